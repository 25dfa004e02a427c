"""The corruption suite: damage each file of a finished study, then run every reader on
the folder. Each must give a clean one-line message (exit 2) or recover (the tables rebuilt from an
intact journal), and nothing outside the folder may change. Also: journal records validated before
replay, and no write through a symlink out of a results folder.

The default run damages every file in one way with the fast readers; ``-m slow`` runs every damage
with every reader (figures and report included) and the kill loop.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from codesign.cli.main import main
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec
from study.study_fixtures import write_spec

FILES = ("trials.parquet", "evaluations.parquet", "learning_curves.parquet", "meta.json", "spec.yaml", "optuna.journal")
BODY = "n_trials: 12\ntasks: [flat]\n"


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    root = tmp_path_factory.mktemp("finished")
    spec = load_spec(write_spec(root, BODY, output="out"))
    run_study(spec, FakeEvaluator(), progress=False)
    return root / "out"


def _damage(path: Path, how: str) -> None:
    if how == "truncate":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif how == "garble":
        data = bytearray(path.read_bytes())
        mid = len(data) // 3
        data[mid: mid + 64] = b"\x00\xff" * 32
        path.write_bytes(bytes(data))
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "delete":
        path.unlink()
    elif how == "folder":
        path.unlink()
        path.mkdir()
    elif how == "wrong json":
        path.write_text("[1, 2, 3]\n")
    else:  # pragma: no cover
        raise ValueError(how)


def _snapshot(root: Path) -> dict[str, tuple[float, int]]:
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_mtime_ns, st.st_size)
    return out


def _copy_study(finished: Path, tmp_path: Path) -> tuple[Path, Path]:
    """The finished study copied into ``tmp_path/box/out``, with a spec to resume it, and a file beside it."""
    box = tmp_path / "box"
    box.mkdir()
    shutil.copytree(finished, box / "out")
    spec = write_spec(box, BODY, output="out")
    (box / "outside.txt").write_text("must not change\n")
    return box, spec


READERS = {
    "status": lambda out, spec: ["status", str(out)],
    "analyze": lambda out, spec: ["analyze", str(out), "--no-write", "--boot", "20"],
    "run": lambda out, spec: ["run", str(spec), "--fake", "--quiet"],
}
SLOW_READERS = {
    "figures": lambda out, spec: ["figures", str(out), "-o", str(out / "figs")],
    "report": lambda out, spec: ["report", str(out), "-o", str(out / "r.html"), "--no-videos"],
}


def _read(argv: list[str], capsys) -> tuple[int, str]:
    rc = main(argv)  # anything but a UserError propagates: a traceback fails the test
    err = capsys.readouterr().err
    return rc, err


def _check_reader(finished, tmp_path, capsys, name, how, reader, make_argv):
    box, spec = _copy_study(finished, tmp_path)
    out = box / "out"
    _damage(out / name, how)
    outside = _snapshot(box)
    rc, err = _read(make_argv(out, spec), capsys)
    assert rc in (0, 2), (rc, err)
    errors = [line for line in err.splitlines() if ": error: " in line]
    if rc == 2:
        assert errors and all(line.startswith(f"codesign {make_argv(out, spec)[0]}: error: ") for line in errors), err
        assert any(str(out) in line or name in line for line in errors), err  # names the damaged file
    assert "Traceback" not in err
    after = _snapshot(box)
    changed = {k for k in set(outside) | set(after) if not k.startswith("out/") and k != "out"
               and outside.get(k) != after.get(k)}
    assert not changed, changed
    return rc, err


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("name,how", [(f, "garble") for f in FILES] + [("trials.parquet", "truncate"),
                                                                        ("meta.json", "wrong json"),
                                                                        ("evaluations.parquet", "folder")])
def test_each_damaged_file_gives_one_line_or_a_recovery(finished, tmp_path, capsys, name, how, reader):
    rc, err = _check_reader(finished, tmp_path, capsys, name, how, reader, READERS[reader])
    if how == "folder" and reader == "run":
        assert rc == 2 and "a folder where codesign run keeps its file" in err, err
    elif name.endswith(".parquet"):
        assert rc == 0, err  # the journal is intact: the tables are rebuilt from it
        assert "journal" in err or reader == "run" or name == "learning_curves.parquet"


@pytest.mark.slow
@pytest.mark.parametrize("reader", sorted({**READERS, **SLOW_READERS}))
@pytest.mark.parametrize("how", ["truncate", "garble", "empty", "delete", "folder"])
@pytest.mark.parametrize("name", FILES)
def test_every_damage_with_every_reader(finished, tmp_path, capsys, name, how, reader):
    _check_reader(finished, tmp_path, capsys, name, how, reader, {**READERS, **SLOW_READERS}[reader])


def _append_record(journal: Path, record: object, at: int | None = None) -> None:
    lines = journal.read_bytes().split(b"\n")[:-1]
    lines.insert(len(lines) if at is None else at, json.dumps(record).encode())
    journal.write_bytes(b"\n".join(lines) + b"\n")


@pytest.mark.parametrize("record", [{"op_code": 99, "worker_id": "w"}, {"a": 1}, [1, 2],
                                    {"op_code": 8, "worker_id": "w", "trial_id": 0},
                                    {"op_code": 6, "worker_id": "w", "trial_id": 0, "state": 1, "values": None}],
                         ids=["unknown op_code", "no op_code", "not an object", "no user_attr", "no timestamp"])
def test_journal_records_are_validated_before_replay(finished, tmp_path, capsys, record):
    box, spec = _copy_study(finished, tmp_path)
    journal = box / "out" / "optuna.journal"
    _append_record(journal, record, at=5)
    before = journal.read_bytes()
    for argv in (["run", str(spec), "--fake", "--quiet"], ["status", str(box / "out")]):
        rc, err = _read(argv, capsys)
        assert rc == 2, err
        line = next(x for x in err.splitlines() if ": error: " in x)
        assert f"{journal}: line 6 of " in line and "not a journal record" in line, line
    assert journal.read_bytes() == before  # refused, not "repaired"


def test_the_torn_tail_repair_does_not_follow_a_symlink(finished, tmp_path, capsys):
    box, spec = _copy_study(finished, tmp_path)
    target = box / "elsewhere.journal"
    journal = box / "out" / "optuna.journal"
    target.write_bytes(journal.read_bytes() + b'{"op_code": 4, "tor')  # a torn last record
    journal.unlink()
    journal.symlink_to(target)
    before = target.read_bytes()
    rc, err = _read(["run", str(spec), "--fake", "--quiet"], capsys)
    assert rc == 2 and "a symbolic link" in err and str(journal) in err, err
    assert target.read_bytes() == before


def test_render_creates_no_folder(tmp_path, capsys):
    out = tmp_path / "nonexistent" / "dir" / "x.mp4"
    assert main(["render", "cube", "-o", str(out)]) == 2
    assert "create the folder first" in capsys.readouterr().err
    assert not (tmp_path / "nonexistent").exists()


def test_an_unreadable_trials_table_is_rebuilt_by_run(finished, tmp_path, capsys):
    box, spec = _copy_study(finished, tmp_path)
    _damage(box / "out" / "trials.parquet", "truncate")
    rc, err = _read(["run", str(spec), "--fake", "--quiet"], capsys)
    assert rc == 0 and "unreadable" in err and "rebuilt" in err, err
    import pyarrow.parquet as pq

    assert pq.read_metadata(box / "out" / "trials.parquet").num_rows == 12


KILL_DRIVER = """
import sys
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec
run_study(load_spec(sys.argv[1]), FakeEvaluator(delay_s=0.05), progress=False, write_interval_s=0.0)
"""


@pytest.mark.slow
def test_kill_loop_never_loses_duplicates_or_hangs(tmp_path):
    """kill -9 the driver at staggered times, resume each time; in the end every trial is done once."""
    import numpy as np

    from codesign.results.reader import load

    path = write_spec(tmp_path, "n_trials: 40\ntasks: [flat]\n")
    script = tmp_path / "drive.py"
    script.write_text(KILL_DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    rng = np.random.default_rng(25)
    kills = 0
    for _ in range(10):
        proc = subprocess.Popen([sys.executable, str(script), str(path)], env=env, stderr=subprocess.PIPE)
        time.sleep(float(rng.uniform(1.5, 4.0)))
        if proc.poll() is not None:
            break
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        kills += 1
    final = subprocess.run([sys.executable, str(script), str(path)], env=env, capture_output=True, text=True, timeout=300)
    assert final.returncode == 0, final.stderr
    assert kills >= 3
    trials, evaluations = load(tmp_path / "out")
    real = trials[trials["error"].fillna("") != "interrupted: driver stopped"]
    assert len(real) == 40 and trials["trial"].is_unique
    complete = real[real["state"] == "COMPLETE"]
    assert set(evaluations["trial"]) == set(complete["trial"])
