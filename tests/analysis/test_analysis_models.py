from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign.analysis.models import leg_effects
from codesign.errors import UserError


def _planted(seed=0, n=60, effect=-0.15):
    """Error falls with eta; 32 legs sit ``effect`` below 20 legs at every eta, and the leg counts
    cover different eta ranges (as in the real studies), so a naive mean difference is biased."""
    rng = np.random.default_rng(seed)
    rows = []
    for legs, lo, hi in ((12, 0.25, 0.85), (20, 0.3, 0.92), (32, 0.35, 0.95)):
        eta = rng.uniform(lo, hi, n)
        err = 1.2 - eta ** 2 + (effect if legs == 32 else 0.0) + rng.normal(0, 0.03, n)
        rows.append(pd.DataFrame({"task": "flat", "n_legs": legs, "eta": eta, "err": err}))
    return pd.concat(rows, ignore_index=True)


@pytest.mark.parametrize("smooth", ["cr", "poly3"])
def test_regression_recovers_a_planted_leg_effect_and_its_sign(smooth):
    out = leg_effects(_planted(), "err", eta_at=(0.5, 0.7, 0.85), smooth=smooth)
    ols = out[out["model"] == "ols_hc3"]
    big = ols[(ols["group_a"] == 20) & (ols["group_b"] == 32)]
    assert len(big) == 3 and (big["effect"] < 0).all() and (big["p"] < 1e-3).all()
    assert ((big["lo"] <= -0.15) & (big["hi"] >= -0.15)).all()  # the intervals cover the truth
    assert big["effect"].to_numpy() == pytest.approx(-0.15, abs=0.03)
    none = ols[(ols["group_a"] == 12) & (ols["group_b"] == 20)]
    assert (none["effect"].abs() < 0.03).all()
    rank = out[(out["model"] == "rank_hc3") & (out["group_a"] == 20) & (out["group_b"] == 32)]
    assert (rank["effect"] < 0).all() and (rank["p"] < 0.01).all()


def test_extrapolation_is_flagged_and_bad_options_are_one_line():
    out = leg_effects(_planted(), "err", eta_at=(0.9,), rank=False)
    flags = out.set_index(["group_a", "group_b"])["extrapolated"]
    assert flags[(12, 20)] and flags[(12, 32)] and not flags[(20, 32)]  # no 12-leg robot above 0.85
    with pytest.raises(UserError, match="smooth must be one of cr, poly3"):
        leg_effects(_planted(), "err", smooth="loess")
    with pytest.raises(UserError, match="no column 'nope'"):
        leg_effects(_planted(), "nope")
    few = leg_effects(_planted(n=5), "err")
    assert few["note"].str.startswith("needs two leg counts").all()


def test_interaction_test_tells_a_shift_from_curves_that_differ():
    """Planted shift only: the interaction is not significant; a steeper 32-leg curve: it is."""
    p_shift = [leg_effects(_planted(seed=s), "err", rank=False)["interaction_p"].iloc[0] for s in range(5)]
    assert min(p_shift) > 0.001 and np.median(p_shift) > 0.05
    steep = _planted(seed=1)
    is32 = steep["n_legs"] == 32
    steep.loc[is32, "err"] -= 0.5 * (steep.loc[is32, "eta"] - 0.6)
    p = leg_effects(steep, "err", rank=False)["interaction_p"].iloc[0]
    assert 0 < p < 1e-6


def test_effect_change_recovers_a_benefit_that_shrinks_with_eta():
    """20 legs are 0.2 m/s better at eta 0.675 and 0.075 better at 0.8 (a shift linear in eta):
    the change is +0.125, the difference of leg_effects' two effects, with the fit's own interval."""
    from codesign.analysis.models import effect_change, leg_effects

    rng = np.random.default_rng(1)
    rows = []
    for legs in (12, 20):
        for eta in rng.uniform(0.45, 0.9, 60):
            shift = (-0.2 + 1.0 * (eta - 0.675)) if legs == 20 else 0.0
            rows.append({"task": "flat", "n_legs": legs, "eta": eta,
                         "tracking_error_mps": 0.9 - 0.8 * eta + shift + rng.normal(0, 0.02)})
    df = pd.DataFrame(rows)
    r = effect_change(df, "tracking_error_mps", 12, 20, 0.675, 0.8)
    assert r["lo"] < 0.125 < r["hi"] and r["lo"] > 0 and abs(r["change"] - 0.125) < 0.03 and not r["extrapolated"]
    eff = leg_effects(df, "tracking_error_mps", eta_at=(0.675, 0.8), smooth="poly3", pairs=[(12, 20)], rank=False)
    e = eff[eff.eta.notna()].set_index("eta").effect
    assert r["effect_low"] == pytest.approx(e[0.675]) and r["effect_high"] == pytest.approx(e[0.8])
    assert r["change"] == pytest.approx(e[0.8] - e[0.675])
    # A point beyond a group's range is flagged; too few robots give no estimate.
    assert effect_change(df, "tracking_error_mps", 12, 20, 0.675, 0.95)["extrapolated"]
    assert np.isnan(effect_change(df.iloc[::10], "tracking_error_mps", 12, 20, 0.675, 0.8)["change"])
