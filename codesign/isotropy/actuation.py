"""Actuation models: how each actuator can push the centre of mass.

Every model reduces to ``a_c = A tau`` with per-actuator bounds ``lo_i <= tau_i <= hi_i``
(Materials and Methods, eq. for A = J_c M^-1). For a radial-leg robot column i of A is
``d_i / m``. The attainable set ``{A tau}`` is a zonotope: a centre
``c0 = sum_i (lo_i + hi_i) / 2 A_i`` plus the segments ``[-g_i, g_i]`` with
``g_i = (hi_i - lo_i) / 2 A_i``. Everything in :mod:`codesign.isotropy` works on that form.

Kinds of actuator (Supplementary Methods):

- ``"bilateral"``: legs and tensegrity rods, ``tau in [-f, f]``; contribution ``|c_i| f``.
- ``"cable"``: unilateral cables ``[0, f]`` with optimal grounding: choosing the grounded end
  per direction makes them contribute ``|c_i| f`` exactly like rods, so they are modelled as
  bilateral (an upper bound, as the supplement says).
- ``"rotor"``: unilateral thrusters ``[0, f]``, contribution ``max(0, c_i) f``; a quadrotor
  gets zero acceleration downwards (the supplement's ``|c_i|`` cannot give that).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codesign.errors import UserError
from codesign.morphology import Morphology

__all__ = ["ActuationModel", "KINDS"]

KINDS = ("bilateral", "cable", "rotor")


@dataclass(frozen=True, eq=False)
class ActuationModel:
    """A general linear actuation map with box bounds.

    Attributes:
      A: (3, n) CoM acceleration per unit actuator effort (1/kg for forces in N).
      lower, upper: (n,) effort bounds, ``lower <= upper``.
    """

    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        a = np.array(self.A, dtype=np.float64)
        lo = np.array(self.lower, dtype=np.float64).reshape(-1)
        hi = np.array(self.upper, dtype=np.float64).reshape(-1)
        if a.ndim != 2 or a.shape[0] != 3:
            raise UserError(f"A must have shape (3, n), got {a.shape}")
        n = a.shape[1]
        if lo.shape != (n,) or hi.shape != (n,):
            raise UserError(f"lower and upper must have shape ({n},), got {lo.shape} and {hi.shape}")
        if not (np.isfinite(a).all() and np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise UserError("A, lower and upper must be finite")
        if np.any(lo > hi):
            i = int(np.flatnonzero(lo > hi)[0])
            raise UserError(f"actuator {i}: lower bound {lo[i]} exceeds upper bound {hi[i]}")
        for name, value in (("A", a), ("lower", lo), ("upper", hi)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_morphology(cls, morphology: Morphology, mass_kg: float = 1.0, kind: str = "bilateral") -> "ActuationModel":
        """Radial legs (or rods, cables, rotors) along ``morphology.directions``.

        ``mass_kg`` is the robot's total mass; the default 1 kg gives accelerations per unit
        mass (numerically the forces in newtons).
        """
        if kind not in KINDS:
            raise UserError(f"unknown actuator kind {kind!r}; expected one of {', '.join(KINDS)}")
        if not (np.isfinite(mass_kg) and mass_kg > 0):
            raise UserError(f"mass_kg must be a positive number, got {mass_kg}")
        f = morphology.force_limits
        lower = np.zeros_like(f) if kind == "rotor" else -f
        return cls(morphology.directions.T / mass_kg, lower, f)

    @property
    def n(self) -> int:
        return int(self.A.shape[1])

    def zonotope(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre (3,) and half-length generators (n, 3) of the attainable set."""
        centre = self.A @ ((self.lower + self.upper) / 2.0)
        gens = (self.A * ((self.upper - self.lower) / 2.0)).T
        return centre, np.ascontiguousarray(gens)

    def support(self, u: np.ndarray) -> np.ndarray:
        """a_max(u) = max over bounds of u . A tau, for directions u of shape (..., 3)."""
        u = np.asarray(u, dtype=np.float64)
        c = u @ self.A  # (..., n) directional sensitivities c_i(u)
        return np.sum(np.maximum(c * self.lower, c * self.upper), axis=-1)
