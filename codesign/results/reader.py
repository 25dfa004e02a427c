"""Read a study's result tables into pandas with fixed dtypes; write the analysis tables.

The tables follow the results contract (``results/<name>/trials.parquet`` and
``evaluations.parquet``); :func:`load` checks that every contract column is present and gives
each a documented dtype, so notebooks and figures can rely on them:

=====================  ==========================================================================
dtype                  columns
=====================  ==========================================================================
``int64``              key columns that are never null: ``trial``, ``n_legs``
``Int64`` (nullable)   other integers: ``seed``; ``episodes``, ``diverged_episodes``,
                       ``train_seed``, ``eval_seed`` (evaluations)
``float64``            every metric, interval bound, timing and ``objective_*`` column; a null
                       is ``NaN`` (numpy and scipy read these directly; pandas' ``Float64``
                       would hand them ``pd.NA`` objects)
``category``           ``state``, categories ``COMPLETE, PRUNED, FAIL, RUNNING``
``string`` (nullable)  ``prune_reason``, ``error``, ``morphology``, ``generator``, ``worker``,
                       ``task``; a null is ``pd.NA``
``datetime64[us, UTC]``  ``datetime_start``, ``datetime_complete`` (``NaT`` when null)
``object``             ``directions`` (flat float64 arrays of length ``3 * n_legs``, row-major
                       x, y, z per leg) and ``force_limits`` (float64 arrays of ``n_legs``)
=====================  ==========================================================================

``reference`` (string, nullable) names the reference designs a spec's ``references:`` added (e.g.
``thomson:12``; null: a sampled trial); folders written before it get the column, all null.
:func:`with_designs` turns it into the boolean ``reference`` the statistics leave out.

Other columns (``param_*`` and anything newer than the contract) are kept as pyarrow reads them.
FAIL trials that failed before their body was built (no ``n_legs``: a search space that could not
build it, or a driver killed between asking the trial and building it) are left out.
Rows come sorted by ``trial`` (and ``task``) with a fresh ``RangeIndex``.

``learning_curves.parquet`` (optional; :func:`load_learning_curves` returns ``None`` without it)
holds one row per training generation of each (trial, task): ``trial`` int64, ``task`` string,
``generation`` int64, ``best`` and ``mean`` float64 (best and mean training return of that
generation), ``evaluations`` Int64 (policy evaluations so far), ``seconds`` float64 (training
wall time so far). ``codesign figures`` draws the learning curves from it.

The analysis writes Parquet only through :func:`codesign.results.store.write_table` (``codesign analyze`` output),
atomically: a temporary file in the same folder, then ``os.replace``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.errors import UserError, did_you_mean
from codesign.results.schema import EPISODES_FILE, LEGACY_CONTROLLER, SURROGATE_COLUMNS, TRIAL_STATES
from codesign.sim.metrics import METRICS
import logging

__all__ = [
    "row_draw",
    "STATES", "TRIALS_FILE", "EVALUATIONS_FILE", "LEARNING_CURVES_FILE", "TRIALS_DTYPES", "EVALUATIONS_DTYPES",
    "LEARNING_CURVES_DTYPES", "SYMMETRIC_GENERATORS", "load", "load_learning_curves", "morphology_of",
    "with_designs", "sampled", "default_controller", "controllers", "ALL", "load_episodes",
    "EPISODES_FILE",
]

TRIALS_FILE = "trials.parquet"
EVALUATIONS_FILE = "evaluations.parquet"
#: Optional: one row per training generation (written by the trainer when it keeps curves).
LEARNING_CURVES_FILE = "learning_curves.parquet"

STATES = TRIAL_STATES
#: Generators whose layouts count as the "symmetric" designs (labelled "Argus" in Fig. 5).
SYMMETRIC_GENERATORS = ("thomson", "polyhedron")

_SURROGATE = SURROGATE_COLUMNS
_TASK_METRICS = METRICS

#: Contract columns of ``trials.parquet`` and the dtype :func:`load` gives them.
TRIALS_DTYPES: dict[str, object] = {
    "trial": "int64",
    "state": pd.CategoricalDtype(list(STATES)),
    "prune_reason": "string",
    "error": "string",
    "n_legs": "int64",
    "directions": "object",
    "force_limits": "object",
    "morphology": "string",
    "generator": "string",
    "seed": "Int64",
    **{name: "float64" for name in _SURROGATE},
    **{name: "float64" for name in ("surrogate_seconds", "train_seconds", "eval_seconds", "wall_seconds")},
    "datetime_start": "datetime64[us, UTC]",
    "datetime_complete": "datetime64[us, UTC]",
    "worker": "string",
}

#: Contract columns of ``evaluations.parquet`` and the dtype :func:`load` gives them.
EVALUATIONS_DTYPES: dict[str, object] = {
    "trial": "int64",
    "task": "string",
    "n_legs": "int64",
    "eta": "float64",
    "eta_exact": "float64",
    **{f"{m}{s}": "float64" for m in _TASK_METRICS for s in ("", "_lo", "_hi")},
    "episodes": "Int64",
    "diverged_episodes": "Int64",
    "train_seconds": "float64",
    "eval_seconds": "float64",
    "train_seed": "Int64",
    "eval_seed": "Int64",
}

#: Columns of the optional ``learning_curves.parquet``.
LEARNING_CURVES_DTYPES: dict[str, object] = {
    "trial": "int64",
    "task": "string",
    "generation": "int64",
    "best": "float64",
    "mean": "float64",
    "evaluations": "Int64",
    "seconds": "float64",
}


def _results_dir(results_dir: str | os.PathLike) -> Path:
    path = Path(results_dir)
    if not path.exists():
        raise UserError(f"results folder {str(path)!r} does not exist")
    if not path.is_dir():
        raise UserError(f"{path}: not a folder; expected a results folder with {TRIALS_FILE} and {EVALUATIONS_FILE}")
    return path


def _read(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise UserError(f"{path}: file not found")
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"{path}: not a readable Parquet file ({str(exc).splitlines()[0]})") from None
    # Integers with nulls would otherwise become float64 and lose exactness above 2**53.
    mapping = {pa.int64(): pd.Int64Dtype(), pa.int32(): pd.Int64Dtype()}
    return table.to_pandas(types_mapper=mapping.get)


def _convert(df: pd.DataFrame, dtypes: dict[str, object], path: Path) -> pd.DataFrame:
    missing = [c for c in dtypes if c not in df.columns]
    if missing:
        more = f" (and {len(missing) - 1} more: {', '.join(missing[1:])})" if len(missing) > 1 else ""
        raise UserError(f"{path}: missing column {missing[0]!r}{more}")
    out = {}
    for col in df.columns:
        want = dtypes.get(col)
        if want is None and col.startswith("objective_"):
            want = "float64"
        out[col] = df[col] if want is None else _column(df[col], want, path, col)
    return pd.DataFrame(out, index=df.index)


def _column(s: pd.Series, want: object, path: Path, col: str) -> pd.Series:
    where = f"{path}: column {col!r}"
    if want == "int64" or want == "Int64":
        try:
            values = pd.to_numeric(s, errors="raise")
        except (TypeError, ValueError):
            raise UserError(f"{where}: expected integers, got {s.dtype}") from None
        if pd.api.types.is_bool_dtype(values) or not pd.api.types.is_numeric_dtype(values):
            raise UserError(f"{where}: expected integers, got {s.dtype}")
        finite = values.dropna()
        if not np.all(np.equal(np.mod(finite.to_numpy(dtype=np.float64), 1.0), 0.0)):
            raise UserError(f"{where}: expected integers, got non-integral values")
        if want == "int64":
            if values.isna().any():
                raise UserError(f"{where}: {int(values.isna().sum())} null value(s); expected int64 without nulls")
            return values.astype("int64")
        return values.astype("Int64")
    if want == "float64":
        if not (pd.api.types.is_numeric_dtype(s) or s.isna().all()) or pd.api.types.is_bool_dtype(s):
            raise UserError(f"{where}: expected float64, got {s.dtype}")
        return pd.Series(s.to_numpy(dtype=np.float64, na_value=np.nan), index=s.index, name=col)
    if want == "string":
        return s.astype("string")
    if isinstance(want, pd.CategoricalDtype):
        values = s.astype("string")
        bad = sorted(set(values.dropna()) - set(want.categories))
        if bad:
            raise UserError(f"{where}: unknown value {bad[0]!r}; expected one of {', '.join(want.categories)}")
        if values.isna().any():
            raise UserError(f"{where}: {int(values.isna().sum())} null value(s); expected one of {', '.join(want.categories)}")
        return values.astype(want)
    if want == "datetime64[us, UTC]":
        try:
            return pd.to_datetime(s, utc=True).astype("datetime64[us, UTC]")
        except (TypeError, ValueError):
            raise UserError(f"{where}: expected timestamps, got {s.dtype}") from None
    if want == "object":  # list<float64>
        return pd.Series([_float_list(v, where) for v in s], index=s.index, name=col, dtype=object)
    raise AssertionError(f"unhandled dtype {want!r}")  # pragma: no cover - schema tables above are closed


def _float_list(value, where: str):
    if value is None or (np.isscalar(value) and pd.isna(value)):
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{where}: expected lists of numbers, got {value!r:.60}") from None
    if arr.ndim != 1:
        raise UserError(f"{where}: expected flat lists of numbers, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def _check_lengths(trials: pd.DataFrame, path: Path) -> None:
    for col, per_leg in (("directions", 3), ("force_limits", 1)):
        for trial, n, v in zip(trials["trial"], trials["n_legs"], trials[col]):
            if v is not None and len(v) != per_leg * n:
                raise UserError(f"{path}: column {col!r}: trial {trial} has {len(v)} values; "
                                f"expected {per_leg} x n_legs = {per_leg * n}")


def _unique(df: pd.DataFrame, keys: list[str], path: Path) -> None:
    dup = df.duplicated(keys, keep=False)
    if dup.any():
        first = df.loc[dup, keys].iloc[0].tolist()
        raise UserError(f"{path}: duplicate rows for {', '.join(keys)} = {', '.join(map(str, first))}")


def default_controller(results_dir: str | os.PathLike) -> str:
    """The controller whose rows a study's objectives read by default: the first of its spec's
    ``controllers:`` (a spec without them, or a folder without a spec: ``cmaes``; a damaged spec is
    the shared loader's one-line error)."""
    from codesign.results.folder import read_spec

    data = read_spec(results_dir) if (Path(results_dir) / "spec.yaml").is_file() else None
    entries = data.get("controllers") if isinstance(data, dict) else None
    if isinstance(entries, list) and entries and isinstance(entries[0], dict):
        return str(entries[0].get("name", entries[0].get("type", LEGACY_CONTROLLER)))
    return LEGACY_CONTROLLER


def controllers(evaluations: pd.DataFrame) -> list[str]:
    """The controllers with rows in ``evaluations`` (from ``load(..., controller=ALL)``), in first-seen order."""
    return list(dict.fromkeys(evaluations["controller"].astype(str)))


#: ``load(controller=ALL)``: the rows of every controller.
ALL = "all"


def load(results_dir: str | os.PathLike, controller: str | None = None,
         notes: Callable[[str], None] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(trials, evaluations)`` of one results folder, with the dtypes of the module docs.

    ``evaluations`` holds one row per trial and task of ``controller`` (None: the study's default,
    :func:`default_controller`; :data:`ALL`: every controller, one row per trial, task and
    controller). Tables written before controllers were named are the ``cmaes`` controller's; a
    folder without rows of ``controller`` is a :class:`~codesign.errors.UserError`.

    A table that is missing, unreadable, lacks a contract column or holds values of the wrong kind
    is rebuilt in memory from the folder's journal when the journal is intact (``notes`` gets one
    line saying so; default: a warning on the ``codesign`` log); otherwise a
    :class:`~codesign.errors.UserError` names the file (and column) and what to do.
    """
    root = _results_dir(results_dir)
    try:
        trials, evaluations = _load(root, _read)
    except UserError as damaged:
        try:
            rebuilt = _from_journal(root)
        except UserError as journal:
            raise UserError(f"{damaged}; and the journal cannot rebuild it: {journal}") from None
        if rebuilt is None:
            raise  # no journal to rebuild from (a committed results folder leaves it out): the file's own message
        (notes or _warn)(f"{damaged}; read from the journal instead (the next codesign run on this folder rewrites "
                         "the tables)")
        trials, evaluations = _load(root, lambda path: rebuilt[path.name])
    if controller != ALL:
        want = controller or default_controller(root)
        have = controllers(evaluations)
        if want not in have and len(evaluations):
            raise UserError(f"{root / EVALUATIONS_FILE}: no rows of controller {want!r}{did_you_mean(want, have)}; "
                            f"it has {', '.join(have)}")
        evaluations = evaluations[evaluations["controller"] == want].reset_index(drop=True)
    return trials, evaluations


def _warn(text: str) -> None:

    logging.getLogger("codesign").warning("%s", text)


def _from_journal(root: Path) -> dict[str, pd.DataFrame] | None:
    import pyarrow as pa

    from codesign.results.folder import read_meta, tables_from_journal

    try:
        name = read_meta(root).get("study_name")
    except UserError:
        name = None  # a damaged meta.json: the journal's only study
    tables = tables_from_journal(root, name if isinstance(name, str) else None)
    if tables is None:
        return None
    mapping = {pa.int64(): pd.Int64Dtype(), pa.int32(): pd.Int64Dtype()}
    return {file: table.to_pandas(types_mapper=mapping.get)
            for file, table in zip((TRIALS_FILE, EVALUATIONS_FILE, LEARNING_CURVES_FILE), tables)}


def _load(root: Path, read: Callable[[Path], pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame]:
    tpath, epath = root / TRIALS_FILE, root / EVALUATIONS_FILE
    raw = read(tpath)
    if "n_legs" in raw.columns and "state" in raw.columns:
        # A trial that failed (or was killed) before its body was built has no leg count and nothing
        # to analyse; the key columns stay never-null for the rest.
        bodiless = (raw["n_legs"].isna() & raw["state"].astype("string").eq("FAIL")).to_numpy(dtype=bool)
        raw = raw[~bodiless]
    trials = _convert(raw, TRIALS_DTYPES, tpath)
    evaluations = _convert(read(epath), EVALUATIONS_DTYPES, epath)
    if "controller" not in evaluations.columns:
        evaluations["controller"] = pd.Series(LEGACY_CONTROLLER, index=evaluations.index, dtype="string")
    else:
        evaluations["controller"] = evaluations["controller"].astype("string").fillna(LEGACY_CONTROLLER)
    _unique(trials, ["trial"], tpath)
    _unique(evaluations, ["trial", "task", "controller"], epath)
    _check_lengths(trials, tpath)
    if "reference" not in trials.columns:
        trials["reference"] = pd.Series(pd.NA, index=trials.index, dtype="string")
    trials = trials.sort_values("trial", kind="stable").reset_index(drop=True)
    evaluations = evaluations.sort_values(["trial", "task", "controller"], kind="stable").reset_index(drop=True)
    return trials, evaluations


def load_learning_curves(results_dir: str | os.PathLike) -> pd.DataFrame | None:
    """The folder's ``learning_curves.parquet`` (columns in ``LEARNING_CURVES_DTYPES``), or ``None``
    when the study did not write one."""
    root = _results_dir(results_dir)
    path = root / LEARNING_CURVES_FILE
    if not path.exists():
        return None
    curves = _convert(_read(path), LEARNING_CURVES_DTYPES, path)
    return curves.sort_values(["trial", "task", "generation"], kind="stable").reset_index(drop=True)


def load_episodes(results_dir: str | os.PathLike) -> pd.DataFrame | None:
    """The folder's ``episodes.parquet`` (codesign.results.schema.EPISODES_SCHEMA), or ``None`` when
    no episodes were replayed. A (trial, task, controller) appears once: a duplicate is a damaged file."""
    root = _results_dir(results_dir)
    path = root / EPISODES_FILE
    if not path.exists():
        return None
    df = _read(path)
    missing = [c for c in ("trial", "task", "controller", "episode") if c not in df.columns]
    if missing:
        raise UserError(f"{path}: no column {missing[0]!r} (expected the columns of EPISODES_SCHEMA)")
    _unique(df, ["trial", "task", "controller", "episode"], path)
    return df.sort_values(["trial", "task", "controller", "episode"], kind="stable").reset_index(drop=True)


def row_draw(row) -> str:
    """How an evaluations row's held-out episodes were drawn (``eval_draw``; a row written before
    draws were recorded, where the column is missing or null: ``"shared"``), so that whatever replays
    or re-scores the row plays its episodes."""
    get = row.get if hasattr(row, "get") else (lambda k, d=None: getattr(row, k, d))
    value = get("eval_draw")
    return "shared" if value is None or pd.isna(value) else str(value)


def morphology_of(row) -> "object":
    """The :class:`~codesign.morphology.Morphology` of one ``trials`` row (a Series or namedtuple)."""
    from codesign.morphology import Morphology

    get = row.get if hasattr(row, "get") else (lambda k, d=None: getattr(row, k, d))
    directions = get("directions")
    if directions is None:
        raise UserError(f"trial {get('trial')}: no directions stored")
    name = get("morphology")
    name = f"trial-{get('trial')}" if name is None or pd.isna(name) or not str(name) else str(name)
    generator = get("generator")
    generator = "custom" if generator is None or pd.isna(generator) else str(generator)
    limits = get("force_limits")
    return Morphology(np.asarray(directions).reshape(-1, 3), None if limits is None else np.asarray(limits),
                      name=name, generator=generator)


def with_designs(trials: pd.DataFrame, evaluations: pd.DataFrame) -> pd.DataFrame:
    """``evaluations`` with each trial's ``morphology``, ``generator``, ``thomson_energy``, a boolean
    ``symmetric`` (generator in ``SYMMETRIC_GENERATORS``) and a boolean ``reference`` (a reference
    design of the spec's ``references:``, not a sampled trial) joined on ``trial``."""
    cols = ["trial", "morphology", "generator", "thomson_energy"] + (["reference"] if "reference" in trials else [])
    out = evaluations.merge(trials[cols].rename(columns={"reference": "_reference"}), on="trial", how="left",
                            validate="many_to_one")
    out["symmetric"] = out["generator"].isin(SYMMETRIC_GENERATORS).fillna(False).astype(bool)
    out["reference"] = out.pop("_reference").notna().to_numpy(dtype=bool) if "_reference" in out else False
    return out


def sampled(evaluations: pd.DataFrame) -> pd.DataFrame:
    """The rows of sampled trials: ``evaluations`` (from :func:`with_designs`) without reference designs.

    Quotas, binned tests, models and predictor tables describe the sampled population only."""
    if "reference" not in evaluations.columns:
        return evaluations
    return evaluations[~evaluations["reference"].to_numpy(dtype=bool)]


def fake_notice(results_dir: str | os.PathLike) -> str | None:
    """A warning line when the folder was made with the FAKE evaluator (made-up task metrics)."""
    from codesign.results.folder import read_meta

    try:
        meta = read_meta(results_dir)
    except UserError as exc:  # the tables do not need meta.json: say it is damaged and go on
        return f"{exc} (so whether the FAKE evaluator made these results is unknown)"
    if (meta.get("evaluator") or {}).get("fake"):
        return (f"{results_dir} was made with the FAKE evaluator: its task metrics are made up from eta, "
                "so any relation between them and isotropy is there by construction")
    return None
