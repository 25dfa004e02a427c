"""``codesign isotropy`` and ``codesign bench isotropy`` from the command line."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from codesign.cli.main import main
from codesign.morphology import ACCEPTED_SPECS, polyhedron, random_directions, save, thomson_energy

KEYS = {"n_legs", "eta", "eta_exact", "a_min", "a_max", "eta_ellipsoid", "eta_mvee", "ellipsoid_eigenvalues", "thomson_energy"}


def _check_dodecahedron(doc: dict) -> None:
    assert KEYS <= set(doc)
    assert doc["n_legs"] == 20
    assert round(doc["eta"], 2) == 0.91
    assert math.isclose(doc["eta_exact"], math.sqrt(5 / 6), rel_tol=1e-12)
    a_max_exact = 2 * (3 + math.sqrt(5)) * 375.0
    assert math.sqrt(5 / 6) * a_max_exact <= doc["a_min"] <= doc["a_max"] <= a_max_exact * (1 + 1e-12)
    assert math.isclose(doc["eta"], doc["a_min"] / doc["a_max"], rel_tol=1e-12)
    assert doc["eta_ellipsoid"] == pytest.approx(1.0, abs=1e-12)
    assert doc["eta_mvee"] == pytest.approx(1.0, abs=1e-4)
    assert len(doc["ellipsoid_eigenvalues"]) == 3
    np.testing.assert_allclose(doc["ellipsoid_eigenvalues"], 20 * 375.0**2 / 3, rtol=1e-12)
    assert math.isclose(doc["thomson_energy"], thomson_energy(polyhedron("dodecahedron").directions), rel_tol=1e-12)


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err.rstrip("\n")


def test_json_in_process(capsys):
    assert main(["isotropy", "dodecahedron", "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert out.count("\n") == 1  # one JSON object on one line
    _check_dodecahedron(json.loads(out))


def test_json_subprocess():
    proc = subprocess.run([sys.executable, "-m", "codesign.cli.main", "isotropy", "dodecahedron", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    _check_dodecahedron(json.loads(proc.stdout))


def test_console_script_is_installed():
    script = Path(sys.executable).with_name("codesign")
    if not script.exists():
        pytest.skip("console script not installed next to this interpreter")
    proc = subprocess.run([str(script), "isotropy", "cube", "--json", "--no-mvee"], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["n_legs"] == 8 and math.isclose(doc["eta_exact"], 1 / math.sqrt(2), rel_tol=1e-12)


def test_readable_summary(capsys):
    assert main(["isotropy", "dodecahedron"]) == 0
    out, _ = capsys.readouterr()
    assert out.startswith("dodecahedron: 20 legs (bilateral), min leg angle 41.8 deg\n")
    assert "eta = 0.9137 (K = 2048 directions), exact 0.912871" in out
    assert "Loewner-John" in out and "Thomson energy" in out


def test_options(capsys, tmp_path):
    assert main(["isotropy", "thomson:12", "--directions", "512", "--no-mvee", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_directions"] == 512 and "eta_mvee" not in doc
    assert math.isclose(doc["eta_exact"], math.sqrt((5 + math.sqrt(5)) / 10), rel_tol=1e-7)
    assert main(["isotropy", "cube", "--kind", "rotor", "--json", "--no-mvee"]) == 0
    assert math.isclose(json.loads(capsys.readouterr().out)["eta_exact"], 1 / math.sqrt(2), rel_tol=1e-12)
    path = save(random_directions(9, 2).with_force_limits(np.linspace(100, 300, 9)), tmp_path / "legs.json")
    assert main(["isotropy", str(path), "--json", "--no-mvee"]) == 0
    assert json.loads(capsys.readouterr().out)["n_legs"] == 9


def test_unknown_spec(capsys):
    from codesign.sim.model_isotropy import model_forms

    err = _one_line_error(capsys, ["isotropy", "sphere"])
    # isotropy takes MuJoCo models too: the model forms are listed beside the morphology SPECs.
    assert err == (f"codesign isotropy: error: unknown morphology 'sphere'; accepted: {ACCEPTED_SPECS}; or a MuJoCo "
                   f"model: {model_forms()}")


def test_a_mistyped_model_name_is_told_the_model_forms(capsys):
    err = _one_line_error(capsys, ["isotropy", "gymnasium:Ant-v5"])
    for form in ("gymnasium:ant", "dm_control:quadruped", "robot_descriptions:NAME", "MJCF .xml", ".mjb"):
        assert form in err
    assert err.endswith("(did you mean 'gymnasium:ant'?)")


def test_missing_file(capsys, tmp_path):
    missing = tmp_path / "nope.json"
    err = _one_line_error(capsys, ["isotropy", str(missing)])
    assert err == f"codesign isotropy: error: {missing}: no such file; accepted: {ACCEPTED_SPECS}"


def test_bad_file_and_arguments(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert _one_line_error(capsys, ["isotropy", str(bad)]) == \
        f"codesign isotropy: error: {bad}: invalid JSON at line 1: Expecting property name enclosed in double quotes"
    assert _one_line_error(capsys, ["isotropy", "thomson:3"]) == \
        "codesign isotropy: error: thomson: leg count must be >= 4, got 3"
    assert _one_line_error(capsys, ["isotropy", "cube", "--directions", "1"]) == \
        "codesign isotropy: error: --directions must be >= 2, got 1"


def test_unknown_spec_subprocess_has_no_traceback():
    proc = subprocess.run([sys.executable, "-m", "codesign.cli.main", "isotropy", "sphere"], capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("codesign isotropy: error: unknown morphology 'sphere'")


def test_bench_isotropy_json(capsys, monkeypatch):
    # The bench pins BLAS to one thread through the environment; keep that out of other tests.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(var, os.environ.get(var, "1"))
    assert main(["bench", "isotropy", "--batch", "200", "--repeat", "1", "--json"]) == 0
    out, _ = capsys.readouterr()
    doc = json.loads(out)
    for key in ("baseline_per_s", "sampled_per_s", "exact_per_s", "sampled_speedup", "exact_speedup"):
        assert doc[key] > 0 and math.isfinite(doc[key]), key
    assert doc["legs"] == 20 and doc["directions"] == 2048 and doc["batch"] == 200
    assert doc["sampled_max_abs_diff_vs_baseline"] < 1e-12  # same formula, same lattice
    assert doc["exact_le_sampled"] is True
    assert 0 < doc["mean_eta_exact"] <= doc["mean_eta_sampled"] < 1


def test_bench_isotropy_text_and_errors(capsys):
    assert main(["bench", "isotropy", "--batch", "50", "--repeat", "1", "--legs", "8", "--directions", "256"]) == 0
    out, _ = capsys.readouterr()
    assert out.startswith("isotropy batch: 50 random 8-leg morphologies, K = 256, one thread, best of 1\n")
    assert "baseline einsum" in out and "sampled (batch)" in out and "exact   (batch)" in out
    assert _one_line_error(capsys, ["bench", "isotropy", "--legs", "3"]) == \
        "codesign bench: error: --legs must be >= 4, --batch and --repeat >= 1"
