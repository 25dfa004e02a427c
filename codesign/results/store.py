"""The one module that writes a study's result files, always write-then-rename.

The tables are rebuilt from the Optuna trials (the storage is the single source of truth), so a
killed driver never leaves them disagreeing with the study: at worst they are a few seconds old.
Every file is written to a hidden temporary name in the same folder (:func:`codesign.fileio.atomic_path`),
flushed to disk and moved over the old one, so a reader sees the old or the new file, never a torn one.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import yaml

from codesign.fileio import atomic_path
from codesign.results.schema import (
    ATTR_EVALUATIONS,
    ATTR_ERROR,
    ATTR_MORPHOLOGY,
    ATTR_PRUNE_REASON,
    ATTR_REFERENCE,
    ATTR_RUN,
    ATTR_SURROGATE,
    ATTR_TRACEBACK,
    EPISODES_FILE,
    EVALUATION_METRICS,
    EVALUATIONS_SCHEMA,
    LEARNING_CURVES_SCHEMA,
    LEGACY_CONTROLLER,
    SURROGATE_COLUMNS,
    TRIAL_STATES,
    objective_column,
    param_column,
    trials_schema,
)

__all__ = [
    "TRIALS_FILE", "EVALUATIONS_FILE", "SPEC_FILE", "META_FILE", "ResultStore", "trials_table",
    "evaluations_table", "learning_curves_table", "LEARNING_CURVES_FILE", "write_table", "write_text",
    "RESCORED_FILE", "evaluation_rows", "conform", "merge_rescored", "EPISODES_FILE", "episodes_table", "add_episodes",
    "RESCORED_CURVES_FILE", "curve_rows", "conform_curves", "merge_rescored_curves",
]

TRIALS_FILE = "trials.parquet"
EVALUATIONS_FILE = "evaluations.parquet"
LEARNING_CURVES_FILE = "learning_curves.parquet"
SPEC_FILE = "spec.yaml"
META_FILE = "meta.json"
#: Rows ``codesign rescore`` added to a finished study (merged into evaluations.parquet).
RESCORED_FILE = "rescored.parquet"
#: Learning curves of the controllers ``codesign rescore`` trained (merged into learning_curves.parquet).
RESCORED_CURVES_FILE = "rescored_learning_curves.parquet"

_TABLE_STATES = TRIAL_STATES


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    # ".tmp" so that a file left by a driver killed mid-write is git-ignored (results folders are committed).
    with atomic_path(path, suffix=".tmp") as tmp:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)  # on disk before the rename, so that a power cut cannot leave an empty table either
        finally:
            os.close(fd)


def write_table(table, path: str | Path) -> Path:
    """Write ``table`` (a ``pyarrow.Table``, or a ``pandas.DataFrame``, written without its index) as
    Parquet at ``path`` atomically; returns the path. The one Parquet writer of the package."""
    if not isinstance(table, pa.Table):
        table = pa.Table.from_pandas(table, preserve_index=False)
    path = Path(path)
    _atomic(path, lambda tmp: pq.write_table(table, tmp))
    return path


def write_text(text: str, path: str | Path) -> None:
    """Write ``text`` (UTF-8) at ``path`` atomically."""
    _atomic(Path(path), lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_meta(directory: str | Path, meta: Mapping[str, Any]) -> None:
    """Write a results folder's meta.json atomically."""
    write_text(json.dumps(dict(meta), indent=2, sort_keys=True) + "\n", Path(directory) / META_FILE)


def _utc(dt: datetime | None) -> datetime | None:
    # Optuna records naive local times; make them explicit UTC instants.
    if dt is None:
        return None
    return dt.astimezone(timezone.utc)


def _float(value: Any) -> float | None:
    if value is None:
        return None
    return float(value)


def _int(value: Any) -> int | None:
    return None if value is None else int(value)


