"""Physical constants of the simulated Argus robots (no MuJoCo import here).

Sources: the paper's "Mechanical design" and "Actions" sections and the authors' robot files,
as collected in ``argus-facts.md``. Every length is in metres, mass in kg, force in N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from codesign.morphology import ARGUS, ArgusMassModel

__all__ = ["RobotConfig", "default_robot_config"]


@dataclass(frozen=True)
class RobotConfig:
    """Everything that turns leg directions into a MuJoCo robot.

    Leg convention: the joint coordinate ``q`` is the extension from home in metres, positive
    outward, in ``[-stroke_m / 2, +stroke_m / 2]``; the actuator's ctrl is the target ``q``.

    Actuator: a MuJoCo ``dcmotor`` with an on-board PD (``kp_n_per_m``, ``kd_n_s_per_m``) on a
    position input, force saturated at ``force_limit_n``. Its speed limit is the motor's own
    back-EMF with the drive voltage clamped: with ``K^2 / R = force_limit_n / rated_speed_mps``
    and ``V_max = K * no_load_speed_mps`` the available thrust is the full 375 N up to the
    rated 1 m/s and falls linearly to zero at the 2 m/s no-load speed (robot files), while
    braking keeps the full 375 N. MuJoCo evaluates this inside every 5 ms physics step. With a
    0.3 kg moving part the envelope acts from the step after a saturated push starts, so a
    free (unloaded) leg can exceed 2 m/s for one step.

    Per-leg limits: leg ``i`` of a robot saturates at its morphology's ``force_limits[i]``, not at
    ``force_limit_n`` (the Argus motor's 375 N, which is also the default of every
    :class:`~codesign.morphology.Morphology`); :meth:`motor_resistance` is taken per leg, so each
    leg keeps the envelope above scaled to its own limit. Limits above ``max_force_limit_n`` are
    refused: the back-EMF damping (limit / rated speed) then overwhelms the 0.3 kg moving part
    at the 5 ms step and the simulation diverges (from about 22 kN with the defaults).
    """

    mass: ArgusMassModel = field(default_factory=lambda: ARGUS)
    stroke_m: float = 0.21
    foot_radius_m: float = 0.06
    # Foot centre at home: the paper's spans (0.95 m retracted, 1.37 m extended) put the foot's
    # outer surface at (0.475 + 0.685) / 2 = 0.58 m from the centre at mid-stroke.
    foot_center_home_m: float = 0.52
    core_radius_m: float = 0.30
    leg_com_inset_m: float = 0.10
    leg_inertia_kgm2: tuple[float, float, float] = (2.5e-3, 2.5e-3, 1.0e-4)
    leg_joint_damping_n_s_per_m: float = 1.0
    kp_n_per_m: float = 2000.0
    kd_n_s_per_m: float = 100.0
    force_limit_n: float = 375.0
    max_force_limit_n: float = 10_000.0
    rated_speed_mps: float = 1.0
    no_load_speed_mps: float = 2.0
    motor_constant: float = 10.0  # N/A; only K^2/R matters for the linear actuator
    action_delay_s: float = 0.020
    timestep_s: float = 0.005
    control_dt_s: float = 0.04  # 25 Hz policy
    action_scale_m: float = 0.105  # k_q: target q = q0 + k_q * filtered action
    filter_alpha: tuple[float, float] = (0.5, 0.9)
    friction: float = 0.7
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        positive = ("stroke_m", "foot_radius_m", "foot_center_home_m", "core_radius_m", "kp_n_per_m", "force_limit_n",
                    "max_force_limit_n", "rated_speed_mps", "no_load_speed_mps", "motor_constant", "timestep_s", "control_dt_s",
                    "action_scale_m", "friction", "gravity_mps2")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RobotConfig.{name} must be a positive number, got {value!r}")
        for name in ("kd_n_s_per_m", "leg_joint_damping_n_s_per_m", "action_delay_s", "leg_com_inset_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"RobotConfig.{name} must be a non-negative number, got {value!r}")
        if self.no_load_speed_mps <= self.rated_speed_mps:
            raise ValueError("RobotConfig.no_load_speed_mps must exceed rated_speed_mps")
        ratio = self.control_dt_s / self.timestep_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"RobotConfig.control_dt_s must be a multiple of timestep_s, got {self.control_dt_s}")
        if self.foot_center_home_m - self.stroke_m / 2 <= self.core_radius_m:
            raise ValueError("RobotConfig: retracted feet would sit inside the core")
        lo, hi = self.filter_alpha
        if not (0 < lo <= hi <= 1):
            raise ValueError(f"RobotConfig.filter_alpha must satisfy 0 < lo <= hi <= 1, got {self.filter_alpha}")

    @property
    def half_stroke_m(self) -> float:
        return self.stroke_m / 2.0

    @property
    def substeps(self) -> int:
        """Physics steps per control step (8 at 5 ms / 25 Hz)."""
        return int(round(self.control_dt_s / self.timestep_s))

    @property
    def motor_resistance(self) -> float:
        """R such that K^2 / R = force_limit_n / rated_speed (Ohm)."""
        return self.leg_motor_resistance(self.force_limit_n)

    def leg_motor_resistance(self, force_limit_n: float) -> float:
        """R such that K^2 / R = force_limit_n / rated_speed (Ohm), for a leg with that limit."""
        return self.motor_constant**2 * self.rated_speed_mps / force_limit_n

    @property
    def motor_vmax(self) -> float:
        """Drive-voltage clamp giving the no-load speed (V)."""
        return self.motor_constant * self.no_load_speed_mps

    def foot_center_m(self, q: float = 0.0) -> float:
        """Distance from the core centre to a foot centre at extension ``q``."""
        return self.foot_center_home_m + q

    def feet_touch_angle_rad(self) -> float:
        """Leg angle below which two fully retracted feet overlap."""
        r = self.foot_center_m(-self.half_stroke_m)
        return 2.0 * math.asin(min(1.0, self.foot_radius_m / r))

    def replace(self, **changes) -> "RobotConfig":
        return replace(self, **changes)


def default_robot_config() -> RobotConfig:
    return RobotConfig()
