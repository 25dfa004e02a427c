"""A policy for any leg count: one small network shared by all legs.

The robot is symmetric, so every leg runs the same network on its own features, expressed in
the *command frame* ``(e1, e2, e3)``: ``e1`` the commanded heading (or the estimated horizontal
velocity when the command is zero), ``e3`` up, ``e2 = e3 x e1``. Gravity is ``-e3`` in this
frame, so the projected gravity carries no information a leg does not already have through
its own axis. A leg's input (:class:`FeatureMap`, 59 values) is

- its axis in the command frame through the real spherical harmonics of degree 0 to 2 (9),
  each multiplied by one of 6 global modulators: 1, command speed / 0.8 m/s, forward speed
  error and lateral velocity (/ 0.8 m/s), rolling acceleration about e2 and spin about e3;
- its own state (5): extension / 0.105 m, velocity (m/s), load (see below), previous action,
  and how isolated the leg is on the body (a constant of the morphology).

What the network may read is the *observation mode*:

- ``"proprio"`` (default): what the paper's actor sees ("Observations", Table S1): base angular
  velocity, base rotation, joint positions and velocities, previous action, the command, with
  the episode's noise and delay and a three-frame history. The base linear velocity is not
  observed: it is estimated from the rolling kinematics ``v = r (w x e3)`` (``r`` the rolling
  radius, ``ROLL_RADIUS_M``) on the three-frame mean of the angular velocity, and the rolling
  acceleration is the difference over that history. Foot contact is not observed either; a
  leg's load is the gap between its commanded and measured extension, which its encoder and
  previous action give.
- ``"privileged"``: the true base linear velocity and the foot-contact sensors replace those
  estimates (the paper's critic states); results name the mode and a study never mixes them.

The network (``hidden`` tanh layers; the default is linear) outputs ``tanh(.)``, the leg's
action in [-1, 1] (target extension = 0.105 m x filtered action). An optional nonlinear
*branch* (``branch`` tanh units) reads 13 raw inputs (:data:`BRANCH_INPUTS`: the leg axis in the
command frame, the five non-constant modulators, the five own-state inputs) and adds
``v . tanh(U x + c)`` to the network's output before its tanh, so that a leg's push can depend on
products of its geometry, its load and the body's motion that the harmonic features do not
span. With ``v = 0`` the branch is silent: a linear prior extended by a branch acts exactly as the
prior. Parameters are a flat float vector (the network's, then the branch's ``U``, ``c``, ``v``);
many parameter vectors (a CMA-ES population) evaluate together on one batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codesign.errors import UserError

__all__ = ["SharedLegPolicy", "FeatureMap", "leg_features", "leg_isolation", "OBSERVATIONS", "N_HARMONICS", "BRANCH_INPUTS",
           "N_MODULATORS", "N_OWN", "HISTORY_FRAMES", "ROLL_RADIUS_M"]

_SPEED_SCALE = 0.8
_ANG_SCALE = 3.0
_EXT_SCALE = 0.105
#: Distance from the core centre to the ground contact when rolling on a foot at mid-stroke:
#: foot centre 0.52 m plus foot radius 0.06 m (``RobotConfig``). A rolling body rests on several
#: tilted feet, so its core rides lower and this estimate reads about 30% fast (true / estimated
#: speed 0.73-0.77 under the prior on three symmetric bodies, ``experiments/speed_estimate.py``).
#: It stays: the prior's weights were fitted with it.
ROLL_RADIUS_M = 0.58
#: Observation frames the proprioceptive actor sees (the paper stacks three).
HISTORY_FRAMES = 3
OBSERVATIONS = ("proprio", "privileged")


def _command_frame(command: np.ndarray, lin_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 3) unit e1 and e2 of the command frame (``lin_vel`` is the fallback heading)."""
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
N_OWN = 5
#: Feature columns the branch reads: the harmonics a1, a2, a3 on the constant modulator, the
#: constant harmonic on the five other modulators, and the own-state inputs.
BRANCH_INPUTS = (1, 2, 3, *(m * N_HARMONICS for m in range(1, N_MODULATORS)),
                 *range(N_MODULATORS * N_HARMONICS, N_MODULATORS * N_HARMONICS + N_OWN))


def leg_isolation(directions: np.ndarray) -> np.ndarray:
    """(n,) how isolated each leg is: its nearest-neighbour angle over the body's mean, minus 1.

    Zero for every leg of a uniform layout; positive for a leg with a gap around it (it has to
    push for its missing neighbours), negative inside a cluster.
    """
    d = np.asarray(directions, dtype=float)
    cos = np.clip(d @ d.T, -1.0, 1.0)
    np.fill_diagonal(cos, -1.0)
    nearest = np.arccos(cos.max(axis=1))
    return nearest / nearest.mean() - 1.0


