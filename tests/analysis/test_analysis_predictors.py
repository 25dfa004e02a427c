from __future__ import annotations

import numpy as np
import pandas as pd

from codesign.analysis.predictors import isotonic_cv, partial_rank, predictor_table


def _driven_by_angle(seed=0, n=40):
    """The metric depends on the minimum leg angle only; eta and the others are noisy correlates."""
    rng = np.random.default_rng(seed)
    rows = []
    for legs in (12, 20):
        angle = rng.uniform(15, 40, n)
        eta = 0.3 + 0.015 * angle + rng.normal(0, 0.08, n)
        rows.append(pd.DataFrame({
            "task": "flat", "n_legs": legs, "min_leg_angle_deg": angle, "eta": eta,
            "eta_exact": eta + rng.normal(0, 0.01, n), "eta_ellipsoid": eta + rng.normal(0, 0.05, n),
            "thomson_energy": 100 - angle + rng.normal(0, 8, n),
            "err": np.exp(-angle / 10) + rng.normal(0, 0.005, n)}))
    return pd.concat(rows, ignore_index=True)


def test_the_true_driver_is_the_best_predictor():
    out = predictor_table(_driven_by_angle(), "err")
    assert len(out) == 2 * 5
    best = out[out["best"]]
    assert best["proxy"].tolist() == ["min_leg_angle_deg", "min_leg_angle_deg"]
    angle = out[out["proxy"] == "min_leg_angle_deg"]
    assert (angle["spearman"] < -0.95).all() and (angle["cv_r2"] > 0.9).all()
    assert (angle["partial_eta"] < -0.8).all()  # it tells a lot beyond eta
    eta = out[out["proxy"] == "eta"]
    assert eta["partial_eta"].isna().all() and (eta["cv_r2"] < angle["cv_r2"].min()).all()
    # ...while eta tells little beyond the angle.
    df = _driven_by_angle()
    assert abs(partial_rank(df["eta"], df["err"], df["min_leg_angle_deg"])) < 0.3


def test_isotonic_cv_of_a_monotone_relation_and_of_noise():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, 80)
    rmse, r2 = isotonic_cv(x, -x ** 3 + rng.normal(0, 0.01, 80))
    assert r2 > 0.95 and rmse < 0.03
    assert isotonic_cv(x, rng.normal(size=80))[1] < 0.2


def test_missing_proxies_are_skipped_and_small_groups_noted():
    df = _driven_by_angle(n=4).drop(columns=["eta_ellipsoid"])
    out = predictor_table(df, "err")
    assert "eta_ellipsoid" not in set(out["proxy"])
    assert out["note"].str.startswith("too few samples").all() and not out["best"].any()
