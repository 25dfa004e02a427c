from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign.analysis.power import mc_power, noether_n, power_table, quota_section, sample_size
from codesign.analysis.stats import Binning
from codesign.errors import UserError


def test_monte_carlo_power_of_a_known_effect_matches_theory():
    from scipy.stats import norm

    # P(a > b) = 0.8 for a unit-normal shift of sqrt(2) * Phi^-1(0.8). Noether's formula is
    # asymptotic and conservative for a large effect: at its n the simulated power is above target.
    auc = 0.8
    n = int(np.ceil(noether_n(auc, alpha=0.05, n_pairs=3, power=0.8)))
    z = norm.ppf(1 - 0.05 / 3 / 2) + norm.ppf(0.8)
    assert n == int(np.ceil(z * z / (6 * 0.3 ** 2)))
    assert 0.8 <= mc_power(n, n, auc, alpha=0.05, n_pairs=3, n_sim=2000) <= 0.95
    assert mc_power(n // 2, n // 2, auc, alpha=0.05, n_pairs=3, n_sim=2000) < 0.8
    # No effect: the rejection rate is the size of the test, at most alpha / n_pairs per comparison.
    assert mc_power(20, 20, 0.5, alpha=0.05, n_pairs=1, n_sim=4000) == pytest.approx(0.05, abs=0.015)


def test_exact_floor_makes_small_cells_powerless():
    # 4 vs 4 with three pairs: smallest p_adj 3 * 2/70 > 0.05, so even a huge effect has power 0.
    assert mc_power(4, 4, 0.999, n_pairs=3) == 0.0
    assert mc_power(5, 5, 0.999, n_pairs=3) == pytest.approx(1.0, abs=0.01)


def test_sample_size_reaches_the_target_and_is_the_smallest():
    n, at_n, guess = sample_size(0.75, n_pairs=3, n_sim=1500, seed=1)
    assert at_n >= 0.8 and mc_power(n - 1, n - 1, 0.75, n_pairs=3, n_sim=1500, seed=1) < 0.8
    assert abs(n - guess) / guess < 0.25
    assert sample_size(0.5, n_sim=200)[0] is None  # no effect, no size
    assert sample_size(0.52, n_sim=200, max_n=30)[0] is None  # out of reach
    with pytest.raises(UserError, match="alpha must be in"):
        sample_size(0.7, alpha=1.5)


def _pilot(seed=0, per_cell=6, shift=1.5):
    rng = np.random.default_rng(seed)
    rows = []
    for task in ("flat", "leg_failure"):
        for centre in (0.3, 0.5, 0.7, 0.85):
            for legs in (12, 20):
                eta = rng.uniform(centre - 0.02, centre + 0.02, per_cell)
                err = rng.normal(size=per_cell) - shift * (legs == 20) * (centre > 0.4)
                rows.append(pd.DataFrame({"task": task, "n_legs": legs, "eta": eta, "err": err}))
    return pd.concat(rows, ignore_index=True)


def test_power_table_on_a_pilot_with_a_known_effect():
    table = power_table(_pilot(), "err", binning=Binning("eta", 4, (0.2, 1.0), "quotas"), n_sim=500)
    assert list(table["task"].unique()) == ["flat", "leg_failure"] and (table["n_pairs"] == 1).all()
    sized = table.dropna(subset=["n_per_group"])
    assert (sized["power_at_n"] >= 0.8).all()
    # Where the 1.5-sd effect is planted the pilot's effect is large and few robots suffice.
    planted = table[table["bin_low"] > 0.35]
    assert planted["prob_superiority"].mean() > 0.75 and planted["n_per_group"].median() <= 20
    assert (table.loc[table["bin_low"] < 0.35, "n_per_group"].fillna(10**6) > 20).all()


def test_quota_section_gives_the_largest_size_of_the_mid_range():
    import yaml

    binning = Binning("eta", 4, (0.2, 1.0), "quotas")
    table = power_table(_pilot(), "err", binning=binning, n_sim=300)
    text, per_bin, notes = quota_section(table, binning, eta_range=(0.4, 1.0))
    q = yaml.safe_load(text)["surrogate"]["prune"]["quotas"]
    mid = table[table["bin_low"] >= 0.4]
    assert per_bin == q["per_bin"] == int(mid["n_per_group"].max())
    assert q == {"metric": "eta", "by": "n_legs", "bins": 4, "range": [0.2, 1.0], "per_bin": per_bin}
    with pytest.raises(UserError, match="no cell lies inside"):
        quota_section(table, binning, eta_range=(0.41, 0.42))
