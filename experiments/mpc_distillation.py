"""Behaviour cloning and DAgger from the MPC reference into the linear shared-leg policy, on one body.

Measured 2026-12-15 on trial 47 of results/redundancy-small-v2 (20 legs, eta 0.74), 32 val
episodes of seed 99: the prior 0.434 m/s tracking error (success 0.75), the MPC 0.226 (4 val
episodes, success 1.0). Cloned from 8 MPC episodes (20,000 leg-steps; ridge 1e-4 to 1e-2) the
student scores 0.76-0.77 m/s and never succeeds; three DAgger rounds (student rollouts labelled by
the MPC) 0.75-0.78. Labelling with the planned target instead of the filter-inverted action:
0.74-0.79. The fit explains half the label variance (R^2 0.52 per leg step) but the closed loop does
not roll: the linear class cannot imitate the planner's state-dependent pushes.
"""
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import provenance

from codesign.results.reader import load, morphology_of
from codesign.control.controllers import FULL_PLANNER_DEFAULTS
from codesign.control.planner import Planner, PlannerSettings
from codesign.control.policy import FeatureMap, SharedLegPolicy
from codesign.control.training import TrainConfig, evaluate, start_params
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

OUT = Path(__file__).resolve().parent / "output" / "mpc_distillation"


def collect(morph, task, seed, indices, split, student=None, beta=1.0, cfg=None, rng_seed=0, labels="action",
            arch=None, nthread=None):
    """(leg features, MPC label) pairs from episodes driven by the MPC, or by the student with
    probability 1 - beta per episode and step (DAgger). ``labels``: ``"action"`` (the filter-inverted
    action the MPC applies) or ``"target"`` (its planned target, in action units; the MPC then drives
    with it too)."""
    runner = EpisodeRunner(morph, None, backend="loop", nthread=nthread)
    batch = sample_episodes(task, morph.n_legs, seed, indices, split)
    session = runner.start(batch, reward=False)
    planner = Planner(session, runner, dataclasses.replace(cfg or PlannerSettings(**FULL_PLANNER_DEFAULTS), seed=rng_seed),
                      nthread=nthread)
    mix = np.random.default_rng([rng_seed, 6])
    fmap = FeatureMap("proprio")
    arch = arch or SharedLegPolicy(())
    X, Y = [], []
    while not session.done:
        f = fmap(session.observe())
        targets = planner.plan()
        if labels == "target":
            a_mpc = np.clip((targets + session.offsets) / runner.config.action_scale_m, -1.0, 1.0)
        else:
            a_mpc = planner.action(targets)
        alive = session.alive.copy()
        X.append(f[alive].reshape(-1, f.shape[-1]))
        Y.append(a_mpc[alive].reshape(-1))
        if student is None or beta >= 1.0:
            action = a_mpc
        else:
            use = mix.random(batch.size) < beta
            action = np.where(use[:, None], a_mpc, arch.act(student, f))
        session.step(action)
    return np.concatenate(X), np.concatenate(Y)


def fit(X, Y, ridge=1e-2, iters=8, x0=None):
    # tanh(X w + b): Gauss-Newton from the atanh least-squares start
    A = np.hstack([X, np.ones((len(X), 1))])
    z = np.arctanh(np.clip(Y, -0.95, 0.95))
    R = ridge * len(A) * np.eye(A.shape[1])
    R[-1, -1] = 0
    w = np.linalg.solve(A.T @ A + R, A.T @ z) if x0 is None else x0.copy()
    for _ in range(iters):
        a = np.tanh(A @ w)
        r = a - Y
        J = A * (1 - a * a)[:, None]
        w = w - np.linalg.solve(J.T @ J + R, J.T @ r + R @ w)
    return w


if __name__ == "__main__":
    provenance.announce()
    t = int(sys.argv[1])
    n_ep = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    labels = sys.argv[3] if len(sys.argv) > 3 else "action"  # or "target"
    trials, ev = load("results/redundancy-small-v2")
    by = trials.set_index("trial")
    m = morphology_of(by.loc[t].to_dict() | {"trial": t})
    task = default_config("flat")
    prior = start_params(SharedLegPolicy(()), TrainConfig())[0]
    r = EpisodeRunner(m)

    def val(p):
        s = evaluate(m, task, p, episodes=32, seed=99, runner=r, split="val").summary()
        return f"te {s['tracking_error_mps']:.3f} rde {s['relative_distance_error']:.3f} succ {s['success_rate']:.2f}"
    print("prior", val(prior), flush=True)
    t0 = time.perf_counter()
    X, Y = collect(m, task, 5, range(n_ep), "train", labels=labels)
    print("collected", X.shape, f"{time.perf_counter()-t0:.0f}s", flush=True)
    for ridge in (1e-4, 1e-3, 1e-2):
        w = fit(X, Y, ridge)
        print("BC ridge", ridge, val(w), flush=True)
    w = fit(X, Y, 1e-3)
    for it in range(3):
        X2, Y2 = collect(m, task, 5, range(100 + it * n_ep, 100 + (it + 1) * n_ep), "train", student=w,
                         beta=0.5 if it == 0 else 0.0, rng_seed=it + 1, labels=labels)
        X, Y = np.concatenate([X, X2]), np.concatenate([Y, Y2])
        w = fit(X, Y, 1e-3)
        print("DAgger", it, X.shape, val(w), f"{time.perf_counter()-t0:.0f}s", flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    np.save(OUT / f"dagger_{t}.npy", w)
    provenance.stamp(OUT / f"dagger_{t}.npy")
