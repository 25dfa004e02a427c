"""``codesign run``: ``-o DIR``, and the line SIGINT / SIGTERM print to continue the study."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from codesign.cli.main import main
from fake_study import write_study_spec


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def test_output_is_the_same_as_set_output(tmp_path, capsys):
    spec = write_study_spec(tmp_path, n_trials=4)
    assert main(["run", str(spec), "--check", "-o", "elsewhere/x"]) == 2  # no elsewhere/: run makes only x
    assert "elsewhere does not exist" in capsys.readouterr().err
    (tmp_path / "elsewhere").mkdir()
    assert main(["run", str(spec), "--check", "-o", "elsewhere/x"]) == 0
    by_o = capsys.readouterr().out
    assert main(["run", str(spec), "--check", "--set", "output=elsewhere/x"]) == 0
    assert capsys.readouterr().out == by_o
    assert by_o.rstrip().endswith("# output folder: elsewhere/x")
    # A folder name YAML would read as a number or a boolean stays a folder name.
    assert main(["run", str(spec), "--check", "-o", "123"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("# output folder: 123")
    assert main(["run", str(spec), "--fake", "--quiet", "-o", "out"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("results in out [FAKE evaluator: made-up numbers, no simulation]")
    assert (tmp_path / "out" / "trials.parquet").is_file()
    assert not (tmp_path / "results").exists()  # the spec's own output was overridden


QUICK = Path(__file__).resolve().parents[2] / "studies" / "quick.yaml"


def _resolved(capsys, *overrides: str) -> dict:
    """The spec ``codesign run studies/quick.yaml --check`` prints with each ``--set`` given."""
    assert main(["run", str(QUICK), "--check", *(a for item in overrides for a in ("--set", item))]) == 0
    return yaml.safe_load(capsys.readouterr().out)


def test_a_spec_with_a_training_section_is_switched_to_other_controllers_from_the_command_line(capsys):
    as_written = _resolved(capsys)
    assert as_written["training"]["sim_steps"] == 200_000 and "controllers" not in as_written
    # A controllers list that names no cmaes replaces the one the training: section configured.
    other = _resolved(capsys, "controllers=[{type: prior}, {type: planner, samples: 8}]")
    assert "training" not in other
    assert [c["type"] for c in other["controllers"]] == ["prior", "planner"] and other["controllers"][1]["samples"] == 8
    # training=null is no section: the study's one cmaes takes its defaults, or the controllers given.
    assert _resolved(capsys, "training=null")["training"]["sim_steps"] == 500_000
    rule = _resolved(capsys, "training=null", "controllers=[{type: rule}]")
    assert "training" not in rule and [c["type"] for c in rule["controllers"]] == ["rule"]
    # A bare cmaes entry in the list set still takes the section's settings.
    kept = _resolved(capsys, "controllers=[{type: cmaes}, {type: prior}]")
    assert [c["type"] for c in kept["controllers"]] == ["cmaes", "prior"] and kept["controllers"][0]["sim_steps"] == 200_000


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "codesign.cli.main", *args]


def _run_then_signal(argv: list[str], cwd: Path, signum: int, timeout: float) -> tuple[int, str, str]:
    """Start ``argv``, signal it once its journal has some trials, and return (status, stdout, stderr)."""
    journal = cwd / "out" / "optuna.journal"
    # Files, not pipes: a full pipe nobody reads would block the progress line, and the run with it.
    with open(cwd / "stdout.txt", "w+") as out, open(cwd / "stderr.txt", "w+") as err:
        proc = subprocess.Popen(argv, stdout=out, stderr=err, text=True, cwd=cwd)
        deadline = time.monotonic() + timeout
        while not (journal.is_file() and journal.stat().st_size > 20_000) and time.monotonic() < deadline:
            time.sleep(0.1)
        os.kill(proc.pid, signum)
        try:
            status = proc.wait(timeout=timeout)
        finally:
            proc.kill()
        out.seek(0)
        err.seek(0)
        return status, out.read(), err.read()


@pytest.mark.parametrize("signum, name, status", [(signal.SIGINT, "SIGINT", 130), (signal.SIGTERM, "SIGTERM", 143)])
def test_signal_prints_the_command_that_continues(tmp_path, signum, name, status):
    spec = write_study_spec(tmp_path, n_trials=100_000)
    code, out, err = _run_then_signal(_cli("run", spec.name, "--fake", "--set", "evaluation.episodes=4", "-o", "out"),
                                      tmp_path, signum, 60)
    assert code == status, err
    last = err.strip().splitlines()[-1]
    expected = f"codesign run: stopped by {name}; continue with: codesign run {spec.name} --set evaluation.episodes=4 --fake -o out"
    assert last == expected
    assert "Traceback" not in err and out == ""
    # The printed command continues the study (with a smaller n_trials, which may change on resume).
    argv = shlex.split(last.split("continue with: ", 1)[1])[1:]
    import pandas as pd

    table = pd.read_parquet(tmp_path / "out" / "trials.parquet")
    done = len(table)
    # The signal never lands inside Optuna's journal lock, where it would turn into an OSError that fails a trial.
    assert done > 0 and not table["state"].eq("FAIL").any(), table["error"].dropna().tolist()
    # The stopped part is recorded in meta.json like a finished one.
    import json

    run = json.loads((tmp_path / "out" / "meta.json").read_text())["runs"][-1]
    assert run["stopped"] == "interrupted" and run["wall_seconds"] > 0
    if signum == signal.SIGINT:  # the same continue command as SIGTERM's (asserted above): one resume is enough
        return
    again = subprocess.run(_cli(*argv, "--quiet", "--set", f"n_trials={done + 3}"), capture_output=True, text=True,
                           cwd=tmp_path, timeout=120)
    assert again.returncode == 0, again.stderr
    assert len(pd.read_parquet(tmp_path / "out" / "trials.parquet")) >= done + 3


@pytest.mark.slow
def test_sigterm_under_ray_has_no_stack_dump(tmp_path):
    spec = write_study_spec(tmp_path, n_trials=100_000)
    text = spec.read_text().replace("executor: {type: serial}", "executor: {type: ray, cpus_per_trial: 1}")
    spec.write_text(text)
    code, _, err = _run_then_signal(_cli("run", spec.name, "--fake", "-o", "out"), tmp_path, signal.SIGTERM, 120)
    assert code == 143, err
    assert "SIGTERM received" not in err and "PC: @" not in err and "Traceback" not in err
    assert err.strip().splitlines()[-1] == f"codesign run: stopped by SIGTERM; continue with: codesign run {spec.name} --fake -o out"
    assert Path(tmp_path / "out" / "trials.parquet").is_file()


@pytest.mark.slow  # starts a local Ray instance (11-19 s on 2 cores); run with -m slow
def test_sigterm_inside_ray_wait_stops_like_ctrl_c(tmp_path):
    """The driver spends its time in ``ray.wait``. A SIGTERM landing there must unwind as a stop (exit 143
    and the continue line), not as Ray's SystemError and a traceback: run in a child process so the
    signal and Ray stay out of the test runner."""
    script = tmp_path / "sigterm_in_ray.py"
    script.write_text(
        "import os, signal, threading, time\n"
        "import ray\n"
        "from codesign.cli.run_cmd import _stop_on_signal\n"
        "ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)\n"
        "ref = ray.remote(lambda: time.sleep(60)).remote()\n"
        "stopper = _stop_on_signal()\n"
        "try:\n"
        "    with stopper:\n"
        "        threading.Timer(2.0, lambda: os.kill(os.getpid(), signal.SIGTERM)).start()\n"
        "        while True:\n"
        "            ray.wait([ref], timeout=1.0)\n"
        "except KeyboardInterrupt:\n"
        "    print('stopped', stopper.signum == signal.SIGTERM)\n"
        "ray.shutdown()\n")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "stopped True", proc.stdout + proc.stderr
    assert "SystemError" not in proc.stderr
