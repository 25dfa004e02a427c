from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from codesign.analysis import (
    assign_bins, bin_edges, bin_summary, correlations, plateau_onset, redundancy_tests, stars, symmetric_isotropy,
)
from codesign.errors import UserError
from codesign.analysis.stats import kendall_tau_b

# --- bins -------------------------------------------------------------------------------------------------


def test_bins_match_numpy_histogram_on_and_between_edges():
    x = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 0.9999, 1.0, -0.1, 1.1, np.nan])
    edges = bin_edges(x, bins=4, range=(0.0, 1.0))
    np.testing.assert_array_equal(edges, [0.0, 0.25, 0.5, 0.75, 1.0])
    idx = assign_bins(x, edges)
    # Interior edges go to the bin above (half-open), the last edge to the last bin (closed),
    # values outside the range or NaN to no bin.
    np.testing.assert_array_equal(idx, [0, 0, 1, 2, 3, 3, 3, -1, -1, -1])
    counts, _ = np.histogram(x[np.isfinite(x)], bins=4, range=(0.0, 1.0))
    np.testing.assert_array_equal(np.bincount(idx[idx >= 0], minlength=4), counts)


def test_default_range_is_the_observed_range():
    x = np.array([0.3, 0.9, 0.5, np.nan])
    np.testing.assert_allclose(bin_edges(x, bins=3), np.histogram_bin_edges(x[:3], bins=3))
    assert assign_bins(x, bin_edges(x, bins=3)).tolist() == [0, 2, 1, -1]


@settings(max_examples=150, deadline=None)
@given(values=st.lists(st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 0.1, 0.2, 0.3, 0.7, 1.0])),
                       min_size=1, max_size=60),
       bins=st.integers(1, 12), use_range=st.booleans())
def test_bins_equal_numpy_histogram(values, bins, use_range):
    x = np.asarray(values)
    rng = (0.1, 0.7) if use_range else None
    edges = bin_edges(x, bins, rng)
    counts, ref_edges = np.histogram(x, bins=bins, range=rng)
    np.testing.assert_array_equal(edges, ref_edges)
    idx = assign_bins(x, edges)
    np.testing.assert_array_equal(np.bincount(idx[idx >= 0], minlength=bins), counts)


@pytest.mark.parametrize("bins,rng,msg", [
    (0, None, "bins must be a positive integer, got 0"),
    (2.5, None, "bins must be a positive integer, got 2.5"),
    (3, (1.0, 0.0), "range must be finite with low < high, got (1.0, 0.0)"),
    (3, (0.0,), "range must be two numbers (low, high), got (0.0,)"),
])
def test_bin_arguments_are_checked(bins, rng, msg):
    with pytest.raises(UserError) as exc:
        bin_edges(np.array([0.1, 0.2]), bins, rng)
    assert str(exc.value) == msg


# --- redundancy tests ---------------------------------------------------------------------------------


def _frame(seed=0, n=40, shift=0.0):
    """Three leg counts, eta uniform in [0, 1); group 32 shifted by ``shift``."""
    rng = np.random.default_rng(seed)
    rows = []
    for legs in (12, 20, 32):
        eta = rng.uniform(0, 1, n)
        err = rng.normal(0, 1, n) + (shift if legs == 32 else 0.0)
        rows.append(pd.DataFrame({"n_legs": legs, "eta": eta, "err": err}))
    return pd.concat(rows, ignore_index=True)


def test_redundancy_tests_match_scipy_per_bin():
    df = _frame(seed=1)
    out = redundancy_tests(df, "err", bins=4, range=(0.0, 1.0))
    assert list(out.columns) == ["bin", "bin_low", "bin_high", "group_a", "group_b", "n_a", "n_b", "U", "p", "p_adj",
                                 "stars", "rank_biserial", "n_tests", "note", "n_pairs", "min_p", "min_p_adj",
                                 "attainable"]
    assert len(out) == 4 * 3
    edges = np.linspace(0, 1, 5)
    for _, r in out.iterrows():
        b = r["bin"]
        lo, hi = edges[b], edges[b + 1]
        inside = (df.eta >= lo) & ((df.eta < hi) if b < 3 else (df.eta <= hi))
        a = df.loc[inside & (df.n_legs == r["group_a"]), "err"].to_numpy()
        c = df.loc[inside & (df.n_legs == r["group_b"]), "err"].to_numpy()
        ref = scipy.stats.mannwhitneyu(a, c, alternative="two-sided")
        assert (r["n_a"], r["n_b"]) == (a.size, c.size)
        assert r["U"] == pytest.approx(ref.statistic) and r["p"] == pytest.approx(ref.pvalue)
        assert r["p_adj"] == pytest.approx(min(1.0, 3 * ref.pvalue))
        assert r["rank_biserial"] == pytest.approx(2 * ref.statistic / (a.size * c.size) - 1)
        assert r["stars"] == stars(r["p_adj"]) and r["n_tests"] == 3
        assert pd.isna(r["note"]) == bool(r["attainable"])
        assert (r["bin_low"], r["bin_high"]) == (pytest.approx(lo), pytest.approx(hi))