def trials_table(trials: Sequence[Any], param_types: Mapping[str, str], objective_metrics: Sequence[str]) -> pa.Table:
    """One row per trial (Optuna ``FrozenTrial`` objects) with :func:`trials_schema`."""
    schema = trials_schema(param_types, objective_metrics)
    rows = []
    for t in sorted(trials, key=lambda t: t.number):
        state = t.state.name
        if state not in _TABLE_STATES:
            continue
        ua = t.user_attrs
        morph = ua.get(ATTR_MORPHOLOGY) or {}
        sur = ua.get(ATTR_SURROGATE) or {}
        run = ua.get(ATTR_RUN) or {}
        row: dict[str, Any] = {
            "trial": t.number,
            "state": state,
            "prune_reason": ua.get(ATTR_PRUNE_REASON) if state == "PRUNED" else None,
            "error": ua.get(ATTR_ERROR) if state == "FAIL" else None,
            "traceback": ua.get(ATTR_TRACEBACK) if state == "FAIL" else None,
            "n_legs": _int(morph.get("n_legs")),
            "directions": morph.get("directions"),
            "force_limits": morph.get("force_limits"),
            "morphology": morph.get("spec"),
            "generator": morph.get("generator"),
            "seed": _int(morph.get("seed")),
            "reference": ua.get(ATTR_REFERENCE),
        }
        for name in SURROGATE_COLUMNS:
            row[name] = _float(sur.get(name))
        for name in param_types:
            row[param_column(name)] = t.params.get(name)
        values = t.values if state == "COMPLETE" and t.values is not None else [None] * len(objective_metrics)
        for metric, value in zip(objective_metrics, values):
            row[objective_column(metric)] = _float(value)
        row.update({
            "surrogate_seconds": _float(sur.get("seconds")),
            "train_seconds": _float(run.get("train_seconds")),
            "eval_seconds": _float(run.get("eval_seconds")),
            "wall_seconds": _float(run.get("wall_seconds")),
            "datetime_start": _utc(t.datetime_start),
            "datetime_complete": _utc(t.datetime_complete),
            "worker": run.get("worker"),
        })
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=schema)


def _task_results(trials: Sequence[Any]):
    """(trial, per-task result dict) for every COMPLETE trial, in trial order."""
    for t in sorted(trials, key=lambda t: t.number):
        if t.state.name == "COMPLETE":
            for r in t.user_attrs.get(ATTR_EVALUATIONS) or ():
                yield t, r


def evaluations_table(trials: Sequence[Any]) -> pa.Table:
    """One row per COMPLETE trial and task, with :data:`EVALUATIONS_SCHEMA`."""
    rows = []
    for t, r in _task_results(trials):
        morph = t.user_attrs.get(ATTR_MORPHOLOGY) or {}
        sur = t.user_attrs.get(ATTR_SURROGATE) or {}
        row: dict[str, Any] = {
            "trial": t.number, "task": r["task"], "n_legs": _int(morph.get("n_legs")),
            "eta": _float(sur.get("eta")), "eta_exact": _float(sur.get("eta_exact")),
        }
        row.update(_result_columns(r))
        row["environment"] = (t.user_attrs.get(ATTR_RUN) or {}).get("environment")
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=EVALUATIONS_SCHEMA)


def _result_columns(r: Mapping[str, Any]) -> dict[str, Any]:
    """The columns of :data:`EVALUATIONS_SCHEMA` that one result dict fills (all but the body's and
    the environment), for a study's rows and a rescore's alike."""
    row: dict[str, Any] = {}
    for m in EVALUATION_METRICS:
        for suffix in ("", "_lo", "_hi"):
            row[f"{m}{suffix}"] = _float(r.get(f"{m}{suffix}"))
    rec = _record(r)
    row.update({
        "episodes": _int(r.get("episodes")), "diverged_episodes": _int(r.get("diverged_episodes")),
        "train_seconds": _float(r.get("train_seconds")), "eval_seconds": _float(r.get("eval_seconds")),
        "train_seed": _int(r.get("train_seed")), "eval_seed": _int(r.get("eval_seed")),
        "observation": rec("observation"), "train_generations": _int(rec("train_generations")),
        "train_sim_steps": _int(rec("train_sim_steps")), "eval_sim_steps": _int(r.get("eval_sim_steps")),
        "core_seconds": _float(r.get("core_seconds")),
        "train_hit_wall_cap": None if rec("train_hit_wall_cap") is None else bool(rec("train_hit_wall_cap")),
        "train_init": rec("train_init"), "train_val_metric": rec("train_val_metric"),
        "train_init_val": _float(rec("train_init_val")), "train_val": _float(rec("train_val")),
        "train_chosen_generation": _int(rec("train_chosen_generation")),
        "eval_draw": r.get("eval_draw", "shared"),  # a result made before draws were recorded: shared
    })
    row.update(_controller_columns(r))
    return row


def _record(r: Mapping[str, Any]) -> Callable[[str], Any]:
    """A result key from the row, else from the controller's own record (where CMA-ES keeps its
    ``train_*`` keys; rows written before controllers had records hold them at the top)."""
    record = r.get("record") or {}
    return lambda key: r[key] if key in r else record.get(key)


def _controller_columns(r: Mapping[str, Any]) -> dict[str, Any]:
    """The controller columns of one result dict (one written before controllers were named is cmaes's)."""
    settings, record = r.get("settings"), r.get("record")
    return {
        "controller": r.get("controller", LEGACY_CONTROLLER),
        "controller_type": r.get("controller_type", LEGACY_CONTROLLER if "controller" not in r else None),
        "sim_steps": _int(r.get("sim_steps")),
        "controller_settings": None if settings is None else json.dumps(settings, sort_keys=True),
        "controller_record": None if record is None else json.dumps(record, sort_keys=True, default=str),
    }