class FeatureMap:
    """Network inputs, step by step, for one batch of episodes (it keeps the observation history).

    Call it once per control step in order; an observation at ``time_s == 0`` starts a new
    history. ``features(obs)`` returns (B, n, F) with ``F = N_HARMONICS * N_MODULATORS + N_OWN``.
    """

    def __init__(self, observation: str = "proprio") -> None:
        if observation not in OBSERVATIONS:
            raise UserError(f"unknown observation mode {observation!r}; expected one of {', '.join(OBSERVATIONS)}")
        self.observation = observation
        self._ang_vel: list[np.ndarray] = []
        self._isolation: tuple[np.ndarray, np.ndarray] | None = None

    def _leg_isolation(self, dirs: np.ndarray) -> np.ndarray:
        if self._isolation is None or self._isolation[0].shape != dirs.shape or not np.array_equal(self._isolation[0], dirs):
            self._isolation = (np.array(dirs, copy=True), leg_isolation(dirs))
        return self._isolation[1]

    def __call__(self, obs) -> np.ndarray:
        if obs.time_s == 0.0 or (self._ang_vel and self._ang_vel[-1].shape != obs.ang_vel.shape):
            self._ang_vel.clear()
        self._ang_vel.append(np.array(obs.ang_vel, dtype=float))
        del self._ang_vel[:-HISTORY_FRAMES]
        w_now = self._ang_vel[-1]
        w_old = self._ang_vel[0]
        if self.observation == "proprio":
            w_mean = np.mean(self._ang_vel, axis=0)
            # Rolling without slip on a sphere of radius r: v = w x (r e3).
            vel = ROLL_RADIUS_M * np.stack([w_mean[:, 1], -w_mean[:, 0], np.zeros(len(w_mean))], axis=1)
            load = np.clip(obs.prev_action - obs.leg_pos / _EXT_SCALE, -2.0, 2.0)
        else:
            w_mean = w_now
            vel = obs.lin_vel
            load = obs.contact
        e1, e2 = _command_frame(obs.command, vel)
        axis = obs.leg_axis
        a1 = np.einsum("bni,bi->bn", axis, e1)
        a2 = np.einsum("bni,bi->bn", axis, e2)
        a3 = axis[..., 2]
        speed = np.linalg.norm(obs.command, axis=1)
        steps = max(1, len(self._ang_vel) - 1)
        roll_acc = np.einsum("bi,bi->b", w_now - w_old, e2) / steps
        mods = [
            np.ones_like(speed),
            speed / _SPEED_SCALE,
            (np.einsum("bi,bi->b", vel, e1) - speed) / _SPEED_SCALE,
            np.einsum("bi,bi->b", vel, e2) / _SPEED_SCALE,
            roll_acc / _ANG_SCALE if self.observation == "proprio" else np.einsum("bi,bi->b", w_mean, e2) / _ANG_SCALE,
            w_mean[:, 2] / _ANG_SCALE,
        ]
        harm = _harmonics(a1, a2, a3)
        iso = np.broadcast_to(self._leg_isolation(obs.leg_dirs), obs.leg_pos.shape)
        cols = [h * m[:, None] for m in mods for h in harm]
        cols += [obs.leg_pos / _EXT_SCALE, obs.leg_vel, load, obs.prev_action, iso]
        return np.stack(cols, axis=-1)


def leg_features(obs, observation: str = "proprio") -> np.ndarray:
    """(B, n, F) network inputs of a single observation (no history: the first frame of an episode).

    Policies stepping through episodes use :class:`FeatureMap`, which keeps the history.
    """
    return FeatureMap(observation)(obs)


@dataclass(frozen=True)
class SharedLegPolicy:
    """Architecture of the shared per-leg network (parameters are kept outside).

    Args:
      hidden: sizes of the tanh hidden layers; ``()`` is a linear policy.
      branch: tanh units of the nonlinear branch (module docs); 0: none.
    """

    hidden: tuple[int, ...] = ()
    branch: int = 0

    def __post_init__(self) -> None:
        if not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in self.hidden):
            raise UserError(f"hidden layer sizes must be positive integers, got {self.hidden!r}")
        if isinstance(self.branch, bool) or not isinstance(self.branch, int) or self.branch < 0:
            raise UserError(f"branch must be an integer >= 0 (tanh units), got {self.branch!r}")

    @property
    def n_network_params(self) -> int:
        """Parameters of the network without the branch (they come first)."""
        return sum(a * b + b for a, b in self.shapes())

    @property
    def n_inputs(self) -> int:
        return N_HARMONICS * N_MODULATORS + N_OWN

    def shapes(self) -> list[tuple[int, int]]:
        sizes = [self.n_inputs, *self.hidden, 1]
        return [(a, b) for a, b in zip(sizes[:-1], sizes[1:])]

    @property
    def n_params(self) -> int:
        return self.n_network_params + self.branch * (len(BRANCH_INPUTS) + 2)

    def init_params(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """Glorot-like random parameters with zero biases (and a silent branch, see :meth:`init_branch`)."""
        parts = []
        for a, b in self.shapes():
            parts.append(rng.standard_normal(a * b) * scale / math.sqrt(a))
            parts.append(np.zeros(b))
        return np.concatenate([*parts, self.init_branch(rng)])

    def init_branch(self, rng: np.random.Generator) -> np.ndarray:
        """Branch parameters ``U, c, v``: random input weights (unit-variance inputs give hidden
        units in their nonlinear range), zero biases and ``v = 0``, so the branch starts silent."""
        r, h = len(BRANCH_INPUTS), self.branch
        return np.concatenate([rng.standard_normal(r * h) * 1.5 / math.sqrt(r), np.zeros(h), np.zeros(h)])

    def with_branch(self, network_params: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(P,) this architecture's parameters from the network's alone (a branchless policy, such as
        the packaged prior): the same actions, plus a silent branch for training to use."""
        network_params = np.asarray(network_params, dtype=float)
        if network_params.shape != (self.n_network_params,):
            raise UserError(f"a network of hidden={self.hidden} has {self.n_network_params} parameters, "
                            f"got shape {network_params.shape}")
        return np.concatenate([network_params, self.init_branch(rng)])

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
        pre = x[..., 0]
        if self.branch:
            r, h, off = len(BRANCH_INPUTS), self.branch, self.n_network_params
            u = params[:, off:off + r * h].reshape(-1, r, h)
            c = params[:, off + r * h:off + r * h + h]
            v = params[:, off + r * h + h:]
            hid = np.tanh(np.einsum("kenr,krh->kenh", features[..., BRANCH_INPUTS], u) + c[:, None, None, :])
            pre = pre + np.einsum("kenh,kh->ken", hid, v)
        out = np.tanh(pre)
        return out[0] if single else out
