"""``codesign model`` (MJCF and geometry report) and ``codesign bench sim``."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from codesign.cli.main import main


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_model_json_report(capsys):
    rc, out, err = _run(capsys, "model", "dodecahedron", "--json")
    assert rc == 0 and err == ""
    report = json.loads(out)
    assert {"n_legs", "mass_kg", "span_retracted_m", "span_home_m", "span_extended_m", "min_leg_angle_deg",
            "feet_clear"} <= set(report)
    assert report["n_legs"] == 20
    assert report["mass_kg"] == pytest.approx(23.0, abs=1e-9)
    assert report["span_retracted_m"] == pytest.approx(0.95, abs=1e-9)
    assert report["span_extended_m"] == pytest.approx(1.37, abs=1e-9)
    assert report["span_retracted_m"] < report["span_home_m"] < report["span_extended_m"]
    assert report["min_leg_angle_deg"] == pytest.approx(41.81, abs=0.01)
    assert report["feet_clear"] is True


def test_model_json_for_another_spec(capsys):
    rc, out, _ = _run(capsys, "model", "icosahedron", "--json")
    assert rc == 0
    report = json.loads(out)
    assert report["n_legs"] == 12 and report["mass_kg"] == pytest.approx(15.24, abs=1e-9)


def test_model_text_report(capsys):
    rc, out, err = _run(capsys, "model", "dodecahedron")
    assert rc == 0 and err == ""
    assert out.splitlines()[0] == "dodecahedron: 20 legs, 23.00 kg"
    assert "0.950 / 1.160 / 1.370 m" in out


def test_model_output_writes_loadable_mjcf(tmp_path, capsys):
    path = tmp_path / "sub" / "argus.xml"
    path.parent.mkdir()  # codesign creates no folder the user did not ask for
    rc, out, err = _run(capsys, "model", "dodecahedron", "--output", str(path))
    assert rc == 0 and err == ""
    assert out.strip() == f"wrote {path} (20 legs, 23.00 kg)"
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nq == 7 + 20 and m.nu == 20
    assert m.body_mass.sum() == pytest.approx(23.0, abs=1e-9)
    np.testing.assert_allclose(m.actuator_ctrlrange, np.tile([-0.105, 0.105], (20, 1)))
    assert m.opt.timestep == 0.005
    assert [p.name for p in path.parent.iterdir()] == ["argus.xml"]  # no temporary file left behind


def test_model_output_and_json_together(tmp_path, capsys):
    path = tmp_path / "a.XML"  # the suffix check ignores case
    rc, out, _ = _run(capsys, "model", "octahedron", "-o", str(path), "--json")
    assert rc == 0
    assert json.loads(out)["n_legs"] == 6
    assert mujoco.MjModel.from_xml_path(str(path)).nu == 6


@pytest.mark.parametrize("name", ["robot.txt", "robot", "robot.xml.json"])
def test_model_output_with_a_bad_suffix(tmp_path, capsys, name):
    path = tmp_path / name
    rc, out, err = _run(capsys, "model", "dodecahedron", "--output", str(path))
    assert rc == 2 and out == ""
    assert err == f"codesign model: error: --output: expected a .xml file, got {path}\n"
    assert list(tmp_path.iterdir()) == []


def test_model_with_a_bad_spec(capsys):
    rc, out, err = _run(capsys, "model", "no_such_polyhedron", "--json")
    assert rc == 2 and out == ""
    assert err.startswith("codesign model: error: ") and err.count("\n") == 1


def test_bench_sim_json(capsys):
    rc, out, err = _run(capsys, "bench", "sim", "dodecahedron", "--episodes", "4", "--raw-episodes", "2", "--json")
    assert rc == 0
    result = json.loads(out)
    keys = {"steps_per_s", "episodes", "wall_s", "raw_steps_per_s", "speedup", "sim_steps", "raw_episodes"}
    assert keys <= set(result)
    assert result["episodes"] == 4 and result["raw_episodes"] == 2
    assert result["sim_steps"] == 4 * 125 * 8  # 5 s of flat at 25 Hz, 8 substeps
    assert result["steps_per_s"] > 0 and result["raw_steps_per_s"] > 0 and result["wall_s"] > 0
    assert result["speedup"] == pytest.approx(result["steps_per_s"] / result["raw_steps_per_s"])
    assert result["diverged_episodes"] == 0


def test_bench_sim_rejects_zero_episodes(capsys):
    rc, out, err = _run(capsys, "bench", "sim", "dodecahedron", "--episodes", "0", "--json")
    assert rc == 2 and out == ""
    assert err == "codesign bench: error: --episodes: an integer >= 1, got 0\n"
