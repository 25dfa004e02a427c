"""A reference of what a body can do without a learned policy: sampling-based predictive control.

In the style of MuJoCo MPC's *predictive sampling*: at every control step (25 Hz), from the
episode's true current MuJoCo state (the same physics draws as the policy's episode), ``samples``
candidate target-extension splines over ``horizon_s`` are rolled out open loop with
``mujoco.rollout``: the nominal plan (the previous best, shifted one step) and Gaussian
perturbations of its knots. Each is scored with the task's velocity-tracking reward (Table S3's
linear-velocity term, plus its action term), the best is kept as the new nominal and its first
step applied. The planner sees everything (true state, model, command), so it is a yardstick
for the body, not a deployable controller; it is slow (``samples x horizon`` physics steps per
control step).

The chosen targets are applied through the same :class:`~codesign.sim.runner.Session` as a
policy (the action filter is inverted so the actuators receive the planned target), so its
metrics are computed exactly as a policy's are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim.config import RobotConfig
from codesign.sim.tasks import TaskConfig, default_config, sample_episodes

__all__ = ["MPCConfig", "run_mpc"]


@dataclass(frozen=True)
class MPCConfig:
    """Predictive sampling settings.

    Attributes:
      samples: candidate plans per control step (the nominal plan is one of them).
      horizon_s: planning horizon, seconds.
      knots: spline knots over the horizon (linear interpolation between them).
      noise: standard deviation of the knot perturbations, in units of the half stroke.
      seed: seeds the perturbations.
      nthread: rollout threads (None: all CPUs).
    """

    samples: int = 16
    horizon_s: float = 0.6
    knots: int = 4
    noise: float = 0.5
    seed: int = 0
    nthread: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 2:
            raise UserError(f"mpc samples must be an integer >= 2, got {self.samples!r}")
        if isinstance(self.knots, bool) or not isinstance(self.knots, int) or self.knots < 2:
            raise UserError(f"mpc knots must be an integer >= 2, got {self.knots!r}")
        if not (isinstance(self.horizon_s, (int, float)) and math.isfinite(self.horizon_s) and self.horizon_s > 0):
            raise UserError(f"mpc horizon_s must be a positive number of seconds, got {self.horizon_s!r}")
        if not (isinstance(self.noise, (int, float)) and math.isfinite(self.noise) and self.noise > 0):
            raise UserError(f"mpc noise must be positive, got {self.noise!r}")


def _interp_matrix(n_ctrl: int, knots: int) -> np.ndarray:
    """(n_ctrl, knots) linear interpolation from knot values to control steps."""
    t = np.linspace(0.0, knots - 1, n_ctrl)
    lo = np.clip(np.floor(t).astype(int), 0, knots - 2)
    frac = t - lo
    w = np.zeros((n_ctrl, knots))
    w[np.arange(n_ctrl), lo] = 1.0 - frac
    w[np.arange(n_ctrl), lo + 1] = frac
    return w


def run_mpc(morphology: Morphology, task: str | TaskConfig, *, episodes: int = 4, seed: int = 0, split: str = "eval",
            config: MPCConfig | None = None, robot: RobotConfig | None = None,
            progress: Callable[[str], None] | None = None):
    """Run the predictive-sampling reference on episodes ``0..episodes-1`` of ``(task, split, seed)``.

    Returns :class:`~codesign.sim.runner.EpisodeResults`, comparable with a policy's on the same
    episodes.
    """
    import mujoco
    from mujoco import rollout

    from codesign.sim.runner import EpisodeRunner

    cfg = config or MPCConfig()
    task_cfg = default_config(task) if isinstance(task, str) else task
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    runner = EpisodeRunner(morphology, robot, nthread=cfg.nthread, backend="loop")
    rc = runner.config
    batch = sample_episodes(task_cfg, morphology.n_legs, seed, range(episodes), split)
    session = runner.start(batch, reward=True)
    backend = session.backend
    n, sub, h = runner.n, rc.substeps, rc.half_stroke_m
    n_plan = max(2, int(round(cfg.horizon_s / rc.control_dt_s)))
    interp = _interp_matrix(n_plan, cfg.knots)
    nthread = runner.nthread
    scratch = [mujoco.MjData(backend.models[0]) for _ in range(nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(backend.models[0], spec)
    nq = backend.models[0].nq
    v0 = 1 + nq  # FULLPHYSICS layout: time, qpos, qvel, ...
    rng = np.random.default_rng([cfg.seed, 5])
    nominal = np.zeros((batch.size, cfg.knots, n))
    weights = 1.0 / (1.0 + np.arange(n_plan))  # nearer steps count more: they are surer
    # Where the knots of the next plan fall on this plan's control steps (one step later).
    t_next = np.linspace(0.0, n_plan - 1, cfg.knots) + 1.0
    steps = np.arange(n_plan)
    k_q = rc.action_scale_m
    while not session.done:
        k = session.k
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
            plan = np.einsum("tk,skn->stn", interp, knots)  # (S, n_plan, n) targets per control step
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
            # Shift the winning plan by one control step for the next warm start.
            nominal[e] = np.stack([np.interp(t_next, steps, plan[best, :, j], right=plan[best, -1, j])
                                   for j in range(n)], axis=1)
        # Invert the action filter so the actuators receive the planned target.
        alpha = session.alpha[:, k:k + 1]
        a_filt = (targets + session.offsets) / k_q
        action = np.clip((a_filt - (1.0 - alpha) * session.a_filt) / alpha, -1.0, 1.0)
        session.step(action)
        if progress is not None and (k + 1) % 25 == 0:
            progress(f"mpc: {(k + 1) * rc.control_dt_s:.1f} / {task_cfg.duration_s:g} s simulated")
    return session.results()
