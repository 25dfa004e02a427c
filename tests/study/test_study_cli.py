"""``codesign run`` and ``codesign status``: exit codes, one-line errors, nothing written on bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from codesign.cli.main import main

from study_fixtures import write_spec

BODY = """\
seed: 2
n_trials: 8
tasks: [flat]
objectives: [{metric: success_rate, direction: maximize}]
surrogate: {prune: {eta_min: 0.75}}
evaluation: {episodes: 4}
"""


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def test_bad_spec_exits_2_with_one_line_and_writes_nothing(tmp_path):
    write_spec(tmp_path, BODY.replace("n_trials: 8", "n_trials: 0"), output=None)
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = subprocess.run([sys.executable, "-m", "codesign.cli.main", "run", "t.yaml", "--fake"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr == "codesign run: error: t.yaml: n_trials: an integer >= 1, got 0\n"
    assert proc.stdout == "" and sorted(p.name for p in tmp_path.iterdir()) == before  # no results/ folder


@pytest.mark.parametrize("args, message", [
    (["run", "missing.yaml"], "codesign run: error: missing.yaml: an existing study spec file, got no such file\n"),
    (["run", "t.yaml", "--set", "sampler.tpye=tpe"],
     "codesign run: error: t.yaml: sampler.tpye: one of the keys type, options (did you mean 'type'?), got unknown key 'tpye'\n"),
    (["run", "t.yaml", "--set", "tasks"], "codesign run: error: --set: KEY.SUB=VALUE, got 'tasks'\n"),
    (["status", "nowhere"], "codesign status: error: nowhere: a results folder, got no such folder\n"),
])
def test_user_errors_in_process(tmp_path, capsys, args, message):
    write_spec(tmp_path, BODY, output=None)
    assert main(args) == 2
    out = capsys.readouterr()
    assert out.err == message and out.out == ""
    assert not (tmp_path / "results").exists()


def test_missing_simulation_evaluator_is_a_user_error(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mujoco" else real(name, *a))
    write_spec(tmp_path, BODY, output=None)
    assert main(["run", "t.yaml"]) == 2
    assert capsys.readouterr().err == (
        "codesign run: error: the simulation evaluator needs MuJoCo (pip install mujoco); use --fake for a dry run "
        "without simulation\n")
    assert not (tmp_path / "results").exists()


def test_check_prints_the_resolved_spec_and_writes_nothing(tmp_path, capsys):
    write_spec(tmp_path, BODY, output=None)
    assert main(["run", "t.yaml", "--check", "--set", "training.sim_steps=7", "--address", "10.0.0.1:6379"]) == 0
    out = capsys.readouterr().out
    resolved = yaml.safe_load(out)
    assert resolved["training"]["sim_steps"] == 7 and resolved["executor"]["address"] == "10.0.0.1:6379"
    assert resolved["search_space"]["families"][0]["type"] == "perturbed"
    assert out.rstrip().endswith("# output folder: results/t")
    assert not (tmp_path / "results").exists()


def test_fake_run_then_status(tmp_path, capsys):
    write_spec(tmp_path, BODY, output=None)
    assert main(["run", "t.yaml", "--fake", "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.err == ""
    line = out.out.strip()
    assert line.startswith("t: ") and "(n_trials reached); 8 trials told in " in line
    assert line.endswith("results in results/t-fake [FAKE evaluator: made-up numbers, no simulation]")
    folder = Path("results/t-fake")
    assert {p.name for p in folder.iterdir()} == {"trials.parquet", "evaluations.parquet", "learning_curves.parquet", "spec.yaml", "meta.json", "codesign.log",
                                               "optuna.journal"}

    assert main(["status", str(folder)]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[0] == "t (results/t-fake), evaluator fake  [FAKE evaluator: made-up numbers]"
    assert lines[1].startswith("  driver: not running; tables written 20")
    assert lines[2].startswith("  trials: 8 finished of n_trials 8: COMPLETE ")
    assert "  n_legs  COMPLETE  PRUNED  FAIL  RUNNING" in lines
    assert any(s.startswith("  pruning saved about ") and "pruned x " in s for s in lines)
    assert any(s.startswith("  best success_rate (mean over tasks) (maximize): ") for s in lines)
    # Every row names the numerical environment that computed it: here, this process's.
    from codesign.environment import environment_id, numerical_environment

    here = environment_id(numerical_environment())
    (cmaes,) = [s for s in lines if s.startswith("  controller cmaes: ")]
    rows = int(cmaes.split(": ")[1].split(" rows over ")[0])
    assert rows > 0 and cmaes.endswith(f"; numerical environment {here} {rows} rows")

    assert main(["status", str(folder), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    states = summary["states"]
    assert summary["evaluator"] == "fake" and summary["states_source"] == "journal"
    assert states["COMPLETE"] + states["PRUNED"] + states["FAIL"] == 8 and states["RUNNING"] == 0
    assert sum(sum(r.values()) for r in summary["per_leg_count"].values()) == 8
    assert summary["training"]["controllers"]["cmaes"]["environments"] == {here: rows}
    saved = summary["simulation_saved"]
    assert saved["pruned_trials"] == states["PRUNED"]
    assert saved["seconds"] == pytest.approx(saved["pruned_trials"] * saved["mean_train_eval_seconds"])

    # A copy (new file times) says when the tables were written, not when they were copied.
    time.sleep(1.1)
    shutil.copytree(folder, "copy", copy_function=shutil.copy)  # as cp without -p: new file times
    assert main(["status", "copy", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["tables_updated"] == summary["tables_updated"] is not None


def test_status_of_a_folder_without_a_spec(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["status", "empty"]) == 2
    assert capsys.readouterr().err == "codesign status: error: empty: a results folder written by codesign run, got no spec.yaml\n"


def test_log_level_info_shows_the_run_log_on_stderr(tmp_path, capsys):
    write_spec(tmp_path, BODY, output=None)
    assert main(["--log-level", "info", "run", "t.yaml", "--fake", "--quiet"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("codesign: INFO: study t: run started")
    assert any(line.startswith("codesign: INFO: trial ") and " complete: " in line for line in err)
    assert "[I " not in "\n".join(err)  # Optuna's own INFO lines stay quiet


def test_status_counts_rows_per_numerical_environment_and_the_unrecorded_ones():
    from codesign.cli.status_cmd import _environments

    rows = pd.DataFrame({"environment": pd.array(["b" * 12, None, "a" * 12, "b" * 12], dtype="string")})
    assert _environments(rows) == {"a" * 12: 1, "b" * 12: 2, "unrecorded": 1}
    assert _environments(pd.DataFrame({"trial": [1, 2]})) == {"unrecorded": 2}  # a table from before the column


def test_status_shows_the_running_drivers_time_left(tmp_path, capsys):
    """codesign status on a running study: the driver's own estimate (progress.json), aged to now."""
    from datetime import datetime, timedelta, timezone

    from codesign.study.progress import PROGRESS_FILE
    from codesign.study.storage import DriverLock

    write_spec(tmp_path, BODY, output=None)
    assert main(["run", "t.yaml", "--fake", "--quiet"]) == 0
    capsys.readouterr()
    folder = Path("results/t-fake")
    assert not (folder / PROGRESS_FILE).exists()  # a finished run leaves no estimate behind
    at = (datetime.now(timezone.utc) - timedelta(seconds=5)).isoformat(timespec="seconds")
    (folder / PROGRESS_FILE).write_text(json.dumps({"left_s": 65.0, "bound": False, "source": "ledger",
                                                    "ledger_rows": 12, "updated": at}))
    with DriverLock(folder):  # as a running driver holds it
        assert main(["status", str(folder)]) == 0
        line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("  time left: "))
        assert line.startswith("  time left: about ") and "(from 12 earlier rows)" in line  # 65 s less its age
        assert main(["status", str(folder), "--json"]) == 0
        left = json.loads(capsys.readouterr().out)["time_left"]
        assert 50 <= left["seconds"] <= 61 and left["source"] == "ledger"  # written 5-6 s ago (whole seconds)
        (folder / PROGRESS_FILE).write_text(json.dumps({"left_s": None, "bound": False, "source": None, "updated": at}))
        assert main(["status", str(folder)]) == 0
        assert "  time left: unknown (no body finished yet, no earlier rows to go by)" in capsys.readouterr().out
    # Once the driver is gone, a left-over estimate is not shown.
    assert main(["status", str(folder)]) == 0
    assert "time left" not in capsys.readouterr().out
