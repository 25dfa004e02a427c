"""Statistics behind the paper's claims: redundancy tests per isotropy bin, correlations, plateau.

Binning (``bin_edges``/``assign_bins``) is exactly ``numpy.histogram``'s: ``bins`` equal-width bins
over ``range`` (default: the observed range of the finite values), half-open ``[low, high)``
except the last, which is closed ``[low, high]``; values outside ``range`` or not finite fall in
no bin.

A study's quota bins (spec ``surrogate.prune.quotas``: ``metric``, ``bins``, ``range``) are the
analysis bins by default (:func:`study_binning`): :class:`Binning` assigns values with
:func:`codesign.study.pruning.quota_bin`, the function the pruner fills its quotas with, so a cell
of the analysis is a quota cell. Its edges are ``numpy.histogram``'s over the quota range.
"""

from __future__ import annotations

import itertools
import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.errors import UserError

__all__ = [
    "ALPHA", "MIN_GROUP_SAMPLES", "MIN_CORRELATION_SAMPLES", "PLATEAU_SLOPE_PER_LEG", "Binning", "assign_bins",
    "bin_edges", "bin_summary", "binning_note", "correlations", "min_p_value", "plateau_onset", "redundancy_tests",
    "stars", "study_binning", "symmetric_isotropy",
]

#: Significance level of the redundancy tests (on the Bonferroni-adjusted p).
ALPHA = 0.05

#: Fewest samples per group for a Mann-Whitney test; smaller pairs are reported with a note.
MIN_GROUP_SAMPLES = 2
#: Fewest (isotropy, metric) pairs for a correlation and its bootstrap interval.
MIN_CORRELATION_SAMPLES = 3
#: Default plateau threshold for :func:`plateau_onset`: gain in eta per added leg.
PLATEAU_SLOPE_PER_LEG = 0.005


