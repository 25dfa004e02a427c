"""``codesign train``, ``evaluate`` and ``render`` from the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from codesign.cli.main import main
from codesign.control.io import load_policy


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("policy") / "octa.npz"
    rc = main(["train", "octahedron", "--task", "flat", "--generations", "1", "--seed", "3", "--no-warm-start",
               "--eval-episodes", "2", "--output", str(path), "--json"])
    assert rc == 0
    return path


def test_train_writes_a_policy_with_its_metadata(policy_file, capsys):
    saved = load_policy(policy_file)
    meta = saved.meta
    assert meta["task"] == "flat" and meta["seed"] == 3 and meta["generations"] == 1 and meta["init"] == "random"
    assert meta["morphology"]["n_legs"] == 6 and meta["morphology"]["name"] == "octahedron"
    assert meta["train_stream"] == {"split": "train", "seed": 3, "episodes": [0, 8]}
    assert meta["eval_stream"] == {"split": "eval", "seed": 3, "episodes": [0, 2]}
    assert len(meta["curve"]) == 1 and set(meta["curve"][0]) >= {"generation", "best", "mean", "evaluations", "seconds"}
    assert np.isfinite(saved.params).all()


def test_evaluate_prints_metrics_with_intervals(policy_file, capsys):
    capsys.readouterr()
    rc = main(["evaluate", "octahedron", "--policy", str(policy_file), "--task", "flat", "--episodes", "3",
               "--seed", "9", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("tracking_error_mps", "relative_distance_error", "success_rate", "cot"):
        assert key in out and f"{key}_lo" in out and f"{key}_hi" in out
    assert out["episodes"] == 3 and out["eval_seeds"] == {"split": "eval", "seed": 9, "episodes": [0, 3]}
    assert 0.0 <= out["success_rate"] <= 1.0


def test_evaluate_notes_a_different_morphology_and_task(policy_file, capsys):
    capsys.readouterr()
    rc = main(["evaluate", "cube", "--policy", str(policy_file), "--task", "payload", "--episodes", "1",
               "--set", "duration_s=1.2"])
    assert rc == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"codesign evaluate: note: {policy_file}: trained on 6 legs, used on 8",
                   f"codesign evaluate: note: {policy_file}: trained for task 'flat', used for 'payload'"]


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "octahedron", "--policy", "missing.npz"], "codesign evaluate: error: missing.npz: no such policy file"),
    (["train", "octahedron", "--task", "swim", "--output", "x.npz"],
     "codesign train: error: unknown task 'swim'; expected one of flat, leg_failure, payload, terrain, stabilization"),
    (["train", "octahedron", "--set", "duration", "--output", "x.npz"],
     "codesign train: error: --set: expected KEY=VALUE, got 'duration'"),
    (["train", "octahedron", "--set", "durationx=3", "--output", "x.npz"],
     "codesign train: error: task flat: unknown key 'durationx' (did you mean 'duration_s'?)"),
    (["render", "octahedron", "--output", "clip.gif"],
     "codesign render: error: --output: expected a .mp4 or .png file, got clip.gif"),
])
def test_user_errors_are_one_line_with_exit_status_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == message
    assert list(tmp_path.iterdir()) == []


def test_render_png_strip(policy_file, tmp_path):
    from codesign.control.render import opengl_available

    if not opengl_available():
        pytest.skip("no OpenGL backend for offscreen rendering here")
    out = tmp_path / "strip.png"
    assert main(["render", "octahedron", "--policy", str(policy_file), "--task", "flat", "--frames", "3",
                 "--output", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
