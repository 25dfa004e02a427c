"""Pareto fronts of result tables."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from codesign.errors import UserError

__all__ = ["pareto_front", "pareto_mask"]

# Rows compared per block: bounds the (block, n, k) comparison arrays to a few tens of MB.
_BLOCK = 512


def pareto_mask(costs: np.ndarray) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``costs`` (n, k), every column minimised.

    Row i is dominated when some row j is no worse in every column and strictly better in one;
    rows with equal vectors therefore never dominate each other and are all kept. Rows holding
    NaN are neither kept nor allowed to dominate.
    """
    c = np.asarray(costs, dtype=np.float64)
    if c.ndim != 2:
        raise UserError(f"costs must be a 2-D array (rows, objectives), got shape {c.shape}")
    finite = ~np.isnan(c).any(axis=1)
    keep = np.zeros(c.shape[0], dtype=bool)
    live = c[finite]
    if live.shape[0] == 0:
        return keep
    dominated = np.zeros(live.shape[0], dtype=bool)
    for start in range(0, live.shape[0], _BLOCK):
        block = live[start:start + _BLOCK]
        no_worse = np.all(live[None, :, :] <= block[:, None, :], axis=2)
        better = np.any(live[None, :, :] < block[:, None, :], axis=2)
        dominated[start:start + _BLOCK] = np.any(no_worse & better, axis=1)
    keep[np.flatnonzero(finite)] = ~dominated
    return keep


def pareto_front(df: pd.DataFrame, maximize: Sequence[str] = (), minimize: Sequence[str] = ()) -> pd.DataFrame:
    """The rows of ``df`` that no other row dominates on the given objective columns.

    Args:
      df: any table (for example ``trials`` or one task's ``evaluations``).
      maximize, minimize: column names; at least one objective in all, none in both lists.

    Returns:
      ``df.loc[mask]``: the non-dominated rows in their original order with their index kept.
      Rows with identical objective vectors are all kept; rows with a missing (NaN) objective
      are left out.
    """
    if isinstance(maximize, str):
        maximize = [maximize]
    if isinstance(minimize, str):
        minimize = [minimize]
    maximize, minimize = list(maximize), list(minimize)
    if not isinstance(df, pd.DataFrame):
        raise UserError(f"pareto_front: expected a pandas DataFrame, got {type(df).__name__}")
    if not maximize and not minimize:
        raise UserError("pareto_front: give at least one column to maximize or minimize")
    both = sorted(set(maximize) & set(minimize))
    if both:
        raise UserError(f"pareto_front: column {both[0]!r} is both maximized and minimized")
    for col in (*maximize, *minimize):
        if col not in df.columns:
            raise UserError(f"pareto_front: no column {col!r}; columns are {', '.join(map(str, df.columns))}")
        s = df[col]
        if pd.api.types.is_bool_dtype(s) or not (pd.api.types.is_numeric_dtype(s) or s.isna().all()):
            raise UserError(f"pareto_front: column {col!r} must be numeric, got {s.dtype}")
    cols = [df[c].to_numpy(dtype=np.float64, na_value=np.nan) for c in (*maximize, *minimize)]
    costs = np.column_stack(cols) if cols else np.empty((len(df), 0))
    costs[:, : len(maximize)] *= -1.0
    return df.loc[pareto_mask(costs)]