def evaluation_rows(trial: int, n_legs: int | None, eta: float | None, eta_exact: float | None,
                    results: Sequence[Mapping[str, Any]]) -> pa.Table:
    """Rows of :data:`EVALUATIONS_SCHEMA` for result dicts of one body (``codesign rescore``)."""
    rows = []
    for r in results:
        row: dict[str, Any] = {"trial": int(trial), "task": r["task"], "n_legs": _int(n_legs), "eta": _float(eta),
                               "eta_exact": _float(eta_exact)}
        row.update(_result_columns(r))
        row["environment"] = r.get("environment")
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=EVALUATIONS_SCHEMA)


def episodes_table(trial: int, task: str, controller: str, eval_seed: int,
                 per_episode: Mapping[str, Sequence[Any]]) -> pa.Table:
    """Rows of :data:`EPISODES_SCHEMA` for one body and task: ``per_episode`` maps each metric (and
    ``success``, ``diverged``) to its values in episode order (NaN or None: missing)."""
    from codesign.results.schema import EPISODES_SCHEMA

    n = len(per_episode["tracking_error_mps"])
    cols = {"trial": [int(trial)] * n, "task": [str(task)] * n, "controller": [str(controller)] * n,
            "episode": list(range(n)), "eval_seed": [int(eval_seed)] * n}
    for f in EPISODES_SCHEMA:
        if f.name in cols:
            continue
        values = list(per_episode.get(f.name, [None] * n))
        if f.type == pa.bool_():
            cols[f.name] = [None if v is None else bool(v) for v in values]
        else:
            cols[f.name] = [None if v is None or v != v else float(v) for v in values]  # NaN: null
    return pa.Table.from_pydict(cols, schema=EPISODES_SCHEMA)


def add_episodes(directory: str | Path, new: pa.Table) -> pa.Table:
    """Append ``new`` to the folder's episodes table (atomically) and return the whole table."""
    path = Path(directory) / EPISODES_FILE
    table = pa.concat_tables([pq.read_table(path), new]) if path.is_file() else new
    write_table(table, path)
    return table


def conform(table: pa.Table) -> pa.Table:
    """``table`` (an evaluations table of any codesign version) with :data:`EVALUATIONS_SCHEMA`: missing
    columns null, rows without a controller the legacy controller's."""
    n = table.num_rows
    cols = []
    for f in EVALUATIONS_SCHEMA:
        if f.name in table.column_names:
            cols.append(table.column(f.name).cast(f.type))
        elif f.name in ("controller", "controller_type"):
            cols.append(pa.array([LEGACY_CONTROLLER] * n, f.type))
        elif f.name == "eval_draw":
            cols.append(pa.array(["shared"] * n, f.type))  # every row before draws were recorded
        else:
            cols.append(pa.nulls(n, f.type))
    return pa.Table.from_arrays(cols, schema=EVALUATIONS_SCHEMA)


def merge_rescored(study_rows: pa.Table, directory: str | Path) -> pa.Table:
    """The study's own rows with those of ``rescored.parquet`` (if any) added; a rescored row replaces
    none of the study's (rescoring only adds controllers the study did not run)."""
    path = Path(directory) / RESCORED_FILE
    if not path.is_file():
        return study_rows
    extra = conform(pq.read_table(path))
    have = {(t, k, c) for t, k, c in zip(*(study_rows.column(x).to_pylist() for x in ("trial", "task", "controller")))}
    keep = [i for i, key in enumerate(zip(*(extra.column(x).to_pylist() for x in ("trial", "task", "controller"))))
            if key not in have]
    return pa.concat_tables([study_rows, extra.take(pa.array(keep, pa.int64()))])


def _curve_row(trial: int, result: Mapping[str, Any], g: Mapping[str, Any]) -> dict[str, Any]:
    return {"trial": int(trial), "task": result["task"], "generation": _int(g.get("generation")),
            "best": _float(g.get("best")), "mean": _float(g.get("mean")), "policy": _float(g.get("policy")),
            "val": _float(g.get("val")), "sim_steps": _int(g.get("sim_steps")),
            "evaluations": _int(g.get("evaluations")), "seconds": _float(g.get("seconds")),
            "controller": result.get("controller", LEGACY_CONTROLLER)}