def test_known_shift_is_significant_and_signed():
    df = _frame(seed=2, n=200, shift=3.0)
    out = redundancy_tests(df, "err", bins=2)
    shifted = out[out["group_b"] == 32]
    same = out[(out["group_a"] == 12) & (out["group_b"] == 20)]
    assert (shifted["stars"] == "***").all()
    # Group a (12 or 20 legs) has the smaller values: negative rank-biserial, near -1 for a 3-sd shift.
    assert (shifted["rank_biserial"] < -0.9).all()
    assert (same["p_adj"] > 0.01).all()


def test_bonferroni_counts_only_tested_pairs_and_caps_at_one():
    # Bin 0: all three groups (3 tests); bin 1: only 12 and 20 have samples (1 test).
    df = pd.DataFrame({
        "n_legs": [12] * 4 + [20] * 4 + [32] * 4 + [12] * 3 + [20] * 3,
        "eta": [0.1] * 12 + [0.9] * 6,
        "err": [1, 2, 3, 4, 1.5, 2.5, 3.5, 4.5, 10, 11, 12, 13, 1, 2, 3, 7, 8, 9],
    })
    out = redundancy_tests(df, "err", bins=2, range=(0.0, 1.0))
    b0, b1 = out[out.bin == 0], out[out.bin == 1]
    assert (b0["n_tests"] == 3).all()
    np.testing.assert_allclose(b0["p_adj"], np.minimum(1.0, 3 * b0["p"]))
    assert b0.loc[(b0.group_a == 12) & (b0.group_b == 20), "p_adj"].item() == 1.0  # 3 p > 1, capped
    tested = b1[b1["p"].notna()]
    assert len(tested) == 1 and tested["n_tests"].item() == 1
    assert tested["p_adj"].item() == pytest.approx(tested["p"].item())
    # 3 vs 3 with full separation: exact two-sided p = 2 / C(6, 3) = 0.1.
    assert tested["p"].item() == pytest.approx(0.1) and tested["stars"].item() == "ns"
    untested = b1[b1["p"].isna()]
    assert len(untested) == 2
    assert untested["note"].tolist() == ["too few samples (n_a=3, n_b=0; need at least 2 per group)",
                                         "too few samples (n_a=3, n_b=0; need at least 2 per group)"]
    assert (untested["stars"] == "n/a").all() and untested["U"].isna().all()


def test_empty_bins_and_pairs_are_reported_not_dropped():
    df = pd.DataFrame({"n_legs": [12, 12, 20, 20], "eta": [0.0, 0.1, 0.0, 1.0], "err": [1.0, 2.0, 3.0, 4.0]})
    out = redundancy_tests(df, "err", bins=5)
    assert out["bin"].tolist() == [0, 1, 2, 3, 4]
    assert out["n_a"].tolist() == [2, 0, 0, 0, 0] and out["n_b"].tolist() == [1, 0, 0, 0, 1]
    assert out["p"].isna().all() and out["note"].notna().all()


@pytest.mark.parametrize("p,expected", [(0.0009, "***"), (0.001, "**"), (0.0099, "**"), (0.01, "*"), (0.049, "*"),
                                        (0.05, "ns"), (1.0, "ns"), (float("nan"), "n/a")])
def test_stars(p, expected):
    assert stars(p) == expected


def test_rows_with_missing_values_are_left_out():
    df = _frame(seed=3, n=30)
    with_nan = df.copy()
    with_nan.loc[0, "err"] = np.nan
    with_nan.loc[1, "eta"] = np.nan
    a = redundancy_tests(with_nan, "err", bins=3, range=(0, 1))
    b = redundancy_tests(df.drop(index=[0, 1]), "err", bins=3, range=(0, 1))
    pd.testing.assert_frame_equal(a, b)


