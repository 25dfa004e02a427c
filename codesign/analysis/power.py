"""Power of the binned redundancy tests and the robots per cell a study needs.

The effect of a comparison (groups a and b of one isotropy cell) is the pilot's rank-biserial
correlation ``r`` (:func:`~codesign.analysis.stats.redundancy_tests`), i.e. the probability of
superiority ``A = P(a > b) = (1 + r) / 2``. The sample size per group comes from Noether's formula
for the Mann-Whitney test with equal groups,

    n = (z_{1 - alpha'/2} + z_{power})^2 / (6 (A - 1/2)^2),    alpha' = alpha / n_pairs,

and is then checked, and corrected, by Monte Carlo on the test the analysis runs: the exact
two-sided Mann-Whitney test (scipy ``method="exact"``; the normal approximation above
``EXACT_MAX`` per group, where the exact null distribution costs minutes to build and the two
agree) with the study's Bonferroni factor, on normal samples shifted so that ``P(a > b) = A``.
The Monte Carlo answer is the smallest ``n`` per group whose simulated power reaches the target,
so the exact test's floor on p at small ``n`` (:func:`~codesign.analysis.stats.min_p_value`) is
part of it. A pilot with 3-6 robots per cell estimates ``r`` loosely; the sizes are as good as
that estimate.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence

import numpy as np
import pandas as pd

from codesign.analysis.stats import ALPHA, Binning, min_p_value, redundancy_tests
from codesign.errors import UserError
import yaml

__all__ = ["EXACT_MAX", "POWER", "MAX_PER_GROUP", "noether_n", "mc_power", "sample_size", "power_table",
           "quota_section"]

#: Target power.
POWER = 0.8
#: Largest group size simulated with the exact test (larger ones use the normal approximation).
EXACT_MAX = 100
#: Largest per-group size searched; a comparison that needs more is reported as out of reach.
MAX_PER_GROUP = 400

_COLUMNS = ["task", "metric", "bin", "bin_low", "bin_high", "group_a", "group_b", "n_a", "n_b", "rank_biserial",
            "prob_superiority", "alpha", "n_pairs", "power_pilot", "n_noether", "n_per_group", "power_at_n", "note"]


def _check_power(alpha: float, power: float, n_pairs: int) -> None:
    if not (0.0 < float(alpha) < 1.0):
        raise UserError(f"alpha must be in (0, 1), got {alpha!r}")
    if not (0.0 < float(power) < 1.0):
        raise UserError(f"power must be in (0, 1), got {power!r}")
    if isinstance(n_pairs, bool) or not isinstance(n_pairs, (int, np.integer)) or n_pairs < 1:
        raise UserError(f"n_pairs must be a positive integer, got {n_pairs!r}")


def noether_n(prob_superiority: float, alpha: float = ALPHA, n_pairs: int = 3, power: float = POWER) -> float:
    """Noether's per-group size (equal groups, two-sided, Bonferroni over ``n_pairs``); inf for no effect."""
    from scipy.stats import norm

    _check_power(alpha, power, n_pairs)
    d = abs(float(prob_superiority) - 0.5)
    if not np.isfinite(d) or d == 0:
        return math.inf
    z = norm.ppf(1 - alpha / n_pairs / 2) + norm.ppf(power)
    return float(z * z / (6.0 * d * d))


def _shift(prob_superiority: float) -> float:
    from scipy.stats import norm

    # For unit-variance normals a - b ~ N(delta, 2), so P(a > b) = Phi(delta / sqrt 2).
    a = min(max(float(prob_superiority), 1e-9), 1 - 1e-9)
    return float(math.sqrt(2.0) * norm.ppf(a))


