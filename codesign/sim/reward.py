"""The paper's Table S3 reward, term by term (numpy only).

Each control period gives every episode one value per term (:data:`TERMS`); a task's weights
(:attr:`codesign.sim.tasks.TaskDefinition.reward_weights`, by default :data:`REWARD_WEIGHTS`)
combine them into the step reward, and a session keeps every term's per-episode mean too, so a
reward can be read one term at a time. ``phi`` terms are ``exp(w * sum psi^2)`` (the paper's
kernel), so they lie in (0, 1]; the others are plain sums of squares.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["TERMS", "REWARD_WEIGHTS", "reward_terms", "combine", "CONTACT_N"]

#: Paper, Table S3: weights of the reward terms.
REWARD_WEIGHTS: Mapping[str, float] = {
    "lin_vel": 1.0, "joint_vel": 0.1, "joint_torque": 0.4, "joint_limit": -1.0, "action_rate": 0.2,
    "action": 0.2, "foot_impact": -0.01, "foot_slip": -0.01,
}
TERMS = tuple(REWARD_WEIGHTS)
#: Touch-sensor reading (N) above which a foot counts as in contact.
CONTACT_N = 1.0


def _phi(sq_sum: np.ndarray, w: float) -> np.ndarray:
    return np.exp(w * sq_sum)


def reward_terms(qvel, force, sensors, qpos, n: int, command, action, a_prev, cfg, mass) -> dict[str, np.ndarray]:
    """Every Table S3 term for one control period, each (B,).

    Args:
      qvel, force, sensors, qpos: (B, substeps, dim) records of the period.
      n: legs. command: (B, 2) m/s. action, a_prev: (B, n) this and the previous action.
      cfg: the :class:`~codesign.sim.config.RobotConfig`. mass: (B,) total mass, kg.
    """
    v = qvel[:, :, :3].mean(axis=1)
    err = np.column_stack([v[:, 0] - command[:, 0], v[:, 1] - command[:, 1], v[:, 2]])
    qd = qvel[:, -1, 6:6 + n]
    x = force[:, -1] / cfg.force_limit_n
    q = qpos[:, -1, 7:7 + n]
    h = cfg.half_stroke_m
    rate = (action - a_prev) / cfg.control_dt_s
    weight = mass * cfg.gravity_mps2
    touch = sensors[:, -1, :n]
    foot_v = sensors[:, -1, n:4 * n].reshape(-1, n, 3)
    return {
        "lin_vel": _phi(err[:, 0] ** 2 + err[:, 1] ** 2 + 0.1 * err[:, 2] ** 2, -5.0),
        "joint_vel": _phi((qd**2).sum(axis=1), -0.2),
        "joint_torque": _phi(((x - np.clip(x, -0.3, 0.3)) ** 2).sum(axis=1), -0.1),
        "joint_limit": ((q - np.clip(q, -h, h)) ** 2).sum(axis=1),
        "action_rate": _phi((rate**2).sum(axis=1), -2e-4),
        "action": _phi(((action - np.clip(action, -0.5, 0.5)) ** 2).sum(axis=1), -0.2),
        "foot_impact": (np.clip(touch / weight[:, None] - 1.0, 0.0, 2.0) ** 2).sum(axis=1),
        "foot_slip": ((np.linalg.norm(foot_v, axis=2) * (touch > CONTACT_N)) ** 2).sum(axis=1),
    }


def combine(terms: Mapping[str, np.ndarray], weights: Mapping[str, float]) -> np.ndarray:
    """(B,) the weighted sum of ``terms``, in :data:`TERMS` order (terms without a weight count 0)."""
    total = None
    for name in TERMS:
        if name in weights:
            part = weights[name] * terms[name]
            total = part if total is None else total + part
    return total if total is not None else np.zeros_like(next(iter(terms.values())))
