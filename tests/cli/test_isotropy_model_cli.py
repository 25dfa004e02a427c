"""``codesign isotropy MODEL``, its trajectory mode, ``codesign figures isotropy-gallery`` and
``codesign bench isotropy --model`` from the command line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pyarrow.parquet as pq
import pytest

from codesign.cli.main import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "models"
QUADROTOR = str(EXAMPLES / "quadrotor.xml")
OCTOROTOR = str(EXAMPLES / "cube_octorotor.xml")


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err.rstrip("\n")


def test_json_on_the_quadrotor(capsys):
    assert main(["isotropy", QUADROTOR, "--keyframe", "hover", "--json"]) == 0
    out, _ = capsys.readouterr()
    doc = json.loads(out)
    assert doc["eta"] == 0.0 and doc["eta_exact"] == 0.0
    assert doc["n_actuators"] == 4 and doc["n_unilateral"] == 4 and doc["n_external"] == 4
    assert doc["base_joints"] == ["root"] and doc["keyframe"] == "hover"
    assert math.isclose(doc["a_max_exact_mps2"], 32.0 / doc["mass_kg"], rel_tol=1e-12)
    assert np.shape(doc["A_mps2_per_effort"]) == (3, 4)


def test_check_against_forward_dynamics(capsys):
    assert main(["isotropy", OCTOROTOR, "--keyframe", "hover", "--check", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["forward_dynamics_max_rel_error"] <= 1e-8
    assert main(["isotropy", OCTOROTOR, "--keyframe", "hover", "--check"]) == 0
    assert "forward dynamics   max relative column error" in capsys.readouterr().out


def test_text_on_the_octorotor_matches_the_rotor_spec(capsys):
    assert main(["isotropy", OCTOROTOR, "--keyframe", "hover"]) == 0
    model_out = capsys.readouterr().out
    assert main(["isotropy", "cube", "--kind", "rotor", "--no-mvee", "--json"]) == 0
    analytic = json.loads(capsys.readouterr().out)
    assert "8 actuators (8 unilateral, 8 external forces)" in model_out
    assert f"exact {analytic['eta_exact']:.6f}" in model_out


def test_qpos_file_and_base_none(tmp_path, capsys):
    q = tmp_path / "q.npy"
    np.save(q, mujoco.MjModel.from_xml_path(OCTOROTOR).key_qpos[0])
    assert main(["isotropy", OCTOROTOR, "--qpos", str(q), "--json"]) == 0
    held = json.loads(capsys.readouterr().out)
    assert main(["isotropy", OCTOROTOR, "--qpos", str(q), "--base", "none", "--json"]) == 0
    free = json.loads(capsys.readouterr().out)
    # Nothing held: J_c M^-1 of the floating drone itself gives the same F / m columns the
    # external-force rule does.
    assert held["n_external"] == 8 and free["n_external"] == 0 and free["base_joints"] == []
    np.testing.assert_allclose(free["A_mps2_per_effort"], held["A_mps2_per_effort"], rtol=0, atol=1e-12)


def _write(path: Path, xml: str) -> str:
    path.write_text(xml)
    return str(path)


def test_bad_models_give_one_line(tmp_path, capsys):
    bare = _write(tmp_path / "bare.xml", "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
    assert "no actuators" in _one_line_error(capsys, ["isotropy", bare])
    model = mujoco.MjModel.from_xml_path(QUADROTOR)
    model.body_mass[1] = 0.0
    model.body_inertia[1] = 0.0
    singular = tmp_path / "massless.mjb"
    mujoco.mj_saveModel(model, str(singular), None)
    # Massless: no mass to divide by (the robot is one body, so M has nothing else to be singular in).
    assert "no mass" in _one_line_error(capsys, ["isotropy", str(singular)])
    arm = mujoco.MjModel.from_xml_string("""<mujoco><worldbody><body><joint name="j0" type="hinge"/>
        <geom size="0.1" mass="1"/><body name="tip" pos="1 0 0"><joint name="j1" type="hinge"/>
        <geom size="0.1" mass="1"/></body></body></worldbody><actuator><motor joint="j0" ctrlrange="-1 1"/></actuator></mujoco>""")
    arm.body_mass[arm.body("tip").id] = 0.0
    arm.body_inertia[arm.body("tip").id] = 0.0
    mujoco.mj_saveModel(arm, str(tmp_path / "arm.mjb"), None)
    assert "singular mass matrix" in _one_line_error(capsys, ["isotropy", str(tmp_path / "arm.mjb")])
    assert "no keyframe 'stand'; its keyframes are hover" in _one_line_error(capsys, ["isotropy", QUADROTOR, "--keyframe", "stand"])
    assert "no such model file" in _one_line_error(capsys, ["isotropy", str(tmp_path / "none.xml")])
    assert "--kind applies to morphology specs" in _one_line_error(capsys, ["isotropy", QUADROTOR, "--kind", "rotor"])
    assert "--keyframe applies to MuJoCo models" in _one_line_error(capsys, ["isotropy", "cube", "--keyframe", "home"])
    assert "--figure needs --trajectory" in _one_line_error(capsys, ["isotropy", QUADROTOR, "--figure", str(tmp_path / "f.png")])


@pytest.fixture(scope="module")
def dodeca_xml(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("argus") / "dodecahedron.xml"
    assert main(["model", "dodecahedron", "-o", str(path)]) == 0
    return str(path)


def test_trajectory_table_and_figure(tmp_path, capsys, dodeca_xml):
    model = mujoco.MjModel.from_xml_path(dodeca_xml)
    rng = np.random.default_rng(0)
    qs = np.tile(model.qpos0, (40, 1))
    quats = rng.standard_normal((40, 4))
    qs[:, 3:7] = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    qs[:, 7:] = rng.uniform(-0.1, 0.1, (40, model.nq - 7))
    traj = tmp_path / "q.npy"
    np.save(traj, qs)
    capsys.readouterr()
    out, fig = tmp_path / "eta.parquet", tmp_path / "eta.png"
    assert main(["isotropy", dodeca_xml, "--trajectory", str(traj), "-o", str(out), "--figure", str(fig),
                 "--timestep", "0.02", "--directions", "512", "--instants", "3"]) == 0
    table = pq.read_table(out).to_pandas()
    assert list(table.columns) == ["step", "time_s", "eta", "a_min_mps2", "a_max_mps2", "eta_exact",
                                   "a_min_exact_mps2", "a_max_exact_mps2"]
    assert len(table) == 40
    np.testing.assert_allclose(table["time_s"], np.arange(40) * 0.02)
    # The exact eta of a rotated dodecahedron is sqrt(5/6) whatever the legs and orientation; the
    # sampled one moves with the lattice.
    np.testing.assert_allclose(table["eta_exact"], math.sqrt(5 / 6), rtol=1e-9)
    assert table["eta"].std() > 0 and (table["eta"] >= table["eta_exact"] - 1e-12).all()
    assert fig.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out
    bad = tmp_path / "bad.npy"
    np.save(bad, qs[:, :5])
    assert "qpos must have shape" in _one_line_error(capsys, ["isotropy", dodeca_xml, "--trajectory", str(bad)])


def test_isotropy_gallery(tmp_path, capsys):
    out = tmp_path / "gallery.png"
    assert main(["figures", "isotropy-gallery", f"{QUADROTOR}@hover", OCTOROTOR, "dodecahedron", "-o", str(out),
                 "--directions", "256"]) == 0
    assert out.stat().st_size > 10_000
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert "no keyframe 'x'" in _one_line_error(capsys, ["figures", "isotropy-gallery", f"{QUADROTOR}@x", "-o", str(out)])
    assert "-o OUT.png" in _one_line_error(capsys, ["figures", "isotropy-gallery", QUADROTOR])
    assert "expected one results folder" in _one_line_error(capsys, ["figures", "a", "b"])


def test_bench_model_json(capsys, dodeca_xml):
    assert main(["bench", "isotropy", "--model", dodeca_xml, "--batch", "30", "--repeat", "1", "--directions", "256",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["actuators"] == 20 and doc["configurations"] == 30
    assert doc["batched_per_s"] > 0 and doc["baseline_per_s"] > 0
    assert doc["max_abs_diff_eta_vs_baseline"] < 1e-12 and doc["max_abs_diff_eta_exact_vs_baseline"] < 1e-12


@pytest.mark.slow
def test_bench_model_rate_on_a_12_actuator_quadruped(capsys):
    """The issue's goal: >= 1,000 configurations/s (sampled and exact eta) for a 12-actuator quadruped."""
    pytest.importorskip("dm_control")
    assert main(["bench", "isotropy", "--model", "dm_control:quadruped", "--batch", "2000", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["actuators"] == 12 and doc["batched_per_s"] >= 1000


def test_episode_of_our_robot_under_a_controller(tmp_path, capsys):
    out = tmp_path / "episode.parquet"
    assert main(["isotropy", "octahedron", "--episode", "0", "-o", str(out), "--directions", "256", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    table = pq.read_table(out).to_pandas()
    assert doc["configurations"] == len(table) > 10
    np.testing.assert_allclose(np.diff(table["time_s"]), table["time_s"].iloc[1], rtol=1e-12)
    # Legs' masses cancel and a rotation moves nothing over the whole sphere: the exact eta of the
    # episode's (randomised) force limits holds along the whole rollout.
    assert table["eta_exact"].max() - table["eta_exact"].min() < 1e-9
    assert 0.5 < table["eta_exact"].iloc[0] <= 1.0
    assert "--episode needs -o" in _one_line_error(capsys, ["isotropy", "octahedron", "--episode", "0"])
    assert "give a morphology SPEC" in _one_line_error(capsys, ["isotropy", QUADROTOR, "--episode", "0", "-o", str(out)])
    assert "--policy needs --episode" in _one_line_error(capsys, ["isotropy", "octahedron", "--policy", "prior"])


def test_a_rank_deficient_model_has_no_weakest_direction(capsys):
    """All four rotors push along z: the weakest acceleration is 0 on the whole plane, so there is no
    direction to print (not the zero vector)."""
    assert main(["isotropy", QUADROTOR, "--keyframe", "hover"]) == 0
    text = capsys.readouterr().out
    assert "min 0 m/s^2 along undefined" in text and "(+0.000, +0.000, +0.000)" not in text
    assert main(["isotropy", QUADROTOR, "--keyframe", "hover", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["u_min_exact"] is None and doc["u_max_exact"] == [0.0, 0.0, 1.0]
