"""Per-episode randomisation applied to the simulation (paper, Table S2).

What is drawn per episode lives in the episode batch (:func:`codesign.sim.tasks.sample_episodes`,
from each episode's own seed); this module applies it: :func:`apply_physics_draws` edits one
episode's ``MjModel`` copy (friction, masses and inertias, payload, PD gains, motor strength,
disabled legs), :func:`draw_step_noise` makes the per-control-step draws up front (action-filter
coefficient, observation noise) and the observation delay in substeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codesign.sim.config import RobotConfig
from codesign.sim.robot import mat_to_quat
from codesign.sim.tasks import EpisodeBatch

__all__ = ["StepNoise", "apply_physics_draws", "draw_step_noise"]

_CORE = 1  # body 0 is the world


def apply_physics_draws(m, episodes: EpisodeBatch, e: int) -> None:
    """Apply episode ``e``'s physics draws to its model copy ``m`` (in place; call ``mj_setConst`` after)."""
    n = episodes.n_legs
    core = _CORE
    mu = episodes.friction[e]
    if math.isfinite(mu):
        m.geom_friction[:, 0] = mu
    scale = episodes.link_mass_scale[e]
    core_mass = (m.body_mass[core] + episodes.core_mass_delta_kg[e]) * scale[0]
    inertia = np.diag(m.body_inertia[core] * scale[0])
    com = episodes.core_com_m[e].copy()
    pay = float(episodes.payload_kg[e])
    if pay > 0:
        p_off = episodes.payload_offset_m[e]
        total = core_mass + pay
        new_com = (core_mass * com + pay * p_off) / total
        inertia = inertia + point_inertia(core_mass, com - new_com) + point_inertia(pay, p_off - new_com)
        com, core_mass = new_com, total
    evals, evecs = np.linalg.eigh(inertia)
    if np.linalg.det(evecs) < 0:
        evecs[:, 0] = -evecs[:, 0]
    m.body_mass[core] = core_mass
    m.body_ipos[core] = com
    m.body_inertia[core] = evals
    m.body_iquat[core] = mat_to_quat(evecs)
    m.body_mass[2:2 + n] *= scale[1:]
    m.body_inertia[2:2 + n] *= scale[1:, None]
    pd = episodes.pd_scale[e]
    m.actuator_gainprm[:, 4] *= pd  # kp of the dcmotor's on-board controller
    m.actuator_gainprm[:, 6] *= pd  # kd
    strength = episodes.motor_strength[e]
    m.actuator_forcerange[:] *= strength[:, None]
    m.actuator_gainprm[:, 0] /= strength  # R: keeps the speed envelope proportional
    m.actuator_forcerange[episodes.disabled[e]] = 0.0


def point_inertia(mass: float, r: np.ndarray) -> np.ndarray:
    """(3, 3) inertia of a point ``mass`` (kg) at ``r`` (m) about the origin."""
    r = np.asarray(r, dtype=float)
    return mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))


@dataclass(frozen=True)
class StepNoise:
    """Per-control-step draws of B episodes of ``n_ctrl`` steps and ``n`` legs.

    Attributes:
      alpha: (B, n_ctrl) action-filter coefficients.
      ang_vel: (B, n_ctrl, 3) angular-velocity noise, rad/s.
      joint_pos: (B, n_ctrl, n) joint-position noise, m.
      joint_vel: (B, n_ctrl, n) joint-velocity noise, m/s.
      delay_substeps: (B,) observation delay in whole physics substeps.
    """

    alpha: np.ndarray
    ang_vel: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    delay_substeps: np.ndarray


def draw_step_noise(episodes: EpisodeBatch, cfg: RobotConfig, n_ctrl: int, n: int) -> StepNoise:
    """The per-step draws of every episode, from its own noise seed (the same whatever the batch)."""
    task = episodes.task
    bsz, sub, dt = episodes.size, cfg.substeps, cfg.timestep_s
    dr = task.randomization
    alpha = np.empty((bsz, n_ctrl))
    noise_w = np.zeros((bsz, n_ctrl, 3))
    noise_q = np.zeros((bsz, n_ctrl, n))
    noise_qd = np.zeros((bsz, n_ctrl, n))
    lo_a, hi_a = cfg.filter_alpha
    for e, noise_seed in enumerate(episodes.noise_seeds):
        rng = np.random.default_rng(int(noise_seed))
        alpha[e] = rng.uniform(lo_a, hi_a, n_ctrl)
        if dr.enabled:
            noise_w[e] = rng.uniform(-dr.ang_vel_noise_rps, dr.ang_vel_noise_rps, (n_ctrl, 3))
            noise_q[e] = rng.uniform(-dr.joint_pos_noise_m, dr.joint_pos_noise_m, (n_ctrl, n))
            noise_qd[e] = rng.uniform(-dr.joint_vel_noise_mps, dr.joint_vel_noise_mps, (n_ctrl, n))
    delay = np.clip(np.rint(episodes.obs_delay_s / dt).astype(int), 0, sub)
    return StepNoise(alpha, noise_w, noise_q, noise_qd, delay)
