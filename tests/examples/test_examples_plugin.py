"""The example plug-in (``examples/plugin``) registers a controller through the ``codesign.plugins``
entry point; the command line lists it and a quick study runs with it under Ray."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
PLUGIN = REPO / "examples" / "plugin"

SPACE = """\
leg_counts: [12]
families:
  - type: perturbed
    base: fibonacci
    scale_rad: [0.0, 0.3]
"""

STUDY = """\
name: plug
search_space: space.yaml
n_trials: 2
objectives:
  - {metric: tracking_error_mps, task: flat, direction: minimize}
tasks: [flat]
task_overrides:
  flat: {duration_s: 1.5, metric_start_s: 0.5}
controllers:
  - {type: example-zero, scale: 0.5}
  - {type: prior}
evaluation: {episodes: 2}
executor: {type: ray, workers: 1}
output: out
"""


def _site_with_plugin(site: Path) -> Path:
    """``site`` holding the example plug-in as an installed distribution (its package and a dist-info
    with the entry point), which is what ``pip install`` leaves and what importlib.metadata reads."""
    site.mkdir(parents=True, exist_ok=True)
    pkg = site / "codesign_example_plugin"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text((PLUGIN / "codesign_example_plugin" / "__init__.py").read_text())
    info = site / "codesign_example_plugin-0.1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: codesign-example-plugin\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[codesign.plugins]\nexample = codesign_example_plugin:register\n")
    return site


def _env(site: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}


def _codesign(*args: str, env: dict[str, str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "codesign.cli.main", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)


def _run_study(tmp_path: Path, env: dict[str, str]) -> None:
    (tmp_path / "space.yaml").write_text(SPACE)
    (tmp_path / "plug.yaml").write_text(STUDY)
    out = _codesign("run", "plug.yaml", env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    evals = pd.read_parquet(tmp_path / "out" / "evaluations.parquet")
    done = pd.read_parquet(tmp_path / "out" / "trials.parquet").query("state == 'COMPLETE'")
    assert len(done) == 2
    assert sorted(evals.controller.unique()) == ["example-zero", "prior"]
    assert (evals.groupby("trial").size() == 2).all()
    zero = evals[evals.controller == "example-zero"]
    assert (zero.controller_type == "example-zero").all() and (zero.episodes == 2).all()
    assert all(json.loads(s) == {"scale": 0.5} for s in zero.controller_settings)
    # Holding the legs at home, the body does not roll: most of the command is left as error.
    assert (zero.tracking_error_mps > 0.5).all()
    # The objective reads the first controller's score.
    assert sorted(done.objective_tracking_error_mps) == pytest.approx(sorted(zero.tracking_error_mps))


@pytest.mark.slow  # starts a local Ray instance (11-19 s on 2 cores); run with -m slow
def test_the_example_plugin_registers_its_controller_and_runs_a_study_under_ray(tmp_path):
    pytest.importorskip("ray")
    env = _env(_site_with_plugin(tmp_path / "site"))
    listed = _codesign("plugins", "--json", env=env, cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    data = json.loads(listed.stdout)
    zero = [r for r in data["registered"] if r["name"] == "example-zero"]
    assert zero == [{"kind": "controller", "name": "example-zero", "origin": "plugin example (codesign-example-plugin 0.1.0)",
                     "description": "example plug-in: every leg's target at zero", "learned": False}]
    assert "example" in data["plugins"]
    _run_study(tmp_path, env)


def test_the_quick_study_is_switched_to_the_plugins_controller_from_the_command_line(tmp_path):
    env = _env(_site_with_plugin(tmp_path / "site"))
    out = _codesign("run", str(REPO / "studies" / "quick.yaml"), "--check", "--set", "controllers=[{type: example-zero}]",
                    env=env, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    spec = yaml.safe_load(out.stdout)
    assert spec["controllers"] == [{"type": "example-zero", "scale": 1.0}] and "training" not in spec


def test_a_broken_plugin_is_named_in_one_line(tmp_path):
    site = _site_with_plugin(tmp_path / "site")
    (site / "codesign_example_plugin" / "__init__.py").write_text("raise ImportError('no such thing')\n")
    out = _codesign("plugins", env=_env(site), cwd=tmp_path, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "codesign plugins: error: plugin example (codesign-example-plugin 0.1.0) (codesign_example_plugin:register) "
        "failed to load: ImportError: no such thing"]


@pytest.mark.slow
def test_the_example_plugin_installs_with_pip_and_runs_a_study(tmp_path):
    pytest.importorskip("ray")
    site = tmp_path / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(PLUGIN)],
                         capture_output=True, text=True, timeout=600)
    assert pip.returncode == 0, pip.stderr
    _run_study(tmp_path, _env(site))


def test_the_plugin_docs_page_shows_the_example():
    page = (REPO / "docs" / "controllers.md").read_text()
    assert 'example = "codesign_example_plugin:register"' in page and "example-zero" in page
    # The page's controller is the example's own code, not a copy that could drift.
    source = (PLUGIN / "codesign_example_plugin" / "__init__.py").read_text()
    cls = "class ZeroController" + source.split("class ZeroController")[1].split("\n\n\ndef register")[0]
    assert cls.strip() in page
    # So is its entry point, which registers without replace=True (a plug-in takes no other's name).
    register = "def register" + source.split("\ndef register")[1]
    assert register.strip() in page and "replace=True" not in register