def _require(df: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise UserError(f"{what}: expected a pandas DataFrame, got {type(df).__name__}")
    for col in columns:
        if col not in df.columns:
            raise UserError(f"{what}: no column {col!r}; columns are {', '.join(map(str, df.columns))}")


def _numeric(df: pd.DataFrame, col: str, what: str) -> np.ndarray:
    s = df[col]
    if pd.api.types.is_bool_dtype(s) or not (pd.api.types.is_numeric_dtype(s) or s.isna().all()):
        raise UserError(f"{what}: column {col!r} must be numeric, got {s.dtype}")
    return s.to_numpy(dtype=np.float64, na_value=np.nan)


def _one_task(df: pd.DataFrame, what: str) -> None:
    # Pooling tasks would compare, e.g., flat-ground errors with leg-failure errors in one test.
    if "task" in df.columns:
        tasks = sorted(map(str, df["task"].dropna().unique()))
        if len(tasks) > 1:
            raise UserError(f"{what}: the frame holds {len(tasks)} tasks ({', '.join(tasks)}); "
                            f"select one first, e.g. df[df.task == {tasks[0]!r}]")


def bin_edges(values: np.ndarray, bins: int = 10, range: tuple[float, float] | None = None) -> np.ndarray:
    """The ``bins + 1`` edges ``numpy.histogram`` uses for ``values`` (NaN ignored)."""
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise UserError(f"bins must be a positive integer, got {bins!r}")
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if range is not None:
        try:
            lo, hi = (float(v) for v in range)
        except (TypeError, ValueError):
            raise UserError(f"range must be two numbers (low, high), got {range!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise UserError(f"range must be finite with low < high, got {range!r}")
        return np.histogram_bin_edges(x, bins=int(bins), range=(lo, hi))
    if x.size == 0:
        raise UserError("no finite values to bin and no range given")
    return np.histogram_bin_edges(x, bins=int(bins))


def assign_bins(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Bin index of each value (``-1`` outside the edges or not finite), as ``numpy.histogram`` counts.

    ``np.histogram`` compares against these same edges, so ``np.bincount`` of the result
    reproduces its counts, values exactly on an edge included.
    """
    x = np.asarray(values, dtype=np.float64)
    e = np.asarray(edges, dtype=np.float64)
    n = e.size - 1
    idx = np.searchsorted(e, x, side="right") - 1
    idx = np.where(x == e[-1], n - 1, idx)
    inside = np.isfinite(x) & (x >= e[0]) & (x <= e[-1])
    return np.where(inside, idx, -1).astype(np.int64)


@dataclass(frozen=True)
class Binning:
    """Equal-width bins of ``metric``: ``bins`` over ``range`` (None: the observed range).

    ``source`` says where they come from (``"quotas"``: the study spec's quota section, assigned
    with the pruner's own :func:`~codesign.study.pruning.quota_bin`; ``"options"``: the caller's).
    """

    metric: str = "eta"
    bins: int = 10
    range: tuple[float, float] | None = None
    source: str = "options"

    def edges(self, values: np.ndarray) -> np.ndarray:
        return bin_edges(values, self.bins, self.range)

    def assign(self, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
        if self.source != "quotas":
            return assign_bins(values, edges)
        from codesign.study.pruning import quota_bin

        # quota_bin reads only .range and .bins, so the cell of a robot is the quota cell it filled.
        out = [quota_bin(float(v), self) for v in np.asarray(values, dtype=np.float64)]
        return np.array([-1 if i is None else i for i in out], dtype=np.int64)

    def describe(self) -> str:
        where = f"[{self.range[0]:g}, {self.range[1]:g}]" if self.range is not None else "the observed range"
        return f"{self.bins} bins of {self.metric} over {where}"


#: The paper's Fig. S3 binning: 10 equal-width isotropy bins over its sampled range 0.25-0.93.
PAPER_BINNING = Binning(metric="eta", bins=10, range=(0.25, 0.93), source="options")


def study_binning(results_dir) -> Binning | None:
    """The quota bins of the study in ``results_dir`` (``spec.yaml``: ``surrogate.prune.quotas``),
    or None when the folder has no spec or the spec no quotas."""
    from codesign.results.folder import read_spec

    path = Path(results_dir) / "spec.yaml"
    if not path.is_file():
        return None
    node = read_spec(results_dir)
    for key in ("surrogate", "prune", "quotas"):
        node = node.get(key) if isinstance(node, dict) else None
    if node is None:
        return None
    where = f"{path}: surrogate.prune.quotas"
    if not isinstance(node, dict):
        raise UserError(f"{where}: expected a mapping with metric, bins and range, got {node!r:.60}")
    metric, bins, rng = node.get("metric", "eta"), node.get("bins", 8), node.get("range", (0.25, 0.93))
    if not isinstance(metric, str):
        raise UserError(f"{where}.metric: expected a surrogate metric name, got {metric!r}")
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
        raise UserError(f"{where}.bins: expected a positive integer, got {bins!r}")
    try:
        lo, hi = (float(v) for v in rng)
    except (TypeError, ValueError):
        raise UserError(f"{where}.range: expected two numbers [low, high], got {rng!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise UserError(f"{where}.range: expected finite numbers with low < high, got {rng!r}")
    return Binning(metric, bins, (lo, hi), "quotas")


def binning_note(used: Binning, quotas: Binning | None) -> str | None:
    """A line saying how the analysis bins differ from the study's quota bins (None when they agree)."""
    if quotas is None:
        return None
    if (used.metric, used.bins, used.range) == (quotas.metric, quotas.bins, quotas.range):
        return None
    return (f"analysis bins ({used.describe()}) differ from the study's quota bins ({quotas.describe()}): "
            "a cell is not a quota cell, so its counts are not what the study filled")


def min_p_value(n_a: int, n_b: int) -> float:
    """Smallest two-sided p the exact Mann-Whitney test can give for ``n_a`` vs ``n_b`` samples
    (no ties): both extreme orderings, ``2 / C(n_a + n_b, n_a)``, at most 1."""
    if n_a < 1 or n_b < 1:
        return 1.0
    return min(1.0, 2.0 / math.comb(int(n_a) + int(n_b), int(n_a)))


def stars(p_adj: float) -> str:
    """``***`` below 0.001, ``**`` below 0.01, ``*`` below 0.05, ``ns`` otherwise, ``n/a`` for NaN."""
    if p_adj is None or not np.isfinite(p_adj):
        return "n/a"
    return "***" if p_adj < 0.001 else "**" if p_adj < 0.01 else "*" if p_adj < 0.05 else "ns"


def _binned(df: pd.DataFrame, metric: str, by: str, value: str, bins: int, range, what: str,
            binning: Binning | None = None):
    if binning is not None:
        value, bins, range = binning.metric, binning.bins, binning.range
    else:
        binning = Binning(value, bins, range)
    _require(df, [metric, by, value], what)
    _one_task(df, what)
    x = _numeric(df, value, what)
    y = _numeric(df, metric, what)
    g = df[by].to_numpy()
    ok = np.isfinite(x) & np.isfinite(y) & ~pd.isna(df[by]).to_numpy()
    if range is None and not ok.any():
        raise UserError(f"{what}: no rows with finite {value!r} and {metric!r}")
    edges = binning.edges(x[ok])
    idx = np.where(ok, binning.assign(x, edges), -1)
    groups = sorted(pd.unique(g[ok]).tolist())
    return edges, idx, y, g, groups


def redundancy_tests(df: pd.DataFrame, metric: str, by: str = "n_legs", value: str = "eta", bins: int = 10,
                     range: tuple[float, float] | None = None, *, binning: Binning | None = None,
                     alpha: float = ALPHA) -> pd.DataFrame:
    """Pairwise two-sided Mann-Whitney U tests of ``metric`` between groups of ``by`` within each
    equal-width bin of ``value`` (the paper's Fig. S3 analysis).

    Rows where ``value``, ``metric`` or ``by`` is missing are left out; the groups are the values of
    ``by`` among the rest, and every bin gets one row per pair of groups ``(a, b)``, ``a < b``:

    - ``bin``, ``bin_low``, ``bin_high``: bin index and edges (see the module docs);
    - ``group_a``, ``group_b``, ``n_a``, ``n_b``: the pair and its sample counts in the bin;
    - ``U``: ``scipy.stats.mannwhitneyu(a, b, alternative="two-sided").statistic``, the U of group a;
      ``p``: its p-value (scipy's ``method="auto"``: exact for small samples without ties);
    - ``n_tests``: pairs of this bin that were tested; ``p_adj = min(1, p * n_tests)`` (Bonferroni
      within the bin); ``stars`` from ``p_adj`` (:func:`stars`);
    - ``rank_biserial = 2 U / (n_a n_b) - 1`` = P(a > b) - P(a < b): positive when group a's
      values tend to be larger, in [-1, 1];
    - ``note``: why a pair was not tested (fewer than ``MIN_GROUP_SAMPLES`` samples in a group),
      with ``U``, ``p``, ``p_adj`` and ``rank_biserial`` NaN and ``stars`` ``n/a``; or that it cannot
      reach significance whatever the data; null otherwise;
    - ``n_pairs``: pairs of groups per bin, the design's Bonferroni factor; ``min_p``: the smallest
      p the exact two-sided test can give at these counts (:func:`min_p_value`); ``min_p_adj =
      min(1, min_p * n_pairs)``; ``attainable``: ``min_p_adj < alpha``. A cell with ``attainable``
      false cannot show a difference, however large: its "ns" says nothing about redundancy.

    ``binning`` (e.g. :func:`study_binning`) replaces ``value``, ``bins`` and ``range``. The frame
    must hold one task (a ``task`` column with several values is an error).
    """
    from scipy.stats import mannwhitneyu

    what = "redundancy_tests"
    edges, idx, y, g, groups = _binned(df, metric, by, value, bins, range, what, binning)
    n_pairs = math.comb(len(groups), 2)
    rows = []
    for b in np.arange(edges.size - 1):
        in_bin = idx == b
        block = []
        for ga, gb in itertools.combinations(groups, 2):
            ya, yb = y[in_bin & (g == ga)], y[in_bin & (g == gb)]
            row = {"bin": int(b), "bin_low": float(edges[b]), "bin_high": float(edges[b + 1]), "group_a": ga,
                   "group_b": gb, "n_a": int(ya.size), "n_b": int(yb.size), "U": np.nan, "p": np.nan,
                   "p_adj": np.nan, "stars": "n/a", "rank_biserial": np.nan, "n_tests": 0, "note": None,
                   "n_pairs": n_pairs, "min_p": min_p_value(ya.size, yb.size)}
            row["min_p_adj"] = min(1.0, row["min_p"] * n_pairs)
            row["attainable"] = bool(row["min_p_adj"] < alpha)
            if ya.size < MIN_GROUP_SAMPLES or yb.size < MIN_GROUP_SAMPLES:
                row["note"] = (f"too few samples (n_a={ya.size}, n_b={yb.size}; "
                               f"need at least {MIN_GROUP_SAMPLES} per group)")
            else:
                res = mannwhitneyu(ya, yb, alternative="two-sided", method="auto")
                row["U"] = float(res.statistic)
                row["p"] = float(res.pvalue)
                row["rank_biserial"] = 2.0 * row["U"] / (ya.size * yb.size) - 1.0
                if not row["attainable"]:
                    row["note"] = (f"cannot reach p_adj < {alpha:g} at n_a={ya.size}, n_b={yb.size} "
                                   f"(smallest attainable p_adj {row['min_p_adj']:.3g})")
            block.append(row)
        tested = sum(1 for r in block if np.isfinite(r["p"]))
        for r in block:
            r["n_tests"] = tested
            if np.isfinite(r["p"]):
                r["p_adj"] = min(1.0, r["p"] * tested)
                r["stars"] = stars(r["p_adj"])
        rows += block
    columns = ["bin", "bin_low", "bin_high", "group_a", "group_b", "n_a", "n_b", "U", "p", "p_adj", "stars",
               "rank_biserial", "n_tests", "note", "n_pairs", "min_p", "min_p_adj", "attainable"]
    out = pd.DataFrame(rows, columns=columns)
    out = out.astype({"bin": "int64", "n_a": "int64", "n_b": "int64", "n_tests": "int64", "U": "float64",
                      "n_pairs": "int64", "min_p": "float64", "min_p_adj": "float64", "attainable": "bool",
                      "p": "float64", "p_adj": "float64", "rank_biserial": "float64", "stars": "string",
                      "note": "string", "bin_low": "float64", "bin_high": "float64"})
    return out


def bin_summary(df: pd.DataFrame, metric: str, by: str = "n_legs", value: str = "eta", bins: int = 10,
                range: tuple[float, float] | None = None, *, binning: Binning | None = None) -> pd.DataFrame:
    """Per bin of ``value`` (as in :func:`redundancy_tests`) and group of ``by``: ``n``, ``mean``,
    ``sd`` (ddof 1), ``median``, ``q1``, ``q3`` and ``iqr`` of ``metric`` (linear-interpolated
    quartiles, numpy's default). Empty groups are listed with ``n = 0`` and NaN statistics."""
    edges, idx, y, g, groups = _binned(df, metric, by, value, bins, range, "bin_summary", binning)
    rows = []
    for b in np.arange(edges.size - 1):
        for grp in groups:
            v = y[(idx == b) & (g == grp)]
            q1, med, q3 = np.percentile(v, [25, 50, 75]) if v.size else (np.nan,) * 3
            rows.append({"bin": int(b), "bin_low": float(edges[b]), "bin_high": float(edges[b + 1]), "group": grp,
                         "n": int(v.size), "mean": float(v.mean()) if v.size else np.nan,
                         "sd": float(v.std(ddof=1)) if v.size > 1 else np.nan, "median": float(med),
                         "q1": float(q1), "q3": float(q3), "iqr": float(q3 - q1)})
    cols = ["bin", "bin_low", "bin_high", "group", "n", "mean", "sd", "median", "q1", "q3", "iqr"]
    return pd.DataFrame(rows, columns=cols).astype({"bin": "int64", "n": "int64"})


#: Pair-sign entries a :func:`kendall_tau_b` chunk holds at once (bounds its memory at about 64 MB).
_TAU_CHUNK_PAIRS = 8_000_000
#: Above this many pairs a row, scipy's O(n log n) per row is the quicker (about n = 150).
_TAU_MAX_PAIRS = 11_000


def kendall_tau_b(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(B,) Kendall's tau-b of each row pair of ``x`` and ``y`` (B, n), as ``scipy.stats.kendalltau``
    gives it (NaN where a row is constant).

    Over the pairs i < j, with s = sign(x_i - x_j) and t = sign(y_i - y_j), tau-b is
    sum(s t) / sqrt(sum(s^2) sum(t^2)): concordant minus discordant pairs over the geometric mean
    of the pairs untied in each variable. One vectorised pass over many bootstrap resamples instead
    of one scipy call each, for rows of up to about 150 values; longer rows go to scipy row by row
    (tests/analysis/test_analysis_stats.py checks both against scipy).
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2:
        raise ValueError(f"kendall_tau_b: x and y must have one shape (B, n), got {x.shape} and {y.shape}")
    b, n = x.shape
    if n * (n - 1) // 2 > _TAU_MAX_PAIRS:
        from scipy.stats import kendalltau

        return np.array([kendalltau(x[k], y[k]).statistic for k in range(b)], dtype=np.float64)
    iu, ju = np.triu_indices(n, k=1)
    out = np.full(b, np.nan)
    step = max(1, _TAU_CHUNK_PAIRS // max(1, iu.size))
    for lo in range(0, b, step):
        s = np.sign(x[lo:lo + step, iu] - x[lo:lo + step, ju])
        t = np.sign(y[lo:lo + step, iu] - y[lo:lo + step, ju])
        den = np.sqrt((s * s).sum(axis=1) * (t * t).sum(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            out[lo:lo + step] = np.where(den > 0, (s * t).sum(axis=1) / den, np.nan)
    return out


def _bootstrap(x: np.ndarray, y: np.ndarray, n_boot: int, confidence: float, rng: np.random.Generator):
    from scipy.stats import rankdata

    n = x.size
    idx = rng.integers(0, n, size=(n_boot, n))
    xs, ys = x[idx], y[idx]
    rx, ry = rankdata(xs, axis=1), rankdata(ys, axis=1)
    rx -= rx.mean(axis=1, keepdims=True)
    ry -= ry.mean(axis=1, keepdims=True)
    den = np.sqrt((rx * rx).sum(axis=1) * (ry * ry).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(den > 0, (rx * ry).sum(axis=1) / den, np.nan)
    tau = kendall_tau_b(xs, ys)
    q = [50.0 * (1.0 - confidence), 50.0 * (1.0 + confidence)]

    def interval(v: np.ndarray) -> tuple[float, float]:
        v = v[np.isfinite(v)]
        return (float(np.nan), float(np.nan)) if v.size == 0 else tuple(float(t) for t in np.percentile(v, q))

    return interval(rho), interval(tau)


def correlations(df: pd.DataFrame, metrics: str | Sequence[str], value: str = "eta", by: str = "n_legs",
                 split: str | None = "task", n_boot: int = 1000, confidence: float = 0.95,
                 seed: int = 0) -> pd.DataFrame:
    """Spearman and Kendall (tau-b) correlation of ``value`` with each metric, per group of ``by``
    and pooled over all groups (``group == "all"``), separately for each value of ``split`` when
    the frame has that column (pass ``split=None`` to pool everything).

    Columns: [``split``], ``metric``, ``group`` (the ``by`` value as text, or ``"all"``), ``n``,
    ``spearman_rho``, ``spearman_p``, ``spearman_lo``, ``spearman_hi``, ``kendall_tau``,
    ``kendall_p``, ``kendall_lo``, ``kendall_hi``, ``note``. P-values are scipy's two-sided ones;
    the intervals are bootstrap percentile intervals at ``confidence`` from ``n_boot`` resamples of
    the (value, metric) pairs with replacement, drawn from ``numpy.random.default_rng`` seeded by
    ``seed`` and the row's (split, metric, group) labels, so each row's interval does not depend on
    which other rows are computed. Rows with fewer than ``MIN_CORRELATION_SAMPLES`` finite pairs,
    or a constant column, get NaN and a ``note``.
    """
    from scipy.stats import kendalltau, spearmanr

    what = "correlations"
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    if not metrics:
        raise UserError(f"{what}: no metrics given")
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise UserError(f"{what}: n_boot must be a positive integer, got {n_boot!r}")
    if not (0.0 < float(confidence) < 1.0):
        raise UserError(f"{what}: confidence must be in (0, 1), got {confidence!r}")
    _require(df, [value, by, *metrics], what)
    use_split = split is not None and split in df.columns
    x_all = _numeric(df, value, what)
    parts = [(None, np.ones(len(df), dtype=bool))]
    if use_split:
        labels = df[split]
        parts = [(s, (labels == s).fillna(False).to_numpy(dtype=bool)) for s in sorted(labels.dropna().unique(), key=str)]
    group_vals = df[by]
    groups = sorted(group_vals.dropna().unique().tolist())
    rows = []
    for label, in_part in parts:
        for metric in metrics:
            y_all = _numeric(df, metric, what)
            scopes = [(str(gv), in_part & (group_vals == gv).fillna(False).to_numpy(dtype=bool)) for gv in groups]
            scopes.append(("all", in_part & group_vals.notna().to_numpy()))
            for name, mask in scopes:
                ok = mask & np.isfinite(x_all) & np.isfinite(y_all)
                x, y = x_all[ok], y_all[ok]
                row = {"metric": metric, "group": name, "n": int(ok.sum()), "note": None}
                if use_split:
                    row = {split: label, **row}
                nan = {k: np.nan for k in ("spearman_rho", "spearman_p", "spearman_lo", "spearman_hi",
                                            "kendall_tau", "kendall_p", "kendall_lo", "kendall_hi")}
                row.update(nan)
                if x.size < MIN_CORRELATION_SAMPLES:
                    row["note"] = f"too few samples (n={x.size}; need at least {MIN_CORRELATION_SAMPLES})"
                elif np.ptp(x) == 0 or np.ptp(y) == 0:
                    row["note"] = f"constant {value if np.ptp(x) == 0 else metric}"
                else:
                    sp, kt = spearmanr(x, y), kendalltau(x, y)
                    key = f"{label}|{metric}|{name}".encode()
                    rng = np.random.default_rng([int(seed), zlib.crc32(key)])
                    (slo, shi), (klo, khi) = _bootstrap(x, y, int(n_boot), float(confidence), rng)
                    row.update(spearman_rho=float(sp.statistic), spearman_p=float(sp.pvalue), spearman_lo=slo,
                               spearman_hi=shi, kendall_tau=float(kt.statistic), kendall_p=float(kt.pvalue),
                               kendall_lo=klo, kendall_hi=khi)
                rows.append(row)
    cols = ([split] if use_split else []) + ["metric", "group", "n", "spearman_rho", "spearman_p", "spearman_lo",
                                               "spearman_hi", "kendall_tau", "kendall_p", "kendall_lo", "kendall_hi",
                                               "note"]
    out = pd.DataFrame(rows, columns=cols)
    out = out.astype({"metric": "string", "group": "string", "n": "int64", "note": "string"})
    if use_split:
        out[split] = out[split].astype("string")
    return out


def plateau_onset(n_legs: Sequence[int], eta: Sequence[float],
                  slope_per_leg: float = PLATEAU_SLOPE_PER_LEG) -> int | None:
    """Smallest leg count after which adding legs never buys ``slope_per_leg`` or more eta per leg.

    With leg counts sorted, the onset is the first ``N`` with a larger count after it such that,
    for every larger ``M``, ``(eta(M) - eta(N)) / (M - N) < slope_per_leg``: from ``N`` on, even
    the best later layout gains less than the threshold per added leg on average. ``None`` when
    no count before the last qualifies. Symmetric layouts are not monotone in eta (18 Thomson legs
    score below 16), which is why the test is against every later count and not the next one.
    """
    n = np.asarray(n_legs, dtype=np.float64)
    e = np.asarray(eta, dtype=np.float64)
    if n.shape != e.shape or n.ndim != 1 or n.size < 2:
        raise UserError(f"plateau_onset: need matching 1-D leg counts and eta values (>= 2), got {n.shape} and {e.shape}")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(e))):
        raise UserError("plateau_onset: leg counts and eta must be finite")
    if not (math.isfinite(slope_per_leg) and slope_per_leg > 0):
        raise UserError(f"plateau_onset: slope_per_leg must be positive, got {slope_per_leg!r}")
    order = np.argsort(n, kind="stable")
    n, e = n[order], e[order]
    if np.any(np.diff(n) == 0):
        raise UserError("plateau_onset: leg counts must be distinct")
    for i in np.arange(n.size - 1):
        gain = (e[i + 1:] - e[i]) / (n[i + 1:] - n[i])
        if np.all(gain < slope_per_leg):
            return int(n[i])
    return None


def symmetric_isotropy(leg_counts: Iterable[int] = range(6, 41, 2), n_directions: int = 2048) -> pd.DataFrame:
    """eta (sampled over ``n_directions``, the paper's definition) and eta_exact of the Thomson
    layout for each leg count, with its Thomson energy: the data of the paper's Fig. 3B."""
    from codesign.isotropy import dynamic_isotropy
    from codesign.morphology import thomson

    rows = []
    for n in leg_counts:
        m = thomson(int(n))
        rows.append({"n_legs": int(n), "morphology": m.spec, "eta": dynamic_isotropy(m, "sampled", n_directions),
                     "eta_exact": dynamic_isotropy(m, "exact"), "thomson_energy": float(m.params["energy"])})
    if not rows:
        raise UserError("symmetric_isotropy: no leg counts given")
    return pd.DataFrame(rows).astype({"morphology": "string"})