def learning_curves_table(trials: Sequence[Any]) -> pa.Table:
    """One row per COMPLETE trial, task and training generation (:data:`LEARNING_CURVES_SCHEMA`)."""
    rows = [_curve_row(t.number, r, g) for t, r in _task_results(trials) for g in r.get("curve") or ()]
    return pa.Table.from_pylist(rows, schema=LEARNING_CURVES_SCHEMA)


def curve_rows(trial: int, results: Sequence[Mapping[str, Any]]) -> pa.Table:
    """:data:`LEARNING_CURVES_SCHEMA` rows of trial ``trial``'s results (per-task dicts, as an
    evaluator returns them); a result without a ``curve`` (a planner's, a replay's) adds none."""
    rows = [_curve_row(trial, r, g) for r in results for g in r.get("curve") or ()]
    return pa.Table.from_pylist(rows, schema=LEARNING_CURVES_SCHEMA)


def conform_curves(table: pa.Table) -> pa.Table:
    """A learning-curves table read from disk in :data:`LEARNING_CURVES_SCHEMA`: columns an older
    version did not write are null, and a null controller is the legacy one's (``cmaes``)."""
    columns = []
    for f in LEARNING_CURVES_SCHEMA:
        if f.name in table.column_names:
            col = table.column(f.name).cast(f.type)
        else:
            col = pa.nulls(table.num_rows, f.type)
        if f.name == "controller":
            col = pc.fill_null(col, LEGACY_CONTROLLER)
        columns.append(col)
    return pa.Table.from_arrays(columns, schema=LEARNING_CURVES_SCHEMA)


def merge_rescored_curves(study_curves: pa.Table, directory: str | Path) -> pa.Table:
    """The study's own learning curves with those of ``rescored_learning_curves.parquet`` (if any)
    added, as :func:`merge_rescored` does for the evaluation rows."""
    path = Path(directory) / RESCORED_CURVES_FILE
    if not path.is_file():
        return study_curves
    extra = conform_curves(pq.read_table(path))
    have = set(zip(*(study_curves.column(x).to_pylist() for x in ("trial", "task", "controller"))))
    keep = [i for i, key in enumerate(zip(*(extra.column(x).to_pylist() for x in ("trial", "task", "controller"))))
            if key not in have]
    return pa.concat_tables([conform_curves(study_curves), extra.take(pa.array(keep, pa.int64()))])


class ResultStore:
    """Writes the tables, spec.yaml and meta.json of one results folder.

    Args:
      directory: the results folder (created if missing).
      param_types: search-space parameter name -> ``"float"``, ``"int"`` or ``"str"``.
      objective_metrics: objective metric names, in the study's order.
      min_interval_s: :meth:`maybe_write` writes at most this often (and never spends more than
        about a quarter of the time writing, for studies with many trials).
    """

    def __init__(self, directory: str | Path, param_types: Mapping[str, str], objective_metrics: Sequence[str],
                 min_interval_s: float = 2.0) -> None:
        if not (isinstance(min_interval_s, (int, float)) and min_interval_s >= 0):
            raise ValueError(f"min_interval_s must be a number >= 0, got {min_interval_s!r}")
        self.directory = Path(directory)
        self.param_types = dict(param_types)
        self.objective_metrics = tuple(objective_metrics)
        self.min_interval_s = float(min_interval_s)
        trials_schema(self.param_types, self.objective_metrics)  # fail early on bad kinds
        self._last_write = -math.inf
        self._last_cost = 0.0
        self.directory.mkdir(exist_ok=True)  # the results folder itself; never a folder above it

    def write(self, trials: Sequence[Any]) -> None:
        """Rebuild and write both tables from these Optuna trials."""
        start = time.perf_counter()
        write_table(trials_table(trials, self.param_types, self.objective_metrics), self.directory / TRIALS_FILE)
        write_table(merge_rescored(evaluations_table(trials), self.directory), self.directory / EVALUATIONS_FILE)
        write_table(merge_rescored_curves(learning_curves_table(trials), self.directory),
                    self.directory / LEARNING_CURVES_FILE)
        self._last_cost = time.perf_counter() - start
        self._last_write = time.monotonic()

    def maybe_write(self, get_trials: Callable[[], Sequence[Any]]) -> bool:
        """Write if the last write is old enough; ``get_trials`` is only called when writing."""
        interval = max(self.min_interval_s, 3.0 * self._last_cost)
        if time.monotonic() - self._last_write < interval:
            return False
        self.write(get_trials())
        return True

    def write_spec(self, resolved: Mapping[str, Any]) -> None:
        header = "# The resolved study spec (every default filled in), written by codesign run.\n"
        write_text(header + yaml.safe_dump(dict(resolved), sort_keys=False), self.directory / SPEC_FILE)

    def write_meta(self, meta: Mapping[str, Any]) -> None:
        write_meta(self.directory, meta)
