"""Batched closed-loop episodes of one morphology: policy at 25 Hz, physics at 200 Hz.

A policy is ``policy(obs: Observation) -> actions`` with actions (B, n) in [-1, 1], called
once per control step for all B episodes. Each step the actions go through the paper's
first-order filter ``a* = alpha a + (1 - alpha) a*_prev`` (alpha drawn in [0.5, 0.9] per
episode and step), become target extensions ``q* = k_q a*`` (k_q = 0.105 m), and reach the
actuators after MuJoCo's 20 ms actuator delay. Physics runs in ``mujoco.batch.Batch`` on a
thread pool (the GIL is released while MuJoCo steps), eight 5 ms substeps per control step,
recording every substep for the work integral and for delayed observations.

Two backends produce identical records (:mod:`codesign.sim.backends`): ``"batch"`` (fast) and
``"loop"`` (one ``MjData`` per episode stepped with ``mj_step`` in Python, the slow reference).
Each episode's physics draws and per-step noise are applied by :mod:`codesign.sim.randomization`,
its reward terms computed by :mod:`codesign.sim.reward`.

A diverging episode (MuJoCo warning, non-finite or runaway state) stops there, is marked
failed with its reason and never raises.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field

import numpy as np

from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim import metrics as M
from codesign.sim.config import RobotConfig
from codesign.sim.backends import BACKENDS
from codesign.sim.randomization import apply_physics_draws, draw_step_noise
from codesign.sim.robot import Block, build_spec, mat_to_quat, quat_to_mat, standing_height_m
from codesign.sim.reward import CONTACT_N, REWARD_WEIGHTS, TERMS, combine, reward_terms
from codesign.sim.tasks import EpisodeBatch, task_definition

__all__ = ["Observation", "EpisodeResults", "EpisodeRunner", "Session", "AgentView", "Policy", "REWARD_WEIGHTS"]

_MAX_SPEED = 100.0  # m/s or rad/s: anything faster is a blow-up, not locomotion


@dataclass(frozen=True, eq=False)
class Observation:
    """What the policy sees at one control step, for B episodes of an n-leg robot.

    Attributes (world frame unless noted; measured values include the episode's sensor
    noise, encoder offsets and observation delay):
      time_s: seconds since the episode start.
      rotation: (B, 3, 3) core orientation, body to world.
      gravity_body: (B, 3) unit gravity direction in the body frame (projected gravity).
      lin_vel: (B, 3) core linear velocity, m/s.
      ang_vel: (B, 3) core angular velocity, rad/s.
      leg_axis: (B, n, 3) unit leg directions.
      leg_pos: (B, n) leg extensions from home, m; leg_vel: (B, n) m/s.
      contact: (B, n) 1.0 where the foot touches something.
      command: (B, 2) commanded horizontal velocity, m/s.
      prev_action: (B, n) the previous (unfiltered) action.
      leg_dirs: (n, 3) leg directions in the body frame.
    """

    time_s: float
    rotation: np.ndarray
    gravity_body: np.ndarray
    lin_vel: np.ndarray
    ang_vel: np.ndarray
    leg_axis: np.ndarray
    leg_pos: np.ndarray
    leg_vel: np.ndarray
    contact: np.ndarray
    command: np.ndarray
    prev_action: np.ndarray
    leg_dirs: np.ndarray


Policy = "Callable[[Observation], np.ndarray]"


@dataclass
class EpisodeResults:
    """Per-episode outcomes (arrays of length B) and how they were produced."""

    task: str
    split: str
    seed: int
    indices: np.ndarray
    tracking_error_mps: np.ndarray
    relative_distance_error: np.ndarray
    success: np.ndarray
    cot: np.ndarray
    stabilization_distance_m: np.ndarray
    distance_m: np.ndarray
    displacement_m: np.ndarray
    positive_work_j: np.ndarray
    returns: np.ndarray
    diverged: np.ndarray
    reasons: list[str]
    steps: int
    sim_steps: int
    trajectories: dict | None = field(default=None, repr=False)
    #: With ``reward=True``: each Table S3 term's per-episode mean over the control periods,
    #: unweighted (codesign.sim.reward.TERMS); ``returns`` is their weighted sum.
    reward_terms: dict | None = field(default=None, repr=False)
    #: Of ``sim_steps``, those a controller simulated itself while acting (planning rollouts).
    planning_sim_steps: int = 0
    #: (B, n) the legs each episode disabled (its failure scenario).
    disabled: np.ndarray | None = field(default=None, repr=False)
    #: How the episodes were drawn across bodies (codesign.sim.tasks.EVAL_DRAWS).
    draw: str = "shared"
    #: (B,) each episode's ground friction (NaN: the model's nominal one) and payload, kg: the truth
    #: an agent's estimates are measured against.
    friction: np.ndarray | None = field(default=None, repr=False)
    payload_kg: np.ndarray | None = field(default=None, repr=False)
    #: (B, 3) where each episode's core centre of mass sits against the nominal model's, m (core
    #: frame; with a payload, the core and payload together), as simulated.
    core_com_m: np.ndarray | None = field(default=None, repr=False)

    def per_episode(self) -> dict[str, np.ndarray]:
        return {
            "tracking_error_mps": self.tracking_error_mps,
            "relative_distance_error": self.relative_distance_error,
            "success": self.success,
            "cot": self.cot,
            "stabilization_distance_m": self.stabilization_distance_m,
        }

    def summary(self, confidence: float = 0.95) -> dict[str, float]:
        """Mean and 95% interval of every metric; diverged episodes count as failures."""
        out = M.summarize(self.per_episode(), confidence)
        out["diverged_episodes"] = int(self.diverged.sum())
        return out



class EpisodeRunner:
    """Runs episodes of one morphology on any task.

    Args:
      morphology: the robot.
      config: physical constants (default :class:`RobotConfig`).
      nthread: threads for the batch backend (default: all CPUs).
      backend: ``"batch"`` or ``"loop"`` (reference).
    """

    def __init__(self, morphology: Morphology, config: RobotConfig | None = None, nthread: int | None = None,
                 backend: str = "batch"):
        if backend not in BACKENDS:
            raise UserError(f"unknown backend {backend!r}; expected batch or loop")
        if nthread is not None and (not isinstance(nthread, int) or nthread < 1):
            raise UserError(f"nthread must be a positive integer, got {nthread!r}")
        import mujoco

        self._mujoco = mujoco
        self.morphology = morphology
        self.config = config or RobotConfig()
        self.nthread = nthread or os.cpu_count() or 1
        self.backend = backend
        self.n = morphology.n_legs
        self._specs: dict[int, object] = {}
        self._models: dict[int, object] = {}
        self._scratch: dict[int, object] = {}

    # -- models --------------------------------------------------------------------------
    def base_model(self, n_blocks: int = 0):
        if n_blocks not in self._models:
            placeholder = tuple(Block(100.0 + 2 * k, 100.0, 0.1, 0.1, 0.05) for k in range(n_blocks))
            spec = build_spec(self.morphology, self.config, placeholder)
            self._specs[n_blocks] = spec
            self._models[n_blocks] = spec.compile()
        return self._models[n_blocks]

    def _terrain_model(self, blocks: tuple):
        """Recompile the terrain spec with this episode's blocks (about 1 ms)."""
        n_blocks = len(blocks)
        self.base_model(n_blocks)
        spec = self._specs[n_blocks]
        for k, (x, y, hx, hy, height, yaw) in enumerate(blocks):
            g = spec.geom(f"block{k}")
            g.size = [hx, hy, height / 2.0]
            g.pos = [x, y, height / 2.0]
            g.quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        return spec.compile()

    def world_model(self, episodes: EpisodeBatch, e: int):
        """Episode ``e``'s world (ground and terrain blocks) with the nominal physics: none of its
        draws (friction, masses, gains, payload, motor strength) and every leg working."""
        blocks = episodes.blocks[e]
        return self._terrain_model(blocks) if blocks else self.base_model(0)

    def episode_models(self, episodes: EpisodeBatch) -> list:
        """One model per episode with its physics draws, payload and disabled legs applied."""
        mujoco = self._mujoco
        models = []
        for e in range(episodes.size):
            if episodes.blocks[e]:
                m = self._terrain_model(episodes.blocks[e])
            else:
                m = copy.copy(self.base_model(0))
            apply_physics_draws(m, episodes, e)
            # Masses changed: refresh the derived constants (inverse weights, mean inertia).
            nb = len(episodes.blocks[e])
            if nb not in self._scratch:
                self._scratch[nb] = mujoco.MjData(m)
            mujoco.mj_setConst(m, self._scratch[nb])
            models.append(m)
        return models

    # -- episodes ------------------------------------------------------------------------
    def run(self, episodes: EpisodeBatch, policy, *, reward: bool = False, record: bool = False) -> EpisodeResults:
        """Run every episode of ``episodes`` to the end (or divergence) under ``policy``."""
        session = self.start(episodes, reward=reward, record=record)
        while not session.done:
            session.step(policy(session.observe()))
        return session.results()

    def start(self, episodes: EpisodeBatch, *, reward: bool = False, record: bool = False) -> "Session":
        """A :class:`Session` at the start of ``episodes``, to be stepped one control period at a time."""
        if episodes.n_legs != self.n:
            raise UserError(f"episodes were drawn for {episodes.n_legs} legs, the robot has {self.n}")
        return Session(self, episodes, reward, record)