def mc_power(n_a: int, n_b: int, prob_superiority: float, *, alpha: float = ALPHA, n_pairs: int = 3,
             n_sim: int = 2000, seed: int = 0) -> float:
    """Fraction of ``n_sim`` simulated cells (normal samples with ``P(a > b) = prob_superiority``) in
    which the two-sided Mann-Whitney test gives ``min(1, p * n_pairs) < alpha``."""
    from scipy.stats import mannwhitneyu

    _check_power(alpha, 0.5, n_pairs)
    if isinstance(n_sim, bool) or not isinstance(n_sim, (int, np.integer)) or n_sim < 1:
        raise UserError(f"n_sim must be a positive integer, got {n_sim!r}")
    n_a, n_b = int(n_a), int(n_b)
    if n_a < 1 or n_b < 1 or min_p_value(n_a, n_b) * n_pairs >= alpha:
        return 0.0
    rng = np.random.default_rng([int(seed), n_a, n_b])
    a = rng.standard_normal((int(n_sim), n_a)) + _shift(prob_superiority)
    b = rng.standard_normal((int(n_sim), n_b))
    method = "exact" if max(n_a, n_b) <= EXACT_MAX else "asymptotic"
    p = mannwhitneyu(a, b, alternative="two-sided", method=method, axis=1).pvalue
    return float(np.mean(np.minimum(1.0, p * n_pairs) < alpha))


def sample_size(prob_superiority: float, *, alpha: float = ALPHA, n_pairs: int = 3, power: float = POWER,
                n_sim: int = 2000, seed: int = 0, max_n: int = MAX_PER_GROUP) -> tuple[int | None, float, float]:
    """``(n, power_at_n, noether)``: the smallest per-group ``n`` (equal groups) whose Monte Carlo
    power (:func:`mc_power`) reaches ``power``, searched by bisection from Noether's size;
    ``n`` is None when even ``max_n`` falls short (``power_at_n`` is then the power at ``max_n``)."""
    _check_power(alpha, power, n_pairs)
    guess = noether_n(prob_superiority, alpha, n_pairs, power)

    def pw(n: int) -> float:
        # Same seed for every n: the power curve is smooth enough in n for a bisection.
        return mc_power(n, n, prob_superiority, alpha=alpha, n_pairs=n_pairs, n_sim=n_sim, seed=seed)

    floor = 2
    while floor < max_n and min_p_value(floor, floor) * n_pairs >= alpha:
        floor += 1
    if not math.isfinite(guess) or pw(max_n) < power:
        return None, (pw(max_n) if math.isfinite(guess) else 0.0), guess
    lo, hi = floor - 1, max_n  # pw(lo) < power (or lo below the floor), pw(hi) >= power
    start = min(max(int(math.ceil(guess)), floor), max_n)
    if pw(start) >= power:
        hi = start
    else:
        lo = start
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if pw(mid) >= power:
            hi = mid
        else:
            lo = mid
    return hi, pw(hi), guess


