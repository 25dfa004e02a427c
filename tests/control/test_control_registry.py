"""A controller written in one file, made a plug-in by its entry point and nothing else: the command
line lists it with its origin, a quick study runs it, and the controller contract suite holds it to
the contract without a line of the suite naming it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from codesign.registry import BUILTIN

REPO = Path(__file__).resolve().parents[2]

# The whole controller: one module, registered when it is imported.
MODULE = '''\
"""Every leg held at one level of its stroke: a controller in one file."""

from dataclasses import dataclass

import numpy as np

from codesign.control.base import (
    Agent, Controller, ControllerSettings, Learned, read_settings, register_controller, write_settings,
)


@dataclass(frozen=True)
class HoldSettings(ControllerSettings):
    level: float = 0.25


class HoldAgent(Agent):
    def __init__(self, settings):
        self.settings = settings

    def act(self, session):
        return np.full((session.size, session.n), self.settings.level)

    def save(self, path):
        return write_settings(path, HoldController.name, self.settings)


@register_controller
class HoldController(Controller):
    name = "onefile"
    Settings = HoldSettings
    description = "every leg held at one level (one file)"

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None):
        return Learned(HoldAgent(self.settings))

    def load(self, path):
        settings, _ = read_settings(path, type(self))
        return HoldAgent(settings)
'''

# studies/quick.yaml made quicker; the new controller is named beside the spec's own (training:) one.
QUICK = ["--set", "n_trials=2", "--set", "training.sim_steps=2000", "--set", "training.val_episodes=1",
         "--set", "training.population=4", "--set", "training.episodes=1", "--set", "training.episode_s=1.2",
         "--set", "evaluation.episodes=2", "--set", "executor.type=serial",
         "--set", "task_overrides={flat: {duration_s: 1.2, metric_start_s: 0.4}}",
         "--set", "controllers=[{type: cmaes}, {type: onefile, level: 0.5}]"]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A site folder holding the module and the entry point ``pip install`` would record for it."""
    site = tmp_path_factory.mktemp("site")
    (site / "onefile_controller.py").write_text(MODULE)
    info = site / "onefile-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: onefile\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[codesign.plugins]\nonefile = onefile_controller\n")
    return site


def _run(*argv: str, site: Path, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    path = os.pathsep.join([str(site), str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=cwd, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": path})


def test_a_one_file_controller_is_listed_with_its_origin(site, tmp_path):
    out = _run("-m", "codesign.cli.main", "plugins", "--json", site=site, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = [r for r in json.loads(out.stdout)["registered"] if r["kind"] == "controller"]
    assert rows[-1] == {"kind": "controller", "name": "onefile", "origin": "plugin onefile (onefile 0.1)",
                        "description": "every leg held at one level (one file)", "learned": False}
    assert {r["origin"] for r in rows[:-1]} == {BUILTIN}


def test_a_one_file_controller_runs_in_a_quick_study(site, tmp_path):
    out = _run("-m", "codesign.cli.main", "run", str(REPO / "studies" / "quick.yaml"), "--quiet", "-o", "out", *QUICK,
               site=site, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    evals = pd.read_parquet(tmp_path / "out" / "evaluations.parquet")
    mine = evals[evals.controller == "onefile"]
    assert len(mine) >= 1 and set(evals.controller) == {"cmaes", "onefile"}
    assert (mine.controller_type == "onefile").all() and (mine.episodes == 2).all()
    assert all(json.loads(s) == {"level": 0.5} for s in mine.controller_settings)


def test_a_one_file_controller_passes_the_controller_contract_suite(site, tmp_path):
    out = _run("-m", "pytest", "-q", "-p", "no:cacheprovider", "-k", "onefile",
               str(REPO / "tests" / "control" / "test_control_controllers.py"), site=site, cwd=REPO)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    # Every contract test that runs per controller ran for it (settings, budget, artefact, seed).
    assert "4 passed" in out.stdout.splitlines()[-1], out.stdout[-3000:]