class AgentView:
    """What an agent sees of a running :class:`Session`: nothing it could change, and the true state
    only where the agent declares it needs it (``Agent.true_state``: the planners).

    Every agent: ``size``, ``n``, ``k`` (the control step), ``done``, ``alive`` (a copy), ``dirs`` (the
    leg directions), ``task``, ``commands``, :meth:`Session.observe` and
    :meth:`Session.targets_to_actions`. With the true state also: ``episodes``,
    ``keeps_mujoco_state``, a copy of an episode's MuJoCo state (:meth:`Session.mujoco_state`),
    its model (:meth:`Session.episode_model`), the targets it was sent, its previous and filtered
    actions.
    """

    OBSERVED = ("size", "n", "k", "done", "dirs", "task", "commands", "observe", "targets_to_actions")
    TRUE_STATE = ("episodes", "keeps_mujoco_state", "mujoco_state", "episode_model", "targets_sent",
                  "previous_action", "filtered_action")

    def __init__(self, session: "Session", true_state: bool = False) -> None:
        self._session, self._true_state = session, bool(true_state)

    @property
    def alive(self) -> np.ndarray:
        return self._session.alive.copy()

    def __getattr__(self, name: str):
        if name.startswith("_"):  # not set yet (a copy being made): no forwarding
            raise AttributeError(name)
        if name in self.OBSERVED or (self._true_state and name in self.TRUE_STATE):
            value = getattr(self._session, name)
            return value.copy() if isinstance(value, np.ndarray) else value  # the session's arrays stay its own
        hint = " (the true state: an agent that needs it sets true_state = True)" if name in self.TRUE_STATE else ""
        raise AttributeError(f"an agent sees no session {name!r}{hint}; it sees "
                             f"{', '.join(('alive',) + self.OBSERVED + (self.TRUE_STATE if self._true_state else ()))}")


