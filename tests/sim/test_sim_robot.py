"""The MuJoCo Argus model: invariants, actuator conventions, sign convention, passive energy."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from codesign.errors import MorphologyError
from codesign.morphology import ARGUS, Morphology, parse
from codesign.sim.config import RobotConfig
from codesign.sim.robot import build_model, geometry_report, standing_height_m, to_xml

SPECS = ("octahedron", "icosahedron", "dodecahedron", "thomson:32")
N_LEGS = {"octahedron": 6, "icosahedron": 12, "dodecahedron": 20, "thomson:32": 32}
H = 0.105  # half stroke, m


def _tilt(angle_rad: float = 0.3, axis=(1.0, 1.0, 0.0)) -> np.ndarray:
    """A fixed tilt, so that a symmetric robot does not balance on one foot or an edge."""
    q = np.zeros(4)
    a = np.asarray(axis, dtype=float)
    mujoco.mju_axisAngle2Quat(q, a / np.linalg.norm(a), angle_rad)
    return q


def _mat(q: np.ndarray) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.ascontiguousarray(q, dtype=float))
    return r.reshape(3, 3)


def _in_the_air(morph, config=None):
    """Model with gravity off, robot far above the ground, at rest."""
    m = build_model(morph, config)
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[2] = 5.0
    mujoco.mj_forward(m, d)
    return m, d


@pytest.fixture(scope="module")
def models():
    return {s: (parse(s), build_model(parse(s))) for s in SPECS}


# -- configuration ------------------------------------------------------------------------

def test_robot_config_defaults():
    cfg = RobotConfig()
    assert cfg.substeps == 8 and cfg.timestep_s == 0.005 and cfg.control_dt_s == 0.04
    assert cfg.half_stroke_m == H and cfg.foot_radius_m == 0.06
    assert (cfg.kp_n_per_m, cfg.kd_n_s_per_m, cfg.force_limit_n) == (2000.0, 100.0, 375.0)
    assert cfg.action_delay_s == 0.020 and cfg.filter_alpha == (0.5, 0.9) and cfg.friction == 0.7
    # Outer foot surface: 0.475 m retracted, 0.685 m extended (the paper's spans / 2).
    assert cfg.foot_center_m(-H) + cfg.foot_radius_m == pytest.approx(0.475)
    assert cfg.foot_center_m(H) + cfg.foot_radius_m == pytest.approx(0.685)


@pytest.mark.parametrize(("changes", "message"), [
    ({"kp_n_per_m": 0.0}, "RobotConfig.kp_n_per_m must be a positive number, got 0.0"),
    ({"timestep_s": math.nan}, "RobotConfig.timestep_s must be a positive number, got nan"),
    ({"no_load_speed_mps": 1.0}, "RobotConfig.no_load_speed_mps must exceed rated_speed_mps"),
    ({"control_dt_s": 0.033}, "RobotConfig.control_dt_s must be a multiple of timestep_s, got 0.033"),
    ({"foot_center_home_m": 0.35}, "RobotConfig: retracted feet would sit inside the core"),
    ({"filter_alpha": (0.9, 0.5)}, "RobotConfig.filter_alpha must satisfy 0 < lo <= hi <= 1, got (0.9, 0.5)"),
])
def test_robot_config_validation(changes, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        RobotConfig().replace(**changes)


# -- model invariants ---------------------------------------------------------------------

@pytest.mark.parametrize("spec", SPECS)
def test_joints_actuators_and_ranges(models, spec):
    morph, m = models[spec]
    n = N_LEGS[spec]
    assert morph.n_legs == n
    assert m.njnt == n + 1 and m.nu == n
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert (m.jnt_type[1:] == mujoco.mjtJoint.mjJNT_SLIDE).all()
    assert m.nq == 7 + n and m.nv == 6 + n
    np.testing.assert_array_equal(m.jnt_range[1:], np.tile([-H, H], (n, 1)))
    assert m.jnt_limited[1:].all()
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([-H, H], (n, 1)))
    assert m.actuator_ctrllimited.all()
    np.testing.assert_array_equal(m.actuator_forcerange, np.tile([-375.0, 375.0], (n, 1)))
    # Actuator i drives joint leg{i} (joint i + 1; 0 is the free joint).
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], np.arange(1, n + 1))
    assert m.opt.timestep == 0.005
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names == ["root"] + [f"leg{i}" for i in range(n)]
    assert [m.actuator(i).name for i in range(n)] == [f"leg{i}" for i in range(n)]


@pytest.mark.parametrize("spec", SPECS)
def test_masses_follow_the_mass_model(models, spec):
    morph, m = models[spec]
    n = morph.n_legs
    assert m.body_mass.sum() == pytest.approx(ARGUS.total_kg(n), rel=1e-12)
    assert mujoco.mj_getTotalmass(m) == pytest.approx(ARGUS.total_kg(n), rel=1e-12)
    assert m.body(1).name == "core"
    assert m.body_mass[1] == pytest.approx(ARGUS.core_kg(n), rel=1e-12)
    np.testing.assert_allclose(m.body_inertia[1], ARGUS.core_inertia_kgm2(n), rtol=1e-12)
    legs = np.array([m.body(f"leg{i}").id for i in range(n)])
    np.testing.assert_allclose(m.body_mass[legs], 0.30, rtol=1e-12)
    assert (m.body_parentid[legs] == 1).all()


def test_paper_masses():
    assert build_model(parse("dodecahedron")).body_mass.sum() == pytest.approx(23.0, abs=1e-9)
    assert build_model(parse("icosahedron")).body_mass.sum() == pytest.approx(15.24, abs=1e-9)


@pytest.mark.parametrize("spec", SPECS)
def test_feet_are_the_only_leg_contacts_and_never_touch_the_robot(models, spec):
    morph, m = models[spec]
    n = morph.n_legs
    feet = [m.geom(f"foot{i}").id for i in range(n)]
    np.testing.assert_array_equal(m.geom_type[feet], mujoco.mjtGeom.mjGEOM_SPHERE)
    np.testing.assert_array_equal(m.geom_size[feet, 0], 0.06)
    robot = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
    world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]

    def can_collide(a, b):
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    for a in robot:
        for b in robot:
            if a != b:
                assert not can_collide(a, b), (m.geom(a).name, m.geom(b).name)
    ground = m.geom("ground").id
    assert world == [ground]
    colliding = {m.geom(g).name for g in robot if can_collide(g, ground)}
    assert colliding == {f"foot{i}" for i in range(n)} | {"core"}
    assert m.npair == 0 and m.nexclude == 0  # nothing overrides the bit masks
    assert m.geom_friction[ground, 0] == pytest.approx(0.7)


def test_leg_axes_point_along_the_directions_and_q_is_outward_extension(dodeca):
    m, d = _in_the_air(dodeca)
    n = dodeca.n_legs
    d.qpos[3:7] = _tilt(0.7, (0.2, -1.0, 0.4))
    q = np.linspace(-H, H, n)
    d.qpos[7:] = q
    mujoco.mj_forward(m, d)
    rot = d.xmat[1].reshape(3, 3)
    world_dirs = dodeca.directions @ rot.T
    for i in range(n):
        np.testing.assert_allclose(d.xaxis[i + 1], world_dirs[i], atol=1e-12)
        foot = d.geom_xpos[m.geom(f"foot{i}").id] - d.xpos[1]
        np.testing.assert_allclose(foot, world_dirs[i] * (0.52 + q[i]), atol=1e-12)


def test_dodecahedron_spans_match_the_paper(dodeca):
    g = geometry_report(dodeca)
    assert g.n_legs == 20
    assert g.mass_kg == pytest.approx(23.0, abs=1e-12)
    assert g.span_retracted_m == pytest.approx(0.95, abs=1e-9)
    assert g.span_extended_m == pytest.approx(1.37, abs=1e-9)
    assert g.span_home_m == pytest.approx((0.95 + 1.37) / 2, abs=1e-9)
    assert g.min_leg_angle_deg == pytest.approx(math.degrees(math.acos(math.sqrt(5) / 3)), abs=1e-9)
    assert g.feet_clear is True
    assert set(g.to_dict()) == {"n_legs", "mass_kg", "span_retracted_m", "span_home_m", "span_extended_m",
                                "min_leg_angle_deg", "feet_touch_angle_deg", "feet_clear"}


def test_icosahedron_report_mass():
    g = geometry_report(parse("icosahedron"))
    assert g.mass_kg == pytest.approx(15.24, abs=1e-12)
    assert g.min_leg_angle_deg == pytest.approx(math.degrees(math.atan(2.0)), abs=1e-9)


def _octa_plus(angle_deg: float) -> Morphology:
    """Octahedron plus a seventh leg ``angle_deg`` from the +x leg."""
    a = math.radians(angle_deg)
    d = np.vstack([np.eye(3), -np.eye(3), [math.cos(a), math.sin(a), 0.0]])
    return Morphology(d, name=f"octa_plus_{angle_deg}")


def test_feet_touch_angle_is_two_retracted_feet_tangent():
    expected = math.degrees(2 * math.asin(0.06 / (0.52 - H)))
    assert expected == pytest.approx(16.6257, abs=1e-4)
    assert geometry_report(_octa_plus(45)).feet_touch_angle_deg == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(("angle", "clear"), [(5.0, False), (16.5, False), (16.7, True), (30.0, True)])
def test_feet_clear_flags_too_close_legs(angle, clear):
    g = geometry_report(_octa_plus(angle))
    assert g.min_leg_angle_deg == pytest.approx(angle, abs=1e-9)
    assert g.feet_clear is clear


def test_overlapping_feet_make_no_contact():
    # Two retracted feet 5 degrees apart overlap by ~8 cm; the model must not see a contact.
    morph = _octa_plus(5.0)
    m, d = _in_the_air(morph)
    d.qpos[7:] = -H
    mujoco.mj_forward(m, d)
    f0 = d.geom_xpos[m.geom("foot0").id]
    f6 = d.geom_xpos[m.geom("foot6").id]
    assert np.linalg.norm(f0 - f6) < 2 * 0.06
    assert d.ncon == 0


@pytest.mark.parametrize("spec", ["dodecahedron", "thomson:32"])
def test_to_xml_round_trips(models, spec):
    morph, m = models[spec]
    m2 = mujoco.MjModel.from_xml_string(to_xml(morph))
    for attr in ("nq", "nv", "nu", "nbody", "ngeom", "nsensor", "nsensordata"):
        assert getattr(m2, attr) == getattr(m, attr), attr
    np.testing.assert_allclose(m2.body_mass, m.body_mass, rtol=1e-9)
    np.testing.assert_allclose(m2.body_inertia, m.body_inertia, rtol=1e-5)
    np.testing.assert_allclose(m2.jnt_range, m.jnt_range, rtol=1e-9)
    np.testing.assert_allclose(m2.actuator_ctrlrange, m.actuator_ctrlrange, rtol=1e-9)
    np.testing.assert_allclose(m2.actuator_forcerange, m.actuator_forcerange, rtol=1e-9)
    np.testing.assert_allclose(m2.actuator_gainprm, m.actuator_gainprm, rtol=1e-5)
    np.testing.assert_allclose(m2.actuator_delay, m.actuator_delay, rtol=1e-9)
    np.testing.assert_array_equal(m2.geom_contype, m.geom_contype)
    np.testing.assert_array_equal(m2.geom_conaffinity, m.geom_conaffinity)
    assert m2.opt.timestep == m.opt.timestep
    # Same physics: a second of free fall with legs commanded out stays together.
    d, d2 = mujoco.MjData(m), mujoco.MjData(m2)
    d.ctrl[:] = d2.ctrl[:] = 0.05
    for _ in range(200):
        mujoco.mj_step(m, d)
        mujoco.mj_step(m2, d2)
    np.testing.assert_allclose(d2.qpos, d.qpos, atol=1e-4)


# -- actuator conventions -----------------------------------------------------------------

@pytest.mark.parametrize("target", [0.05, -0.08])
def test_ctrl_is_the_target_extension(dodeca, target):
    m, d = _in_the_air(dodeca)
    d.ctrl[:] = 0.0
    d.ctrl[3] = target
    qs = []
    for _ in range(100):  # 0.5 s
        mujoco.mj_step(m, d)
        qs.append(d.qpos[7 + 3])
    qs = np.array(qs)
    # It moves toward the target from the start (after the delay) and settles on it.
    assert np.sign(qs[10]) == np.sign(target) and abs(qs[10]) > 0.3 * abs(target)
    assert qs[-1] == pytest.approx(target, abs=2e-3)
    others = np.delete(d.qpos[7:], 3)
    assert np.abs(others).max() < 1e-4


def test_ctrl_is_clamped_to_the_stroke(dodeca):
    m, d = _in_the_air(dodeca, RobotConfig(action_delay_s=0.0))
    d.ctrl[:] = 0.5
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, 2000.0 * H, rtol=1e-12)


def test_pd_force_below_saturation(dodeca):
    m, d = _in_the_air(dodeca, RobotConfig(action_delay_s=0.0))
    n = dodeca.n_legs
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-0.05, 0.05, n)
        qd = rng.uniform(-0.8, 0.8, n)
        target = rng.uniform(-0.05, 0.05, n)
        d.qpos[7:] = q
        d.qvel[6:] = qd
        d.ctrl[:] = target
        mujoco.mj_forward(m, d)
        expected = 2000.0 * (target - q) - 100.0 * qd
        assert np.abs(expected).max() < 375.0
        np.testing.assert_allclose(d.actuator_force, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.actuator_velocity, qd, rtol=1e-12)


def test_pd_force_with_the_delay_buffer_filled(dodeca):
    """Default model (20 ms delay): after >= 5 constant-ctrl steps the force is the PD law."""
    m, d = _in_the_air(dodeca)
    d.ctrl[:] = np.linspace(-0.02, 0.02, dodeca.n_legs)
    for _ in range(6):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    expected = 2000.0 * (d.ctrl - d.qpos[7:]) - 100.0 * d.qvel[6:]
    np.testing.assert_allclose(d.actuator_force, expected, rtol=1e-9, atol=1e-9)


def test_actuator_delay_is_20_ms(dodeca):
    m, d = _in_the_air(dodeca)
    np.testing.assert_allclose(m.actuator_delay, 0.020)
    d.ctrl[:] = 0.0
    d.ctrl[0] = 0.05
    forces = []
    for _ in range(6):
        mujoco.mj_step(m, d)  # actuator_force is the force applied during this step
        forces.append(d.actuator_force[0])
    np.testing.assert_array_equal(forces[:4], 0.0)  # t = 0, 5, 10, 15 ms: old command
    assert forces[4] == pytest.approx(2000.0 * 0.05, rel=1e-12)  # t = 20 ms, nothing moved yet


@pytest.mark.parametrize(("q", "target", "sign"), [(-H, H, 1.0), (H, -H, -1.0)])
def test_force_saturates(dodeca, q, target, sign):
    m, d = _in_the_air(dodeca, RobotConfig(action_delay_s=0.0))
    d.qpos[7:] = q
    d.ctrl[:] = target
    mujoco.mj_forward(m, d)  # PD asks for 420 N
    np.testing.assert_allclose(d.actuator_force, sign * 375.0, rtol=1e-12)


@pytest.mark.parametrize(("speed", "force"), [
    (0.0, 375.0), (0.5, 375.0), (1.0, 375.0), (1.25, 281.25), (1.5, 187.5), (2.0, 0.0),
])
def test_speed_envelope_when_pushing_along_the_motion(dodeca, speed, force):
    # A stiff PD always asks for more than 375 N, so the envelope alone sets the force.
    m, d = _in_the_air(dodeca, RobotConfig(action_delay_s=0.0, kp_n_per_m=1e6))
    d.qpos[7:] = 0.0
    d.qvel[6:] = speed
    d.ctrl[:] = H
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, force, atol=1e-6)
    d.qvel[6:] = -speed  # mirror image: retracting, pushing inward
    d.ctrl[:] = -H
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, -force, atol=1e-6)


@pytest.mark.parametrize("speed", [0.5, 1.5, 2.0, 3.0])
def test_braking_keeps_full_force(dodeca, speed):
    m, d = _in_the_air(dodeca, RobotConfig(action_delay_s=0.0, kp_n_per_m=1e6))
    d.qvel[6:] = -speed  # retracting while the command pushes outward
    d.ctrl[:] = H
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, 375.0, rtol=1e-12)


def test_speed_envelope_binds_with_the_default_gains(dodeca):
    m, d = _in_the_air(dodeca, RobotConfig(action_delay_s=0.0))
    d.qpos[7:] = -0.1
    d.qvel[6:] = 1.5
    d.ctrl[:] = H
    mujoco.mj_forward(m, d)  # PD asks 2000 * 0.205 - 150 = 260 N, the motor gives 187.5 N
    np.testing.assert_allclose(d.actuator_force, 187.5, rtol=1e-9)


# -- sign convention and passive energy ---------------------------------------------------

def _settled(morph, seconds=2.0):
    m = build_model(morph)
    d = mujoco.MjData(m)
    q = _tilt()
    d.qpos[3:7] = q
    d.qpos[2] = standing_height_m(morph, RobotConfig(), _mat(q)) + 0.01
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    return m, d


@pytest.mark.parametrize("spec", ["icosahedron", "dodecahedron"])
def test_extending_downward_legs_lifts_the_core(spec):
    morph = parse(spec)
    m, d = _settled(morph)
    assert np.linalg.norm(d.qvel[:6]) < 0.05  # resting
    z0 = d.qpos[2]
    axes = morph.directions @ d.xmat[1].reshape(3, 3).T
    down = np.flatnonzero(axes[:, 2] < -0.5)
    assert down.size >= 3
    touching = np.flatnonzero(d.sensordata[:morph.n_legs] > 1.0)
    assert set(touching) <= set(down)
    for target, check in ((H, lambda dz: dz > 0.05), (-H, lambda dz: dz < -0.03)):
        d2 = mujoco.MjData(m)
        d2.qpos[:], d2.qvel[:] = d.qpos, d.qvel
        d2.ctrl[:] = 0.0
        d2.ctrl[down] = target
        for _ in range(100):
            mujoco.mj_step(m, d2)
        dz = d2.qpos[2] - z0
        assert check(dz), (target, dz)
        assert np.sign(d2.qpos[7 + down]).tolist() == [np.sign(target)] * down.size


def test_extending_the_lowest_leg_alone_lifts_the_core(dodeca):
    m, d = _settled(dodeca)
    z0 = d.qpos[2]
    axes = dodeca.directions @ d.xmat[1].reshape(3, 3).T
    d.ctrl[:] = 0.0
    d.ctrl[int(np.argmin(axes[:, 2]))] = H
    for _ in range(60):
        mujoco.mj_step(m, d)
    assert d.qpos[2] - z0 > 0.01


@pytest.mark.parametrize(("spec", "lin", "ang"), [
    ("octahedron", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ("icosahedron", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ("dodecahedron", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ("dodecahedron", (1.5, -1.0, 0.5), (1.0, -2.0, 1.5)),
])
def test_passive_drop_never_gains_energy_and_comes_to_rest(spec, lin, ang):
    morph = parse(spec)
    m = build_model(morph)
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(m)
    q = _tilt()
    d.qpos[3:7] = q
    d.qpos[2] = standing_height_m(morph, RobotConfig(), _mat(q)) + 0.5
    d.qvel[:3] = lin
    d.qvel[3:6] = _mat(q).T @ np.asarray(ang)  # free-joint angular velocity is in the body frame
    d.ctrl[:] = 0.0  # scripted.passive: legs held at home by the PD
    mujoco.mj_forward(m, d)
    energy = []
    for _ in range(1000):  # 5 s
        # Gravity + kinetic (MuJoCo) + the PD's spring, the only other store of energy; mj_step
        # evaluates d.energy on the state it starts from, so the spring term is taken first.
        spring = 0.5 * 2000.0 * float(np.sum(d.qpos[7:] ** 2))
        mujoco.mj_step(m, d)
        energy.append(d.energy[0] + d.energy[1] + spring)
    energy = np.array(energy)
    e0 = energy[0]  # the state at t = 0
    assert np.isfinite(energy).all()
    assert energy.max() <= e0 + 1e-3 * abs(e0)
    assert energy[-1] < e0 - 10.0  # the 0.5 m drop (>= 45 J) was dissipated
    assert np.linalg.norm(d.qvel) < 1e-3
    assert d.ncon >= 3  # resting on feet, not balanced on one


# -- per-leg force limits -----------------------------------------------------------------

def test_each_leg_saturates_at_its_own_force_limit(dodeca):
    limits = np.linspace(100.0, 750.0, dodeca.n_legs)
    m, d = _in_the_air(dodeca.with_force_limits(limits), RobotConfig(action_delay_s=0.0, kp_n_per_m=1e6))
    np.testing.assert_allclose(m.actuator_forcerange, np.column_stack([-limits, limits]), rtol=1e-12)
    d.ctrl[:] = H
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, limits, rtol=1e-12)


@pytest.mark.parametrize(("speed", "fraction"), [(0.5, 1.0), (1.0, 1.0), (1.5, 0.5), (2.0, 0.0)])
def test_the_speed_envelope_scales_with_each_legs_limit(dodeca, speed, fraction):
    # Full thrust to the rated 1 m/s, zero at the 2 m/s no-load speed, whatever the leg's limit.
    limits = np.where(np.arange(dodeca.n_legs) % 2 == 0, 750.0, 150.0)
    m, d = _in_the_air(dodeca.with_force_limits(limits), RobotConfig(action_delay_s=0.0, kp_n_per_m=1e6))
    d.qvel[6:] = speed
    d.ctrl[:] = H
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, fraction * limits, atol=1e-6)


def test_the_episode_models_carry_the_morphologys_limits(dodeca):
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import default_config, sample_episodes

    limits = np.linspace(200.0, 600.0, dodeca.n_legs)
    episodes = sample_episodes(default_config("flat"), dodeca.n_legs, 0, range(3))
    models = EpisodeRunner(dodeca.with_force_limits(limits), nthread=1).episode_models(episodes)
    for e, m in enumerate(models):
        strength = episodes.motor_strength[e]
        np.testing.assert_allclose(m.actuator_forcerange[:, 1], limits * strength, rtol=1e-12)
        np.testing.assert_allclose(m.actuator_gainprm[:, 0], 100.0 / (limits * strength), rtol=1e-12)  # R = K^2 v / f


@pytest.mark.parametrize("limit", [1e30, 1e5, 10_000.5])
def test_force_limits_the_simulator_cannot_step_are_refused(icosa, limit):
    with pytest.raises(MorphologyError) as err:
        build_model(icosa.with_force_limits(np.r_[375.0, np.full(11, limit)]))
    assert str(err.value) == f"icosahedron: force_limits[1]: a force the simulator can step, in (0, 10000] N, got {limit:g}"


def test_the_largest_accepted_force_limit_simulates(icosa):
    m = build_model(icosa.with_force_limits(RobotConfig().max_force_limit_n))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for k in range(400):
        if k % 8 == 0:
            d.ctrl[:] = rng.uniform(-H, H, m.nu)
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qvel).all() and np.abs(d.qvel[6:]).max() < 10.0  # m/s; it diverges from ~22 kN
