"""Opening a results folder for a run of the driver: proving that the storage made the folder's
tables, and recovering what a killed driver left behind.

A folder's results are continued only from the storage that made them: results beside no journal,
an empty one, one without this study, with fewer trials than ``trials.parquet`` or another spec
hash than ``meta.json`` are refused before anything is written (:func:`open_study`). Trials a
killed driver left RUNNING are told FAIL (``interrupted: driver stopped``) and their parameters
and seeds are enqueued again, so exactly that work is redone, once (:func:`recover`).
"""

from __future__ import annotations

import json
import logging
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from codesign import __version__
from codesign.errors import UserError
from codesign.results.folder import read_meta, refuse_non_files, refuse_outside_links
from codesign.results.schema import (
    ATTR_ERROR,
    ATTR_INTERRUPTED,
    ATTR_MORPHOLOGY,
    ATTR_REDO_OF,
    ATTR_REFERENCE,
    ATTR_RUN,
    ATTR_SEEDS,
    ATTR_SURROGATE,
    INTERRUPTED_MESSAGE,
    STUDY_ATTR,
)
from codesign.results.store import EVALUATIONS_FILE, LEARNING_CURVES_FILE, META_FILE, SPEC_FILE, TRIALS_FILE
from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import error_message
from codesign.study.progress import Counts, Costs
from codesign.study.pruning import Pruning
from codesign.study.spec import _RUN_ONLY_KEYS, StudySpec
from codesign.study.storage import JOURNAL_FILE, LOCK_FILE, journal_path, masked_url, open_storage

__all__ = ["RESULT_FILES", "LOG_FILE", "open_study", "recover", "enqueue_references", "refuse_links",
           "storage_name"]

logger = logging.getLogger("codesign.study.driver")  # the driver's log: its records keep their logger name

#: The run's log (``codesign`` loggers, INFO and up) in the results folder, appended to on resume.
LOG_FILE = "codesign.log"

#: Files whose presence means a results folder holds a study's results.
RESULT_FILES = (TRIALS_FILE, EVALUATIONS_FILE, LEARNING_CURVES_FILE, META_FILE, SPEC_FILE)

Note = Callable[[str], None]


def storage_name(spec: StudySpec) -> str:
    """The storage as a message names it: the journal's path, or the URL without its password."""
    return str(journal_path(spec)) if spec.storage is None else masked_url(spec.storage)


def refuse_links(directory: Path) -> None:
    """The files a run appends to or locks in place (the rest are replaced by rename, which never writes
    through a link) must not be links out of the folder."""
    refuse_outside_links(directory, (JOURNAL_FILE, LOCK_FILE, LOG_FILE, "policies"))
    refuse_non_files(directory, (JOURNAL_FILE, LOCK_FILE, LOG_FILE, *RESULT_FILES))


def open_study(spec: StudySpec, evaluator: Evaluator, note: Note) -> tuple[Any, Any]:
    """The Optuna study of ``spec`` and its storage, created or loaded, once the folder is proven to
    be this study's (a one-line :class:`UserError` otherwise, with nothing written)."""
    import optuna

    results = [name for name in RESULT_FILES if (spec.output_dir / name).exists()]
    journal = journal_path(spec)
    if results and spec.storage is None and (not journal.exists() or journal.stat().st_size == 0):
        raise UserError(_unproven(spec, results, ""))  # before opening it: that would create the journal
    storage = open_storage(spec)
    if spec.name in optuna.study.get_all_study_names(storage):
        study = optuna.load_study(storage=storage, study_name=spec.name)
    elif results:
        raise UserError(_unproven(spec, results, "no record of this study"))
    else:
        study = optuna.create_study(storage=storage, study_name=spec.name,
                                    directions=[o.direction for o in spec.objectives])
    mine = {"design_hash": spec.design_hash(), "evaluator": evaluator.name,
            "codesign_version": __version__, "spec": spec.to_dict()}
    attrs = study.user_attrs.get(STUDY_ATTR)
    where = spec.output_dir if spec.storage is None else masked_url(spec.storage)
    if attrs is None:
        if study.trials:
            raise UserError(f"{where}: study {spec.name!r} exists but was not made by codesign run; use another name")
        if results:
            raise UserError(_unproven(spec, results, "no record of this study"))
        study.set_user_attr(STUDY_ATTR, mine)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # set_metric_names is marked experimental
            study.set_metric_names([o.label for o in spec.objectives])
    else:
        if attrs.get("evaluator") != evaluator.name:
            raise UserError(f"{where}: the study was run with the {attrs.get('evaluator')} evaluator, not "
                            f"{evaluator.name}; use another output folder")
        if attrs.get("design_hash") != mine["design_hash"]:
            old_spec = attrs.get("spec", {})
            changed = ", ".join(_differences(old_spec, mine["spec"])) or "?"
            hint = ""
            if "draw" not in (old_spec.get("evaluation") or {}) and spec.evaluation.draw != "shared":
                # Studies made before per-body draws were all shared; their specs say nothing of it.
                hint = ("; it was made before evaluation.draw existed, when every draw was shared: add "
                        "evaluation: {draw: shared} to its spec to continue it")
            raise UserError(f"{where}: the study was started with a different spec (changed: {changed}); only "
                            "n_trials, executor, storage, output and audit may change on resume; use another name or "
                            f"output{hint}")
        if results:
            _check_tables_match(spec, evaluator, study, note)
    return study, storage


