"""The one reader of a results folder's files, shared by ``status``, ``analyze``, ``figures``,
``report``, ``audit`` and ``run``.

Each file is read in one place, and a damaged one gives one line naming it and what to do about
it (a :class:`~codesign.errors.UserError`, or a note where the reader can go on). The journal
(``optuna.journal``) is the study's single source of truth: its records are validated before
Optuna replays them (Optuna's replay asserts on an unknown ``op_code`` and raises ``KeyError`` on
a record without its keys), and the Parquet tables, when damaged or missing, are rebuilt from it in
memory wherever it is intact. Nothing here writes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable

from codesign.errors import UserError
from codesign.config import Context, read_yaml
from datetime import datetime
import yaml

__all__ = ["JOURNAL_FILE", "META_FILE", "SPEC_FILE", "check_journal", "journal_problem", "read_meta", "read_spec",
           "journal_trials", "tables_from_journal", "refuse_outside_links", "refuse_non_files"]

JOURNAL_FILE = "optuna.journal"
META_FILE = "meta.json"
SPEC_FILE = "spec.yaml"

#: Keys (and their JSON types) each Optuna journal operation needs when replayed, by ``op_code``
#: (``optuna.storages.journal.JournalOperation``, 0-10; 10 is skipped by the replay).
_OPS: dict[int, dict[str, tuple[type, ...]]] = {
    0: {"study_name": (str,), "directions": (list,)},
    1: {"study_id": (int,)},
    2: {"study_id": (int,), "user_attr": (dict,)},
    3: {"study_id": (int,), "system_attr": (dict,)},
    4: {"study_id": (int,), "datetime_start": (str, type(None))},
    5: {"trial_id": (int,), "param_name": (str,), "param_value_internal": (int, float), "distribution": (str,)},
    6: {"trial_id": (int,), "state": (int,), "values": (list, type(None))},
    7: {"trial_id": (int,), "step": (int,), "intermediate_value": (int, float, type(None))},
    8: {"trial_id": (int,), "user_attr": (dict,)},
    9: {"trial_id": (int,), "system_attr": (dict,)},
    10: {},
}
_ONE_ATTR = ("user_attr", "system_attr")


def record_problem(line: bytes) -> str | None:
    """Why one journal line is not a record Optuna can replay, or None when it is."""
    try:
        rec = json.loads(line)
    except ValueError:  # JSONDecodeError and UnicodeDecodeError
        return "not JSON"
    if not isinstance(rec, dict):
        return f"not a JSON object ({type(rec).__name__})"
    op = rec.get("op_code")
    if isinstance(op, bool) or not isinstance(op, int) or op not in _OPS:
        return f"op_code {json.dumps(op)[:20]} is none of Optuna's journal operations (0-10)"
    if not isinstance(rec.get("worker_id"), str):
        return "no worker_id string"
    for key, types in _OPS[op].items():
        if key not in rec:
            return f"op_code {op} without its key {key!r}"
        value = rec[key]
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            return f"op_code {op}: {key!r} has the wrong type ({type(value).__name__})"
        if key in _ONE_ATTR and len(value) != 1:
            return f"op_code {op}: {key!r} holds {len(value)} attributes, not 1"
    if op == 6:
        state = rec["state"]
        if not 0 <= state <= 4:
            return f"op_code 6: state {state} is no trial state"
        # Optuna's replay reads the start time of a trial set RUNNING and the end time of a finished one.
        need = "datetime_start" if state == 0 else "datetime_complete" if state in (1, 2, 3) else None
        if need is not None and not _iso(rec.get(need)):
            return f"op_code 6: state {state} without a {need} timestamp"
    if op == 4:
        for key in ("datetime_start", "datetime_complete"):
            if rec.get(key) is not None and not _iso(rec[key]):
                return f"op_code 4: {key!r} is not a timestamp"
    return None


def _iso(value: Any) -> bool:

    if not isinstance(value, str):
        return False
    try:
        datetime.fromisoformat(value)
    except ValueError:
        return False
    return True


def split_records(data: bytes) -> tuple[int, list[bytes], tuple[int, str] | None]:
    """A journal's bytes as (where its last whole line ends, its whole lines, the first damaged one as
    (index, why) or None); what follows the last newline is a torn tail, not a line."""
    end = data.rfind(b"\n") + 1
    lines = data[:end].split(b"\n")[:-1]
    for i, line in enumerate(lines):
        why = record_problem(line)
        if why is not None:
            return end, lines, (i, why)
    return end, lines, None


def journal_problem(path: Path, *, allow_torn_tail: bool = True) -> str | None:
    """The first damaged record of the journal at ``path`` as "line N of M: why", or None.

    A last line without its newline is a torn append (a kill mid-write), which the driver cuts
    and readers skip; it is damage only when ``allow_torn_tail`` is False."""
    data = path.read_bytes()
    end, lines, bad = split_records(data)
    if bad is not None:
        return f"line {bad[0] + 1} of {len(lines)} is not a journal record ({bad[1]})"
    if data[end:] and not allow_torn_tail:
        return "its last line is torn"
    return None


def check_journal(path: Path) -> None:
    """Raise a one-line UserError when a journal record is damaged (a torn last line is not)."""
    why = journal_problem(path)
    if why is not None:
        raise UserError(f"{path}: {why}; it is damaged, not just cut off: restore the journal from a copy, or "
                        "move the folder away and run the study again")


def read_meta(directory: str | Path) -> dict[str, Any]:
    """meta.json of a results folder, or {} when there is none yet; a damaged one is a UserError."""
    path = Path(directory) / META_FILE
    if not path.is_file():
        return {}
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: a JSON object written by codesign run, got {_short(exc)}; move it away (the "
                        "next codesign run writes it again)") from None
    if not isinstance(meta, dict):
        raise UserError(f"{path}: a JSON object written by codesign run, got a JSON {type(meta).__name__}; move it "
                        "away (the next codesign run writes it again)")
    return meta


def read_spec(directory: str | Path) -> dict[str, Any]:
    """The resolved spec (spec.yaml) of a results folder as plain data; missing or damaged: a UserError."""


    path = Path(directory) / SPEC_FILE
    if not path.is_file():
        raise UserError(f"{directory}: a results folder written by codesign run, got no {SPEC_FILE}")
    try:
        spec = read_yaml(path, Context(str(path), path.parent))
    except UserError as exc:
        raise UserError(f"{exc}; restore {SPEC_FILE} or rerun codesign run on the study's spec, which writes it "
                        "again") from None
    except yaml.YAMLError as exc:  # pragma: no cover - read_yaml turns these into SpecError
        raise UserError(f"{path}: valid YAML, got {_short(exc)}") from None
    if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
        raise UserError(f"{path}: a study spec with a name, got {type(spec).__name__}; restore {SPEC_FILE} or rerun "
                        "codesign run on the study's spec, which writes it again")
    for key in ("objectives", "surrogate", "search_space"):
        if key in spec and spec[key] is not None and not isinstance(spec[key], (dict, list)):
            raise UserError(f"{path}: {key}: a mapping or list, got {spec[key]!r:.40}; restore {SPEC_FILE} or rerun "
                            "codesign run on the study's spec")
    return spec


def journal_trials(directory: str | Path, name: str | None) -> tuple[list[Any], dict[str, Any]] | None:
    """``(trials, codesign study attributes)`` of study ``name`` (None: the journal's only study) in the
    folder's journal, or None when the folder has no journal or the journal no such study. A damaged
    record is a UserError; the journal is replayed only once every record checks out."""
    path = Path(directory) / JOURNAL_FILE
    if not path.is_file() or path.stat().st_size == 0:
        return None
    check_journal(path)
    import optuna
    from optuna.storages.journal import JournalFileBackend

    from codesign.results.schema import STUDY_ATTR

    storage = optuna.storages.JournalStorage(JournalFileBackend(str(path)))
    try:
        names = optuna.study.get_all_study_names(storage)
        if name is None:
            if len(names) != 1:
                return None
            name = names[0]
        if name not in names:
            return None
        study = optuna.load_study(study_name=name, storage=storage)
        return study.get_trials(deepcopy=False), dict(study.user_attrs.get(STUDY_ATTR) or {})
    except (KeyError, ValueError, TypeError, AttributeError, IndexError) as exc:
        # Records of the right shape that still do not replay (a trial id no study has, a state
        # change of a finished trial): damage Optuna's replay meets first.
        raise UserError(f"{path}: its records do not replay ({type(exc).__name__}: {_short(exc)}); restore the "
                        "journal from a copy, or move the folder away and run the study again") from None


def tables_from_journal(directory: str | Path, name: str | None) -> tuple[Any, Any, Any] | None:
    """``(trials, evaluations, learning curves)`` Arrow tables rebuilt from the journal, or None
    without a journal of this study (what ``codesign run`` writes from the same trials)."""
    found = journal_trials(directory, name)
    if found is None:
        return None
    trials, attrs = found
    from codesign.results.store import evaluations_table, learning_curves_table, trials_table

    spec = attrs.get("spec") or {}
    metrics = [o.get("metric") for o in spec.get("objectives") or [] if isinstance(o, dict)]
    kinds: dict[str, str] = {}
    for t in trials:
        for key, dist in t.distributions.items():
            kinds.setdefault(key, _param_kind(dist))
    return trials_table(trials, kinds, metrics), evaluations_table(trials), learning_curves_table(trials)


def _param_kind(dist: Any) -> str:
    from optuna.distributions import FloatDistribution, IntDistribution

    if isinstance(dist, FloatDistribution):
        return "float"
    if isinstance(dist, IntDistribution):
        return "int"
    choices = getattr(dist, "choices", ())
    if choices and all(isinstance(c, int) and not isinstance(c, bool) for c in choices):
        return "int"  # a categorical leg count
    if choices and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in choices):
        return "float"
    return "str"


def refuse_outside_links(directory: Path, names: tuple[str, ...], what: Callable[[str], str] | None = None) -> None:
    """Refuse to write in ``directory`` when one of ``names`` there is a symbolic link: a write through it
    (an append, a truncation, a lock) would change a file outside the results folder."""
    for name in names:
        path = directory / name
        if os.path.islink(path):
            target = os.readlink(path)
            raise UserError(f"{path}: a symbolic link (to {target}); codesign writes nothing through a link out of a "
                            f"results folder: replace it with the file itself{what(name) if what else ''}")


def refuse_non_files(directory: Path, names: tuple[str, ...]) -> None:
    """Refuse to run when one of ``names`` in ``directory`` exists but is not a regular file (a folder,
    a FIFO): the rename or append that writes it would fail half-way through the run."""
    for name in names:
        path = directory / name
        if os.path.lexists(path) and not os.path.islink(path) and not path.is_file():
            kind = "a folder" if path.is_dir() else "not a regular file"
            raise UserError(f"{path}: {kind} where codesign run keeps its file; move it away to continue the study"
                            + (" (the tables are rebuilt from the journal)" if name.endswith(".parquet") else ""))


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:160]
