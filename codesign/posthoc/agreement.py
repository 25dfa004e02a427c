"""How two scorings of the same bodies agree: rank correlation and a robust slope, NaN where too
few bodies are finite to say (the audit's and the calibration's one home for both)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["spearman", "theil_sen"]


def spearman(a, b) -> float:
    """Spearman's rho of the finite pairs of ``a`` and ``b``; NaN with fewer than 3 pairs or a constant side."""
    from scipy.stats import spearmanr

    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return math.nan
    return float(spearmanr(a[ok], b[ok]).statistic)


def theil_sen(x, y) -> float:
    """Median slope of ``y`` on ``x`` (robust to one odd body); NaN with fewer than 3 finite pairs or constant ``x``."""
    from scipy.stats import theilslopes

    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0:
        return math.nan
    return float(theilslopes(y[ok], x[ok]).slope)