def _unproven(spec: StudySpec, results: list[str], why: str) -> str:
    """The refusal for a folder holding results that the storage cannot show to be this study's."""
    out = spec.output_dir
    if spec.storage is None:
        path = journal_path(spec)
        why = "no journal" if not path.exists() else "an empty journal" if path.stat().st_size == 0 else \
            f"a journal with {why}"
        store = JOURNAL_FILE
    else:
        why = f"storage {masked_url(spec.storage)} with {why}"
        store = "the storage"
    return (f"{out}: holds results ({', '.join(results)}) but {why} (study {spec.name!r}), so this run "
            f"cannot continue them and would overwrite them; to continue, put back the {store} that made "
            "them (committed results folders leave optuna.journal* out), else set another output")


def _check_tables_match(spec: StudySpec, evaluator: Evaluator, study: Any, note: Note) -> None:
    """The folder's tables must be this study's: the same spec and no more trials than it has."""
    import pyarrow.parquet as pq

    out = spec.output_dir
    try:
        meta = read_meta(out)
    except UserError:
        raise
    except (OSError, ValueError) as exc:
        raise UserError(f"{out / META_FILE}: a JSON object written by codesign run, got {error_message(exc)}; "
                        "move it away to continue the study (it is rewritten)") from None
    for key, mine in (("study_name", spec.name), ("spec_hash", spec.design_hash())):
        if meta and meta.get(key) != mine:
            raise UserError(f"{out / META_FILE}: {key}: {mine!r} (the study in {storage_name(spec)}), got "
                            f"{meta.get(key)!r}: these results are another study's; set another output")
    recorded = (meta.get("evaluator") or {}).get("controller") if meta else None
    current = evaluator.describe().get("controller")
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
            note(f"{trials}: unreadable ({error_message(exc)}); rebuilt from {storage_name(spec)}")
            rows = 0
        if rows > len(study.trials):
            raise UserError(f"{trials}: has {rows} trials but {storage_name(spec)} only {len(study.trials)}: "
                            "it is not the storage that made these results; put that one back, else set another "
                            "output")


def _differences(old: Any, new: Any, path: str = "") -> list[str]:
    """Dotted keys whose values differ between two plain specs (design keys only)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            if not path and key in _RUN_ONLY_KEYS:
                continue
            out += _differences(old.get(key), new.get(key), f"{path}.{key}" if path else str(key))
        return out
    return [] if old == new else [path or "(top level)"]


def recover(spec: StudySpec, study: Any, storage: Any, counts: Counts, pruning: Pruning, costs: Costs) -> None:
    """Fail and re-enqueue trials a killed driver left RUNNING; rebuild the counts, the pruning state
    and the cost ledger from the study's trials."""
    from optuna.trial import TrialState

    study_id = storage.get_study_id_from_name(spec.name)
    trials = study.get_trials(deepcopy=False)
    redone = {t.user_attrs.get(ATTR_REDO_OF) for t in trials if ATTR_REDO_OF in t.user_attrs}
    for t in trials:
        if t.state != TrialState.RUNNING:
            continue
        if t.number not in redone:  # a driver killed between enqueue and tell already re-enqueued it
            attrs = {ATTR_REDO_OF: t.number}
            for key in (ATTR_SEEDS, ATTR_REFERENCE):
                if key in t.user_attrs:
                    attrs[key] = t.user_attrs[key]
            study.enqueue_trial(t.params, user_attrs=attrs)
        # Through the storage's public API: a RUNNING trial of another process has no Trial handle here.
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, t.number)
        storage.set_trial_user_attr(trial_id, ATTR_INTERRUPTED, True)
        storage.set_trial_user_attr(trial_id, ATTR_ERROR, INTERRUPTED_MESSAGE)
        study.tell(t.number, state=TrialState.FAIL)
        logger.warning("trial %d was left running by a stopped driver: FAIL, queued again", t.number)
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        morph = t.user_attrs.get(ATTR_MORPHOLOGY)
        if ATTR_REFERENCE in t.user_attrs:
            morph = None  # reference designs stay out of the quotas and the duplicate check
        if t.state == TrialState.COMPLETE:
            counts.complete += 1
            if morph and (t.user_attrs.get(ATTR_RUN) or {}).get("wall_seconds") is not None:
                costs.body(float(t.user_attrs[ATTR_RUN]["wall_seconds"]))  # an earlier run's cost
            if morph:
                pruning.admit(t.number, morph["key"], morph["n_legs"], t.user_attrs.get(ATTR_SURROGATE, {}))
        elif t.state == TrialState.PRUNED:
            counts.pruned += 1
            if morph:
                pruning.seen(t.number, morph["key"])
        elif t.state == TrialState.FAIL:
            if t.user_attrs.get(ATTR_INTERRUPTED):
                counts.interrupted += 1
            else:
                counts.failed += 1
                if morph:
                    pruning.seen(t.number, morph["key"])


def enqueue_references(spec: StudySpec, study: Any) -> int:
    """Queue the spec's reference designs that the storage has no trial for (run first, once);
    returns how many reference trials are waiting."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    have = {t.user_attrs.get(ATTR_REFERENCE) for t in trials}
    pending = sum(1 for t in trials if t.state == TrialState.WAITING and ATTR_REFERENCE in t.user_attrs)
    for ref in spec.reference_specs():
        if ref not in have:
            study.enqueue_trial({}, user_attrs={ATTR_REFERENCE: ref})
            pending += 1
    return pending
