"""Which surrogate predicts a task metric: eta against the other isotropy proxies.

Per task, metric and leg count, for each proxy (eta, eta_exact, eta_ellipsoid, Thomson energy,
minimum leg angle):

- ``spearman``: Spearman correlation of proxy and metric;
- ``partial_eta``: the partial rank correlation given eta (Pearson correlation of the residuals
  of the proxy's and the metric's ranks after a linear fit on eta's ranks): what the proxy tells
  beyond eta (null for eta itself);
- ``cv_rmse``: K-fold cross-validated RMSE of a monotone (isotonic) fit of the metric on the
  proxy, its direction chosen on each training fold by the sign of Spearman, predictions at new
  proxy values by linear interpolation of the fit, clipped at its ends; ``cv_r2 = 1 -
  MSE / MSE_mean`` against predicting the training fold's mean. Folds are a seeded shuffle.

``best`` marks the proxy with the smallest ``cv_rmse`` in each (task, metric, leg count).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np
import pandas as pd

from codesign.errors import UserError

__all__ = ["PROXIES", "isotonic_cv", "partial_rank", "predictor_table"]

#: The surrogates compared, in table order.
PROXIES = ("eta", "eta_exact", "eta_ellipsoid", "thomson_energy", "min_leg_angle_deg")
#: Fewest robots in a (task, leg count) for a row.
MIN_SAMPLES = 6

_COLUMNS = ["task", "metric", "group", "proxy", "n", "spearman", "partial_eta", "cv_rmse", "cv_r2", "best", "note"]


def _isotonic_predict(x: np.ndarray, y: np.ndarray, x_new: np.ndarray, increasing: bool) -> np.ndarray:
    from scipy.optimize import isotonic_regression

    order = np.argsort(x, kind="stable")
    xs, ys = x[order], y[order]
    fit = isotonic_regression(ys, increasing=increasing).x
    # Tied proxy values get one fitted value (their mean), so interpolation is well defined.
    ux, inv = np.unique(xs, return_inverse=True)
    fy = np.bincount(inv, weights=fit) / np.bincount(inv)
    return np.interp(x_new, ux, fy)


def isotonic_cv(x: np.ndarray, y: np.ndarray, *, folds: int = 5, seed: int = 0) -> tuple[float, float]:
    """``(cv_rmse, cv_r2)`` of a monotone fit of ``y`` on ``x`` (module docs)."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n = x.size
    k = int(min(folds, n))
    if k < 2:
        raise UserError(f"isotonic_cv: need at least 2 samples and folds, got n={n}, folds={folds}")
    fold = np.random.default_rng(seed).permutation(n) % k
    err, base = np.empty(n), np.empty(n)
    for f in range(k):
        test, train = fold == f, fold != f
        rho = spearmanr(x[train], y[train]).statistic if np.ptp(x[train]) > 0 and np.ptp(y[train]) > 0 else 0.0
        pred = _isotonic_predict(x[train], y[train], x[test], increasing=not (rho < 0))
        err[test] = y[test] - pred
        base[test] = y[test] - y[train].mean()
    mse, mse0 = float(np.mean(err ** 2)), float(np.mean(base ** 2))
    return float(np.sqrt(mse)), (1.0 - mse / mse0) if mse0 > 0 else float("nan")


def partial_rank(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> float:
    """Partial Spearman correlation of ``x`` and ``y`` given ``z`` (residuals of ranks on ``z``'s ranks)."""
    from scipy.stats import rankdata

    rx, ry, rz = rankdata(x), rankdata(y), rankdata(z)
    design = np.column_stack([np.ones_like(rz), rz])

    def resid(v):
        coef, *_ = np.linalg.lstsq(design, v, rcond=None)
        return v - design @ coef

    ex, ey = resid(rx), resid(ry)
    den = float(np.sqrt((ex @ ex) * (ey @ ey)))
    return float(ex @ ey / den) if den > 1e-12 * max(1.0, float(rx @ rx)) else float("nan")


def predictor_table(evaluations: pd.DataFrame, metrics: str | Sequence[str] = "relative_distance_error", *,
                    proxies: Sequence[str] = PROXIES, by: str = "n_legs", folds: int = 5,
                    seed: int = 0) -> pd.DataFrame:
    """The proxy comparison per task, metric and leg count (module docs). ``evaluations`` needs the
    proxy columns (join them from trials: :func:`~codesign.results.reader.with_designs` brings the
    Thomson energy; the others with ``evaluations.merge(trials[["trial", ...]], on="trial")``);
    missing proxies are skipped."""
    from scipy.stats import spearmanr

    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    for col in (*metrics, by, "eta"):
        if col not in evaluations.columns:
            raise UserError(f"predictor_table: no column {col!r}; columns are {', '.join(map(str, evaluations.columns))}")
    if isinstance(folds, bool) or not isinstance(folds, (int, np.integer)) or folds < 2:
        raise UserError(f"predictor_table: folds must be an integer >= 2, got {folds!r}")
    present = [p for p in proxies if p in evaluations.columns]
    if not present:
        raise UserError(f"predictor_table: none of the proxies {', '.join(proxies)} is a column")
    tasks = sorted(evaluations["task"].dropna().unique(), key=str) if "task" in evaluations.columns else [None]
    rows = []
    for task in tasks:
        sub = evaluations if task is None else evaluations[(evaluations["task"] == task).fillna(False).to_numpy(dtype=bool)]
        for metric in metrics:
            for grp in sorted(sub[by].dropna().unique().tolist()):
                part = sub[(sub[by] == grp).to_numpy(dtype=bool)]
                y_all = part[metric].to_numpy(dtype=np.float64, na_value=np.nan)
                eta_all = part["eta"].to_numpy(dtype=np.float64, na_value=np.nan)
                block = []
                for proxy in present:
                    x_all = part[proxy].to_numpy(dtype=np.float64, na_value=np.nan)
                    ok = np.isfinite(x_all) & np.isfinite(y_all) & np.isfinite(eta_all)
                    x, y, z = x_all[ok], y_all[ok], eta_all[ok]
                    row = {"task": None if task is None else str(task), "metric": metric, "group": str(grp),
                           "proxy": proxy, "n": int(ok.sum()), "spearman": np.nan, "partial_eta": np.nan,
                           "cv_rmse": np.nan, "cv_r2": np.nan, "best": False, "note": None}
                    if x.size < MIN_SAMPLES:
                        row["note"] = f"too few samples (n={x.size}; need at least {MIN_SAMPLES})"
                    elif np.ptp(x) == 0 or np.ptp(y) == 0:
                        row["note"] = f"constant {proxy if np.ptp(x) == 0 else metric}"
                    else:
                        row["spearman"] = float(spearmanr(x, y).statistic)
                        if proxy != "eta":
                            row["partial_eta"] = partial_rank(x, y, z)
                        key = zlib.crc32(f"{task}|{metric}|{grp}".encode())
                        # Same folds for every proxy of a cell, so their errors are comparable.
                        row["cv_rmse"], row["cv_r2"] = isotonic_cv(x, y, folds=folds, seed=seed + key)
                    block.append(row)
                scored = [r for r in block if np.isfinite(r["cv_rmse"])]
                if scored:
                    min(scored, key=lambda r: r["cv_rmse"])["best"] = True
                rows += block
    out = pd.DataFrame(rows, columns=_COLUMNS)
    return out.astype({"task": "string", "metric": "string", "group": "string", "proxy": "string", "n": "int64",
                       "best": "bool", "note": "string"})
