"""A policy for any leg count: one small network shared by all legs.

The robot is symmetric, so every leg runs the same network on its own features, expressed in
the *command frame* ``(e1, e2, e3)``: ``e1`` the commanded heading (or the current horizontal
velocity when the command is zero), ``e3`` up, ``e2 = e3 x e1``. Gravity is ``-e3`` in this
frame, so the projected gravity carries no information a leg does not already have through
its own axis. A leg's input (:func:`leg_features`, 58 values) is

- its axis in the command frame through the real spherical harmonics of degree 0 to 2 (9),
  each multiplied by one of 6 global modulators: 1, command speed / 0.8 m/s, forward speed
  error and lateral velocity (/ 0.8 m/s), rolling rate about e2 and spin about e3 (/ 3 rad/s);
- its own state (4): extension / 0.105 m, velocity (m/s), contact (0/1), previous action.

The products let a linear map place "push here" anywhere on the sphere and scale it with the
speed error; pooled features over legs (the mean axis of the legs in contact, say) are not in
this feature version. The network (``hidden`` tanh layers; the default is linear) outputs
``tanh(.)``, the leg's action in [-1, 1] (target extension = 0.105 m x filtered action).
Parameters are a flat float vector; many parameter vectors (a CMA-ES population) evaluate
together on one batch of observations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codesign.errors import UserError

__all__ = ["SharedLegPolicy", "leg_features", "N_HARMONICS", "N_MODULATORS", "N_OWN"]

_SPEED_SCALE = 0.8
_ANG_SCALE = 3.0
_EXT_SCALE = 0.105


def _command_frame(command: np.ndarray, lin_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 3) unit e1 and e2 of the command frame."""
    b = command.shape[0]
    c = np.zeros((b, 3))
    c[:, :2] = command
    speed = np.linalg.norm(c, axis=1)
    fallback = np.zeros((b, 3))
    fallback[:, :2] = lin_vel[:, :2]
    fb_speed = np.linalg.norm(fallback, axis=1)
    e1 = np.where(speed[:, None] > 1e-6, c, np.where(fb_speed[:, None] > 1e-6, fallback, np.array([1.0, 0.0, 0.0])))
    e1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.stack([-e1[:, 1], e1[:, 0], np.zeros(b)], axis=1)
    return e1, e2


def _harmonics(a1: np.ndarray, a2: np.ndarray, a3: np.ndarray) -> list[np.ndarray]:
    """Real spherical harmonics of degree 0-2 (unnormalised) of a unit leg axis."""
    return [np.ones_like(a1), a1, a2, a3, a1 * a2, a1 * a3, a2 * a3, a1 * a1 - a2 * a2, 3.0 * a3 * a3 - 1.0]


N_HARMONICS = 9
N_MODULATORS = 6
N_OWN = 4


def leg_features(obs) -> np.ndarray:
    """(B, n, F) network inputs from an :class:`~codesign.sim.runner.Observation`.

    ``F = N_HARMONICS * N_MODULATORS + N_OWN``: the leg axis in the command frame enters through
    its degree-0..2 spherical harmonics, each multiplied by a global modulator (1, command speed,
    forward speed error, lateral velocity, rolling rate about e2, spin about e3), so that even a
    linear map can place "push here" anywhere on the sphere and scale it with the speed error;
    then the leg's own state (extension, velocity, contact, previous action).
    """
    e1, e2 = _command_frame(obs.command, obs.lin_vel)
    axis = obs.leg_axis
    a1 = np.einsum("bni,bi->bn", axis, e1)
    a2 = np.einsum("bni,bi->bn", axis, e2)
    a3 = axis[..., 2]
    speed = np.linalg.norm(obs.command, axis=1)
    v = obs.lin_vel
    w = obs.ang_vel
    mods = [
        np.ones_like(speed),
        speed / _SPEED_SCALE,
        (np.einsum("bi,bi->b", v, e1) - speed) / _SPEED_SCALE,
        np.einsum("bi,bi->b", v, e2) / _SPEED_SCALE,
        np.einsum("bi,bi->b", w, e2) / _ANG_SCALE,
        w[:, 2] / _ANG_SCALE,
    ]
    harm = _harmonics(a1, a2, a3)
    cols = [h * m[:, None] for m in mods for h in harm]
    cols += [obs.leg_pos / _EXT_SCALE, obs.leg_vel, obs.contact, obs.prev_action]
    return np.stack(cols, axis=-1)


@dataclass(frozen=True)
class SharedLegPolicy:
    """Architecture of the shared per-leg network (parameters are kept outside).

    Args:
      hidden: sizes of the tanh hidden layers; ``()`` is a linear policy.
    """

    hidden: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise UserError(f"hidden layer sizes must be positive integers, got {self.hidden!r}")

    @property
    def n_inputs(self) -> int:
        return N_HARMONICS * N_MODULATORS + N_OWN

    def shapes(self) -> list[tuple[int, int]]:
        sizes = [self.n_inputs, *self.hidden, 1]
        return [(a, b) for a, b in zip(sizes[:-1], sizes[1:])]

    @property
    def n_params(self) -> int:
        return sum(a * b + b for a, b in self.shapes())

    def init_params(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """Glorot-like random parameters with zero biases."""
        parts = []
        for a, b in self.shapes():
            parts.append(rng.standard_normal(a * b) * scale / math.sqrt(a))
            parts.append(np.zeros(b))
        return np.concatenate(parts)

    def _unpack(self, params: np.ndarray):
        """(K, P) -> list of (W (K, a, b), bias (K, b))."""
        k = params.shape[0]
        out, off = [], 0
        for a, b in self.shapes():
            w = params[:, off:off + a * b].reshape(k, a, b)
            off += a * b
            bias = params[:, off:off + b]
            off += b
            out.append((w, bias))
        return out

    def act(self, params: np.ndarray, features: np.ndarray) -> np.ndarray:
        """Actions for K parameter vectors.

        Args:
          params: (P,) one policy, or (K, P) a population.
          features: (B, n, F) for one policy, or (K, E, n, F) with E episodes per policy.

        Returns:
          (B, n) or (K, E, n) actions in [-1, 1].
        """
        params = np.asarray(params, dtype=float)
        single = params.ndim == 1
        if single:
            params = params[None]
            features = features[None]
        if params.shape[1] != self.n_params:
            raise UserError(f"policy expects {self.n_params} parameters, got {params.shape[1]}")
        if features.ndim != 4 or features.shape[0] != params.shape[0] or features.shape[-1] != self.n_inputs:
            raise UserError(f"features must have shape (K, E, n, {self.n_inputs}) for K = {params.shape[0]} policies, "
                            f"got {features.shape}")
        x = features
        layers = self._unpack(params)
        for depth, (w, b) in enumerate(layers):
            x = np.einsum("kenf,kfh->kenh", x, w) + b[:, None, None, :]
            if depth < len(layers) - 1:
                x = np.tanh(x)
        out = np.tanh(x[..., 0])
        return out[0] if single else out
