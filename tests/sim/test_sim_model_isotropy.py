"""Dynamic isotropy of MuJoCo models: the round trip on exported Argus robots, drones against the
analytic rotor model, every column against a forward-dynamics reference, effort bounds and bad models."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from codesign.cli.main import main
from codesign.errors import UserError
from codesign.isotropy import ActuationModel, isotropy
from codesign.morphology import ARGUS, Morphology, parse
from codesign.sim.model_isotropy import (
    SHIPPED_MODELS, ModelIsotropy, forward_dynamics_columns, is_model_source, model_isotropy, resolve_model,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "models"
PLATONIC = ("tetrahedron", "octahedron", "cube", "icosahedron", "dodecahedron")
RANDOM = ("random:7:1", "random:12:7", "random:20:3")
# Per-column tolerance of the forward-dynamics reference, relative to the column's norm.
FD_RTOL = 1e-8


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``codesign model SPEC -o F.xml`` for the Platonic and random layouts, spec -> path."""
    folder = tmp_path_factory.mktemp("argus")
    out = {}
    for spec in PLATONIC + RANDOM:
        path = folder / f"{spec.replace(':', '_')}.xml"
        assert main(["model", spec, "-o", str(path)]) == 0
        out[spec] = path
    return out


def _random_legs(mi: ModelIsotropy, rng) -> np.ndarray:
    """qpos0 with every leg at a random extension and the core at a random orientation."""
    q = mi.configuration()
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(-0.1, 0.1, mi.model.nq - 7)
    return q


def _rotation(quat: np.ndarray) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, quat)
    return r.reshape(3, 3)


@pytest.mark.parametrize("spec", PLATONIC + RANDOM)
def test_exported_argus_matches_the_analytic_model(exported, spec):
    morph = parse(spec)
    mi = ModelIsotropy(exported[spec])
    assert mi.mass_kg == pytest.approx(ARGUS.total_kg(morph.n_legs), rel=1e-12)
    analytic = ActuationModel.from_morphology(morph, mass_kg=ARGUS.total_kg(morph.n_legs))
    rng = np.random.default_rng(0)
    for q in (mi.configuration(), _random_legs(mi, rng)):
        act = mi.actuation(q)
        # Legs' masses cancel with the base held: a column is R d_i / m wherever the legs are.
        np.testing.assert_allclose(act.A, _rotation(q[3:7]) @ analytic.A, rtol=0, atol=1e-12 * np.abs(analytic.A).max())
        np.testing.assert_array_equal(act.lower, -morph.force_limits)
        np.testing.assert_array_equal(act.upper, morph.force_limits)
    report = mi.report(mi.configuration())
    assert abs(report.eta - isotropy(analytic, "sampled").eta) <= 1e-6
    assert abs(report.eta_exact - isotropy(analytic, "exact").eta) <= 1e-6
    assert not report.external.any() and not report.unilateral.any()


def test_armature_is_the_term_the_analytic_model_leaves_out(exported):
    """Leg armature adds to each slide DoF's inertia, so a column becomes d_i / m * m_leg / (m_leg + a)."""
    model = mujoco.MjModel.from_xml_path(str(exported["dodecahedron"]))
    leg_mass = float(model.body_mass[model.body("leg0").id])
    armature = 0.25 * leg_mass
    model.dof_armature[6:] = armature
    act = ModelIsotropy(model).actuation(model.qpos0)
    analytic = ActuationModel.from_morphology(parse("dodecahedron"), mass_kg=float(model.body_subtreemass[1]))
    np.testing.assert_allclose(act.A, analytic.A * leg_mass / (leg_mass + armature), rtol=1e-12)


def test_quadrotor_gives_zero():
    r = model_isotropy(EXAMPLES / "quadrotor.xml", keyframe="hover")
    assert r.eta == 0.0 and r.eta_exact == 0.0
    assert r.external.all() and r.unilateral.all()
    # Straight up it has all four rotors: 4 * 8 N over its mass.
    assert r.a_max_exact == pytest.approx(4 * 8.0 / r.mass_kg, rel=1e-12)
    np.testing.assert_allclose(r.u_max_exact, [0, 0, 1], atol=1e-12)


