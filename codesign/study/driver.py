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

Opening and proving a folder and recovering a killed run are :mod:`codesign.study.opening`'s;
``meta.json`` is :mod:`codesign.study.provenance`'s. Under the driver lock a journal lock left by a
killed driver is removed and a torn last journal record is cut (said on stderr).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import math
import os
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from codesign import __version__
from codesign.environment import numerical_environment
from codesign.errors import UserError
from codesign.fileio import atomic_write_text, owned_folder, strict_json
from codesign.isotropy import surrogate_report
from codesign.morphology import Morphology
from codesign.results.schema import (
    ATTR_ERROR,
    ATTR_EVALUATIONS,
    ATTR_MORPHOLOGY,
    ATTR_PRUNE_REASON,
    ATTR_REFERENCE,
    ATTR_RUN,
    ATTR_SEEDS,
    ATTR_SURROGATE,
    ATTR_TRACEBACK,
    EVALUATION_METRICS,
)
from codesign.results.store import ResultStore
from codesign.study.evaluators import Evaluator
from codesign.study.executors import Executor, Job, make_executor
from codesign.study.executors.base import error_message, full_traceback
from codesign.study.checks import output_parent_to_make
from codesign.study.ledger import body_seconds, contention, read_ledger
from codesign.study.progress import PROGRESS_FILE, Counts, Progress
from codesign.study.opening import LOG_FILE, RESULT_FILES, enqueue_references, open_study, recover, refuse_links
from codesign.study.provenance import Provenance
from codesign.study.pruning import Pruning
from codesign.study.spec import StudySpec, derive_seed, make_sampler
from codesign.study.storage import (
    JOURNAL_FILE,
    LOCK_FILE,
    DriverLock,
    clear_stale_journal_lock,
    driver_pid,
    journal_path,
    open_storage,
    repair_journal_tail,
)
from codesign.config import thaw

__all__ = ["run_study", "StudySummary", "JOURNAL_FILE", "LOCK_FILE", "LOG_FILE", "RESULT_FILES", "open_storage",
           "journal_path", "morphology_key", "driver_pid"]

