"""Behaviour cloning and DAgger from the MPC reference into the linear shared-leg policy, on one body.

Measured 2026-12-15 on trial 47 of results/redundancy-small-v2 (20 legs, eta 0.74), 32 val
episodes of seed 99: the prior 0.434 m/s tracking error (success 0.75), the MPC 0.226 (4 val
episodes, success 1.0). Cloned from 8 MPC episodes (20,000 leg-steps; ridge 1e-4 to 1e-2) the
student scores 0.76-0.77 m/s and never succeeds; three DAgger rounds (student rollouts labelled by
the MPC) 0.75-0.78. Labelling with the planned target instead of the filter-inverted action:
0.74-0.79. The fit explains half the label variance (R^2 0.52 per leg step) but the closed loop does
not roll: the linear class cannot imitate the planner's state-dependent pushes.
"""
import sys, time, numpy as np, mujoco
from mujoco import rollout
from codesign.analysis.io import load, morphology_of
from codesign.control.mpc import MPCConfig, _interp_matrix
from codesign.control.policy import FeatureMap, SharedLegPolicy
from codesign.control.training import TrainConfig, evaluate, start_params
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

def collect(morph, task, seed, indices, split, student=None, beta=1.0, cfg=MPCConfig(), rng_seed=0):
    runner = EpisodeRunner(morph, None, backend="loop")
    rc = runner.config
    batch = sample_episodes(task, morph.n_legs, seed, indices, split)
    session = runner.start(batch, reward=False)
    backend = session.backend
    n, sub, h = runner.n, rc.substeps, rc.half_stroke_m
    n_plan = max(2, int(round(cfg.horizon_s / rc.control_dt_s)))
    interp = _interp_matrix(n_plan, cfg.knots)
    scratch = [mujoco.MjData(backend.models[0]) for _ in range(runner.nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(backend.models[0], spec)
    v0 = 1 + backend.models[0].nq
    rng = np.random.default_rng([rng_seed, 5])
    mix = np.random.default_rng([rng_seed, 6])
    nominal = np.zeros((batch.size, cfg.knots, n))
    weights = 1.0 / (1.0 + np.arange(n_plan))
    t_next = np.linspace(0.0, n_plan - 1, cfg.knots) + 1.0
    steps = np.arange(n_plan)
    fmap = FeatureMap("proprio")
    arch = SharedLegPolicy(())
    X, Y = [], []
    while not session.done:
        k = session.k
        f = fmap(session.observe())
        targets = np.zeros((batch.size, n))
        for e in range(batch.size):
            if not session.alive[e]:
                continue
            m, d = backend.models[e], backend.datas[e]
            state = np.empty(nstate)
            mujoco.mj_getState(m, d, state, spec)
            knots = nominal[e][None] + cfg.noise * h * rng.standard_normal((cfg.samples, cfg.knots, n))
            knots[0] = nominal[e]
            knots = np.clip(knots, -h, h)
            plan = np.einsum("tk,skn->stn", interp, knots)
            ctrl = np.repeat(plan, sub, axis=1)
            states, _ = rollout.rollout([m] * cfg.samples, scratch, state[None], ctrl)
            v = states[:, :, v0:v0 + 3].reshape(cfg.samples, n_plan, sub, 3).mean(axis=2)
            cmd = batch.command_mps[e]
            err2 = (v[..., 0] - cmd[0]) ** 2 + (v[..., 1] - cmd[1]) ** 2 + 0.1 * v[..., 2] ** 2
            act = plan / h
            over = ((act - np.clip(act, -0.5, 0.5)) ** 2).sum(axis=2)
            reward = np.exp(-5.0 * err2) + 0.2 * np.exp(-0.2 * over)
            finite = np.isfinite(reward).all(axis=1)
            total = np.where(finite, reward @ weights, -np.inf)
            best = int(np.argmax(total))
            targets[e] = plan[best, 0]
            nominal[e] = np.stack([np.interp(t_next, steps, plan[best, :, j], right=plan[best, -1, j]) for j in range(n)], axis=1)
        alpha = session.alpha[:, k:k + 1]
        a_filt = (targets + session.offsets) / rc.action_scale_m
        a_mpc = np.clip((a_filt - (1.0 - alpha) * session.a_filt) / alpha, -1.0, 1.0)
        alive = session.alive.copy()
        X.append(f[alive].reshape(-1, f.shape[-1])); Y.append(a_mpc[alive].reshape(-1))
        if student is None or beta >= 1.0:
            action = a_mpc
        else:
            a_st = arch.act(student, f)
            use = mix.random(batch.size) < beta
            action = np.where(use[:, None], a_mpc, a_st)
        session.step(action)
    return np.concatenate(X), np.concatenate(Y)

def fit(X, Y, ridge=1e-2, iters=8, x0=None):
    # tanh(X w + b): Gauss-Newton from the atanh least-squares start
    A = np.hstack([X, np.ones((len(X), 1))])
    z = np.arctanh(np.clip(Y, -0.95, 0.95))
    R = ridge * len(A) * np.eye(A.shape[1]); R[-1, -1] = 0
    w = np.linalg.solve(A.T @ A + R, A.T @ z) if x0 is None else x0.copy()
    for _ in range(iters):
        a = np.tanh(A @ w); r = a - Y; J = A * (1 - a * a)[:, None]
        w = w - np.linalg.solve(J.T @ J + R, J.T @ r + R @ w)
    return w

if __name__ == "__main__":
    t = int(sys.argv[1]); n_ep = int(sys.argv[2]) if len(sys.argv) > 2 else 8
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
    X, Y = collect(m, task, 5, range(n_ep), "train")
    print("collected", X.shape, f"{time.perf_counter()-t0:.0f}s", flush=True)
    for ridge in (1e-4, 1e-3, 1e-2):
        w = fit(X, Y, ridge)
        print("BC ridge", ridge, val(w), flush=True)
    w = fit(X, Y, 1e-3)
    for it in range(3):
        X2, Y2 = collect(m, task, 5, range(100 + it * n_ep, 100 + (it + 1) * n_ep), "train", student=w, beta=0.5 if it == 0 else 0.0, rng_seed=it + 1)
        X, Y = np.concatenate([X, X2]), np.concatenate([Y, Y2])
        w = fit(X, Y, 1e-3)
        print("DAgger", it, X.shape, val(w), f"{time.perf_counter()-t0:.0f}s", flush=True)
    np.save(f"/tmp/explore/dagger_{t}.npy", w)