def _octorotor(directions: np.ndarray, thrust_n: float, mass_kg: float):
    """A drone with one thruster site per direction on its free base, built with MjSpec."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="frame", pos=[0, 0, 1])
    body.add_freejoint(name="root")
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.05], mass=mass_kg)
    quat = np.zeros(4)
    for i, d in enumerate(directions):
        mujoco.mju_quatZ2Vec(quat, np.ascontiguousarray(d))
        body.add_site(name=f"rotor{i}", pos=(0.2 * d).tolist(), quat=quat.tolist())
        act = spec.add_actuator(name=f"rotor{i}", target=f"rotor{i}", trntype=mujoco.mjtTrn.mjTRN_SITE)
        act.gear = [0, 0, 1, 0, 0, 0.02 * (-1) ** i]
        act.ctrlrange = [0, thrust_n]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return spec.compile()


def test_cube_octorotor_matches_the_analytic_rotor_model():
    cube = parse("cube")
    r = model_isotropy(EXAMPLES / "cube_octorotor.xml", keyframe="hover")
    analytic = ActuationModel.from_morphology(Morphology(cube.directions, np.full(8, 10.0)), mass_kg=2.0, kind="rotor")
    np.testing.assert_allclose(r.actuation.A, analytic.A, atol=1e-9 / 2.0)  # the zaxis is written to 9 digits
    assert r.eta == pytest.approx(isotropy(analytic, "sampled").eta, abs=1e-6)
    assert r.eta_exact == pytest.approx(isotropy(analytic, "exact").eta, abs=1e-6)


def test_tilted_octorotor_is_unilateral_like_the_rotor_model():
    rng = np.random.default_rng(3)
    d = rng.standard_normal((8, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    model = _octorotor(d, 12.0, 1.7)
    r = model_isotropy(model)
    analytic = ActuationModel.from_morphology(Morphology(d, np.full(8, 12.0)), mass_kg=1.7, kind="rotor")
    np.testing.assert_allclose(r.actuation.A, analytic.A, rtol=0, atol=1e-12)
    assert r.eta_exact == pytest.approx(isotropy(analytic, "exact").eta, abs=1e-12)
    # One-sided: it is not the bilateral answer.
    bilateral = ActuationModel.from_morphology(Morphology(d, np.full(8, 12.0)), mass_kg=1.7)
    assert abs(r.eta_exact - isotropy(bilateral, "exact").eta) > 1e-3


def _fd_check(source, qpos) -> float:
    mi = ModelIsotropy(source)
    a = mi.actuation(qpos).A
    ref = forward_dynamics_columns(source, qpos)
    norms = np.linalg.norm(ref, axis=0)
    assert (norms > 0).all(), "every actuator of these models moves the centre of mass"
    rel = np.linalg.norm(a - ref, axis=0) / norms
    assert rel.max() <= FD_RTOL, (source, rel.max())
    return float(rel.max())


def _shipped_configurations(source: str):
    mi = ModelIsotropy(source)
    from codesign.bench.isotropy import random_configurations

    return [mi.configuration(), *random_configurations(mi, 2, seed=5)]


@pytest.mark.parametrize("name", list(SHIPPED_MODELS))
def test_columns_match_forward_dynamics_on_shipped_models(name):
    pytest.importorskip(SHIPPED_MODELS[name][0])
    for q in _shipped_configurations(name):
        _fd_check(name, q)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.xml")), ids=lambda p: p.stem)
def test_columns_match_forward_dynamics_on_example_models(path):
    _fd_check(path, ModelIsotropy(path).configuration("hover"))


def test_columns_match_forward_dynamics_on_exported_argus(exported):
    mi = ModelIsotropy(exported["random:12:7"])
    _fd_check(exported["random:12:7"], _random_legs(mi, np.random.default_rng(2)))


TRANSMISSIONS = """
<mujoco>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint name="root"/>
      <geom type="box" size="0.2 0.1 0.05" mass="3"/>
      <site name="anchor" pos="0.2 0 0"/>
      <body name="arm" pos="0.2 0 0">
        <joint name="shoulder" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.5"/>
        <site name="crank" pos="0.1 0 0"/>
        <body name="forearm" pos="0.3 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" armature="0.01"/>
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.3"/>
          <site name="tip" pos="0.25 0 0"/>
          <body name="tail" pos="0.25 0 0">
            <joint name="passive" type="hinge" axis="0 0 1" stiffness="5"/>
            <geom type="sphere" size="0.03" mass="0.2" pos="0.05 0 0"/>
          </body>
        </body>
      </body>
      <body name="slider" pos="-0.2 0 0">
        <joint name="slide" type="slide" axis="1 0 0"/>
        <geom type="box" size="0.03 0.03 0.03" mass="0.4"/>
        <site name="slider" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="cable">
      <site site="anchor"/>
      <site site="tip"/>
    </spatial>
  </tendon>
  <actuator>
    <motor name="shoulder" joint="shoulder" gear="2" ctrlrange="-3 3"/>
    <position name="elbow" joint="elbow" kp="50" ctrlrange="-1 1"/>
    <motor name="cable" tendon="cable" ctrlrange="-20 0"/>
    <general name="crank" cranksite="crank" slidersite="slider" cranklength="0.45" ctrlrange="-5 5"/>
    <motor name="push" joint="slide" ctrlrange="0 10"/>
  </actuator>
