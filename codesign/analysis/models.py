"""Redundancy at equal eta by model: the leg-count effect on a task metric as a function of eta.

Within an isotropy bin the leg counts do not have the same eta (in a bin the mean eta of 12-leg
robots can sit well above that of 32-leg ones), and the error falls steeply with eta, so a
within-bin test partly compares eta. A regression takes eta out: per task,

    metric ~ s(eta) * C(n_legs)

with ``s`` a natural cubic regression spline (patsy ``cr(eta, df, constraints="center")``) or a
cubic polynomial in centred eta, each leg count with its own curve (the interaction), fitted by
OLS with HC3 (heteroscedasticity-robust) standard errors. The effect of going from ``a`` to ``b``
legs at eta ``e`` is the difference of the two fitted curves there, with a 95% interval from the
robust covariance (t with the residual degrees of freedom). The rank variant fits the same model
to the metric's ranks divided by the number of robots (Conover-Iman rank transform): its effect is
a shift in rank fraction, insensitive to outliers and to the metric's scale. An effect at an eta
outside the observed eta range of either leg count is an extrapolation and is flagged.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import pandas as pd

from codesign.errors import UserError

__all__ = ["ETA_AT", "SMOOTHS", "leg_effects", "effect_change"]

#: Default eta values of the effect table (the paper's mid range and its ends).
ETA_AT = (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9)
#: The smooth functions of eta on offer.
SMOOTHS = ("cr", "poly3")
#: Fewest robots per leg count for a model (its own curve needs that many points and some spare).
MIN_PER_GROUP = 8

_COLUMNS = ["task", "metric", "model", "smooth", "group_a", "group_b", "eta", "effect", "se", "lo", "hi", "p",
            "extrapolated", "n", "n_a", "n_b", "interaction_p", "note"]


def _formula(smooth: str, df: int) -> str:
    if smooth == "cr":
        return f"cr(x, df={int(df)}, constraints='center') * C(g)"
    return "(x + I(x ** 2) + I(x ** 3)) * C(g)"


def _fit(x: np.ndarray, y: np.ndarray, g: np.ndarray, smooth: str, df: int):
    import patsy
    from statsmodels.regression.linear_model import OLS

    data = pd.DataFrame({"x": x, "g": g})
    design = patsy.dmatrix(_formula(smooth, df), data, return_type="dataframe")
    res = OLS(y, design.to_numpy()).fit(cov_type="HC3")
    inter_p = np.nan
    if any(":" in c for c in design.columns):
        # A nested-model F test (the curves differ only by a shift, against a curve per leg count).
        # The HC3 Wald test of the same restrictions was numerically unreliable here: with a
        # spline per group and a few robots near the ends of each eta range its covariance is
        # close to singular and it reported p-values of 1e-77 and 0.
        main = patsy.dmatrix(_formula(smooth, df).replace(" * ", " + "), data, return_type="dataframe")
        full_plain = OLS(y, design.to_numpy()).fit()
        main_plain = OLS(y, main.to_numpy()).fit()
        inter_p = float(full_plain.compare_f_test(main_plain)[1])
    return res, design.design_info, inter_p


def _eta_points(evaluations: pd.DataFrame, metric: str, eta_at: Sequence[float], value: str, smooth: str, df: int,
               confidence: float) -> np.ndarray:
    """:func:`leg_effects`'s arguments checked (one-line :class:`UserError` each); the eta values as an array."""
    if smooth not in SMOOTHS:
        raise UserError(f"leg_effects: smooth must be one of {', '.join(SMOOTHS)}, got {smooth!r}")
    if isinstance(df, bool) or not isinstance(df, (int, np.integer)) or not 3 <= df <= 8:
        raise UserError(f"leg_effects: df must be an integer in [3, 8], got {df!r}")
    if not (0.0 < float(confidence) < 1.0):
        raise UserError(f"leg_effects: confidence must be in (0, 1), got {confidence!r}")
    for col in (metric, value, "n_legs"):
        if col not in evaluations.columns:
            raise UserError(f"leg_effects: no column {col!r}; columns are {', '.join(map(str, evaluations.columns))}")
    try:
        at = np.asarray([float(e) for e in eta_at], dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"leg_effects: eta values must be numbers, got {eta_at!r}") from None
    if at.size == 0 or not np.all(np.isfinite(at)):
        raise UserError(f"leg_effects: need finite eta values, got {eta_at!r}")
    return at


