"""Dynamic isotropy of one morphology or of a batch (paper, Materials and Methods).

``eta = min_u a_max(u) / max_u a_max(u)`` with ``a_max(u) = sum_i |u . A_i| tau_i_max``:

- ``method="sampled"``: over K deterministic near-uniform directions (default K = 2048), as
  the paper computes it; always ``>= eta_exact`` because sampling misses the extremes.
- ``method="exact"``: over the whole sphere, from the zonotope's facets and vertices.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from codesign.errors import UserError
from codesign.isotropy.actuation import ActuationModel
from codesign.isotropy.zonotope import exact_extrema, sampled_extrema, sphere_directions
from codesign.morphology import Morphology

__all__ = [
    "DEFAULT_DIRECTIONS",
    "METHODS",
    "IsotropyResult",
    "a_max",
    "direction_lattice",
    "isotropy",
    "dynamic_isotropy",
    "dynamic_isotropy_batch",
    "as_model",
]

#: The paper samples 2,048 directions for every isotropy score and acceleration cloud.
DEFAULT_DIRECTIONS = 2048
METHODS = ("sampled", "exact")


@functools.lru_cache(maxsize=16)
def _directions_cached(k: int) -> np.ndarray:
    u = sphere_directions(k)
    u.setflags(write=False)
    return u


def direction_lattice(n_directions: int = DEFAULT_DIRECTIONS) -> np.ndarray:
    """The (K, 3) read-only direction lattice used for sampled isotropy (see ``sphere_directions``)."""
    k = _check_k(n_directions)
    return _directions_cached(k)


def _check_k(n_directions) -> int:
    if isinstance(n_directions, bool) or not isinstance(n_directions, (int, np.integer)) or n_directions < 2:
        raise UserError(f"n_directions must be an integer >= 2, got {n_directions!r}")
    return int(n_directions)


def as_model(robot: Morphology | ActuationModel, kind: str = "bilateral", mass_kg: float = 1.0) -> ActuationModel:
    if isinstance(robot, ActuationModel):
        return robot
    if isinstance(robot, Morphology):
        return ActuationModel.from_morphology(robot, mass_kg=mass_kg, kind=kind)
    raise UserError(f"expected a Morphology or an ActuationModel, got {type(robot).__name__}")


def a_max(robot: Morphology | ActuationModel, u: np.ndarray, kind: str = "bilateral", mass_kg: float = 1.0) -> np.ndarray:
    """Maximum CoM acceleration along unit direction(s) ``u`` (..., 3), shape (...).

    For a morphology the unit is m/s^2 for a robot of ``mass_kg`` (default 1 kg, i.e. N/kg).
    """
    return as_model(robot, kind, mass_kg).support(u)


@dataclass(frozen=True, eq=False)  # numpy fields: a generated __eq__ would raise on ``==``
class IsotropyResult:
    """Extremes of the support function and their ratio.

    Attributes:
      eta: a_min / a_max in [0, 1].
      a_min, a_max: smallest and largest maximum acceleration over directions (model units).
      u_min, u_max: (3,) directions where they occur.
      method: ``"sampled"`` or ``"exact"``; n_directions: K for sampled, ``None`` for exact.
    """

    eta: float
    a_min: float
    a_max: float
    u_min: np.ndarray
    u_max: np.ndarray
    method: str
    n_directions: int | None


def isotropy(robot: Morphology | ActuationModel, method: str = "sampled", n_directions: int = DEFAULT_DIRECTIONS,
             kind: str = "bilateral", mass_kg: float = 1.0) -> IsotropyResult:
    """Dynamic isotropy with the extremes and where they are."""
    model = as_model(robot, kind, mass_kg)
    c0, g = model.zonotope()
    if method == "exact":
        lo, hi, ulo, uhi = exact_extrema(c0[None], g[None], return_directions=True)
        return IsotropyResult(_ratio(lo[0], hi[0]), float(lo[0]), float(hi[0]), ulo[0], uhi[0], "exact", None)
    if method == "sampled":
        u = direction_lattice(n_directions)
        lo, hi, klo, khi = sampled_extrema(c0[None], g[None], u)
        return IsotropyResult(_ratio(max(lo[0], 0.0), hi[0]), float(max(lo[0], 0.0)), float(hi[0]),
                              u[klo[0]].copy(), u[khi[0]].copy(), "sampled", int(n_directions))
    raise UserError(f"unknown isotropy method {method!r}; expected one of {', '.join(METHODS)}")


def _ratio(lo: float, hi: float) -> float:
    return float(lo / hi) if hi > 0 else 0.0


def dynamic_isotropy(robot: Morphology | ActuationModel, method: str = "sampled", n_directions: int = DEFAULT_DIRECTIONS,
                     kind: str = "bilateral") -> float:
    """eta of one morphology (see :func:`isotropy` for the extremes)."""
    return isotropy(robot, method, n_directions, kind).eta


def dynamic_isotropy_batch(directions: np.ndarray, method: str = "sampled", n_directions: int = DEFAULT_DIRECTIONS,
                           force_limits: np.ndarray | float | None = None, kind: str = "bilateral") -> np.ndarray:
    """eta for a batch of radial-leg robots.

    Args:
      directions: (B, n, 3) leg axes (normalised here; need not be unit).
      method: ``"sampled"`` (the paper's K-direction definition) or ``"exact"``.
      n_directions: K for the sampled method; ignored by the exact one.
      force_limits: (B, n), (n,), a scalar in newtons, or ``None`` for 375 N. A zero limit
        removes a leg, so robots with different leg counts can share one padded batch (the
        direction of a removed leg may then be anything finite, zeros included).
      kind: ``"bilateral"``, ``"cable"`` or ``"rotor"`` (see :mod:`codesign.isotropy.actuation`).

    Returns:
      (B,) float64 isotropy in [0, 1]. Mass does not enter: eta is scale invariant.
    """
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim != 3 or d.shape[2] != 3:
        raise UserError(f"directions must have shape (B, n, 3), got {d.shape}")
    bsz, n, _ = d.shape
    if force_limits is None:
        f = np.full((bsz, n), 375.0)
    else:
        try:
            f = np.asarray(force_limits, dtype=np.float64)
        except (TypeError, ValueError):
            raise UserError(f"force_limits must be numbers, got {force_limits!r:.80}") from None
        # Only (B, n), (n,) and scalars: a (B,) vector would silently broadcast wrongly when B == n.
        if f.ndim > 2 or (f.ndim >= 1 and f.shape[-1] != n) or (f.ndim == 2 and f.shape[0] != bsz):
            raise UserError(f"force_limits must have shape {(bsz, n)}, ({n},) or be a scalar, got shape {f.shape}")
        f = np.broadcast_to(f, (bsz, n))
    if not (np.isfinite(d).all() and np.isfinite(f).all()):
        raise UserError("directions and force_limits must be finite")
    if np.any(f < 0):
        raise UserError("force_limits must be >= 0 (0 removes a leg)")
    norms = np.linalg.norm(d, axis=2)
    live = f > 0
    if np.any(live & (norms == 0)):
        b, i = map(int, np.argwhere(live & (norms == 0))[0])
        raise UserError(f"directions[{b}, {i}] is zero but its force limit is not")
    unit = np.divide(d, norms[..., None], out=np.zeros_like(d), where=norms[..., None] > 0)
    if kind not in ("bilateral", "cable", "rotor"):
        raise UserError(f"unknown actuator kind {kind!r}; expected bilateral, cable or rotor")
    if kind == "rotor":
        half = f / 2.0
        gens = unit * half[..., None]
        centres = np.einsum("bnc,bn->bc", unit, half)
    else:
        gens = unit * f[..., None]
        centres = np.zeros((bsz, 3))
    if method == "exact":
        lo, hi = exact_extrema(centres, gens)
    elif method == "sampled":
        lo, hi, _, _ = sampled_extrema(centres, gens, direction_lattice(n_directions))
        lo = np.maximum(lo, 0.0)
    else:
        raise UserError(f"unknown isotropy method {method!r}; expected one of {', '.join(METHODS)}")
    return np.divide(lo, hi, out=np.zeros(bsz), where=hi > 0)
