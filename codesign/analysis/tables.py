"""The tables ``codesign analyze`` prints and stores: correlations, Pareto fronts, redundancy tests,
the model-based leg-count effect at equal eta and the comparison of isotropy proxies."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.results.reader import sampled, with_designs
from codesign.results.store import write_table
from codesign.analysis.pareto import pareto_front
from codesign.analysis.models import ETA_AT, leg_effects
from codesign.analysis.predictors import PROXIES, predictor_table
from codesign.analysis.stats import (
    ALPHA, PAPER_BINNING, Binning, bin_edges, bin_summary, binning_note, correlations, redundancy_tests,
)
from codesign.analysis.style import METRIC_GOALS
from codesign.errors import UserError

__all__ = ["ANALYSIS_DIR", "TABLES", "Analysis", "analyze", "write_analysis"]

#: Folder under the results folder that ``codesign analyze`` writes to.
ANALYSIS_DIR = "analysis"
#: Table names, in print order; each is stored as ``<name>.parquet``.
TABLES = ("correlations", "pareto_front", "redundancy_tests", "bin_summary", "redundancy_tests_paper_bins",
          "bin_summary_paper_bins", "leg_effects", "predictors")

_PARETO_COLUMNS = ["task", "metric", "trial", "n_legs", "morphology", "symmetric", "eta", "value"]


@dataclass
class Analysis:
    """The analysis tables (``TABLES`` order) and notes on what could not be computed."""

    tables: dict[str, pd.DataFrame]
    notes: list[str] = field(default_factory=list)
    #: The isotropy bins of the redundancy tests.
    binning: Binning | None = None


def _finite(df: pd.DataFrame, col: str) -> np.ndarray:
    return np.isfinite(df[col].to_numpy(dtype=np.float64, na_value=np.nan))


def _binning(bins: int | None, range, quotas: Binning | None) -> Binning:
    if bins is None and range is None and quotas is not None:
        return quotas
    metric = quotas.metric if quotas is not None else "eta"
    return Binning(metric, 10 if bins is None else bins, None if range is None else tuple(range))


def analyze(trials: pd.DataFrame, evaluations: pd.DataFrame, *, metrics: Sequence[str] | None = None,
            redundancy_metric: str = "relative_distance_error", bins: int | None = None,
            range: tuple[float, float] | None = None, quotas: Binning | None = None, n_boot: int = 1000,
            seed: int = 0, maximize: Sequence[str] = (), minimize: Sequence[str] = (),
            eta_at: Sequence[float] = ETA_AT, alpha: float = ALPHA) -> Analysis:
    """The analysis of one study's ``(trials, evaluations)`` (as :func:`~codesign.results.reader.load` gives).

    - ``correlations``: :func:`~codesign.analysis.stats.correlations` of eta with each of ``metrics``
      (default: the task metrics with finite values) per task and leg count, pooled too.
    - ``pareto_front``: with ``maximize``/``minimize`` (columns of ``trials``, e.g.
      ``objective_success_rate`` and ``n_legs``), the non-dominated trials; otherwise, per task and
      metric, the designs on the front of (maximise eta, best direction of the metric), columns
      ``task, metric, trial, n_legs, morphology, symmetric, eta, value``.
    - ``redundancy_tests_paper_bins`` and ``bin_summary_paper_bins``: the same in the paper's
      Fig. S3 bins (:data:`~codesign.analysis.stats.PAPER_BINNING`), whatever the study's.
    - ``redundancy_tests`` and ``bin_summary``: per task, for ``redundancy_metric``, with a ``task``
      column first (:func:`~codesign.analysis.stats.redundancy_tests`, ``bin_summary``). The bins
      are the study's quota bins ``quotas`` (:func:`~codesign.analysis.stats.study_binning`) unless
      ``bins`` or ``range`` is given (then ``bins`` (default 10) over ``range`` (default the
      observed range)); a note says when they differ from the quotas, and how many comparisons
      cannot reach ``p_adj < alpha`` at their counts.
    - ``leg_effects``: :func:`~codesign.analysis.models.leg_effects` of ``redundancy_metric`` at
      ``eta_at``, OLS and rank models.
    - ``predictors``: :func:`~codesign.analysis.predictors.predictor_table` of each metric.
    """
    notes: list[str] = []
    ev = with_designs(trials, evaluations)
    if metrics is None:
        metrics = [m for m in METRIC_GOALS if m in ev.columns and _finite(ev, m).any()]
    else:
        metrics = list(metrics)
        for m in metrics:
            if m not in ev.columns:
                raise UserError(f"no metric {m!r} in evaluations; expected one of {', '.join(METRIC_GOALS)}")
    if redundancy_metric not in ev.columns:
        raise UserError(f"no metric {redundancy_metric!r} in evaluations; expected one of {', '.join(METRIC_GOALS)}")

    # Argument errors (bins, range, front columns) should show before the slow bootstrap.
    binning = _binning(bins, range, quotas)
    bin_edges(np.array([0.0]), binning.bins, binning.range)
    note = binning_note(binning, quotas)
    if note:
        notes.append(note)
    extra = [c for c in dict.fromkeys([binning.metric, *PROXIES]) if c not in ev.columns and c in trials.columns]
    if extra:
        ev = ev.merge(trials[["trial", *extra]], on="trial", how="left", validate="many_to_one")
    if binning.metric not in ev.columns:
        raise UserError(f"bins: no column {binning.metric!r} in trials or evaluations (the quota metric)")
    front = _front(trials, ev, metrics, maximize, minimize)

    if ev.empty:
        notes.append("no evaluations (no COMPLETE trials): correlations and redundancy tests are empty")
    # The Pareto front above shows every design; the statistics describe the sampled population, so
    # the spec's reference designs (references:) stay out of them.
    refs = ev[ev["reference"].to_numpy(dtype=bool)]
    if len(refs):
        notes.append(f"{refs['trial'].nunique()} reference designs (references:) are on the Pareto front but left "
                     "out of the correlations, redundancy tests, models and predictor tables")
    ev = sampled(ev)
    if metrics and not ev.empty:
        corr = correlations(ev, metrics, n_boot=n_boot, seed=seed)
    else:
        corr = pd.DataFrame(columns=["task", "metric", "group", "n"])
        if not ev.empty:
            notes.append("no task metric with finite values: no correlations")

    red, summ = _redundancy(ev, redundancy_metric, binning, alpha, notes)
    # Beside the study's bins, the paper's own (Fig. S3), so that the two can be read together.
    paper_notes: list[str] = []
    red_paper, summ_paper = _redundancy(ev, redundancy_metric, PAPER_BINNING, alpha, paper_notes)
    notes += [f"paper's bins ({PAPER_BINNING.describe()}): {n}" for n in paper_notes if n not in notes]

    effects = leg_effects(ev, redundancy_metric, eta_at=eta_at) if len(ev) else pd.DataFrame(columns=["task"])
    if len(effects) and effects["note"].notna().any():
        notes += [f"leg_effects, task {r.task}: {r.note}" for r in effects[effects["note"].notna()].itertuples()]
    preds = (predictor_table(ev, metrics or [redundancy_metric], seed=seed) if len(ev)
             else pd.DataFrame(columns=["task", "metric", "group", "proxy"]))
    tables = {"correlations": corr, "pareto_front": front, "redundancy_tests": red, "bin_summary": summ,
              "redundancy_tests_paper_bins": red_paper, "bin_summary_paper_bins": summ_paper,
              "leg_effects": effects, "predictors": preds}
    return Analysis(tables, notes, binning)


def _front(trials: pd.DataFrame, ev: pd.DataFrame, metrics: Sequence[str], maximize: Sequence[str],
           minimize: Sequence[str]) -> pd.DataFrame:
    """The ``pareto_front`` table of :func:`analyze`."""
    if maximize or minimize:
        front = pareto_front(trials, maximize=maximize, minimize=minimize)
        keep = [c for c in ("trial", "state", "n_legs", "morphology", "generator", "eta") if c in front.columns]
        keep += [c for c in (*maximize, *minimize) if c not in keep]
        front = front[keep].reset_index(drop=True)
    else:
        parts = []
        for task in sorted(ev["task"].dropna().unique(), key=str):
            sub = ev[(ev["task"] == task).fillna(False).to_numpy(dtype=bool)]
            for m in metrics:
                goal = METRIC_GOALS.get(m, "min")
                f = pareto_front(sub, maximize=["eta"] + ([m] if goal == "max" else []),
                                 minimize=[m] if goal == "min" else [])
                if len(f):
                    parts.append(pd.DataFrame({
                        "task": str(task), "metric": m, "trial": f["trial"].to_numpy(), "n_legs": f["n_legs"].to_numpy(),
                        "morphology": f["morphology"].to_numpy(), "symmetric": f["symmetric"].to_numpy(dtype=bool),
                        "eta": f["eta"].to_numpy(dtype=float), "value": f[m].to_numpy(dtype=float)}))
        front = (pd.concat(parts, ignore_index=True).sort_values(["task", "metric", "eta"], kind="stable")
                 .reset_index(drop=True) if parts else pd.DataFrame(columns=_PARETO_COLUMNS))
        front = front.astype({"task": "string", "metric": "string", "morphology": "string"})
    return front


def _redundancy(ev: pd.DataFrame, redundancy_metric: str, binning: Binning, alpha: float,
                notes: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The ``redundancy_tests`` and ``bin_summary`` tables of :func:`analyze` (notes appended to ``notes``)."""
    tests, summaries = [], []
    for task in sorted(ev["task"].dropna().unique(), key=str):
        sub = ev[(ev["task"] == task).fillna(False).to_numpy(dtype=bool)]
        if not (_finite(sub, redundancy_metric) & _finite(sub, "eta")).any():
            notes.append(f"task {task}: no finite {redundancy_metric}; no redundancy tests")
            continue
        if sub.loc[_finite(sub, redundancy_metric), "n_legs"].nunique() < 2:
            notes.append(f"task {task}: one leg count only; no redundancy tests")
            continue
        t = redundancy_tests(sub, redundancy_metric, binning=binning, alpha=alpha)
        s = bin_summary(sub, redundancy_metric, binning=binning)
        tested = t[t["n_a"].gt(0) & t["n_b"].gt(0)]
        blocked = tested[~tested["attainable"]]
        if len(blocked):
            notes.append(f"task {task}: {len(blocked)} of {len(tested)} comparisons with robots on both sides "
                         f"cannot reach p_adj < {alpha:g} at their counts (smallest attainable p_adj "
                         f"{blocked['min_p_adj'].min():.3g} to {blocked['min_p_adj'].max():.3g}); their 'ns' is "
                         "no evidence either way")
        t.insert(0, "metric", redundancy_metric)
        s.insert(0, "metric", redundancy_metric)
        t.insert(0, "task", str(task))
        s.insert(0, "task", str(task))
        tests.append(t)
        summaries.append(s)
    red = pd.concat(tests, ignore_index=True) if tests else pd.DataFrame(columns=["task", "metric", "bin"])
    summ = pd.concat(summaries, ignore_index=True) if summaries else pd.DataFrame(columns=["task", "metric", "bin"])
    for df in (red, summ):
        for col in ("task", "metric"):
            df[col] = df[col].astype("string")
    return red, summ


def write_analysis(analysis: Analysis, output: str | os.PathLike) -> list[Path]:
    """Store each table as ``output/<name>.parquet`` (atomically, one file at a time)."""
    out = Path(output)
    return [write_table(analysis.tables[name], out / f"{name}.parquet") for name in TABLES]
