"""The :class:`Morphology` value: where the legs point and how hard they push."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from codesign.errors import MorphologyError
from codesign.limits import LIMITS

__all__ = ["Morphology", "DEFAULT_FORCE_LIMIT_N", "MIN_LEGS", "check_leg_limit"]

#: Peak thrust of one Argus leg actuator (paper, Mechanical design).
DEFAULT_FORCE_LIMIT_N = 375.0
#: Fewer legs cannot span R^3 with positive margin for a legged sphere.
MIN_LEGS = 4

# Directions shorter than this (before normalisation) are treated as zero.
_MIN_NORM = 1e-9
# A normalised float64 vector has |norm - 1| of a few ulps; leave such rows unchanged.
_UNIT_TOL = 8 * np.finfo(np.float64).eps


def _frozen_array(values: np.ndarray) -> np.ndarray:
    out = np.array(values, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Morphology:
    """A radial-leg robot: one unit direction and one force limit per leg.

    Attributes:
      directions: (n, 3) unit leg axes in the body frame, pointing outward.
      force_limits: (n,) peak actuator force per leg in newtons.
      name: a short human-readable label.
      generator: name of the generator that made it (``"file"`` for loaded ones).
      params: generator parameters, enough with ``generator`` and ``seed`` to rebuild it.
      seed: the random seed the generator used, or ``None`` for deterministic layouts.

    Directions given with non-unit length are normalised; zero, non-finite or too few
    directions and non-positive limits raise :class:`~codesign.errors.MorphologyError`.
    """

    directions: np.ndarray
    force_limits: np.ndarray = field(default=None)  # type: ignore[assignment]
    name: str = "custom"
    generator: str = "custom"
    params: Mapping[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        try:
            d = np.asarray(self.directions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MorphologyError(f"directions must be numbers, got {self.directions!r:.80}") from exc
        if d.ndim != 2 or d.shape[1] != 3:
            raise MorphologyError(f"directions must have shape (n, 3), got {d.shape}")
        n = d.shape[0]
        if n < MIN_LEGS:
            raise MorphologyError(f"a morphology needs at least {MIN_LEGS} legs, got {n}")
        bad = ~np.isfinite(d).all(axis=1)
        if bad.any():
            raise MorphologyError(f"direction {int(np.flatnonzero(bad)[0])} is not finite: {d[bad][0].tolist()}")
        norms = np.linalg.norm(d, axis=1)
        zero = norms < _MIN_NORM
        if zero.any():
            raise MorphologyError(f"direction {int(np.flatnonzero(zero)[0])} is zero")
        # Rows already unit to rounding are kept bit for bit: re-normalising them would move them
        # by an ulp, so Morphology(m.directions), a file round trip or a zero perturbation
        # would no longer compare equal to m.
        d = np.where(np.abs(norms - 1.0)[:, None] <= _UNIT_TOL, d, d / norms[:, None])

        if self.force_limits is None:
            f = np.full(n, DEFAULT_FORCE_LIMIT_N)
        else:
            try:
                f = np.asarray(self.force_limits, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise MorphologyError(f"force_limits must be numbers, got {self.force_limits!r:.80}") from exc
            if f.ndim == 0:
                f = np.full(n, float(f))
            if f.shape != (n,):
                raise MorphologyError(f"force_limits must have one value per leg ({n}), got shape {f.shape}")
            bad = ~(np.isfinite(f) & (f > 0))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise MorphologyError(f"force limit {i} must be a positive finite number of newtons, got {f[i]}")
        if not isinstance(self.name, str) or not self.name:
            raise MorphologyError(f"name must be a non-empty string, got {self.name!r}")
        if self.seed is not None and not isinstance(self.seed, (int, np.integer)):
            raise MorphologyError(f"seed must be an integer or None, got {self.seed!r}")

        object.__setattr__(self, "directions", _frozen_array(d))
        object.__setattr__(self, "force_limits", _frozen_array(f))
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "seed", None if self.seed is None else int(self.seed))

    @property
    def n_legs(self) -> int:
        return int(self.directions.shape[0])

    @property
    def spec(self) -> str:
        """The generator spec string that rebuilds this morphology (see ``generators.parse``)."""
        return str(self.params.get("spec", self.name))

    def min_leg_angle_rad(self) -> float:
        """Smallest angle between two leg axes, in radians."""
        g = np.clip(self.directions @ self.directions.T, -1.0, 1.0)
        np.fill_diagonal(g, -1.0)
        return float(np.arccos(g.max()))

    def rotated(self, rotation: np.ndarray) -> "Morphology":
        """The same robot turned by a (3, 3) rotation matrix (body frame to new frame)."""
        r = np.asarray(rotation, dtype=np.float64)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise MorphologyError("rotation must be a proper (3, 3) rotation matrix")
        return Morphology(self.directions @ r.T, self.force_limits, self.name, self.generator, dict(self.params), self.seed)

    def with_force_limits(self, force_limits: float | np.ndarray) -> "Morphology":
        return Morphology(self.directions, force_limits, self.name, self.generator, dict(self.params), self.seed)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (directions, limits and provenance)."""
        return {
            "name": self.name,
            "generator": self.generator,
            "params": {k: v for k, v in self.params.items()},
            "seed": self.seed,
            "directions": self.directions.tolist(),
            "force_limits": self.force_limits.tolist(),
        }

    def key(self, decimals: int = 6) -> bytes:
        """A rotation-*dependent* fingerprint of the leg set, independent of leg order."""
        d = np.round(self.directions, decimals) + 0.0  # +0.0 folds -0.0 into 0.0
        order = np.lexsort(d.T[::-1])
        f = np.round(self.force_limits[order], 3)
        return d[order].tobytes() + f.tobytes()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Morphology):
            return NotImplemented
        return (
            self.directions.shape == other.directions.shape
            and bool(np.array_equal(self.directions, other.directions))
            and bool(np.array_equal(self.force_limits, other.force_limits))
        )

    def __hash__(self) -> int:
        # +0.0 folds -0.0 into 0.0: they compare equal, so they must hash equal.
        return hash(((self.directions + 0.0).tobytes(), (self.force_limits + 0.0).tobytes()))

    def __repr__(self) -> str:
        f = self.force_limits
        limits = f"{f[0]:g} N" if np.all(f == f[0]) else f"{f.min():g}-{f.max():g} N"
        return f"Morphology(name={self.name!r}, n_legs={self.n_legs}, force_limits={limits}, min_angle={math.degrees(self.min_leg_angle_rad()):.1f} deg)"


def check_leg_limit(n: int, what: str) -> None:
    """Refuse a leg count over the limit before any (n, n) pairwise array is made (thomson:100000 asks for 224 GiB)."""

    lim = LIMITS["legs"]
    if n > lim.value:
        raise MorphologyError(f"{what}: leg count must be at most {lim.value} ({lim.how()}), got {n}")
