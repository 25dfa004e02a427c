"""Mass model of the Argus family, scaled with leg count (authors' robot description files)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ArgusMassModel", "ARGUS"]


@dataclass(frozen=True)
class ArgusMassModel:
    """Core and moving-leg masses as a function of the number of legs.

    The core (frame, motors, electronics, batteries) weighs ``core_base_kg + core_per_leg_kg * n``;
    each leg adds a moving part of ``leg_moving_kg``. With the defaults, 20 legs give
    17.0 + 20 x 0.30 = 23.0 kg and 12 legs 11.64 + 3.6 kg, as in the robot files.
    ``core_inertia_20_kgm2`` is the core's principal inertia for 20 legs; other leg counts scale
    it with core mass and the square of the span (which does not change with leg count).
    """

    core_base_kg: float = 3.6
    core_per_leg_kg: float = 0.67
    leg_moving_kg: float = 0.30
    core_inertia_20_kgm2: tuple[float, float, float] = (0.9, 0.9, 0.95)

    def core_kg(self, n_legs: int) -> float:
        return self.core_base_kg + self.core_per_leg_kg * n_legs

    def total_kg(self, n_legs: int) -> float:
        return self.core_kg(n_legs) + self.leg_moving_kg * n_legs

    def core_inertia_kgm2(self, n_legs: int) -> tuple[float, float, float]:
        scale = self.core_kg(n_legs) / self.core_kg(20)
        return tuple(scale * i for i in self.core_inertia_20_kgm2)  # type: ignore[return-value]


ARGUS = ArgusMassModel()
