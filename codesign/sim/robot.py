"""Argus robots as MuJoCo models, built in code with ``MjSpec`` from a :class:`Morphology`.

Model layout (names are part of the API):

- ``core``: free-floating body (free joint ``root``), mass and inertia from the Argus mass model,
  a collision sphere ``core`` of ``core_radius_m``, an IMU site ``imu``;
- ``leg{i}``: one body per leg, z axis along the leg direction, slide joint ``leg{i}`` (extension
  from home, positive outward, range +-stroke/2), the moving part's mass; foot sphere geom
  ``foot{i}`` (the only contact geometry of the leg), visual rod ``rod{i}``, site ``foot{i}``
  and touch sensor ``touch{i}``;
- actuator ``leg{i}``: dcmotor with on-board PD on a position input, ctrl = target extension (m),
  20 ms delay (MuJoCo's actuator delay buffer), force saturated at the morphology's
  ``force_limits[i]`` with the speed envelope scaled to it (see :class:`RobotConfig`);
- sensors: ``touch{i}`` (n values, N) then ``foot_vel{i}`` (3n values, world-frame m/s);
- ``ground``: plane with friction 0.7; optional ``block{k}`` boxes for the terrain task.

Feet collide with the ground and blocks but not with each other or the core.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from codesign.errors import MorphologyError
from codesign.morphology import Morphology
from codesign.sim.config import RobotConfig

__all__ = ["build_spec", "build_model", "check_force_limits", "GeometryReport", "geometry_report", "Block", "to_xml"]

# Contact bits: ground and blocks (1) collide with feet and core (2); feet and core never
# touch each other (2 & 1 == 0 both ways).
_WORLD_BITS = (1, 1)  # contype, conaffinity
_ROBOT_BITS = (2, 1)


@dataclass(frozen=True)
class Block:
    """A terrain box: centre (x, y) in m, half sizes (hx, hy) in m, height in m, yaw in rad."""

    x: float
    y: float
    hx: float
    hy: float
    height: float
    yaw: float = 0.0


def _mj():
    import mujoco

    return mujoco


def check_force_limits(morphology: Morphology, config: RobotConfig | None = None) -> np.ndarray:
    """The morphology's per-leg force limits (N) if the simulator can step them, else MorphologyError."""
    cfg = config or RobotConfig()
    f = np.asarray(morphology.force_limits, dtype=np.float64)
    bad = ~(np.isfinite(f) & (f > 0) & (f <= cfg.max_force_limit_n))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise MorphologyError(f"{morphology.spec}: force_limits[{i}]: a force the simulator can step, in "
                              f"(0, {cfg.max_force_limit_n:g}] N, got {f[i]:g}")
    return f


