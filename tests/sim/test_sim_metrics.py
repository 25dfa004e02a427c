"""Per-episode metrics on hand-made trajectories with known answers, and their summaries."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from codesign.sim import metrics as M

DT = 0.04


def test_metric_names():
    assert M.METRICS == ("tracking_error_mps", "relative_distance_error", "success_rate", "cot",
                         "stabilization_distance_m")


# -- tracking error -----------------------------------------------------------------------

def test_tracking_error_ignores_samples_before_the_start():
    times = (np.arange(50) + 1) * DT  # 0.04 .. 2.0 s
    cmd = np.array([0.8, 0.0])
    vel = np.zeros((50, 2))
    vel[times < 1.0 - 1e-9] = [5.0, 5.0]  # wild start, ignored
    vel[times >= 1.0 - 1e-9] = [0.8, 0.3]  # error 0.3 from t = 1 s on
    assert M.tracking_error(vel, cmd, times, 1.0) == pytest.approx(0.3, abs=1e-12)
    # From t = 0 the early samples count: 24 samples of |(4.2, 5)|, 26 of 0.3.
    expected = (24 * math.hypot(4.2, 5.0) + 26 * 0.3) / 50
    assert M.tracking_error(vel, cmd, times, 0.0) == pytest.approx(expected, rel=1e-12)


def test_tracking_error_includes_the_start_sample():
    times = np.array([0.5, 1.0, 1.5])
    vel = np.array([[9.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    # Samples at t >= 1.0: errors 0 and 1 against a (1, 0) command.
    assert M.tracking_error(vel, [1.0, 0.0], times, 1.0) == pytest.approx(0.5)


def test_tracking_error_is_euclidean():
    vel = np.array([[3.0, 4.0], [0.0, 0.0]])
    assert M.tracking_error(vel, [0.0, 0.0], np.array([1.0, 2.0]), 0.0) == pytest.approx(2.5)


def test_tracking_error_with_no_sample_after_the_start_is_nan():
    assert math.isnan(M.tracking_error(np.zeros((3, 2)), [1.0, 0.0], np.array([0.1, 0.2, 0.3]), 1.0))


# -- distance, success --------------------------------------------------------------------

def test_relative_distance_error():
    # Commanded 0.8 m/s along x for 5 s = (4, 0); travelled (3, 4).
    assert M.relative_distance_error([3.0, 4.0], [0.8, 0.0], 5.0) == pytest.approx(math.sqrt(17) / 4, rel=1e-12)
    assert M.relative_distance_error([4.0, 0.0], [0.8, 0.0], 5.0) == pytest.approx(0.0, abs=1e-12)
    assert M.relative_distance_error([0.0, 0.0], [0.0, 0.8], 5.0) == pytest.approx(1.0)
    assert math.isnan(M.relative_distance_error([1.0, 0.0], [0.0, 0.0], 5.0))


def test_success_threshold_is_inclusive_at_the_fraction():
    cmd, duration = [0.5, 0.0], 4.0  # 2 m commanded, threshold 1 m (exact in binary)
    assert M.success([1.0, 7.0], cmd, duration, 0.5) is True  # sideways drift does not count
    assert M.success([np.nextafter(1.0, 0.0), 0.0], cmd, duration, 0.5) is False
    assert M.success([2.0, 0.0], cmd, duration, 1.0) is True
    assert M.success([1.5, 0.0], cmd, duration, 1.0) is False


def test_success_is_along_the_command():
    assert M.success([-2.0, 0.0], [-0.8, 0.0], 5.0) is True
    assert M.success([2.0, 0.0], [-0.8, 0.0], 5.0) is False
    assert M.success([0.0, 3.0], [0.0, 0.8], 5.0) is True
    assert M.success([5.0, 5.0], [0.0, 0.0], 5.0) is False  # no command, no success


# -- path length and cost of transport ----------------------------------------------------

def test_path_length():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    assert M.path_length(square) == pytest.approx(4.0)
    assert M.path_length(np.array([[0.0, 0.0], [3.0, 4.0]])) == pytest.approx(5.0)
    assert M.path_length(np.array([[1.0, 2.0]])) == 0.0
    assert M.path_length(np.zeros((0, 2))) == 0.0


def test_cost_of_transport():
    assert M.cost_of_transport(100.0, 10.0, 2.0) == pytest.approx(100.0 / (10.0 * 9.81 * 2.0), rel=1e-12)
    assert M.cost_of_transport(100.0, 10.0, 2.0, gravity_mps2=1.62) == pytest.approx(100.0 / (10 * 1.62 * 2))


def test_cost_of_transport_at_zero_distance():
    assert M.cost_of_transport(5.0, 23.0, 0.0) == math.inf
    assert math.isnan(M.cost_of_transport(0.0, 23.0, 0.0))


# -- stabilisation distance ---------------------------------------------------------------

def _drop_trajectory():
    """Flies 2 samples, touches at sample 2, rolls 0.1 m per sample until sample 6, then stops."""
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6])
    pos = np.column_stack([x, np.zeros_like(x)])
    contact = np.array([0, 0] + [1] * 11, dtype=bool)
    speed = np.array([2.5] * 6 + [0.0] * 7)  # slow from sample 6 on
    return pos, contact, speed


def test_stabilization_distance_from_first_contact_to_rest():
    pos, contact, speed = _drop_trajectory()
    dist, rest = M.stabilization_distance(pos, contact, speed, DT, rest_speed_mps=0.05, rest_hold_s=0.2)
    assert rest is True
    assert dist == pytest.approx(0.6 - 0.2, abs=1e-12)


def test_stabilization_distance_needs_the_full_hold():
    pos, contact, speed = _drop_trajectory()
    # Slow for 7 samples = 0.28 s: enough for a 0.28 s hold, not for 0.32 s.
    assert M.stabilization_distance(pos, contact, speed, DT, 0.05, 0.28)[1] is True
    dist, rest = M.stabilization_distance(pos, contact, speed, DT, 0.05, 0.32)
    assert rest is False
    assert dist == pytest.approx(0.6 - 0.2, abs=1e-12)  # to the end


def test_stabilization_distance_without_rest_runs_to_the_end():
    pos, contact, _ = _drop_trajectory()
    pos = pos.copy()
    pos[-1] = [0.6, 0.3]
    speed = np.full(len(pos), 1.0)
    dist, rest = M.stabilization_distance(pos, contact, speed, DT)
    assert rest is False
    assert dist == pytest.approx(math.hypot(0.4, 0.3), abs=1e-12)


def test_stabilization_distance_slow_before_contact_is_not_rest():
    pos, contact, speed = _drop_trajectory()
    speed = speed.copy()
    speed[:2] = 0.0  # apex of a throw: slow but airborne
    dist, rest = M.stabilization_distance(pos, contact, speed, DT, 0.05, 0.2)
    assert rest and dist == pytest.approx(0.4, abs=1e-12)


def test_stabilization_distance_without_contact():
    pos, _, speed = _drop_trajectory()
    dist, rest = M.stabilization_distance(pos, np.zeros(len(pos), bool), speed, DT)
    assert math.isnan(dist) and rest is False


# -- intervals and summaries --------------------------------------------------------------

@pytest.mark.parametrize("values", [[1.0, 2.0, 4.0, 8.0], [0.3, 0.1], list(np.linspace(-1, 3, 17))])
@pytest.mark.parametrize("confidence", [0.95, 0.9])
def test_mean_interval_is_student_t(values, confidence):
    v = np.asarray(values)
    lo, hi = stats.t.interval(confidence, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
    mean, got_lo, got_hi = M.mean_interval(v, confidence)
    assert mean == pytest.approx(v.mean(), rel=1e-12)
    assert got_lo == pytest.approx(lo, rel=1e-12) and got_hi == pytest.approx(hi, rel=1e-12)


def test_mean_interval_drops_non_finite_values():
    with_nan = M.mean_interval([1.0, math.nan, 2.0, math.inf, 4.0, -math.inf])
    assert with_nan == pytest.approx(M.mean_interval([1.0, 2.0, 4.0]), rel=1e-12)


def test_mean_interval_edge_cases():
    assert all(math.isnan(x) for x in M.mean_interval([]))
    assert all(math.isnan(x) for x in M.mean_interval([math.nan, math.nan]))
    mean, lo, hi = M.mean_interval([2.5])
    assert mean == 2.5 and math.isnan(lo) and math.isnan(hi)
    assert M.mean_interval([3.0, 3.0, 3.0]) == (3.0, 3.0, 3.0)


def _wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    z = stats.norm.ppf(0.5 + confidence / 2)
    centre = (k + z * z / 2) / (n + z * z)
    half = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
    return centre - half, centre + half


@pytest.mark.parametrize(("k", "n"), [(0, 8), (3, 8), (8, 8), (17, 64), (1, 1)])
def test_rate_interval_is_wilson(k, n):
    s = np.zeros(n, bool)
    s[:k] = True
    rate, lo, hi = M.rate_interval(s)
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert rate == k / n
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)
    w_lo, w_hi = _wilson(k, n)
    assert lo == pytest.approx(max(0.0, w_lo), abs=1e-9) and hi == pytest.approx(min(1.0, w_hi), abs=1e-9)


def test_rate_interval_empty():
    assert all(math.isnan(x) for x in M.rate_interval([]))


def test_summarize_keys_and_values():
    per = {
        "tracking_error_mps": np.array([0.1, 0.2, 0.3, math.nan]),
        "relative_distance_error": np.array([0.5, 0.5, 0.7, 0.9]),
        "success": np.array([True, False, True, False]),
        "cot": np.array([0.2, math.inf, 0.4, 0.3]),
        "stabilization_distance_m": np.full(4, math.nan),
    }
    out = M.summarize(per)
    expected = {"episodes", "success_rate", "success_rate_lo", "success_rate_hi"}
    for key in ("tracking_error_mps", "relative_distance_error", "cot", "stabilization_distance_m"):
        expected |= {key, f"{key}_lo", f"{key}_hi"}
    assert set(out) == expected
    assert out["episodes"] == 4
    assert out["tracking_error_mps"] == pytest.approx(0.2)  # nan left out
    assert out["cot"] == pytest.approx(0.3)  # inf left out
    assert out["success_rate"] == 0.5  # nothing left out of the rate
    assert (out["success_rate_lo"], out["success_rate_hi"]) == pytest.approx(M.rate_interval(per["success"])[1:])
    assert (out["relative_distance_error_lo"], out["relative_distance_error_hi"]) == pytest.approx(
        M.mean_interval(per["relative_distance_error"])[1:])
    assert math.isnan(out["stabilization_distance_m"])


def test_summarize_only_the_metrics_given():
    out = M.summarize({"success": np.array([True, True, False]), "unrelated": np.zeros(3)})
    assert set(out) == {"success_rate", "success_rate_lo", "success_rate_hi", "episodes"}
    assert out["success_rate"] == pytest.approx(2 / 3) and out["episodes"] == 3


def test_summarize_confidence():
    v = np.array([1.0, 2.0, 3.0, 5.0])
    wide = M.summarize({"cot": v}, confidence=0.99)
    narrow = M.summarize({"cot": v}, confidence=0.8)
    assert wide["cot_lo"] < narrow["cot_lo"] < narrow["cot"] < narrow["cot_hi"] < wide["cot_hi"]