def full_physics_state(model, data) -> np.ndarray:
    """A copy of ``data``'s full MuJoCo physics state (``mjSTATE_FULLPHYSICS``)."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


class Session:
    """B episodes in progress: ``observe()``, then ``step(actions)``, until ``done``.

    ``step`` returns the per-episode reward of that control period (Table S3) when the session
    was started with ``reward=True`` (zero for diverged episodes), else ``None``.
    """

    def __init__(self, runner: EpisodeRunner, episodes: EpisodeBatch, reward: bool, record: bool):
        cfg = runner.config
        task = episodes.task
        n, bsz = runner.n, episodes.size
        self.runner, self.episodes, self.cfg, self.task = runner, episodes, cfg, task
        self.n, self.size = n, bsz
        models = runner.episode_models(episodes)
        backend = BACKENDS[runner.backend](models, runner.nthread)
        self.backend = backend
        self.total_mass = np.array([float(m.body_mass.sum()) for m in models])
        nominal_com = runner.base_model(0).body_ipos[1]
        self.core_com_m = np.array([m.body_ipos[1] - nominal_com for m in models])
        self.n_ctrl = n_ctrl = int(round(task.duration_s / cfg.control_dt_s))
        sub = self.sub = cfg.substeps
        self.dirs = runner.morphology.directions

        # Initial state: legs at home, lowest foot ``lift`` above the ground (plus 5 mm).
        for e in range(bsz):
            r = episodes.rotation[e]
            z = standing_height_m(runner.morphology, cfg, r, 0.0, 0.005 + float(episodes.lift_m[e]))
            backend.qpos[e, :3] = (0.0, 0.0, z)
            backend.qpos[e, 3:7] = mat_to_quat(r)
            backend.qpos[e, 7:7 + n] = 0.0
            backend.qvel[e, :] = 0.0
            backend.qvel[e, :3] = episodes.lin_vel_mps[e]
            backend.qvel[e, 3:6] = r.T @ episodes.ang_vel_rps[e]  # free-joint angular velocity is local
        backend.ctrl[:] = 0.0
        backend.forward()

        # Per-step random draws, from each episode's own stream, made up front.
        draws = draw_step_noise(episodes, cfg, n_ctrl, n)
        self.alpha, self.noise_w, self.noise_q = draws.alpha, draws.ang_vel, draws.joint_pos
        self.noise_qd = draws.joint_vel
        self.delay_steps = draws.delay_substeps
        self.offsets = episodes.joint_offset_m

        nq, nv, ns = models[0].nq, models[0].nv, models[0].nsensordata
        self.out = {k: np.zeros((bsz, sub, d)) for k, d in
                    (("qpos", nq), ("qvel", nv), ("actuator_force", n), ("actuator_velocity", n), ("sensordata", ns))}
        # history[:, 0] is the state before the last period, history[:, 1:] its substeps.
        self.hist_q = np.repeat(backend.qpos[:, None, :], sub + 1, axis=1)
        self.hist_v = np.repeat(backend.qvel[:, None, :], sub + 1, axis=1)
        self.hist_s = np.zeros((bsz, sub + 1, ns))

        self.alive = np.ones(bsz, dtype=bool)
        self.reasons = [""] * bsz
        self.last_warn = backend.warnings()
        self.positions = np.zeros((bsz, n_ctrl + 1, 2))
        self.positions[:, 0] = backend.qpos[:, :2]
        self.vel_xy = np.zeros((bsz, n_ctrl, 2))
        self.speed = np.zeros((bsz, n_ctrl))
        self.touching = np.zeros((bsz, n_ctrl), dtype=bool)
        self.work = np.zeros(bsz)
        self.rewards = np.zeros((bsz, n_ctrl)) if reward else None
        self.reward_weights = task_definition(task.name).reward_weights
        self.reward_terms = {name: np.zeros((bsz, n_ctrl)) for name in TERMS} if reward else None
        self.end_step = np.full(bsz, n_ctrl)
        self.a_prev = np.zeros((bsz, n))
        self.a_filt = np.zeros((bsz, n))
        self.rows = np.arange(bsz)
        self.traj = ({"qpos": np.zeros((bsz, n_ctrl + 1, nq)), "action": np.zeros((bsz, n_ctrl, n)),
                      "ctrl": np.zeros((bsz, n_ctrl, n))} if record else None)
        if record:
            self.traj["qpos"][:, 0] = backend.qpos
            self.traj["qvel0"] = backend.qvel.copy()
        self.sim_steps = 0
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= self.n_ctrl

    def targets_to_actions(self, targets: np.ndarray) -> np.ndarray:
        """(B, n) actions in [-1, 1] whose filtered command reaches ``targets`` (B, n; m) this control
        step: the action filter inverted with this step's coefficient, so that an agent that plans
        targets (the planners) need not know the filter."""
        alpha = self.alpha[:, self.k:self.k + 1]
        a_filt = (targets + self.offsets) / self.cfg.action_scale_m
        return np.clip((a_filt - (1.0 - alpha) * self.a_filt) / alpha, -1.0, 1.0)

    @property
    def commands(self) -> np.ndarray:
        """(B, 2) each episode's commanded velocity, m/s (what the observation's ``command`` holds)."""
        return self.episodes.command_mps

    @property
    def keeps_mujoco_state(self) -> bool:
        """Whether each episode's MuJoCo state can be read (the loop backend keeps one ``MjData`` each)."""
        return hasattr(self.backend, "datas")

    def episode_model(self, e: int):
        """Episode ``e``'s own ``MjModel``: its physics draws and disabled legs (true state)."""
        return self.backend.models[e]

    def targets_sent(self, e: int) -> np.ndarray:
        """A copy of the actuator targets (m) episode ``e`` was driven with over the last period."""
        return np.array(self.backend.ctrl[e], dtype=float)

    def previous_action(self, e: int) -> np.ndarray:
        """A copy of the action episode ``e`` got at the last control step."""
        return self.a_prev[e].copy()

    def filtered_action(self, e: int) -> np.ndarray:
        """A copy of episode ``e``'s filtered action: where the next step's filter starts (true state,
        for an agent that predicts its own closed loop from an episode's state)."""
        return self.a_filt[e].copy()

    def view(self, true_state: bool = False) -> "AgentView":
        """What an agent is handed of this session (:class:`AgentView`)."""
        return AgentView(self, true_state)

    def mujoco_state(self, e: int) -> np.ndarray:
        """A copy of episode ``e``'s full MuJoCo physics state (``mjSTATE_FULLPHYSICS``): the true state
        a planner starts its rollouts from (loop backend, which keeps one ``MjData`` per episode)."""
        if not hasattr(self.backend, "datas"):
            raise UserError("an episode's MuJoCo state needs a session on the loop backend (EpisodeRunner(backend='loop'))")
        return full_physics_state(self.backend.models[e], self.backend.datas[e])

    def observe(self) -> Observation:
        """The observation at the current control step (delayed, noisy, as the policy sees it)."""
        k, sub, n = self.k, self.sub, self.n
        # Delayed by whole substeps into the last period's records.
        pick = sub - self.delay_steps if k > 0 else np.full(self.size, sub)
        q_obs = self.hist_q[self.rows, pick]
        v_obs = self.hist_v[self.rows, pick]
        s_obs = self.hist_s[self.rows, pick]
        rot = quat_to_mat(q_obs[:, 3:7])
        kk = min(k, self.n_ctrl - 1)
        return Observation(
            time_s=k * self.cfg.control_dt_s,
            rotation=rot,
            gravity_body=-rot[:, 2, :],
            lin_vel=v_obs[:, :3],
            ang_vel=np.einsum("bij,bj->bi", rot, v_obs[:, 3:6]) + self.noise_w[:, kk],
            leg_axis=np.einsum("bij,nj->bni", rot, self.dirs),
            leg_pos=q_obs[:, 7:7 + n] + self.offsets + self.noise_q[:, kk],
            leg_vel=v_obs[:, 6:6 + n] + self.noise_qd[:, kk],
            contact=(s_obs[:, :n] > CONTACT_N).astype(float),
            command=self.episodes.command_mps,
            prev_action=self.a_prev,
            leg_dirs=self.dirs,
        )

    def step(self, action: np.ndarray) -> np.ndarray | None:
        """Apply actions (B, n) in [-1, 1] for one control period.

        Stages: filter the action into joint targets, simulate the live episodes for one period,
        retire the ones that diverged, record metrics (and the reward) of the rest, then hold the
        retired ones at their last good state.
        """
        if self.done:
            raise UserError("the episodes are over; start a new session")
        action = self._apply_action(action)
        step_reward = np.zeros(self.size) if self.rewards is not None else None
        ids = np.flatnonzero(self.alive)
        if ids.size:
            rec, failed = self._simulate(ids)
            ok = self._retire_diverged(ids, rec, failed)
            self._record(ids[ok], {key: value[ok] for key, value in rec.items()}, action, step_reward)
        self.a_prev = action
        self._hold_retired()
        self.k += 1
        return step_reward

    def _apply_action(self, action: np.ndarray) -> np.ndarray:
        """Check and clip the actions, run the paper's action filter and set the joint targets."""
        cfg, n, k = self.cfg, self.n, self.k
        action = np.asarray(action, dtype=float)
        if action.shape != (self.size, n):
            raise UserError(f"policy returned actions of shape {action.shape}, expected {(self.size, n)}")
        if not np.isfinite(action).all():
            raise UserError("policy returned non-finite actions (NaN or inf)")
        action = np.clip(action, -1.0, 1.0)
        al = self.alpha[:, k:k + 1]
        self.a_filt = al * action + (1.0 - al) * self.a_filt
        h = cfg.half_stroke_m
        target = np.clip(cfg.action_scale_m * self.a_filt - self.offsets, -h, h)
        self.backend.ctrl[:] = target
        if self.traj is not None:
            self.traj["action"][:, k] = action
            self.traj["ctrl"][:, k] = target
        return action

    def _simulate(self, ids: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """One control period of physics substeps for the episodes ``ids``; their substep records
        (each (len(ids), substeps, dim)) and the positions in ``ids`` whose step failed."""
        sub = self.sub
        rec = {key: arr[: ids.size] for key, arr in self.out.items()}
        failed = self.backend.rollout(sub, ids, rec)
        self.sim_steps += ids.size * sub
        for hist, key in ((self.hist_q, "qpos"), (self.hist_v, "qvel"), (self.hist_s, "sensordata")):
            hist[ids, 0] = hist[ids, sub]
            hist[ids, 1:] = rec[key]
        return rec, failed

    def _retire_diverged(self, ids: np.ndarray, rec: dict[str, np.ndarray], failed: np.ndarray) -> np.ndarray:
        """Retire episodes with a MuJoCo error or warning or a state blow-up; (len(ids),) mask of the rest."""
        warn = self.backend.warnings()
        bad = np.zeros(ids.size, dtype=bool)
        bad[failed] = True
        rose = (warn[ids] > self.last_warn[ids]).any(axis=1)
        self.last_warn = warn
        qp, qv = rec["qpos"], rec["qvel"]
        finite = np.isfinite(qp).all(axis=(1, 2)) & np.isfinite(qv).all(axis=(1, 2))
        runaway = ~finite | (np.abs(np.nan_to_num(qv, nan=np.inf)) > _MAX_SPEED).any(axis=(1, 2))
        runaway |= (np.nan_to_num(qp[:, -1, 2], nan=-np.inf) < -0.5)
        t_s = self.k * self.cfg.control_dt_s
        for pos in np.flatnonzero(bad | rose | runaway):
            e = ids[pos]
            if bad[pos]:
                self.reasons[e] = f"MuJoCo error at t={t_s:.2f} s"
            elif rose[pos]:
                self.reasons[e] = f"MuJoCo warning {_warning_names(np.flatnonzero(warn[e] > 0))} at t={t_s:.2f} s"
            else:
                self.reasons[e] = f"state blow-up (non-finite or > {_MAX_SPEED:g} m/s) at t={t_s:.2f} s"
            self.alive[e] = False
            self.end_step[e] = self.k
        return ~(bad | rose | runaway)

    def _record(self, good: np.ndarray, rec: dict[str, np.ndarray], action: np.ndarray,
                step_reward: np.ndarray | None) -> None:
        """Metric records of the good episodes for this period (and their Table S3 reward)."""
        if not good.size:
            return
        cfg, n, k = self.cfg, self.n, self.k
        rq, rv = rec["qpos"], rec["qvel"]
        self.positions[good, k + 1] = rq[:, -1, :2]
        self.vel_xy[good, k] = rv[:, :, :2].mean(axis=1)
        self.speed[good, k] = np.linalg.norm(rv[:, -1, :3], axis=1)
        self.touching[good, k] = (rec["sensordata"][:, -1, :n] > CONTACT_N).any(axis=1)
        power = rec["actuator_force"] * rec["actuator_velocity"]
        self.work[good] += np.maximum(power, 0.0).sum(axis=(1, 2)) * cfg.timestep_s
        if step_reward is not None:
            terms = reward_terms(rv, rec["actuator_force"], rec["sensordata"], rq, n, self.episodes.command_mps[good],
                                 action[good], self.a_prev[good], cfg, self.total_mass[good])
            step_reward[good] = combine(terms, self.reward_weights)
            self.rewards[good, k] = step_reward[good]
            for name, value in terms.items():
                self.reward_terms[name][good, k] = value
        if self.traj is not None:
            self.traj["qpos"][good, k + 1] = rq[:, -1]

    def _hold_retired(self) -> None:
        """Retired episodes keep their last good state, so displacements stay defined."""
        k = self.k
        for e in np.flatnonzero(~self.alive):
            self.positions[e, k + 1] = self.positions[e, min(k, self.end_step[e])]
            if self.traj is not None:
                self.traj["qpos"][e, k + 1] = self.traj["qpos"][e, min(k, self.end_step[e])]

    def results(self) -> EpisodeResults:
        """Metrics of the episodes so far (call when ``done``)."""
        cfg, task, episodes = self.cfg, self.task, self.episodes
        bsz, n_ctrl = self.size, self.n_ctrl
        positions, alive = self.positions, self.alive
        times = (np.arange(n_ctrl) + 1) * cfg.control_dt_s
        te = np.full(bsz, np.nan)
        rde = np.full(bsz, np.nan)
        succ = np.zeros(bsz, dtype=bool)
        cot = np.full(bsz, np.nan)
        stab = np.full(bsz, np.nan)
        dist = np.zeros(bsz)
        disp = positions[:, -1] - positions[:, 0]
        for e in range(bsz):
            dist[e] = M.path_length(positions[e])
            if not alive[e]:
                continue
            cmd = episodes.command_mps[e]
            if task.metric_at_s is None:
                te[e] = M.tracking_error(self.vel_xy[e], cmd, times, task.metric_start_s)
            else:
                te[e] = M.tracking_error_at(self.vel_xy[e], cmd, times, task.metric_at_s)
            if task.is_locomotion:
                rde[e] = M.relative_distance_error(disp[e], cmd, task.duration_s)
                succ[e] = M.success(disp[e], cmd, task.duration_s, task.success_fraction)
                cot[e] = M.cost_of_transport(self.work[e], self.total_mass[e], dist[e], cfg.gravity_mps2)
            else:
                stab[e], succ[e] = M.stabilization_distance(positions[e, 1:], self.touching[e], self.speed[e],
                                                            cfg.control_dt_s, task.rest_speed_mps, task.rest_hold_s)
        returns = self.rewards.mean(axis=1) if self.rewards is not None else np.full(bsz, np.nan)
        terms = ({name: v.mean(axis=1) for name, v in self.reward_terms.items()} if self.reward_terms is not None
                 else None)
        traj = self.traj
        return EpisodeResults(
            task=task.name, split=episodes.split, seed=episodes.seed, indices=episodes.indices.copy(),
            tracking_error_mps=te, relative_distance_error=rde, success=succ, cot=cot, stabilization_distance_m=stab,
            distance_m=dist, displacement_m=disp, positive_work_j=self.work.copy(), returns=returns,
            diverged=~alive.copy(), reasons=list(self.reasons), steps=n_ctrl, sim_steps=self.sim_steps,
            trajectories=None if traj is None else {**traj, "positions": positions, "vel_xy": self.vel_xy},
            reward_terms=terms, disabled=episodes.disabled.copy(), draw=episodes.draw,
            friction=episodes.friction.copy(), payload_kg=episodes.payload_kg.copy(),
            core_com_m=self.core_com_m.copy(),
        )


def _warning_names(idx) -> str:
    import mujoco

    names = []
    for i in idx:
        try:
            names.append(mujoco.mjtWarning(int(i)).name.removeprefix("mjWARN_"))
        except ValueError:
            names.append(str(int(i)))
    return "/".join(names) or "?"