def test_redundancy_tests_refuse_mixed_tasks_and_unknown_columns():
    df = _frame()
    df["task"] = ["flat", "leg_failure"] * (len(df) // 2)
    with pytest.raises(UserError) as exc:
        redundancy_tests(df, "err")
    assert str(exc.value) == ("redundancy_tests: the frame holds 2 tasks (flat, leg_failure); "
                              "select one first, e.g. df[df.task == 'flat']")
    with pytest.raises(UserError, match=r"^redundancy_tests: no column 'cot'; columns are n_legs, eta, err, task$"):
        redundancy_tests(df[df.task == "flat"], "cot")


def test_bin_summary_against_numpy():
    df = _frame(seed=4)
    out = bin_summary(df, "err", bins=3, range=(0, 1))
    assert len(out) == 9
    r = out[(out.bin == 1) & (out.group == 20)].iloc[0]
    sel = df[(df.n_legs == 20) & (df.eta >= 1 / 3) & (df.eta < 2 / 3)]["err"].to_numpy()
    assert r["n"] == sel.size
    assert r["mean"] == pytest.approx(sel.mean()) and r["sd"] == pytest.approx(sel.std(ddof=1))
    assert r["median"] == pytest.approx(np.median(sel))
    assert r["iqr"] == pytest.approx(np.subtract(*np.percentile(sel, [75, 25])))
    assert out["n"].sum() == len(df)


# --- correlations -------------------------------------------------------------------------------------


def _corr_frame(seed=0, n=60):
    rng = np.random.default_rng(seed)
    rows = []
    for legs in (12, 20):
        eta = rng.uniform(0.3, 0.9, n)
        rows.append(pd.DataFrame({"n_legs": legs, "eta": eta, "err": -eta + rng.normal(0, 0.1, n),
                                  "noise": rng.normal(0, 1, n)}))
    return pd.concat(rows, ignore_index=True)


def test_correlations_match_scipy_and_intervals_cover():
    df = _corr_frame()
    out = correlations(df, ["err", "noise"], n_boot=400, seed=7)
    assert out["group"].tolist() == ["12", "20", "all", "12", "20", "all"]
    for _, r in out.iterrows():
        sub = df if r["group"] == "all" else df[df.n_legs == int(r["group"])]
        sp = scipy.stats.spearmanr(sub.eta, sub[r["metric"]])
        kt = scipy.stats.kendalltau(sub.eta, sub[r["metric"]])
        assert r["n"] == len(sub)
        assert r["spearman_rho"] == pytest.approx(sp.statistic) and r["spearman_p"] == pytest.approx(sp.pvalue)
        assert r["kendall_tau"] == pytest.approx(kt.statistic) and r["kendall_p"] == pytest.approx(kt.pvalue)
        assert r["spearman_lo"] <= r["spearman_rho"] <= r["spearman_hi"]
        assert r["kendall_lo"] <= r["kendall_tau"] <= r["kendall_hi"]
    err = out[out.metric == "err"]
    assert (err["spearman_hi"] < -0.6).all()  # strong negative relation, interval well away from 0
    noise = out[out.metric == "noise"]
    assert ((noise["spearman_lo"] < 0) & (noise["spearman_hi"] > 0)).all()


@pytest.mark.parametrize("n", [3, 40, 160])
def test_vectorised_kendall_tau_b_is_scipy_s_on_rows_with_ties_and_constant_rows(n):
    """Both paths (pair signs up to about 150 values, scipy beyond) against scipy row by row."""
    rng = np.random.default_rng(n)
    x = rng.integers(0, 5, size=(30, n)).astype(float)  # bootstrap-like: many ties
    y = 0.5 * x + rng.normal(size=(30, n))
    y[:, : n // 2] = np.round(y[:, : n // 2])
    x[0] = 2.0  # a constant row: no untied pair
    got = kendall_tau_b(x, y)
    want = np.array([scipy.stats.kendalltau(a, b).statistic for a, b in zip(x, y)])
    assert np.isnan(got[0]) and np.isnan(want[0])
    np.testing.assert_allclose(got[1:], want[1:], rtol=0, atol=1e-12)


def test_bootstrap_is_seeded_and_independent_of_other_rows():
    df = _corr_frame(seed=1)
    a = correlations(df, ["err", "noise"], n_boot=200, seed=3)
    b = correlations(df, ["err", "noise"], n_boot=200, seed=3)
    c = correlations(df, ["noise"], n_boot=200, seed=3)
    d = correlations(df, ["noise"], n_boot=200, seed=4)
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a[a.metric == "noise"].reset_index(drop=True), c)
    assert not np.allclose(c["spearman_lo"], d["spearman_lo"])


def test_monotone_relation_gives_unit_correlation_and_degenerate_interval():
    df = pd.DataFrame({"n_legs": 12, "eta": np.linspace(0.2, 0.9, 20), "err": np.linspace(5, 1, 20) ** 2})
    r = correlations(df, "err", n_boot=100).iloc[0]
    assert r["spearman_rho"] == pytest.approx(-1.0) and r["kendall_tau"] == pytest.approx(-1.0)
    assert r["spearman_lo"] == pytest.approx(-1.0) and r["spearman_hi"] == pytest.approx(-1.0)


def test_correlations_split_by_task_and_small_groups_get_notes():
    df = _corr_frame(n=10)
    df["task"] = "flat"
    extra = pd.DataFrame({"n_legs": [32, 32], "eta": [0.5, 0.6], "err": [1.0, 0.5], "noise": [0, 0], "task": "flat"})
    df = pd.concat([df, extra, df.assign(task="payload")], ignore_index=True)
    out = correlations(df, "err", n_boot=50)
    assert list(out.columns[:3]) == ["task", "metric", "group"]
    # Every split lists every leg count of the frame, with a note where it has too few rows.
    assert out["task"].tolist() == ["flat"] * 4 + ["payload"] * 4
    assert out["group"].tolist() == ["12", "20", "32", "all"] * 2
    small = out[(out.task == "flat") & (out.group == "32")].iloc[0]
    assert small["note"] == "too few samples (n=2; need at least 3)" and np.isnan(small["spearman_rho"])
    absent = out[(out.task == "payload") & (out.group == "32")].iloc[0]
    assert absent["n"] == 0 and absent["note"] == "too few samples (n=0; need at least 3)"
    const = correlations(df.assign(err=1.0), "err", n_boot=50, split=None)
    assert const["note"].tolist() == ["constant err", "constant err", "too few samples (n=2; need at least 3)",
                                      "constant err"]


def test_correlations_validate_arguments():
    df = _corr_frame(n=5)
    with pytest.raises(UserError, match=r"^correlations: no column 'cot'"):
        correlations(df, ["cot"])
    with pytest.raises(UserError, match=r"^correlations: n_boot must be a positive integer, got 0$"):
        correlations(df, ["err"], n_boot=0)
    with pytest.raises(UserError, match=r"^correlations: confidence must be in \(0, 1\), got 95$"):
        correlations(df, ["err"], confidence=95)


# --- plateau ------------------------------------------------------------------------------------------


def test_plateau_onset_definition():
    n = [6, 8, 10, 12, 14]
    # Gains per leg from 10 on: 0.004 and 0.002 -> below 0.005; from 8: (0.80 - 0.70) / 2 = 0.05.
    eta = [0.5, 0.7, 0.8, 0.808, 0.812]
    assert plateau_onset(n, eta, 0.005) == 10
    # A late jump keeps the plateau from starting before it.
    assert plateau_onset(n + [16], [0.5, 0.7, 0.8, 0.808, 0.9, 0.902], 0.005) == 14
    assert plateau_onset(n, [0.5, 0.7, 0.8, 0.808, 0.9], 0.005) is None
    # Non-monotone: a dip does not start the plateau if a later layout beats it by a lot.
    assert plateau_onset([6, 8, 10, 12], [0.5, 0.9, 0.6, 0.91], 0.005) == 8
    assert plateau_onset([6, 8], [0.5, 0.9], 0.005) is None
    with pytest.raises(UserError, match="leg counts must be distinct"):
        plateau_onset([6, 6], [0.5, 0.6])


def test_thomson_layouts_plateau_where_the_paper_says():
    table = symmetric_isotropy(range(6, 41, 2))
    assert table["n_legs"].tolist() == list(range(6, 41, 2))
    assert table["eta"].between(0, 1).all() and (table["eta"] >= table["eta_exact"] - 1e-12).all()
    onset = plateau_onset(table["n_legs"], table["eta"])
    assert onset is not None and 16 <= onset <= 22  # paper, Fig. 3B: plateau from about 16-22 legs
    assert table.set_index("n_legs").loc[onset:, "eta"].min() > table.set_index("n_legs").loc[:onset - 1, "eta"].max() - 0.05


# --- one binning: the study's quota bins are the analysis bins ------------------------------------

def _spec(root, quotas="metric: eta\n      by: n_legs\n      bins: 8\n      range: [0.25, 0.93]\n      per_bin: 4"):
    root.mkdir(parents=True, exist_ok=True)
    (root / "spec.yaml").write_text(f"name: x\nsurrogate:\n  prune:\n    quotas:\n      {quotas}\n")
    return root


def test_study_binning_reads_the_quota_section(tmp_path):
    from codesign.analysis.stats import Binning, study_binning

    assert study_binning(_spec(tmp_path / "a")) == Binning("eta", 8, (0.25, 0.93), "quotas")
    (tmp_path / "b").mkdir()
    assert study_binning(tmp_path / "b") is None  # no spec: no quotas
    with pytest.raises(UserError, match=r"spec.yaml: surrogate.prune.quotas.bins: expected a positive integer"):
        study_binning(_spec(tmp_path / "c", "bins: 0"))


def test_quota_binning_is_the_pruners_binning():
    from codesign.analysis.stats import Binning
    from codesign.study.pruning import quota_bin
    from codesign.study.spec import QuotaSpec

    q = QuotaSpec(bins=8, range=(0.25, 0.93), per_bin=4)
    b = Binning("eta", 8, (0.25, 0.93), "quotas")
    edges = b.edges(np.array([0.5]))
    x = np.concatenate([np.random.default_rng(0).uniform(0.2, 1.0, 500), edges, [np.nan]])
    want = [-1 if quota_bin(float(v), q) is None else quota_bin(float(v), q) for v in x]
    assert b.assign(x, edges).tolist() == want
    np.testing.assert_allclose(edges, np.linspace(0.25, 0.93, 9))


def test_binning_note_says_when_the_bins_differ():
    from codesign.analysis.stats import Binning, binning_note

    quotas = Binning("eta", 8, (0.25, 0.93), "quotas")
    assert binning_note(quotas, quotas) is None and binning_note(Binning(), None) is None
    note = binning_note(Binning("eta", 10, None), quotas)
    assert note.startswith("analysis bins (10 bins of eta over the observed range) differ from the study's quota "
                           "bins (8 bins of eta over [0.25, 0.93])")


def test_smallest_attainable_p_and_unreachable_cells():
    from codesign.analysis.stats import min_p_value

    assert min_p_value(4, 4) == pytest.approx(2 / 70) and min_p_value(5, 5) == pytest.approx(2 / 252)
    assert min_p_value(0, 5) == 1.0 and min_p_value(1, 1) == 1.0
    # The exact test's most extreme outcome reaches this bound.
    ref = scipy.stats.mannwhitneyu([1, 2, 3, 4], [5, 6, 7, 8], method="exact").pvalue
    assert ref == pytest.approx(min_p_value(4, 4))
    rng = np.random.default_rng(3)
    rows = [pd.DataFrame({"n_legs": legs, "eta": np.full(n, 0.5), "err": rng.normal(size=n) + 10 * (legs == 32)})
            for legs, n in ((12, 4), (20, 4), (32, 6))]
    out = redundancy_tests(pd.concat(rows, ignore_index=True), "err", bins=1, range=(0, 1))
    r = out.set_index(["group_a", "group_b"])
    assert r.loc[(12, 20), "n_pairs"] == 3 and not r.loc[(12, 20), "attainable"]
    assert r.loc[(12, 20), "min_p_adj"] == pytest.approx(3 * 2 / 70)
    assert "cannot reach p_adj < 0.05" in r.loc[(12, 20), "note"]
    assert r.loc[(12, 32), "attainable"] and pd.isna(r.loc[(12, 32), "note"])  # 4 vs 6: 3 * 2/210 < 0.05
    assert r.loc[(12, 32), "p_adj"] < 0.05  # a 10-sd shift is found where the counts allow it