def leg_effects(evaluations: pd.DataFrame, metric: str = "relative_distance_error", *,
                eta_at: Sequence[float] = ETA_AT, value: str = "eta", smooth: str = "cr", df: int = 4,
                pairs: Sequence[tuple[int, int]] | None = None, rank: bool = True,
                confidence: float = 0.95) -> pd.DataFrame:
    """The leg-count effect on ``metric`` at each eta of ``eta_at``, per task (module docs).

    One row per task, model (``"ols_hc3"``; ``"rank_hc3"`` too when ``rank``), pair ``(a, b)``
    with ``a < b`` (default: every pair of leg counts) and eta: ``effect`` = fitted ``b`` minus
    fitted ``a`` (for an error metric, negative means the extra legs help), ``se``, ``lo``/``hi``
    (``confidence`` interval), ``p`` (two-sided, effect = 0), ``extrapolated`` (eta outside either
    group's observed range), ``n``/``n_a``/``n_b`` robots, ``interaction_p`` (nested-model F test that
    every leg count has the same eta curve up to a shift) and ``note`` when a task cannot be fitted.
    """
    import patsy
    from scipy.stats import rankdata, t as student_t

    at = _eta_points(evaluations, metric, eta_at, value, smooth, df, confidence)
    tasks = sorted(evaluations["task"].dropna().unique(), key=str) if "task" in evaluations.columns else [None]
    rows = []
    for task in tasks:
        sub = evaluations if task is None else evaluations[(evaluations["task"] == task).fillna(False).to_numpy(dtype=bool)]
        x = sub[value].to_numpy(dtype=np.float64, na_value=np.nan)
        y = sub[metric].to_numpy(dtype=np.float64, na_value=np.nan)
        g = sub["n_legs"].to_numpy()
        ok = np.isfinite(x) & np.isfinite(y)
        x, y, g = x[ok], y[ok], g[ok]
        counts = {int(k): int((g == k).sum()) for k in np.unique(g)}
        groups = sorted(k for k, n in counts.items() if n >= MIN_PER_GROUP)
        base = {"task": None if task is None else str(task), "metric": metric, "smooth": smooth}
        if len(groups) < 2:
            rows.append({**base, "model": "ols_hc3", "n": int(ok.sum()),
                         "note": f"needs two leg counts with at least {MIN_PER_GROUP} robots; counts {counts}"})
            continue
        keep = np.isin(g, groups)
        x, y, g = x[keep], y[keep], g[keep].astype(np.int64)
        want = pairs if pairs is not None else list(itertools.combinations(groups, 2))
        models = [("ols_hc3", y)] + ([("rank_hc3", rankdata(y) / y.size)] if rank else [])
        for model, target in models:
            res, info, inter_p = _fit(x, target, g, smooth, df)
            crit = float(student_t.ppf(0.5 + confidence / 2, res.df_resid))
            cov = np.asarray(res.cov_params())
            beta = np.asarray(res.params)
            for a, b in want:
                a, b = int(a), int(b)
                if a not in groups or b not in groups:
                    rows.append({**base, "model": model, "group_a": a, "group_b": b,
                                 "note": f"leg count {a if a not in groups else b} has too few robots"})
                    continue
                da = np.asarray(patsy.build_design_matrices([info], pd.DataFrame({"x": at, "g": a}))[0])
                db = np.asarray(patsy.build_design_matrices([info], pd.DataFrame({"x": at, "g": b}))[0])
                contrast = db - da
                est = contrast @ beta
                se = np.sqrt(np.einsum("ij,jk,ik->i", contrast, cov, contrast))
                with np.errstate(divide="ignore", invalid="ignore"):
                    p = 2 * student_t.sf(np.abs(est / se), res.df_resid)
                ra, rb = x[g == a], x[g == b]
                for k, e in enumerate(at):
                    rows.append({**base, "model": model, "group_a": a, "group_b": b, "eta": float(e),
                                 "effect": float(est[k]), "se": float(se[k]), "lo": float(est[k] - crit * se[k]),
                                 "hi": float(est[k] + crit * se[k]), "p": float(p[k]),
                                 "extrapolated": bool(e < max(ra.min(), rb.min()) or e > min(ra.max(), rb.max())),
                                 "n": int(y.size), "n_a": int(ra.size), "n_b": int(rb.size),
                                 "interaction_p": inter_p, "note": None})
    out = pd.DataFrame(rows, columns=_COLUMNS)
    out["extrapolated"] = [v is True or v is np.True_ for v in out["extrapolated"]]
    return out.astype({"task": "string", "metric": "string", "model": "string", "smooth": "string",
                       "group_a": "Int64", "group_b": "Int64", "n": "Int64", "n_a": "Int64", "n_b": "Int64",
                       "note": "string", "eta": "float64", "effect": "float64", "se": "float64", "lo": "float64",
                       "hi": "float64", "p": "float64", "interaction_p": "float64"})


