"""Build a small results folder that follows the results contract (notes/contracts.md) exactly.

Used by the analysis and CLI tests; imported by path from tests/cli, so keep it self-contained.
The morphologies and their surrogate metrics are real (computed with codesign.isotropy); the task
metrics are synthetic, drawn from a seeded generator with a known dependence on eta.
"""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from codesign.isotropy import isotropy
from codesign.morphology import perturbed, thomson, thomson_energy

TASK_METRICS = ("tracking_error_mps", "relative_distance_error", "success_rate", "cot", "stabilization_distance_m")
SURROGATE = ("eta", "eta_exact", "eta_ellipsoid", "eta_mvee", "thomson_energy", "min_leg_angle_deg", "a_min", "a_max",
             "a_min_exact", "a_max_exact", "disturbance_bound_n")

TRIALS_SCHEMA = pa.schema(
    [("trial", pa.int64()), ("state", pa.string()), ("prune_reason", pa.string()), ("error", pa.string()),
     ("n_legs", pa.int64()), ("directions", pa.list_(pa.float64())), ("force_limits", pa.list_(pa.float64())),
     ("morphology", pa.string()), ("generator", pa.string()), ("seed", pa.int64())]
    + [(name, pa.float64()) for name in SURROGATE]
    + [("param_scale_rad", pa.float64()), ("objective_tracking_error_mps", pa.float64())]
    + [(name, pa.float64()) for name in ("surrogate_seconds", "train_seconds", "eval_seconds", "wall_seconds")]
    + [("datetime_start", pa.timestamp("us", tz="UTC")), ("datetime_complete", pa.timestamp("us", tz="UTC")),
       ("worker", pa.string())]
)

EVALUATIONS_SCHEMA = pa.schema(
    [("trial", pa.int64()), ("task", pa.string()), ("n_legs", pa.int64()), ("eta", pa.float64()),
     ("eta_exact", pa.float64())]
    + [(f"{m}{s}", pa.float64()) for m in TASK_METRICS for s in ("", "_lo", "_hi")]
    + [("episodes", pa.int64()), ("diverged_episodes", pa.int64()), ("train_seconds", pa.float64()),
       ("eval_seconds", pa.float64()), ("train_seed", pa.int64()), ("eval_seed", pa.int64())]
)

CURVES_SCHEMA = pa.schema(
    [("trial", pa.int64()), ("task", pa.string()), ("generation", pa.int64()), ("best", pa.float64()),
     ("mean", pa.float64()), ("evaluations", pa.int64()), ("seconds", pa.float64())]
)


def _surrogate(m) -> dict:
    s, e = isotropy(m, "sampled"), isotropy(m, "exact")
    w = np.linalg.eigvalsh((m.directions * m.force_limits[:, None]).T @ (m.directions * m.force_limits[:, None]))
    return {"eta": s.eta, "eta_exact": e.eta, "eta_ellipsoid": math.sqrt(w[0] / w[-1]), "eta_mvee": None,
            "thomson_energy": thomson_energy(m.directions), "min_leg_angle_deg": math.degrees(m.min_leg_angle_rad()),
            "a_min": s.a_min, "a_max": s.a_max, "a_min_exact": e.a_min, "a_max_exact": e.a_max,
            "disturbance_bound_n": e.a_min}


def write_results(root: Path, *, seed: int = 0, leg_counts=(12, 20, 32), per_count: int = 14,
                  tasks=("flat", "leg_failure"), learning_curves: bool = True) -> Path:
    """Write trials.parquet, evaluations.parquet (and learning_curves.parquet) under ``root``."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    t0 = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    trials, evals, curves = [], [], []
    number = 0
    for n in leg_counts:
        base = thomson(n)
        designs = [(base, "thomson", f"thomson:{n}", 0, 0.0)]
        scales = np.linspace(0.05, 1.2, per_count)
        for k, scale in enumerate(scales):
            m = perturbed(base, float(scale), seed=k)
            designs.append((m, "perturbed", m.spec, k, float(scale)))
        designs.append((base, "thomson", f"thomson:{n}", 0, 0.0))  # a repeat, pruned as a duplicate
        first = number
        for m, generator, spec, mseed, scale in designs:
            sur = _surrogate(m)
            state, prune, error = "COMPLETE", None, None
            if number > first and m.key() == base.key():
                state, prune = "PRUNED", f"duplicate of trial {first}"
            elif sur["eta"] < 0.45:
                state, prune = "PRUNED", "eta below floor 0.45"
            elif number % 11 == 5:
                state, error = "FAIL", "simulation diverged in episode 3"
            complete = state == "COMPLETE"
            start = t0 + dt.timedelta(seconds=60 * number)
            row = {"trial": number, "state": state, "prune_reason": prune, "error": error, "n_legs": n,
                   "directions": m.directions.ravel().tolist(), "force_limits": m.force_limits.tolist(),
                   "morphology": spec, "generator": generator, "seed": mseed, **sur, "param_scale_rad": scale,
                   "objective_tracking_error_mps": None, "surrogate_seconds": 0.01,
                   "train_seconds": 30.0 if complete else None, "eval_seconds": 3.0 if complete else None,
                   "wall_seconds": 34.0 if complete else 0.02, "datetime_start": start,
                   "datetime_complete": start + dt.timedelta(seconds=34) if state != "FAIL" else None,
                   "worker": None if state == "PRUNED" else "node-0"}
            if complete:
                for ti, task in enumerate(tasks):
                    eta = sur["eta"]
                    te = max(0.01, 0.6 - 0.5 * eta + 0.02 * n / 32 + rng.normal(0, 0.03))
                    rde = max(0.0, 1.1 - eta + rng.normal(0, 0.05))
                    sr = float(np.clip(eta + rng.normal(0, 0.05), 0, 1))
                    cot = max(0.1, 2.5 - 1.5 * eta + rng.normal(0, 0.1))
                    e = {"trial": number, "task": task, "n_legs": n, "eta": eta, "eta_exact": sur["eta_exact"]}
                    for name, v in (("tracking_error_mps", te), ("relative_distance_error", rde),
                                    ("success_rate", sr), ("cot", cot), ("stabilization_distance_m", float("nan"))):
                        e[name], e[f"{name}_lo"], e[f"{name}_hi"] = v, v - 0.02, v + 0.02
                    e.update(episodes=32, diverged_episodes=int(rng.integers(0, 2)), train_seconds=15.0,
                             eval_seconds=1.5, train_seed=1000 + number, eval_seed=2000 + number)
                    evals.append(e)
                    for gen in range(6):
                        best = -1.0 + (1 - math.exp(-gen / 2)) * (1 + eta) + rng.normal(0, 0.01)
                        curves.append({"trial": number, "task": task, "generation": gen, "best": best,
                                       "mean": best - 0.3, "evaluations": 16 * (gen + 1), "seconds": 2.5 * (gen + 1)})
                    if ti == 0:
                        row["objective_tracking_error_mps"] = te
            trials.append(row)
            number += 1
    pq.write_table(pa.Table.from_pylist(trials, schema=TRIALS_SCHEMA), root / "trials.parquet")
    pq.write_table(pa.Table.from_pylist(evals, schema=EVALUATIONS_SCHEMA), root / "evaluations.parquet")
    if learning_curves:
        pq.write_table(pa.Table.from_pylist(curves, schema=CURVES_SCHEMA), root / "learning_curves.parquet")
    return root
