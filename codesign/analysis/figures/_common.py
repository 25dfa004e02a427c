"""What the figure families share: the tasks of a table, its metrics with data, morphology specs
and the caption naming whose scores a figure shows."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.errors import UserError
from codesign.morphology import Morphology, parse
from codesign.sim.metrics import METRICS

#: Line colours of tasks, leg-count pairs and proxies, in order.
_TASK_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def _as_morphology(m):
    if isinstance(m, Morphology):
        return m
    if isinstance(m, (str, os.PathLike)):
        return parse(m if isinstance(m, str) else Path(m))
    raise UserError(f"expected a Morphology or a morphology spec, got {type(m).__name__}")


def _metrics_in(df: pd.DataFrame, metrics: Sequence[str] | None) -> list[str]:
    if metrics is not None:
        metrics = [metrics] if isinstance(metrics, str) else list(metrics)
        for m in metrics:
            if m not in df.columns:
                raise UserError(f"no column {m!r} in the table; columns are {', '.join(map(str, df.columns))}")
        return metrics
    found = [m for m in METRICS
             if m in df.columns and np.isfinite(df[m].to_numpy(dtype=np.float64, na_value=np.nan)).any()]
    if not found:
        raise UserError("no task metric with finite values in the table")
    return found


def _tasks(df: pd.DataFrame) -> list:
    return sorted(df["task"].dropna().unique(), key=str) if "task" in df.columns else [None]


def _task_rows(df: pd.DataFrame, task) -> pd.DataFrame:
    return df if task is None else df[(df["task"] == task).fillna(False).to_numpy(dtype=bool)]


def _score_caption(evaluations: pd.DataFrame, what: str) -> str:
    """``what``, then whose scores these are and over how many evaluation episodes each."""
    parts = [what]
    if "controller" in evaluations and evaluations["controller"].notna().any():
        parts.append("controller " + ", ".join(sorted(map(str, evaluations["controller"].dropna().unique()))))
    if "episodes" in evaluations and evaluations["episodes"].notna().any():
        n = sorted({int(e) for e in evaluations["episodes"].dropna()})
        parts.append(f"{'/'.join(map(str, n))} episodes per score")
    return "; ".join(parts)