def power_table(evaluations: pd.DataFrame, metric: str = "relative_distance_error", *, binning: Binning,
                alpha: float = ALPHA, power: float = POWER, n_sim: int = 2000, seed: int = 0,
                max_n: int = MAX_PER_GROUP) -> pd.DataFrame:
    """Per task, cell and pair of leg counts of a pilot study: its effect, the power it had and the
    robots per leg count needed for ``power`` (columns in the module's ``_COLUMNS``).

    ``power_pilot`` is the Monte Carlo power at the pilot's own counts for the pilot's effect;
    ``n_per_group`` the :func:`sample_size` (null with a ``note`` when the pilot could not estimate
    the effect or the effect needs more than ``max_n``).
    """
    if metric not in evaluations.columns:
        raise UserError(f"power: no metric {metric!r} in evaluations")
    tasks = sorted(evaluations["task"].dropna().unique(), key=str) if "task" in evaluations.columns else [None]
    rows = []
    for task in tasks:
        sub = evaluations if task is None else evaluations[(evaluations["task"] == task).fillna(False).to_numpy(dtype=bool)]
        ok = np.isfinite(sub[metric].to_numpy(dtype=np.float64, na_value=np.nan))
        if sub.loc[ok, "n_legs"].nunique() < 2:
            continue
        tests = redundancy_tests(sub, metric, binning=binning, alpha=alpha)
        for _, t in tests.iterrows():
            r = float(t["rank_biserial"])
            n_pairs = int(t["n_pairs"])
            row = {"task": None if task is None else str(task), "metric": metric, "bin": int(t["bin"]),
                   "bin_low": float(t["bin_low"]), "bin_high": float(t["bin_high"]), "group_a": t["group_a"],
                   "group_b": t["group_b"], "n_a": int(t["n_a"]), "n_b": int(t["n_b"]), "rank_biserial": r,
                   "prob_superiority": (1.0 + r) / 2.0, "alpha": float(alpha), "n_pairs": n_pairs,
                   "power_pilot": np.nan, "n_noether": np.nan, "n_per_group": pd.NA, "power_at_n": np.nan,
                   "note": None}
            if not np.isfinite(r):
                row["note"] = f"no effect estimate (pilot n_a={row['n_a']}, n_b={row['n_b']})"
            else:
                key = zlib.crc32(f"{task}|{row['bin']}|{row['group_a']}|{row['group_b']}".encode())
                row["power_pilot"] = mc_power(row["n_a"], row["n_b"], row["prob_superiority"], alpha=alpha,
                                              n_pairs=n_pairs, n_sim=n_sim, seed=seed + key)
                n, at_n, guess = sample_size(row["prob_superiority"], alpha=alpha, n_pairs=n_pairs, power=power,
                                             n_sim=n_sim, seed=seed + key, max_n=max_n)
                row["n_noether"], row["power_at_n"] = guess, at_n
                if n is None:
                    row["note"] = ("no pilot effect (r = 0)" if r == 0 else
                                   f"needs more than {max_n} per group (power {at_n:.2f} at {max_n})")
                else:
                    row["n_per_group"] = n
            rows.append(row)
    out = pd.DataFrame(rows, columns=_COLUMNS)
    return out.astype({"task": "string", "metric": "string", "n_per_group": "Int64", "note": "string",
                       "bin": "int64", "n_a": "int64", "n_b": "int64", "n_pairs": "int64"})


def quota_section(table: pd.DataFrame, binning: Binning, *, eta_range: Sequence[float] = (0.5, 0.9),
                  power: float = POWER, by: str | None = "n_legs") -> tuple[str, int | None, list[str]]:
    """The ``surrogate.prune.quotas`` section (YAML text) of a study whose every comparison in a
    cell inside ``eta_range`` has ``power``: ``per_bin`` is the largest ``n_per_group`` among those
    cells. Returns the text, that ``per_bin`` (None when no cell could be sized) and notes on the
    cells left out (no estimate, or out of reach)."""

    try:
        lo, hi = (float(v) for v in eta_range)
    except (TypeError, ValueError):
        raise UserError(f"eta range must be two numbers (low, high), got {eta_range!r}") from None
    if binning.range is None:
        raise UserError("quota section: the bins need a fixed range (the study's quota range or --range)")
    mid = table[(table["bin_low"] >= lo - 1e-9) & (table["bin_high"] <= hi + 1e-9)]
    if mid.empty:
        raise UserError(f"no cell lies inside [{lo:g}, {hi:g}] of {binning.metric}; bins are {binning.describe()}")
    sized = mid[mid["n_per_group"].notna()]
    notes = [f"{r.task} bin [{r.bin_low:.3g}, {r.bin_high:.3g}] {r.group_a} vs {r.group_b}: {r.note}"
             for r in mid[mid["n_per_group"].isna()].itertuples()]
    per_bin = int(sized["n_per_group"].max()) if len(sized) else None
    section = {"surrogate": {"prune": {"quotas": {
        "metric": binning.metric, "by": by, "bins": int(binning.bins),
        "range": [float(binning.range[0]), float(binning.range[1])], "per_bin": per_bin}}}}
    head = [f"# Quotas for {power:.0%} power of every sized comparison in cells inside [{lo:g}, {hi:g}] "
            f"of {binning.metric}", f"# (codesign power; {len(sized)} of {len(mid)} comparisons sized)."]
    head += [f"# not sized: {n}" for n in notes]
    return "\n".join(head) + "\n" + yaml.safe_dump(section, sort_keys=False), per_bin, notes
