"""The example that registers a custom task and family runs a real (tiny) study with them."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_custom_task_and_family_example_runs_a_study(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "examples" / "custom_task_and_family.py"), str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    trials = pd.read_parquet(tmp_path / "results" / "trials.parquet")
    evaluations = pd.read_parquet(tmp_path / "results" / "evaluations.parquet")
    done = trials[trials["state"] == "COMPLETE"]
    assert len(done) >= 1 and (done["generator"] == "rings").all()
    assert set(trials["n_legs"].dropna()) <= {8, 12} and trials["param_rings_tilt_rad"].between(0.3, 0.9).all()
    assert (evaluations["task"] == "slow_flat").all() and evaluations["tracking_error_mps"].notna().all()


def test_a_registered_task_gets_its_own_episode_stream_and_leaves_the_others_alone():
    from codesign.morphology import generators
    from codesign.sim import tasks
    from codesign.sim.tasks import default_config, sample_episodes, task_definition
    from codesign.study import search_space

    # The registries are process-wide: registrations made here must not leak into other tests.
    with tasks.TASKS.scope(), search_space.FAMILIES.scope(), generators.GENERATORS.scope():
        before = sample_episodes(default_config("flat"), 12, 0, range(3), "eval").command_mps.copy()
        runpy.run_path(str(REPO / "examples" / "custom_task_and_family.py"), run_name="example")
        assert task_definition("slow_flat").code == 1001
        after = sample_episodes(default_config("flat"), 12, 0, range(3), "eval").command_mps
        assert (before == after).all()
        slow = sample_episodes(default_config("slow_flat"), 12, 0, range(3), "eval").command_mps
        assert abs(float((slow**2).sum(axis=1).max()) ** 0.5 - 0.4) < 1e-9
    assert "slow_flat" not in tasks.task_names() and "rings" not in search_space.FAMILIES
    assert "rings" not in generators.GENERATORS


def test_the_example_family_bodies_are_named_by_a_spec_everywhere_a_spec_is_accepted(capsys):
    from codesign.cli.main import main
    from codesign.errors import MorphologyError
    from codesign.morphology import generators, parse
    from codesign.sim import tasks
    from codesign.study import search_space

    with tasks.TASKS.scope(), search_space.FAMILIES.scope(), generators.GENERATORS.scope():
        example = runpy.run_path(str(REPO / "examples" / "custom_task_and_family.py"), run_name="example")
        body = example["rings"](8, 0.5)
        assert parse(body.spec) == body and parse("RINGS:8:0.5") == body
        # A registered generator is a BASE of the built-in reshaping generators too.
        assert parse("perturbed:rings:8:0.5:0.1:3") == parse(f"perturbed:{body.spec}:0.1:3")
        assert "rings:N:TILT" in generators.accepted_specs()
        assert main(["isotropy", "rings:8:0.5", "--directions", "64"]) == 0
        assert "8" in capsys.readouterr().out
        with pytest.raises(MorphologyError, match=r"unknown morphology 'ring:8:0.5'; accepted: .*rings:N:TILT.* "
                                                  r"\(did you mean 'rings'\?\)"):
            parse("ring:8:0.5")
        with pytest.raises(MorphologyError, match="TILT is radians in"):
            parse("rings:8:2")
    with pytest.raises(MorphologyError, match="unknown morphology 'rings:8:0.5'"):
        parse("rings:8:0.5")
