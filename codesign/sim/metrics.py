"""Per-episode task metrics from trajectories, and their summaries (pure numpy/scipy).

Definitions (paper, "Policy training, tasks and evaluations"; Fig. 4, 5 and S3):

- ``tracking_error_mps``: mean over time, after ``metric_start_s`` (or, where the task sets
  ``metric_at_s``, at that time only), of the horizontal velocity
  error ``|v_xy - v*_xy|`` of the core (velocity averaged over each control period).
- ``relative_distance_error``: ``|d - v* T| / (|v*| T)`` with ``d`` the core's horizontal
  displacement over the episode of length ``T``.
- ``success``: displacement along the command ``>= success_fraction * |v*| T``.
- ``cot``: positive actuator mechanical work / (total weight x horizontal distance travelled),
  the distance being the core's path length sampled at the control rate.
- ``stabilization_distance_m``: horizontal distance of the core from the first foot contact to
  where it comes to rest (speed below ``rest_speed_mps`` for ``rest_hold_s``) or to the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codesign.errors import UserError
from codesign.registry import Registry, calling_module

__all__ = [
    "tracking_error",
    "tracking_error_at",
    "relative_distance_error",
    "success",
    "cost_of_transport",
    "path_length",
    "stabilization_distance",
    "mean_interval",
    "rate_interval",
    "summarize",
    "METRICS",
    "TASK_METRICS",
    "MetricInfo",
    "register_metric",
    "metric_info",
]


@dataclass(frozen=True)
class MetricInfo:
    """What a per-task metric is: the one definition that schema, analysis, figures and CLI read.

    Attributes:
      name: column name in ``evaluations.parquet`` (with ``_lo`` and ``_hi`` 95% bounds).
      unit: SI unit, ``"1"`` for a dimensionless quantity.
      goal: ``"min"`` or ``"max"``: which way is better.
      label: axis label with the unit.
      description: one line.
      bounds: the values the metric can take (a figure clips a t interval to them).
    """

    name: str
    unit: str
    goal: str
    label: str
    description: str
    bounds: tuple[float, float] = (0.0, math.inf)


#: The task-metric registry: name -> :class:`MetricInfo` (:func:`register_metric` adds one).
TASK_METRICS: Registry[MetricInfo] = Registry("task metric")


def register_metric(info: MetricInfo, *, replace: bool = False, origin: str | None = None) -> MetricInfo:
    """Add a task metric's definition under its ``name`` (``replace=True`` redefines one registered
    from the same plug-in or module, :mod:`codesign.registry`).

    The results tables' columns are the built-in :data:`METRICS`; a registered metric is known by
    name to everything that reads a definition (labels, goals, bounds)."""
    if not isinstance(info, MetricInfo):
        raise UserError(f"register_metric needs a MetricInfo, got {type(info).__name__}")
    if info.goal not in ("min", "max"):
        raise UserError(f"task metric {info.name!r}: goal is 'min' or 'max', got {info.goal!r}")
    return TASK_METRICS.register(info.name, info, origin=origin, replace=replace, caller=calling_module())


# The per-task metrics, in table order (module docs: their definitions).
for _info in (
    MetricInfo("tracking_error_mps", "m/s", "min", "tracking error (m/s)",
               "mean horizontal velocity error after metric_start_s"),
    MetricInfo("relative_distance_error", "1", "min", "relative distance error (–)",
               "|displacement - commanded displacement| / commanded distance"),
    MetricInfo("success_rate", "1", "max", "success rate (–)",
               "fraction of episodes covering success_fraction of the commanded distance (stabilisation: at rest)",
               (0.0, 1.0)),
    MetricInfo("cot", "1", "min", "cost of transport (–)", "positive actuator work / (weight x distance travelled)"),
    MetricInfo("stabilization_distance_m", "m", "min", "stabilisation distance (m)",
               "distance from first contact to rest (stabilisation task)"),
):
    register_metric(_info)

#: The built-in task metrics: the results tables' columns, in table order.
METRICS = TASK_METRICS.names()


def metric_info(name: str) -> MetricInfo:
    """The :class:`MetricInfo` of a task metric; unknown names say which exist."""
    return TASK_METRICS.get(name)


def tracking_error(vel_xy: np.ndarray, command_xy: np.ndarray, times_s: np.ndarray, start_s: float) -> float:
    """Mean ``|v - v*|`` over samples with ``times_s >= start_s``; vel_xy (T, 2), times_s (T,)."""
    vel_xy = np.asarray(vel_xy, dtype=float)
    keep = np.asarray(times_s) >= start_s - 1e-12
    if not keep.any():
        return math.nan
    err = np.linalg.norm(vel_xy[keep] - np.asarray(command_xy, dtype=float), axis=1)
    return float(err.mean())


def tracking_error_at(vel_xy: np.ndarray, command_xy: np.ndarray, times_s: np.ndarray, at_s: float) -> float:
    """``|v - v*|`` of the sample whose period ends at ``at_s`` (the last one ending by then); vel_xy (T, 2)."""
    times_s = np.asarray(times_s, dtype=float)
    ended = np.flatnonzero(times_s <= at_s + 1e-9)
    if len(ended) == 0:
        return math.nan
    k = int(ended[-1])
    return float(np.linalg.norm(np.asarray(vel_xy, dtype=float)[k] - np.asarray(command_xy, dtype=float)))


def relative_distance_error(displacement_xy: np.ndarray, command_xy: np.ndarray, duration_s: float) -> float:
    target = np.asarray(command_xy, dtype=float) * duration_s
    dist = float(np.linalg.norm(target))
    if dist == 0:
        return math.nan
    return float(np.linalg.norm(np.asarray(displacement_xy, dtype=float) - target) / dist)


def success(displacement_xy: np.ndarray, command_xy: np.ndarray, duration_s: float, fraction: float = 0.5) -> bool:
    cmd = np.asarray(command_xy, dtype=float)
    speed = float(np.linalg.norm(cmd))
    if speed == 0:
        return False
    along = float(np.dot(displacement_xy, cmd / speed))
    return bool(along >= fraction * speed * duration_s)


def path_length(positions_xy: np.ndarray) -> float:
    p = np.asarray(positions_xy, dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def cost_of_transport(positive_work_j: float, mass_kg: float, distance_m: float, gravity_mps2: float = 9.81) -> float:
    """Positive work over (weight x distance); infinite when the robot did not move."""
    if distance_m <= 0:
        return math.inf if positive_work_j > 0 else math.nan
    return float(positive_work_j / (mass_kg * gravity_mps2 * distance_m))


def stabilization_distance(positions_xy: np.ndarray, contact: np.ndarray, speed_mps: np.ndarray, dt_s: float,
                           rest_speed_mps: float = 0.05, rest_hold_s: float = 0.2) -> tuple[float, bool]:
    """Distance from first contact to rest, and whether rest was reached.

    Args:
      positions_xy: (T, 2) core positions at the control-rate samples.
      contact: (T,) any foot or the core touching something at that sample.
      speed_mps: (T,) core speed at that sample.
    """
    p = np.asarray(positions_xy, dtype=float)
    touch = np.flatnonzero(np.asarray(contact, dtype=bool))
    if touch.size == 0:
        return math.nan, False
    first = int(touch[0])
    hold = max(1, int(round(rest_hold_s / dt_s)))
    slow = np.asarray(speed_mps) < rest_speed_mps
    for k in range(first, len(p) - hold + 1):
        if slow[k:k + hold].all():
            return float(np.linalg.norm(p[k] - p[first])), True
    return float(np.linalg.norm(p[-1] - p[first])), False


def mean_interval(values: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t interval of the finite values (NaN where undefined)."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(v.mean())
    if v.size == 1:
        return mean, math.nan, math.nan
    sem = float(v.std(ddof=1) / math.sqrt(v.size))
    if sem == 0:
        return mean, mean, mean
    half = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * sem)
    return mean, mean - half, mean + half


def rate_interval(successes: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Success rate with its Wilson score interval."""
    from scipy import stats

    s = np.asarray(successes, dtype=bool)
    if s.size == 0:
        return math.nan, math.nan, math.nan
    k = int(s.sum())
    ci = stats.binomtest(k, s.size).proportion_ci(confidence, method="wilson")
    return k / s.size, float(ci.low), float(ci.high)


def summarize(per_episode: dict[str, np.ndarray], confidence: float = 0.95) -> dict[str, float]:
    """``{metric, metric_lo, metric_hi}`` for every metric present, plus ``episodes``.

    ``per_episode`` holds arrays keyed like :data:`METRICS` but with ``success`` (bool) in
    place of ``success_rate``; non-finite values (diverged or undefined) are left out of the
    means, never out of the success rate.
    """
    out: dict[str, float] = {}
    for key, values in per_episode.items():
        if key == "success":
            out["success_rate"], out["success_rate_lo"], out["success_rate_hi"] = rate_interval(values, confidence)
        elif key in METRICS:
            out[key], out[f"{key}_lo"], out[f"{key}_hi"] = mean_interval(values, confidence)
    n = {len(np.asarray(v)) for v in per_episode.values()}
    out["episodes"] = int(n.pop()) if len(n) == 1 else 0
    return out