</mujoco>
"""


def test_joint_tendon_slider_crank_and_passive_dofs_go_through_one_path():
    model = mujoco.MjModel.from_xml_string(TRANSMISSIONS)
    q = model.qpos0.copy()
    q[7:10] = [0.4, -0.7, 0.3]
    _fd_check(model, q)
    act = ModelIsotropy(model).actuation(q)
    # The passive hinge has no column but its inertia is in M: welding it changes the elbow column.
    welded = mujoco.MjModel.from_xml_string(TRANSMISSIONS.replace('<joint name="passive" type="hinge" axis="0 0 1" stiffness="5"/>', ""))
    qw = np.delete(q, 7 + 2)
    assert np.linalg.norm(ModelIsotropy(welded).actuation(qw).A[:, 1] - act.A[:, 1]) > 1e-6 * np.linalg.norm(act.A[:, 1])


def test_effort_bounds_follow_the_transmission_and_its_state():
    model = mujoco.MjModel.from_xml_string(TRANSMISSIONS)
    q = model.qpos0.copy()
    q[8] = 0.3  # elbow angle, rad
    act = ModelIsotropy(model).actuation(q)
    # motor: gain 1 over ctrlrange; position servo: kp (ctrl - q); one-sided cable and pusher.
    np.testing.assert_allclose(act.lower[[0, 2, 3, 4]], [-3, -20, -5, 0])
    np.testing.assert_allclose(act.upper[[0, 2, 3, 4]], [3, 0, 5, 10])
    np.testing.assert_allclose([act.lower[1], act.upper[1]], [50 * (-1 - 0.3), 50 * (1 - 0.3)], rtol=1e-12)
    r = ModelIsotropy(model).report(q)
    assert r.unilateral.tolist() == [False, False, True, False, True]


def test_forcerange_clips_and_a_one_sided_joint_actuator_is_unilateral():
    xml = TRANSMISSIONS.replace('<motor name="shoulder" joint="shoulder" gear="2" ctrlrange="-3 3"/>',
                                '<motor name="shoulder" joint="shoulder" gear="2" ctrlrange="-3 3" forcerange="0 2"/>')
    act = ModelIsotropy(mujoco.MjModel.from_xml_string(xml)).actuation(mujoco.MjModel.from_xml_string(xml).qpos0)
    assert (act.lower[0], act.upper[0]) == (0.0, 2.0)
    # A joint's actuatorfrcrange clips the gear-scaled force at the joint: +-4 N m over gear 2.
    xml = TRANSMISSIONS.replace('<joint name="shoulder" type="hinge" axis="0 1 0"/>',
                                '<joint name="shoulder" type="hinge" axis="0 1 0" actuatorfrcrange="-4 4"/>')
    model = mujoco.MjModel.from_xml_string(xml)
    act = ModelIsotropy(model).actuation(model.qpos0)
    assert (act.lower[0], act.upper[0]) == (-2.0, 2.0)
    q = model.qpos0.copy()
    q[7:10] = [0.4, -0.7, 0.3]  # bent, so that the cable has a lever arm
    _fd_check(model, q)


def test_trajectory_agrees_with_one_configuration_at_a_time():
    model = mujoco.MjModel.from_xml_string(TRANSMISSIONS)
    mi = ModelIsotropy(model)
    rng = np.random.default_rng(4)
    qs = np.tile(model.qpos0, (6, 1))
    qs[:, 7:] += rng.uniform(-1, 1, (6, model.nq - 7))
    traj = mi.trajectory(qs, 256)
    for k, q in enumerate(qs):
        r = mi.report(q, 256)
        assert traj["eta"][k] == pytest.approx(r.eta, abs=1e-12)
        assert traj["eta_exact"][k] == pytest.approx(r.eta_exact, abs=1e-12)
        assert traj["a_max_exact"][k] == pytest.approx(r.a_max_exact, rel=1e-12)


def test_base_option_holds_the_named_joints():
    model = mujoco.MjModel.from_xml_string(TRANSMISSIONS)
    free = ModelIsotropy(model, base=())
    # Nothing held: internal actuators cannot move the centre of mass of a floating robot.
    act = free.actuation(model.qpos0)
    assert np.abs(act.A[:, [0, 1, 3]]).max() < 1e-12
    with pytest.raises(UserError, match="no joint 'rot'"):
        ModelIsotropy(model, base=["rot"])


def _singular_model(tmp_path: Path) -> Path:
    model = mujoco.MjModel.from_xml_string(TRANSMISSIONS)
    tail = model.body("tail").id
    model.body_mass[tail] = 0.0
    model.body_inertia[tail] = 0.0
    path = tmp_path / "singular.mjb"
    mujoco.mj_saveModel(model, str(path), None)
    return path


def test_bad_models_raise_user_errors(tmp_path):
    with pytest.raises(UserError, match="no actuators"):
        ModelIsotropy(mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='1'/></body></worldbody></mujoco>"))
    with pytest.raises(UserError, match="singular mass matrix.*passive"):
        ModelIsotropy(_singular_model(tmp_path)).actuation(mujoco.MjModel.from_xml_string(TRANSMISSIONS).qpos0)
    with pytest.raises(UserError, match="no keyframe 'stand'.*no keyframes"):
        ModelIsotropy(mujoco.MjModel.from_xml_string(TRANSMISSIONS)).configuration("stand")
    unbounded = TRANSMISSIONS.replace('gear="2" ctrlrange="-3 3"', 'gear="2" ctrllimited="false"')
    with pytest.raises(UserError, match="'shoulder' has an unbounded effort"):
        ModelIsotropy(mujoco.MjModel.from_xml_string(unbounded)).actuation(mujoco.MjModel.from_xml_string(unbounded).qpos0)
    # A dcmotor's effort bound is its saturation, compiled into forcerange; without one there is none.
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b")
    body.add_freejoint(name="root")
    body.add_geom(size=[0.1, 0, 0], mass=1)
    leg = body.add_body(name="leg", pos=[0.2, 0, 0])
    leg.add_joint(name="slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    leg.add_geom(size=[0.05, 0, 0], mass=0.2)
    spec.add_actuator(name="motor", target="slide", trntype=mujoco.mjtTrn.mjTRN_JOINT).set_to_dcmotor(
        motorconst=[0.1, 0.1], resistance=1.0)
    dc = spec.compile()
    with pytest.raises(UserError, match="'motor' has an unbounded effort.*without a forcerange"):
        ModelIsotropy(dc).actuation(dc.qpos0)
    with pytest.raises(UserError, match=r"qpos must have shape \(11,\)"):
        ModelIsotropy(mujoco.MjModel.from_xml_string(TRANSMISSIONS)).actuation(np.zeros(3))


def test_model_sources(tmp_path):
    assert is_model_source("a.xml") and is_model_source("b.MJB") and is_model_source("gymnasium:ant")
    assert not is_model_source("dodecahedron") and not is_model_source("thomson:20")
    with pytest.raises(UserError, match="no such model file"):
        resolve_model(tmp_path / "missing.xml")
    with pytest.raises(UserError, match="unknown model 'gymnasium:antt'.*did you mean 'gymnasium:ant'"):
        resolve_model("gymnasium:antt")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='nothing'/></body></worldbody></mujoco>")
    with pytest.raises(UserError, match="MuJoCo cannot load it"):
        ModelIsotropy(bad)


def test_mujocos_load_error_is_whole_and_its_warnings_are_not_printed(tmp_path, capfd):
    """MuJoCo's message is kept whole (its line number is on its second line), on one line; a garbage .mjb
    prints no WARNING line of MuJoCo's C callback before the error, its warning joins the error instead."""
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco>\n<worldbody>\n<body>\n<geom size='1'\n</body></worldbody></mujoco>\n")
    with pytest.raises(UserError) as err:
        ModelIsotropy(broken)
    assert "\n" not in str(err.value) and "XML parse error 6: " in str(err.value) and "Line number=4" in str(err.value)
    garbage = tmp_path / "garbage.mjb"
    garbage.write_bytes(b"garbage")
    with pytest.raises(UserError) as err:
        ModelIsotropy(garbage)
    assert str(err.value) == (f"{garbage}: MuJoCo cannot load it: mj_loadModel: failed to load from mjb "
                              "(MuJoCo warned: Model file has an incomplete header)")
    out, errors = capfd.readouterr()
    assert "WARNING" not in out + errors
    assert mujoco.get_mju_user_warning() is None  # MuJoCo's own handler is back


def test_robot_descriptions_names(monkeypatch):
    pytest.importorskip("robot_descriptions")
    with pytest.raises(UserError, match="robot_descriptions has no description 'no_such_robot'"):
        resolve_model("robot_descriptions:no_such_robot")
    import codesign.sim.model_isotropy as mod

    monkeypatch.setattr(mod.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(UserError, match=r"needs the robots extra \(pip install 'codesign\[robots\]'\)"):
        resolve_model("robot_descriptions:go2_mj_description")


@pytest.mark.slow  # the first use clones all of Menagerie
def test_robot_descriptions_menagerie_go2():
    """With the robots extra and network access, Go2 from Menagerie loads; skips cleanly otherwise."""
    pytest.importorskip("robot_descriptions")
    try:
        path = resolve_model("robot_descriptions:go2_mj_description")
    except Exception as exc:  # noqa: BLE001 (a download failure of any kind means: no Menagerie here)
        pytest.skip(f"Menagerie not available: {type(exc).__name__}: {str(exc)[:80]}")
    r = model_isotropy(path, keyframe="home")
    assert r.actuation.n == 12 and 0.0 < r.eta_exact <= r.eta < 1.0
