"""Hand-written controllers: references for tests and benchmarks, not trained policies."""

from __future__ import annotations

import numpy as np

__all__ = ["roll_toward_command", "passive"]


def roll_toward_command(obs, extend_below: float = -0.3, behind: float = 0.1) -> np.ndarray:
    """Extend the legs that point down and back (against the command), retract the others.

    Pushing off the ground behind the centre of mass tips the sphere forward: the simplest
    rolling gait, with no tuning for speed.
    """
    cmd = obs.command
    speed = np.linalg.norm(cmd, axis=1, keepdims=True)
    c = np.divide(cmd, speed, out=np.zeros_like(cmd), where=speed > 0)
    back = np.einsum("bnk,bk->bn", obs.leg_axis[..., :2], c)
    down = obs.leg_axis[..., 2]
    return np.where((down < extend_below) & (back < behind) & (speed > 0), 1.0, -1.0)


def passive(obs) -> np.ndarray:
    """Legs held at home: the passive robot."""
    return np.zeros(obs.leg_pos.shape)