logger = logging.getLogger(__name__)
#: Seconds between two writes of ``progress.json``.
PROGRESS_INTERVAL_S = 2.0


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
    if spec.evaluation.draw != "shared" and not evaluator.takes_draw():
        raise UserError(f"evaluation.draw: {spec.evaluation.draw} needs an evaluator that takes eval_draw; "
                        f"evaluator {evaluator.name!r} does not (set evaluation.draw: shared)")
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
        self._published = -math.inf
        self.pending_references = 0
        self.study: Any = None
        self.storage: Any = None
        self.store: ResultStore | None = None
        self.resources = _resources(spec) if spec.needs_simulation else {}
        #: This (the driver's) machine's, recorded per run; each worker's comes with its outcomes.
        self.environment = numerical_environment()
        self.meta = Provenance(spec, evaluator, self.environment, self._note)

    # -- the run -------------------------------------------------------------------------
    def run(self) -> StudySummary:
        start = time.monotonic()
        started = datetime.now(timezone.utc).isoformat(timespec="seconds")
        if self.executor is None and self.spec.needs_simulation:
            self.executor = make_executor(self.spec.executor, self.evaluator)
        self.progress.costs.capacity = self._capacity()
        self.progress.costs.to_fill = self.pruning.trials_to_fill
        try:
            root = output_parent_to_make(self.spec)
            if root is not None:  # results/ of .../results/<name>: run owns the results root too
                root.mkdir(exist_ok=True)
            owned_folder(self.spec.output_dir)  # any other parent must exist (checked at load)
            refuse_links(self.spec.output_dir)
            with DriverLock(self.spec.output_dir), contextlib.ExitStack() as log:
                if self.spec.storage is None:
                    clear_stale_journal_lock(journal_path(self.spec), self._note)
                    repair_journal_tail(journal_path(self.spec), self._note)
                self.study, self.storage = open_study(self.spec, self.evaluator, self._note)
                # Only once the folder is known to be this study's: a refused run leaves it as it was.
                log.enter_context(_log_to(self.spec.output_dir / LOG_FILE))
                logger.info("study %s: run started (codesign %s, evaluator %s, output %s)", self.spec.name,
                            __version__, self.evaluator.name, self.spec.output_dir)
                self.store = ResultStore(self.spec.output_dir, self.space.param_types(),
                                         [o.key for o in self.spec.objectives], self.write_interval_s)
                self.store.write_spec(self.spec.to_dict())
                self.meta.attach(self.store, self.study)
                self.meta.check_environment()
                # This part is recorded before it computes anything (codesign.study.provenance).
                self.meta.write({"started": started, "finished": None, "wall_seconds": None, "told": 0,
                                  "stopped": "running", "environment": self.environment})
                stopped = "interrupted"  # unless the loop returns: a signal or an error ends this part
                try:
                    recover(self.spec, self.study, self.storage, self.counts, self.pruning, self.progress.costs)
                    self._read_ledger()
                    self.pending_references = enqueue_references(self.spec, self.study)
                    n_existing = len(self.study.get_trials(deepcopy=False))
                    seed = derive_seed(self.spec.seed, "sampler") if self.spec.sampler.type == "qmc" else \
                        derive_seed(self.spec.seed, "sampler", n_existing)  # a resumed run must not replay the first draws
                    self.study.sampler = make_sampler(self.spec, seed)
                    self._loop()
                    stopped = self._stop_reason() or "stopped"
                finally:
                    self.store.write(self.study.get_trials(deepcopy=False))
                    self.progress.close(self.counts, self.pruning.open_slots())
                    # The estimate is for a running study: a finished folder keeps only its results.
                    (self.spec.output_dir / PROGRESS_FILE).unlink(missing_ok=True)
                    # Every part of a study run in parts is recorded, an interrupted one too.
                    wall = time.monotonic() - start
                    logger.info("study %s: %s after %.1f s; told %d (%s)", self.spec.name, stopped, wall, self.told,
                                self.counts)
                    self.meta.write({"started": started,
                                      "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                                      "wall_seconds": round(wall, 3), "told": self.told, "stopped": stopped,
                                      "environment": self.environment})
        finally:
            if self.owns_executor and self.executor is not None:
                self.executor.close()
        return StudySummary(self.spec.output_dir, self.counts, stopped, self.told, wall, self.evaluator.name)

    def _read_ledger(self) -> None:
        """What a body costs before this run has finished one: the cost ledger of earlier rows."""
        if not self.spec.needs_simulation or self.evaluator.name == "fake":
            return  # nothing simulated, or made-up numbers in no time: no earlier row says what they cost
        ledger = read_ledger(self.spec.output_dir)
        costs = self.progress.costs
        # The load now, with this run's workers added (they are not running yet), is a floor for the
        # load later, which counts them.
        floor = contention(self._capacity())
        core = body_seconds(ledger, self.spec)
        costs.ledger, costs.ledger_rows = core, len(ledger)
        costs.slowdown = lambda: max(floor, contention(0))
        costs.leg_counts = tuple(self.space.leg_count_values())
        if core:
            logger.info("study %s: cost ledger of %d earlier rows (%s): %s core-s per body by leg count, x %.2f for "
                        "the load on this machine", self.spec.name, len(ledger), ", ".join(ledger.sources),
                        ", ".join(f"{n}: {v:.1f}" for n, v in sorted(core.items())), floor)

    def _publish(self, force: bool = False) -> None:
        """The progress line's time left in ``progress.json``, for ``codesign status`` (at most every
        few seconds; removed when the run ends)."""
        now = time.monotonic()
        if not force and now - self._published < PROGRESS_INTERVAL_S:
            return
        self._published = now
        est = self.progress.estimate(self._live_counts(), self.pruning.open_slots())
        est.update(updated=datetime.now(timezone.utc).isoformat(timespec="seconds"), pid=os.getpid())
        try:
            atomic_write_text(self.spec.output_dir / PROGRESS_FILE, strict_json(est) + "\n")
        except OSError as exc:  # a full disk: the estimate is not worth stopping the study for
            logger.debug("progress.json not written: %s", exc)

    def _note(self, text: str) -> None:
        print(f"codesign: {text}", file=self.notes, flush=True)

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
            self._publish()

    def _live_counts(self) -> Counts:
        self.counts.running = len(self.running)
        return self.counts

    def _after_tell(self) -> None:
        self.store.maybe_write(lambda: self.study.get_trials(deepcopy=False))
        self.progress.update(self._live_counts(), self.pruning.open_slots())
        self._publish()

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
        self.progress.costs.submitted(trial.number, morph.n_legs)
        if reference is None:
            self.pruning.admit(trial.number, key, morph.n_legs, sur)
        if not self.spec.needs_simulation:
            self._complete(trial, morph.n_legs, sur, [])
            self.progress.costs.body(time.perf_counter() - asked, trial.number)
            return
        self.executor.submit(Job(
            number=trial.number, morphology=morph.to_dict(), tasks=tuple(self.spec.tasks),
            controllers=tuple(c.plain() for c in self.spec.controllers),
            train_seed=int(seeds["train"]), eval_episodes=self.spec.evaluation.episodes, eval_seed=int(seeds["eval"]),
            task_overrides=_plain(self.spec.task_overrides), eval_draw=self.spec.evaluation.draw,
            resources=self.resources,
        ))
        self.running[trial.number] = (trial, morph.n_legs, sur)

    def _finish(self, outcome: Any) -> None:
        trial, n_legs, sur = self.running.pop(outcome.number)
        results = outcome.results or []
        if outcome.error is None:
            self.progress.costs.body(float(outcome.wall_seconds), outcome.number)
        else:
            self.progress.costs.ended(outcome.number)
        trial.set_user_attr(ATTR_RUN, {
            "worker": outcome.worker, "wall_seconds": outcome.wall_seconds,
            "train_seconds": sum(float(r["train_seconds"]) for r in results) if results else None,
            "eval_seconds": sum(float(r["eval_seconds"]) for r in results) if results else None,
            "environment": self.meta.worker_environment(outcome),
        })
        if outcome.error is not None:
            self.pruning.release(outcome.number)
            self._fail(trial, outcome.error, outcome.traceback)
            return
        self._save_policies(trial, results)
        self._complete(trial, n_legs, sur, results)

    def _save_policies(self, trial: Any, results: list[dict[str, Any]]) -> None:
        """Each controller's learned artefact for each task, written by that controller's own agent
        (``policies/trial-NNNNN-TASK[-CONTROLLER].npz``) before the trial is told."""
        if not any(r.get("policy") for r in results):
            return  # nothing learned (planners, the fake evaluator): keep codesign.control (and MuJoCo) unimported
        from codesign.control.registry import get_controller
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
            owned_folder(path.parent)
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
    from codesign.control.registry import make_controller

    cpus, gpus = 0.0, 0.0
    for c in spec.controllers:
        res = make_controller(c.type, c.settings).resources()
        cpus, gpus = max(cpus, res.cpus), max(gpus, res.gpus)
    return {"cpus": cpus, "gpus": gpus}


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

    return thaw(value)
