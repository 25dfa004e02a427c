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

__all__ = ["MPCConfig", "Planner", "run_mpc"]


@dataclass(frozen=True)
class MPCConfig:
    """Predictive sampling settings.

    The defaults are the audit's yardstick. The planner has to look far enough ahead to see a push
    tip the body over an edge: on five bodies the prior cannot roll, 64 plans over 1.2 s tracked
    0.11-0.23 m/s better than 16 plans over 0.6 s (the defaults before), for about 9 times the
    physics; 128 plans added nothing and a 2 s horizon 0.03 m/s on the one body tried
    (``experiments/mpc_strength.py``). It is a lower bound on what a body can do, not a ceiling.
    It also plans on the episode's own model (its friction, masses and gains), which no policy
    observes: planning on the nominal model, its median gain over the prior on five such bodies
    fell from 0.28 to 0.21 m/s, and on one body below zero (``mpc_strength.py --nominal``), so
    its lead over a policy overstates what a better policy could gain.

    Attributes:
      samples: candidate plans per control step (the nominal plan is one of them).
      horizon_s: planning horizon, seconds.
      knots: spline knots over the horizon (linear interpolation between them).
      noise: standard deviation of the knot perturbations, in units of the half stroke.
      seed: seeds the perturbations.
      nthread: rollout threads (None: all CPUs).
    """

    samples: int = 64
    horizon_s: float = 1.2
    knots: int = 6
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


class Planner:
    """Predictive sampling on a running :class:`~codesign.sim.runner.Session` (loop backend).

    Each :meth:`plan` rolls the candidate splines out from every live episode's current MuJoCo
    state and returns the winning targets (B, n) in metres; :meth:`action` inverts the action
    filter so that the actuators receive them.
    """

    def __init__(self, session, runner, cfg: MPCConfig) -> None:
        import mujoco

        self._mujoco = mujoco
        self.session, self.cfg = session, cfg
        backend = session.backend
        rc = runner.config
        self.n, self.sub, self.h, self.k_q = runner.n, rc.substeps, rc.half_stroke_m, rc.action_scale_m
        self.n_plan = max(2, int(round(cfg.horizon_s / rc.control_dt_s)))
        self.interp = _interp_matrix(self.n_plan, cfg.knots)
        self.scratch = [mujoco.MjData(backend.models[0]) for _ in range(runner.nthread)]
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(backend.models[0], self.spec)
        self.v0 = 1 + backend.models[0].nq  # FULLPHYSICS layout: time, qpos, qvel, ...
        self.rng = np.random.default_rng([cfg.seed, 5])
        self.nominal = np.zeros((session.size, cfg.knots, self.n))
        self.weights = 1.0 / (1.0 + np.arange(self.n_plan))  # nearer steps count more: they are surer
        # Where the knots of the next plan fall on this plan's control steps (one step later).
        self.t_next = np.linspace(0.0, self.n_plan - 1, cfg.knots) + 1.0
        self.steps = np.arange(self.n_plan)

    def plan(self) -> np.ndarray:
        """(B, n) target extensions (m) for this control step; zero for retired episodes."""
        from mujoco import rollout

        mujoco, cfg, session = self._mujoco, self.cfg, self.session
        backend, n, h = session.backend, self.n, self.h
        targets = np.zeros((session.size, n))
        for e in range(session.size):
            if not session.alive[e]:
                continue
            m, d = backend.models[e], backend.datas[e]
            state = np.empty(self.nstate)
            mujoco.mj_getState(m, d, state, self.spec)
            knots = self.nominal[e][None] + cfg.noise * h * self.rng.standard_normal((cfg.samples, cfg.knots, n))
            knots[0] = self.nominal[e]
            knots = np.clip(knots, -h, h)
            plan = np.einsum("tk,skn->stn", self.interp, knots)  # (S, n_plan, n) targets per control step
            ctrl = np.repeat(plan, self.sub, axis=1)
            states, _ = rollout.rollout([m] * cfg.samples, self.scratch, state[None], ctrl)
            v = states[:, :, self.v0:self.v0 + 3].reshape(cfg.samples, self.n_plan, self.sub, 3).mean(axis=2)
            cmd = session.episodes.command_mps[e]
            err2 = (v[..., 0] - cmd[0]) ** 2 + (v[..., 1] - cmd[1]) ** 2 + 0.1 * v[..., 2] ** 2
            act = plan / h
            over = ((act - np.clip(act, -0.5, 0.5)) ** 2).sum(axis=2)
            reward = np.exp(-5.0 * err2) + 0.2 * np.exp(-0.2 * over)
            finite = np.isfinite(reward).all(axis=1)
            total = np.where(finite, reward @ self.weights, -np.inf)
            best = int(np.argmax(total))
            targets[e] = plan[best, 0]
            # Shift the winning plan by one control step for the next warm start.
            self.nominal[e] = np.stack([np.interp(self.t_next, self.steps, plan[best, :, j], right=plan[best, -1, j])
                                        for j in range(n)], axis=1)
        return targets

    def action(self, targets: np.ndarray) -> np.ndarray:
        """(B, n) actions in [-1, 1] that make the filtered command reach ``targets`` this step."""
        session = self.session
        alpha = session.alpha[:, session.k:session.k + 1]
        a_filt = (targets + session.offsets) / self.k_q
        return np.clip((a_filt - (1.0 - alpha) * session.a_filt) / alpha, -1.0, 1.0)


def run_mpc(morphology: Morphology, task: str | TaskConfig, *, episodes: int = 4, seed: int = 0, split: str = "eval",
            config: MPCConfig | None = None, robot: RobotConfig | None = None,
            progress: Callable[[str], None] | None = None):
    """Run the predictive-sampling reference on episodes ``0..episodes-1`` of ``(task, split, seed)``.

    Returns :class:`~codesign.sim.runner.EpisodeResults`, comparable with a policy's on the same
    episodes.
    """
    from codesign.sim.runner import EpisodeRunner

    cfg = config or MPCConfig()
    task_cfg = default_config(task) if isinstance(task, str) else task
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    runner = EpisodeRunner(morphology, robot, nthread=cfg.nthread, backend="loop")
    batch = sample_episodes(task_cfg, morphology.n_legs, seed, range(episodes), split)
    session = runner.start(batch, reward=True)
    planner = Planner(session, runner, cfg)
    while not session.done:
        k = session.k
        session.step(planner.action(planner.plan()))
        if progress is not None and (k + 1) % 25 == 0:
            progress(f"mpc: {(k + 1) * runner.config.control_dt_s:.1f} / {task_cfg.duration_s:g} s simulated")
    return session.results()
