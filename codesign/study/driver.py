"""The study driver: owns the Optuna study and talks to it with ask/tell only.

For each asked trial it derives the trial's seeds, builds the morphology from the search space,
computes the surrogate metrics (cached per morphology), applies the pruning rules and either
tells PRUNED (reason in the ``prune_reason`` user attribute) or hands a :class:`Job` to the
executor; outcomes are told as they arrive, up to ``executor.capacity`` trials at once. Workers
never touch the storage. Everything a trial needs to be rebuilt (seeds, morphology, surrogate,
results) is stored as Optuna user attributes, and the Parquet tables are rebuilt from them.

Resume: running the same spec again loads the study. COMPLETE and PRUNED trials stay. Trials a
killed driver left RUNNING are told FAIL (``interrupted: driver stopped``) and their parameters
and seeds are enqueued again (``study.enqueue_trial``), so exactly that work is redone, once.
``n_trials`` counts finished trials: COMPLETE, PRUNED and FAIL except the interrupted ones.

A folder's results are continued only from the storage that made them: results beside no journal,
an empty one, one without this study, with fewer trials than ``trials.parquet`` or another spec
hash than ``meta.json`` are refused before anything is written. Under the driver lock a journal
lock left by a killed driver is removed and a torn last journal record is cut (said on stderr).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import platform
import sys
import time
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from codesign import __version__
from codesign.environment import environment_id, numerical_environment, resume_note, worker_note
from codesign.errors import UserError
from codesign.isotropy import surrogate_report
from codesign.morphology import Morphology
from codesign.results.schema import (
    ATTR_ERROR,
    ATTR_EVALUATIONS,
    ATTR_INTERRUPTED,
    ATTR_MORPHOLOGY,
    ATTR_PRUNE_REASON,
    ATTR_REDO_OF,
    ATTR_REFERENCE,
    ATTR_RUN,
    ATTR_SEEDS,
    ATTR_SURROGATE,
    ATTR_TRACEBACK,
    EVALUATION_METRICS,
    INTERRUPTED_MESSAGE,
    STUDY_ATTR,
)
from codesign.results.folder import read_meta
from codesign.results.store import (
    EVALUATIONS_FILE,
    LEARNING_CURVES_FILE,
    META_FILE,
    SPEC_FILE,
    TRIALS_FILE,
    ResultStore,
)
from codesign.study.evaluators import Evaluator
from codesign.study.executors import Executor, Job, make_executor
from codesign.study.executors.base import error_message, full_traceback
from codesign.study.progress import Counts, Progress
from codesign.study.pruning import Pruning
from codesign.study.spec import StudySpec, derive_seed, make_sampler
from codesign.study.storage import (
    JOURNAL_FILE,
    LOCK_FILE,
    DriverLock,
    clear_stale_journal_lock,
    driver_pid,
    journal_path,
    masked_url,
    open_storage,
    repair_journal_tail,
)

__all__ = ["run_study", "StudySummary", "JOURNAL_FILE", "LOCK_FILE", "LOG_FILE", "RESULT_FILES", "open_storage",
           "journal_path", "morphology_key", "driver_pid"]

#: The run's log (``codesign`` loggers, INFO and up) in the results folder, appended to on resume.
LOG_FILE = "codesign.log"

logger = logging.getLogger(__name__)

#: Files whose presence means a results folder holds a study's results.
RESULT_FILES = (TRIALS_FILE, EVALUATIONS_FILE, LEARNING_CURVES_FILE, META_FILE, SPEC_FILE)


@dataclass(frozen=True)
class StudySummary:
    """How a run of the driver ended."""

    output_dir: Path
    counts: Counts
    stopped: str
    told: int
    wall_seconds: float
    evaluator: str


def morphology_key(morphology: Morphology) -> str:
    """A short hex digest of :meth:`Morphology.key` (stored per trial for duplicate checks)."""
    return hashlib.sha1(morphology.key()).hexdigest()


def run_study(spec: StudySpec, evaluator: Evaluator, *, executor: Executor | None = None, progress: bool = True,
              stream: TextIO | None = None, write_interval_s: float = 2.0) -> StudySummary:
    """Run (or continue) the study of ``spec`` until ``n_trials`` trials are finished.

    Args:
      spec: a loaded :class:`StudySpec`.
      evaluator: what evaluates dispatched trials (:class:`SimEvaluator` or :class:`FakeEvaluator`).
      executor: where jobs run; ``None`` makes the one ``spec.executor`` names (and closes it after).
      progress: print the progress line on ``stream`` (default stderr).
      write_interval_s: the Parquet tables are rewritten at most this often (and at the end).
    """
    if not isinstance(spec, StudySpec):
        raise TypeError(f"spec must be a StudySpec, got {type(spec).__name__}")
    if not isinstance(evaluator, Evaluator):
        raise TypeError(f"evaluator must be an Evaluator, got {type(evaluator).__name__}")
    if spec.needs_simulation:
        evaluator.check_available()
    return _Driver(spec, evaluator, executor, Progress(spec.name, spec.n_trials, stream, progress), write_interval_s,
                   stream if stream is not None else sys.stderr).run()


class _Driver:
    def __init__(self, spec: StudySpec, evaluator: Evaluator, executor: Executor | None, progress: Progress,
                 write_interval_s: float, notes: TextIO) -> None:
        self.spec = spec
        self.notes = notes
        self.evaluator = evaluator
        self.executor = executor
        self.owns_executor = executor is None
        self.progress = progress
        self.write_interval_s = write_interval_s
        self.space = spec.search_space
        self.metrics = spec.surrogate.metrics
        self.pruning = Pruning(spec.surrogate.prune, spec.min_leg_angle_deg, self.space.leg_count_values())
        self.counts = Counts()
        self.running: dict[int, tuple[Any, int, dict[str, float]]] = {}
        self.cache: dict[str, dict[str, float]] = {}
        self.told = 0
        self.pending_references = 0
        self.study: Any = None
        self.storage: Any = None
        self.store: ResultStore | None = None
        self.run_index: int | None = None  # this part's entry in meta.json runs (_write_meta)
        self.resources = _resources(spec) if spec.needs_simulation else {}
        #: This (the driver's) machine's, recorded per run; each worker's comes with its outcomes.
        self.environment = numerical_environment()
        #: Every numerical environment this run has seen, by id: the driver's and its workers'.
        self.environments: dict[str, dict[str, Any]] = {environment_id(self.environment): self.environment}

    # -- the run -------------------------------------------------------------------------
    def run(self) -> StudySummary:
        start = time.monotonic()
        started = datetime.now(timezone.utc).isoformat(timespec="seconds")
        if self.executor is None and self.spec.needs_simulation:
            self.executor = make_executor(self.spec.executor, self.evaluator)
        self.progress.costs.capacity = self._capacity()
        self.progress.costs.to_fill = self.pruning.trials_to_fill
        try:
            self.spec.output_dir.mkdir(parents=True, exist_ok=True)
            _refuse_links(self.spec.output_dir)
            with DriverLock(self.spec.output_dir), contextlib.ExitStack() as log:
                if self.spec.storage is None:
                    clear_stale_journal_lock(journal_path(self.spec), self._note)
                    repair_journal_tail(journal_path(self.spec), self._note)
                self.study = self._open_study()
                # Only once the folder is known to be this study's: a refused run leaves it as it was.
                log.enter_context(_log_to(self.spec.output_dir / LOG_FILE))
                logger.info("study %s: run started (codesign %s, evaluator %s, output %s)", self.spec.name,
                            __version__, self.evaluator.name, self.spec.output_dir)
                self.store = ResultStore(self.spec.output_dir, self.space.param_types(),
                                         [o.key for o in self.spec.objectives], self.write_interval_s)
                self.store.write_spec(self.spec.to_dict())
                self._check_environment()
                # This part is recorded before it computes anything (see _write_meta).
                self._write_meta({"started": started, "finished": None, "wall_seconds": None, "told": 0,
                                  "stopped": "running", "environment": self.environment})
                stopped = "interrupted"  # unless the loop returns: a signal or an error ends this part
                try:
                    self._recover()
                    self._enqueue_references()
                    n_existing = len(self.study.get_trials(deepcopy=False))
                    seed = derive_seed(self.spec.seed, "sampler") if self.spec.sampler.type == "qmc" else \
                        derive_seed(self.spec.seed, "sampler", n_existing)  # a resumed run must not replay the first draws
                    self.study.sampler = make_sampler(self.spec, seed)
                    self._loop()
                    stopped = self._stop_reason() or "stopped"
                finally:
                    self.store.write(self.study.get_trials(deepcopy=False))
                    self.progress.close(self.counts, self.pruning.open_slots())
                    # Every part of a study run in parts is recorded, an interrupted one too.
                    wall = time.monotonic() - start
                    logger.info("study %s: %s after %.1f s; told %d (%s)", self.spec.name, stopped, wall, self.told,
                                self.counts)
                    self._write_meta({"started": started,
                                      "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                                      "wall_seconds": round(wall, 3), "told": self.told, "stopped": stopped,
                                      "environment": self.environment})
        finally:
            if self.owns_executor and self.executor is not None:
                self.executor.close()
        return StudySummary(self.spec.output_dir, self.counts, stopped, self.told, wall, self.evaluator.name)

    def _note(self, text: str) -> None:
        print(f"codesign: {text}", file=self.notes, flush=True)

    def _open_study(self) -> Any:
        import optuna

        results = [name for name in RESULT_FILES if (self.spec.output_dir / name).exists()]
        journal = journal_path(self.spec)
        if results and self.spec.storage is None and (not journal.exists() or journal.stat().st_size == 0):
            raise UserError(self._unproven(results, ""))  # before opening it: that would create the journal
        storage = self.storage = open_storage(self.spec)
        if self.spec.name in optuna.study.get_all_study_names(storage):
            study = optuna.load_study(storage=storage, study_name=self.spec.name)
        elif results:
            raise UserError(self._unproven(results, "no record of this study"))
        else:
            study = optuna.create_study(storage=storage, study_name=self.spec.name,
                                        directions=[o.direction for o in self.spec.objectives])
        mine = {"design_hash": self.spec.design_hash(), "evaluator": self.evaluator.name,
                "codesign_version": __version__, "spec": self.spec.to_dict()}
        attrs = study.user_attrs.get(STUDY_ATTR)
        where = self.spec.output_dir if self.spec.storage is None else masked_url(self.spec.storage)
        if attrs is None:
            if study.trials:
                raise UserError(f"{where}: study {self.spec.name!r} exists but was not made by codesign run; use another name")
            if results:
                raise UserError(self._unproven(results, "no record of this study"))
            study.set_user_attr(STUDY_ATTR, mine)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # set_metric_names is marked experimental
                study.set_metric_names([o.label for o in self.spec.objectives])
        else:
            if attrs.get("evaluator") != self.evaluator.name:
                raise UserError(f"{where}: the study was run with the {attrs.get('evaluator')} evaluator, not "
                                f"{self.evaluator.name}; use another output folder")
            if attrs.get("design_hash") != mine["design_hash"]:
                changed = ", ".join(_differences(attrs.get("spec", {}), mine["spec"])) or "?"
                raise UserError(f"{where}: the study was started with a different spec (changed: {changed}); only "
                                "n_trials, executor, storage, output and audit may change on resume; use another name or output")
            if results:
                self._check_tables_match(study)
        return study

    def _storage_name(self) -> str:
        return str(journal_path(self.spec)) if self.spec.storage is None else masked_url(self.spec.storage)

    def _unproven(self, results: list[str], why: str) -> str:
        """The refusal for a folder holding results that the storage cannot show to be this study's."""
        out = self.spec.output_dir
        if self.spec.storage is None:
            path = journal_path(self.spec)
            why = "no journal" if not path.exists() else "an empty journal" if path.stat().st_size == 0 else \
                f"a journal with {why}"
            store = JOURNAL_FILE
        else:
            why = f"storage {masked_url(self.spec.storage)} with {why}"
            store = "the storage"
        return (f"{out}: holds results ({', '.join(results)}) but {why} (study {self.spec.name!r}), so this run "
                f"cannot continue them and would overwrite them; to continue, put back the {store} that made "
                "them (committed results folders leave optuna.journal* out), else set another output")

    def _check_tables_match(self, study: Any) -> None:
        """The folder's tables must be this study's: the same spec and no more trials than it has."""
        import pyarrow.parquet as pq

        out = self.spec.output_dir
        try:
            meta = read_meta(out)
        except UserError:
            raise
        except (OSError, ValueError) as exc:
            raise UserError(f"{out / META_FILE}: a JSON object written by codesign run, got {error_message(exc)}; "
                            "move it away to continue the study (it is rewritten)") from None
        for key, mine in (("study_name", self.spec.name), ("spec_hash", self.spec.design_hash())):
            if meta and meta.get(key) != mine:
                raise UserError(f"{out / META_FILE}: {key}: {mine!r} (the study in {self._storage_name()}), got "
                                f"{meta.get(key)!r}: these results are another study's; set another output")
        recorded = (meta.get("evaluator") or {}).get("controller") if meta else None
        current = self.evaluator.describe().get("controller")
        if recorded is not None and current is not None and recorded != current:
            raise UserError(f"{out / META_FILE}: evaluator.controller: {json.dumps(current, sort_keys=True)} (this "
                            f"installation), got {json.dumps(recorded, sort_keys=True)}: these results were scored with "
                            "another packaged prior or feature map, and a study never mixes controllers; set another "
                            "output, or install the codesign that made them")
        trials = out / TRIALS_FILE
        if trials.exists():
            try:
                rows = pq.read_metadata(trials).num_rows
            except (OSError, ValueError) as exc:
                # The storage already proved the folder this study's (its design hash): a table it cannot
                # read is rebuilt from it, as a missing one is.
                self._note(f"{trials}: unreadable ({error_message(exc)}); rebuilt from {self._storage_name()}")
                rows = 0
            if rows > len(study.trials):
                raise UserError(f"{trials}: has {rows} trials but {self._storage_name()} only {len(study.trials)}: "
                                "it is not the storage that made these results; put that one back, else set another "
                                "output")

    def _killed_run(self, entry: dict[str, Any]) -> dict[str, Any]:
        """What the journal says of a part whose driver died without recording its end."""
        try:
            since = datetime.fromisoformat(str(entry.get("started")))
        except ValueError:
            return {"stopped": "killed"}
        # The trials a part told: not those its own recovery failed for the part before it.
        told = [t.datetime_complete for t in self.study.get_trials(deepcopy=False)
                if t.datetime_complete is not None and t.datetime_complete.astimezone(timezone.utc) >= since
                and not t.user_attrs.get(ATTR_INTERRUPTED)]
        last = max(told).astimezone(timezone.utc) if told else None
        return {"stopped": "killed", "told": len(told),
                "finished": last.isoformat(timespec="seconds") if last else None,
                "wall_seconds": round((last - since).total_seconds(), 3) if last else None,
                "note": "the driver stopped without recording its end (SIGKILL or the machine went down); "
                        "finished is the last trial the journal kept, told counts trials told from its start"}

    def _write_meta(self, run: dict[str, Any] | None) -> None:
        import optuna

        meta = read_meta(self.spec.output_dir)
        now = datetime.now(timezone.utc).isoformat(timespec="seconds")
        meta.setdefault("created", now)
        meta.update({
            "updated": now, "study_name": self.spec.name, "spec_hash": self.spec.design_hash(),
            "codesign_version": __version__, "optuna_version": optuna.__version__, "python": platform.python_version(),
            "evaluator": self.evaluator.describe(), "storage": masked_url(self.spec.storage),
        })
        meta["environments"] = {**(meta.get("environments") or {}), **self.environments}
        if run is not None:
            runs = meta.setdefault("runs", [])
            if self.run_index is None:
                # This part's first entry (``running``). A driver killed outright (SIGKILL, a machine
                # shut down) never replaced its own: the next run, holding the folder's lock, marks it
                # ``killed`` with what the journal kept of it. So every part is recorded.
                for entry in runs:
                    if isinstance(entry, dict) and entry.get("stopped") == "running":
                        entry.update(self._killed_run(entry))
                runs.append(run)
                self.run_index = len(runs) - 1
            else:
                runs[self.run_index] = run
        self.store.write_meta(meta)

    def _check_environment(self) -> None:
        """Say when this part computes in another numerical environment than the study's last part:
        the same seeds then need not give the same scores, though the protocol is the same."""
        text = resume_note(read_meta(self.spec.output_dir).get("runs") or [], self.environment)
        if text:
            text = f"{self.spec.output_dir}: {text}"
            logger.info("%s", text)
            self._note(text)

    # -- resume --------------------------------------------------------------------------
    def _recover(self) -> None:
        """Fail and re-enqueue trials a killed driver left RUNNING; rebuild the counts and pruning state."""
        from optuna.trial import TrialState

        storage = self.storage
        study_id = storage.get_study_id_from_name(self.spec.name)
        trials = self.study.get_trials(deepcopy=False)
        redone = {t.user_attrs.get(ATTR_REDO_OF) for t in trials if ATTR_REDO_OF in t.user_attrs}
        for t in trials:
            if t.state != TrialState.RUNNING:
                continue
            if t.number not in redone:  # a driver killed between enqueue and tell already re-enqueued it
                attrs = {ATTR_REDO_OF: t.number}
                for key in (ATTR_SEEDS, ATTR_REFERENCE):
                    if key in t.user_attrs:
                        attrs[key] = t.user_attrs[key]
                self.study.enqueue_trial(t.params, user_attrs=attrs)
            # Through the storage's public API: a RUNNING trial of another process has no Trial handle here.
            trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, t.number)
            storage.set_trial_user_attr(trial_id, ATTR_INTERRUPTED, True)
            storage.set_trial_user_attr(trial_id, ATTR_ERROR, INTERRUPTED_MESSAGE)
            self.study.tell(t.number, state=TrialState.FAIL)
            logger.warning("trial %d was left running by a stopped driver: FAIL, queued again", t.number)
        for t in sorted(self.study.get_trials(deepcopy=False), key=lambda t: t.number):
            morph = t.user_attrs.get(ATTR_MORPHOLOGY)
            if ATTR_REFERENCE in t.user_attrs:
                morph = None  # reference designs stay out of the quotas and the duplicate check
            if t.state == TrialState.COMPLETE:
                self.counts.complete += 1
                if morph and (t.user_attrs.get(ATTR_RUN) or {}).get("wall_seconds") is not None:
                    self.progress.costs.body(float(t.user_attrs[ATTR_RUN]["wall_seconds"]))  # an earlier run's cost
                if morph:
                    self.pruning.admit(t.number, morph["key"], morph["n_legs"], t.user_attrs.get(ATTR_SURROGATE, {}))
            elif t.state == TrialState.PRUNED:
                self.counts.pruned += 1
                if morph:
                    self.pruning.seen(t.number, morph["key"])
            elif t.state == TrialState.FAIL:
                if t.user_attrs.get(ATTR_INTERRUPTED):
                    self.counts.interrupted += 1
                else:
                    self.counts.failed += 1
                    if morph:
                        self.pruning.seen(t.number, morph["key"])

    def _enqueue_references(self) -> None:
        """Queue the spec's reference designs that the storage has no trial for (run first, once)."""
        from optuna.trial import TrialState

        trials = self.study.get_trials(deepcopy=False)
        have = {t.user_attrs.get(ATTR_REFERENCE) for t in trials}
        self.pending_references = sum(1 for t in trials if t.state == TrialState.WAITING and ATTR_REFERENCE in t.user_attrs)
        for ref in self.spec.reference_specs():
            if ref not in have:
                self.study.enqueue_trial({}, user_attrs={ATTR_REFERENCE: ref})
                self.pending_references += 1

    # -- the loop ------------------------------------------------------------------------
    def _stop_reason(self) -> str | None:
        if self.pruning.full() and not self.pending_references:
            return "all quotas full"
        if self.spec.sampler.type == "grid" and self.study.sampler.is_exhausted(self.study):
            return "grid exhausted"
        if self.counts.finished + len(self.running) >= self.spec.n_trials:
            return "n_trials reached"
        return None

    def _capacity(self) -> int:
        return self.executor.capacity if self.executor is not None else 1

    def _loop(self) -> None:
        while True:
            while len(self.running) < self._capacity() and self._stop_reason() is None:
                self._ask_one()
                self._after_tell()
            if not self.running:
                return
            for outcome in self.executor.wait(timeout_s=1.0):
                self._finish(outcome)
                self._after_tell()
            self.progress.update(self._live_counts(), self.pruning.open_slots())

    def _live_counts(self) -> Counts:
        self.counts.running = len(self.running)
        return self.counts

    def _after_tell(self) -> None:
        self.store.maybe_write(lambda: self.study.get_trials(deepcopy=False))
        self.progress.update(self._live_counts(), self.pruning.open_slots())

    def _seeds(self, number: int) -> dict[str, int]:
        train = self.spec.train_seed
        return {
            "morphology": derive_seed(self.spec.seed, "morphology", number),
            "train": train if train is not None else derive_seed(self.spec.seed, "train", number),
            "eval": self.spec.eval_seed,
        }

    def _surrogate(self, morph: Morphology, key: str) -> dict[str, float]:
        start = time.perf_counter()
        if key not in self.cache:
            report = surrogate_report(morph, n_directions=self.spec.surrogate.n_directions, mvee="eta_mvee" in self.metrics)
            self.cache[key] = {m: float(report[m]) for m in self.metrics}
        return {**self.cache[key], "seconds": time.perf_counter() - start}

    def _ask_one(self) -> None:
        from optuna.trial import TrialState

        trial = self.study.ask()
        asked = time.perf_counter()
        try:
            seeds = trial.user_attrs.get(ATTR_SEEDS)
            if seeds is None:
                seeds = self._seeds(trial.number)
                trial.set_user_attr(ATTR_SEEDS, seeds)
            reference = trial.user_attrs.get(ATTR_REFERENCE)
            if reference is not None:
                from codesign.morphology import parse

                self.pending_references -= 1
                morph = parse(reference)
            else:
                morph = self.space.sample(trial, seeds["morphology"])
            key = morphology_key(morph)
            trial.set_user_attr(ATTR_MORPHOLOGY, {
                "spec": morph.spec, "name": morph.name, "generator": morph.generator, "n_legs": morph.n_legs,
                "seed": morph.seed, "key": key, "directions": morph.directions.ravel().tolist(),
                "force_limits": morph.force_limits.tolist(),
            })
            sur = self._surrogate(morph, key)
            trial.set_user_attr(ATTR_SURROGATE, sur)
            _readable(trial, {"n_legs": morph.n_legs, **{f"surrogate.{m}": v for m, v in sur.items() if m != "seconds"}})
        except (UserError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # A body the search space cannot build, or a surrogate that fails numerically on it, fails
            # alone and the study goes on; anything else is a bug here and stops the study (below).
            self._fail(trial, f"preparing the trial: {error_message(exc)}", full_traceback(exc))
            return
        except Exception as exc:
            self._fail(trial, f"preparing the trial: {error_message(exc)}", full_traceback(exc))
            raise  # a signal (KeyboardInterrupt) is not caught: the trial stays RUNNING and is redone on resume
        angle = math.degrees(morph.min_leg_angle_rad())
        reason = None if reference is not None else self.pruning.reason(key, morph.n_legs, angle, sur)
        if reason is not None:
            trial.set_user_attr(ATTR_PRUNE_REASON, reason)
            logger.debug("trial %d pruned: %s", trial.number, reason)
            self.pruning.seen(trial.number, key)
            self.study.tell(trial, state=TrialState.PRUNED)
            self.counts.pruned += 1
            self.told += 1
            self.progress.costs.pruned(time.perf_counter() - asked)
            return
        self.progress.costs.submitted()
        if reference is None:
            self.pruning.admit(trial.number, key, morph.n_legs, sur)
        if not self.spec.needs_simulation:
            self._complete(trial, morph.n_legs, sur, [])
            self.progress.costs.body(time.perf_counter() - asked)
            return
        self.executor.submit(Job(
            number=trial.number, morphology=morph.to_dict(), tasks=tuple(self.spec.tasks),
            controllers=tuple(c.plain() for c in self.spec.controllers),
            train_seed=int(seeds["train"]), eval_episodes=self.spec.evaluation.episodes, eval_seed=int(seeds["eval"]),
            task_overrides=_plain(self.spec.task_overrides),
            resources=self.resources,
        ))
        self.running[trial.number] = (trial, morph.n_legs, sur)

    def _finish(self, outcome: Any) -> None:
        trial, n_legs, sur = self.running.pop(outcome.number)
        results = outcome.results or []
        if outcome.error is None:
            self.progress.costs.body(float(outcome.wall_seconds))
        trial.set_user_attr(ATTR_RUN, {
            "worker": outcome.worker, "wall_seconds": outcome.wall_seconds,
            "train_seconds": sum(float(r["train_seconds"]) for r in results) if results else None,
            "eval_seconds": sum(float(r["eval_seconds"]) for r in results) if results else None,
            "environment": self._worker_environment(outcome),
        })
        if outcome.error is not None:
            self.pruning.release(outcome.number)
            self._fail(trial, outcome.error, outcome.traceback)
            return
        self._save_policies(trial, results)
        self._complete(trial, n_legs, sur, results)

    def _worker_environment(self, outcome: Any) -> str | None:
        """The id of the numerical environment that computed ``outcome`` (None: not reported). The
        first outcome from an environment other than the driver's is said once, in one line: a
        cluster of unlike nodes gives scores that the same seeds need not repeat on another node."""
        if outcome.environment is None:
            return None
        key, record = outcome.environment
        if key not in self.environments:
            self.environments[key] = record
            text = worker_note(outcome.number, outcome.worker, self.environment, key, record)
            logger.info("%s", text)
            self._note(text)
            self._write_meta(None)
        return key

    def _save_policies(self, trial: Any, results: list[dict[str, Any]]) -> None:
        """Each controller's learned artefact for each task, written by that controller's own agent
        (``policies/trial-NNNNN-TASK[-CONTROLLER].npz``) before the trial is told."""
        if not any(r.get("policy") for r in results):
            return  # nothing learned (planners, the fake evaluator): keep codesign.control (and MuJoCo) unimported
        from codesign.control.base import get_controller
        from codesign.control.io import morphology_fingerprint
        from codesign.results.paths import policy_path

        m = trial.user_attrs.get(ATTR_MORPHOLOGY) or {}
        morph_meta = {k: m.get(k) for k in ("name", "spec", "n_legs")}
        if m.get("directions") is not None:
            morph = Morphology(np.reshape(m["directions"], (-1, 3)), m.get("force_limits"), m.get("name"))
            morph_meta.update(directions=morph.directions.tolist(), fingerprint=morphology_fingerprint(morph))
        default = self.spec.controller().name
        for r in results:
            # check_results named every row's controller; the spec says which type that name is.
            name = str(r["controller"])
            controller = get_controller(self.spec.controller(name).type)
            if not controller.learned:
                continue
            agent = controller.agent_from_result(r, {
                "task": r["task"], "trial": trial.number, "study": self.spec.name, "seed": r.get("train_seed"),
                "morphology": morph_meta, "curve": r.get("curve", []), "controller": name})
            path = policy_path(self.spec.output_dir, trial.number, r["task"], None if name == default else name)
            path.parent.mkdir(parents=True, exist_ok=True)
            agent.save(path)

    def _complete(self, trial: Any, n_legs: int, sur: dict[str, float], results: list[dict[str, Any]]) -> None:
        try:
            values = self._values(n_legs, sur, results)
        except ValueError as exc:
            self.pruning.release(trial.number)
            self._fail(trial, str(exc))
            return
        if results:
            trial.set_user_attr(ATTR_EVALUATIONS, results)
            _readable(trial, {f"{r['task']}.{m}": r.get(m) for r in results for m in EVALUATION_METRICS})
        self.study.tell(trial, values)
        logger.info("trial %d complete: %s", trial.number, ", ".join(f"{v:.4g}" for v in values))
        self.counts.complete += 1
        self.told += 1

    def _fail(self, trial: Any, message: str, traceback_text: str | None = None) -> None:
        from optuna.trial import TrialState

        trial.set_user_attr(ATTR_ERROR, message)
        if traceback_text:
            trial.set_user_attr(ATTR_TRACEBACK, traceback_text)
        logger.warning("trial %d failed: %s", trial.number, message)
        self.study.tell(trial, state=TrialState.FAIL)
        self.counts.failed += 1
        self.told += 1

    def _values(self, n_legs: int, sur: dict[str, float], results: list[dict[str, Any]]) -> list[float]:
        default = self.spec.controller().name
        values = []
        for obj in self.spec.objectives:
            controller = obj.controller or default
            mine = [r for r in results if r.get("controller", default) == controller]
            by_task = {r["task"]: r for r in mine}
            if obj.metric == "n_legs":
                value = float(n_legs)
            elif obj.surrogate:
                value = sur[obj.metric]
            elif obj.task is not None:
                value = float(by_task[obj.task][obj.metric])
            else:
                value = float(sum(float(r[obj.metric]) for r in mine) / len(mine))
            if not math.isfinite(value):
                raise ValueError(f"objective {obj.label} is {value}")
            values.append(value)
        return values


def _resources(spec: StudySpec) -> dict[str, float]:
    """What one trial needs: the most any of the study's controllers declares (they run one after another)."""
    from codesign.control.base import make_controller

    cpus, gpus = 0.0, 0.0
    for c in spec.controllers:
        res = make_controller(c.type, c.settings).resources()
        cpus, gpus = max(cpus, res.cpus), max(gpus, res.gpus)
    return {"cpus": cpus, "gpus": gpus}


def _refuse_links(directory: Path) -> None:
    """The files a run appends to or locks in place (the rest are replaced by rename, which never writes
    through a link) must not be links out of the folder."""
    from codesign.results.folder import refuse_non_files, refuse_outside_links

    refuse_outside_links(directory, (JOURNAL_FILE, LOCK_FILE, LOG_FILE, "policies"))
    refuse_non_files(directory, (JOURNAL_FILE, LOCK_FILE, LOG_FILE, *RESULT_FILES))


@contextlib.contextmanager
def _log_to(path: Path):
    """Copy the ``codesign`` loggers' INFO records into ``path`` for the length of a run."""
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setLevel(logging.INFO)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("codesign")
    old_level = root.level
    if root.getEffectiveLevel() > logging.INFO:
        root.setLevel(logging.INFO)
    root.addHandler(handler)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
        handler.close()


def _readable(trial: Any, attrs: dict[str, Any]) -> None:
    """Flat numeric user attributes, one per metric, for optuna-dashboard's trial view (the tables
    are rebuilt from the structured attributes, not from these)."""
    for key, value in attrs.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            trial.set_user_attr(key, value)


def _plain(value: Any) -> Any:
    from codesign.config import thaw

    return thaw(value)


def _differences(old: Any, new: Any, path: str = "") -> list[str]:
    """Dotted keys whose values differ between two plain specs (design keys only)."""
    from codesign.study.spec import _RUN_ONLY_KEYS

    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            if not path and key in _RUN_ONLY_KEYS:
                continue
            out += _differences(old.get(key), new.get(key), f"{path}.{key}" if path else str(key))
        return out
    return [] if old == new else [path or "(top level)"]