def build_spec(morphology: Morphology, config: RobotConfig | None = None, blocks: tuple[Block, ...] = ()):
    """An ``mujoco.MjSpec`` of the robot standing on the ground (not compiled)."""
    mujoco = _mj()
    cfg = config or RobotConfig()
    limits = check_force_limits(morphology, cfg)
    n = morphology.n_legs
    spec = mujoco.MjSpec()
    spec.modelname = f"argus_{morphology.name}".replace(" ", "_")
    spec.option.timestep = cfg.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -cfg.gravity_mps2]
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720

    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                           rgb1=[0.82, 0.84, 0.86], rgb2=[0.70, 0.72, 0.75], width=512, height=512)
    mat = spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name

    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 6], dir=[0, 0, -1], type=int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL), diffuse=[0.8, 0.8, 0.8])
    world.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material="grid",
                   friction=[cfg.friction, 0.005, 0.0001], contype=_WORLD_BITS[0], conaffinity=_WORLD_BITS[1])
    for k, b in enumerate(blocks):
        world.add_geom(name=f"block{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[b.hx, b.hy, b.height / 2.0],
                       pos=[b.x, b.y, b.height / 2.0], quat=[math.cos(b.yaw / 2), 0, 0, math.sin(b.yaw / 2)],
                       friction=[cfg.friction, 0.005, 0.0001], rgba=[0.55, 0.45, 0.35, 1],
                       contype=_WORLD_BITS[0], conaffinity=_WORLD_BITS[1])

    core = world.add_body(name="core", pos=[0, 0, standing_height_m(morphology, cfg)])
    core.add_freejoint(name="root")
    core.explicitinertial = True
    core.mass = cfg.mass.core_kg(n)
    core.inertia = list(cfg.mass.core_inertia_kgm2(n))
    core.ipos = [0, 0, 0]
    core.add_geom(name="core", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.core_radius_m, 0, 0], mass=0,
                  rgba=[0.25, 0.27, 0.30, 0.35], contype=_ROBOT_BITS[0], conaffinity=_ROBOT_BITS[1],
                  friction=[cfg.friction, 0.005, 0.0001])
    core.add_site(name="imu", pos=[0, 0, 0])
    core.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[0, -3.2, 1.4],
                    xyaxes=[1, 0, 0, 0, 0.4, 0.92])

    quat = np.zeros(4)
    h = cfg.half_stroke_m
    rod_len = cfg.foot_center_home_m - h - 0.05
    for i, d in enumerate(morphology.directions):
        mujoco.mju_quatZ2Vec(quat, np.ascontiguousarray(d))
        leg = core.add_body(name=f"leg{i}", pos=(d * cfg.foot_center_home_m).tolist(), quat=quat.tolist())
        leg.explicitinertial = True
        leg.mass = cfg.mass.leg_moving_kg
        leg.ipos = [0, 0, -cfg.leg_com_inset_m]
        leg.inertia = list(cfg.leg_inertia_kgm2)
        leg.add_joint(name=f"leg{i}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], range=[-h, h],
                      limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=cfg.leg_joint_damping_n_s_per_m)
        leg.add_geom(name=f"foot{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.foot_radius_m, 0, 0], mass=0,
                     rgba=[0.85, 0.35, 0.15, 1], friction=[cfg.friction, 0.005, 0.0001],
                     contype=_ROBOT_BITS[0], conaffinity=_ROBOT_BITS[1])
        leg.add_geom(name=f"rod{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, -rod_len, 0, 0, 0],
                     size=[0.012, 0, 0], mass=0, rgba=[0.15, 0.15, 0.15, 1], contype=0, conaffinity=0, group=1)
        leg.add_site(name=f"foot{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.foot_radius_m * 1.05, 0, 0],
                     rgba=[0, 0, 0, 0])
        spec.add_sensor(name=f"touch{i}", type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"foot{i}")
        act = spec.add_actuator(name=f"leg{i}", target=f"leg{i}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        k = cfg.motor_constant
        f = float(limits[i])
        act.set_to_dcmotor(motorconst=[k, k], resistance=cfg.leg_motor_resistance(f), saturation=[f, 0, 0],
                           controller=[cfg.kp_n_per_m, 0, cfg.kd_n_s_per_m, 0, 0, cfg.motor_vmax],
                           ctrlspec=int(mujoco.mjtCtrlInput.mjINPUT_POS))
        act.ctrlrange = [-h, h]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if cfg.action_delay_s > 0:
            act.nsample = int(math.ceil(cfg.action_delay_s / cfg.timestep_s)) + 1
            act.delay = cfg.action_delay_s
    for i in range(n):
        spec.add_sensor(name=f"foot_vel{i}", type=mujoco.mjtSensor.mjSENS_FRAMELINVEL, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"foot{i}")
    return spec


def build_model(morphology: Morphology, config: RobotConfig | None = None, blocks: tuple[Block, ...] = ()):
    """Compiled ``mujoco.MjModel`` of :func:`build_spec`."""
    return build_spec(morphology, config, blocks).compile()


def to_xml(morphology: Morphology, config: RobotConfig | None = None) -> str:
    """A self-contained MJCF string (loads with ``mujoco.MjModel.from_xml_string``).

    Body frames and inertials are written at full double precision: MuJoCo's writer keeps six
    significant digits, which tilts each leg axis by up to ~1e-6 rad and moves the exported
    model's eta by up to 1.0e-6 from the analytic one (REPRODUCTION.md, "isotropy of MuJoCo models").
    """
    spec = build_spec(morphology, config)
    spec.compile()
    return _full_precision(spec.to_xml(), spec)


_XML_TAG = re.compile(r"<(body|inertial)\b([^>]*?)(/?)>")
_XML_ATTR = re.compile(r'\b(pos|quat|mass|diaginertia)="[^"]*"')


def _full_precision(xml: str, spec) -> str:
    """``xml`` with each body's pos/quat and its inertial's pos/mass/diaginertia from ``spec``, in ``repr``."""
    current = [None]

    def values(tag: str, attrs: str) -> dict[str, list[float]]:
        if tag == "body":
            name = re.search(r'name="([^"]*)"', attrs)
            current[0] = spec.body(name.group(1)) if name else None
            b = current[0]
            return {} if b is None else {"pos": list(b.pos), "quat": list(b.quat)}
        b = current[0]
        if b is None:
            return {}
        return {"pos": list(b.ipos), "mass": [b.mass], "diaginertia": list(b.inertia)}

    def tag_sub(match: re.Match) -> str:
        tag, attrs, close = match.groups()
        vals = values(tag, attrs)
        attrs = _XML_ATTR.sub(lambda a: f'{a.group(1)}="{" ".join(repr(float(v)) for v in vals[a.group(1)])}"'
                              if a.group(1) in vals else a.group(0), attrs)
        return f"<{tag}{attrs}{close}>"

    return _XML_TAG.sub(tag_sub, xml)


def standing_height_m(morphology: Morphology, config: RobotConfig, rotation: np.ndarray | None = None,
                      q: float = 0.0, clearance_m: float = 0.0) -> float:
    """Core height at which the lowest foot (legs at extension ``q``) just clears the ground."""
    d = morphology.directions if rotation is None else morphology.directions @ np.asarray(rotation).T
    lowest = float(np.max(-d[:, 2]))
    return lowest * config.foot_center_m(q) + config.foot_radius_m + clearance_m


@dataclass(frozen=True)
class GeometryReport:
    n_legs: int
    mass_kg: float
    span_retracted_m: float
    span_home_m: float
    span_extended_m: float
    min_leg_angle_deg: float
    feet_touch_angle_deg: float
    feet_clear: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _span(directions: np.ndarray, radius: float, foot: float) -> float:
    p = directions * radius
    diff = p[:, None, :] - p[None, :, :]
    return float(np.sqrt((diff**2).sum(-1)).max()) + 2.0 * foot


def geometry_report(morphology: Morphology, config: RobotConfig | None = None) -> GeometryReport:
    """Mass, spans (outer foot surfaces) at three extensions, and whether retracted feet touch."""
    cfg = config or RobotConfig()
    d = morphology.directions
    h = cfg.half_stroke_m
    angle = morphology.min_leg_angle_rad()
    touch = cfg.feet_touch_angle_rad()
    return GeometryReport(
        n_legs=morphology.n_legs,
        mass_kg=cfg.mass.total_kg(morphology.n_legs),
        span_retracted_m=_span(d, cfg.foot_center_m(-h), cfg.foot_radius_m),
        span_home_m=_span(d, cfg.foot_center_m(0.0), cfg.foot_radius_m),
        span_extended_m=_span(d, cfg.foot_center_m(h), cfg.foot_radius_m),
        min_leg_angle_deg=math.degrees(angle),
        feet_touch_angle_deg=math.degrees(touch),
        feet_clear=bool(angle >= touch),
    )


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(B, 4) MuJoCo (w, x, y, z) unit quaternions to (B, 3, 3) rotation matrices."""
    w, x, y, z = (q[..., k] for k in range(4))
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def mat_to_quat(r: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).ravel())
    return q