def effect_change(evaluations: pd.DataFrame, metric: str, a: int, b: int, low: float, high: float, *,
                  value: str = "eta", smooth: str = "poly3", df: int = 4, confidence: float = 0.95) -> dict:
    """How the ``a -> b`` legs effect on ``metric`` changes from eta ``low`` to eta ``high``, in the
    model of :func:`leg_effects` (one task's rows): ``change`` = effect(high) - effect(low), with its
    HC3 standard error from the one fit (the two effects' covariance counted) and a t interval.
    Returns ``effect_low``, ``effect_high``, ``change``, ``se``, ``lo``, ``hi``, ``n`` robots of the
    pair and ``extrapolated`` (either eta outside either group's range); NaN where a group has fewer
    than :data:`MIN_PER_GROUP` robots."""
    import patsy
    from scipy.stats import t as student_t

    at = _eta_points(evaluations, metric, (low, high), value, smooth, df, confidence)
    x = evaluations[value].to_numpy(dtype=np.float64, na_value=np.nan)
    y = evaluations[metric].to_numpy(dtype=np.float64, na_value=np.nan)
    g = evaluations["n_legs"].to_numpy()
    ok = np.isfinite(x) & np.isfinite(y) & np.isin(g, [a, b])
    x, y, g = x[ok], y[ok], g[ok].astype(np.int64)
    nan = {"effect_low": np.nan, "effect_high": np.nan, "change": np.nan, "se": np.nan, "lo": np.nan, "hi": np.nan,
           "n": int(y.size), "extrapolated": False}
    if min(int((g == a).sum()), int((g == b).sum())) < MIN_PER_GROUP:
        return nan
    res, info, _ = _fit(x, y, g, smooth, df)
    da = np.asarray(patsy.build_design_matrices([info], pd.DataFrame({"x": at, "g": a}))[0])
    db = np.asarray(patsy.build_design_matrices([info], pd.DataFrame({"x": at, "g": b}))[0])
    contrast = db - da  # row k: the effect at at[k]
    beta, cov = np.asarray(res.params), np.asarray(res.cov_params())
    c = contrast[1] - contrast[0]
    est, se = float(c @ beta), float(np.sqrt(c @ cov @ c))
    half = float(student_t.ppf(0.5 + confidence / 2, res.df_resid)) * se
    ra, rb = x[g == a], x[g == b]
    return {"effect_low": float(contrast[0] @ beta), "effect_high": float(contrast[1] @ beta), "change": est,
            "se": se, "lo": est - half, "hi": est + half, "n": int(y.size),
            "extrapolated": bool(at.min() < max(ra.min(), rb.min()) or at.max() > min(ra.max(), rb.max()))}
