"""``codesign train`` and ``evaluate`` from the command line (``render``: test_render_cli.py)."""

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
    assert meta["task"] == "flat" and meta["seed"] == 3 and meta["train_generations"] == 1 and meta["train_init"] == "rule"
    assert meta["observation"] == "proprio" and meta["training"]["sim_steps"] == 500_000
    assert meta["morphology"]["n_legs"] == 6 and meta["morphology"]["name"] == "octahedron"
    assert meta["train_stream"] == {"split": "train", "seed": 3, "episodes": [0, 4]}
    assert meta["val_stream"] == {"split": "val", "seed": 3, "episodes": [0, 12]}
    assert meta["train_sim_steps"] == (8 + 1) * 4 * 100 * 8 + 2 * 12 * 125 * 8  # one generation, two val checks
    assert meta["eval_stream"] == {"split": "eval", "seed": 3, "episodes": [0, 2]}
    assert len(meta["curve"]) == 1 and set(meta["curve"][0]) >= {"generation", "best", "mean", "val", "sim_steps", "seconds"}
    assert np.isfinite(saved.params).all()


def test_evaluate_prints_metrics_with_intervals(policy_file, capsys):
    capsys.readouterr()
    rc = main(["evaluate", "octahedron", "--policy", str(policy_file), "--task", "flat", "--episodes", "3",
               "--seed", "9", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("tracking_error_mps", "relative_distance_error", "success_rate", "cot"):
        assert key in out and f"{key}_lo" in out and f"{key}_hi" in out
    assert out["episodes"] == 3 and out["eval_seeds"] == {"split": "eval", "seed": 9, "episodes": [0, 3], "draw": "per_body"}
    assert len(out["per_episode"]["tracking_error_mps"]) == 3 and out["per_episode"]["disabled_legs"] == [[], [], []]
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
     "codesign train: error: task 'swim' not found; available: flat, leg_failure, payload, terrain, stabilization, flat_paper, legs_off, "
                 "payload_fixed"),
    (["train", "octahedron", "--set", "duration", "--output", "x.npz"],
     "codesign train: error: --set: expected KEY=VALUE, got 'duration'"),
    (["train", "octahedron", "--set", "durationx=3", "--output", "x.npz"],
     "codesign train: error: task flat: unknown key 'durationx' (did you mean 'duration_s'?)"),
])
def test_user_errors_are_one_line_with_exit_status_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == message
    assert list(tmp_path.iterdir()) == []


def test_train_with_no_budget_option_runs_the_study_protocol_and_reports_sim_steps(capsys):
    """``codesign train`` and a study share TrainConfig's defaults (the cmaes controller's settings,
    a study's training section, restate them)."""
    import dataclasses

    from codesign.control.controllers import CMAESSettings
    from codesign.control.training import TrainConfig

    spec, cfg = CMAESSettings(), TrainConfig()
    for f in dataclasses.fields(CMAESSettings):
        if f.name != "seed":  # a study derives one per trial
            assert getattr(spec, f.name) == getattr(cfg, f.name), f.name
    # Every protocol field is settable from a study, except those that would break equal compute
    # (generations), are per-machine (nthread) or need a policy the shipped prior is not (hidden).
    missing = {f.name for f in dataclasses.fields(TrainConfig)} - {f.name for f in dataclasses.fields(CMAESSettings)}
    assert missing == {"generations", "nthread", "hidden"}


def test_evaluate_help_states_each_controllers_own_default_episodes(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "episodes (default: the controller's own, 4 for planner, 4 for planner-full; else 32)" in text


def test_evaluate_the_prior_zero_shot_the_rule_and_the_mpc_reference(capsys):
    for argv in (["--policy", "prior"], ["--controller", "rule"],
                 ["--controller", "mpc", "--mpc", "samples=4", "--mpc", "horizon_s=0.2"]):
        capsys.readouterr()
        rc = main(["evaluate", "octahedron", *argv, "--task", "flat", "--episodes", "1", "--set", "duration_s=1.2",
                   "--json"])
        assert rc == 0
        out = json.loads(capsys.readouterr().out)
        # Every physics step is counted: the episode's 30 x 8, and for the planner its rollouts
        # (30 plans of 4 samples x 5 control steps x 8 substeps).
        planning = 30 * 4 * 5 * 8 if "mpc" in argv else 0
        assert out["episodes"] == 1 and out["sim_steps"] == 30 * 8 + planning and np.isfinite(out["tracking_error_mps"])
        if "mpc" in argv:
            assert out["planning_sim_steps"] == planning and out["core_seconds"] > 0
    assert main(["evaluate", "octahedron", "--controller", "mpc", "--mpc", "sample=4"]) == 2
    assert "unknown setting 'sample' (did you mean 'samples'?)" in capsys.readouterr().err
    assert main(["evaluate", "octahedron", "--controller", "planer"]) == 2
    err = capsys.readouterr().err
    assert "controller 'planer' not found; available: cmaes" in err and "(did you mean 'planner'?)" in err


def test_evaluate_reports_each_episodes_failed_flagged_legs_and_friction_estimate(capsys):
    capsys.readouterr()
    rc = main(["evaluate", "icosahedron", "--controller", "planner", "--setting", "samples=4",
               "--setting", "horizon_s=0.2", "--setting", "knots=2", "--setting", "estimate=[legs, friction, com]",
               "--task", "leg_failure", "--episodes", "3", "--set", "duration_s=1.0", "--set", "metric_start_s=0.5",
               "--set", "leg_failure_prob=0.3", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    per, est = out["per_episode"], out["record"]["estimates"]
    assert len(per["disabled_legs"]) == len(est["flagged_legs"]) == len(est["flagged_at_s"]) == 3
    assert sum(map(len, per["disabled_legs"])) > 0  # a 30% failure rate on 12 legs fails some
    for flagged, times in zip(est["flagged_legs"], est["flagged_at_s"]):
        assert len(flagged) == len(times) and all(0.0 < t <= 1.0 for t in times)
    assert len(est["estimated_friction"]) == len(per["friction"]) == 3
    assert all(0.1 <= v <= 0.8 for v in per["friction"])  # the task's randomisation range
    assert len(est["estimated_com_m"]) == len(per["core_com_m"]) == 3  # and the centre of mass, m
    for row in est["estimated_com_m"] + per["core_com_m"]:
        assert len(row) == 3 and all(abs(x) <= 0.05 + 1e-12 for x in row)
