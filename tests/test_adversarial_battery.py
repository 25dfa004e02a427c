"""The adversarial battery (``experiments/adversarial_battery.py``) in the test suite: every bad input gets one line.

By default the spec-reading inputs run in-process (fast: nothing is simulated) and each must be
refused in one line with exit 2 and nothing written; ``-m slow`` runs the whole battery, the
morphology and render inputs included, each as its own capped process, and checks the issue's goals:
every input handled and no peak above 2 GiB.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

from codesign.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("adversarial_battery", ROOT / "experiments" / "adversarial_battery.py")
battery = importlib.util.module_from_spec(_spec)
sys.modules["adversarial_battery"] = battery
_spec.loader.exec_module(battery)

IN_PROCESS = [c for c in battery.CASES if c.category in ("size", "finite", "type", "set", "storage", "yaml", "address",
                                                        "command")
              or (c.category == "output" and c.argv[0] == "run")]


def test_the_battery_covers_every_category_of_bad_input():
    assert len(battery.CASES) >= 252
    assert {c.category for c in battery.CASES} >= {"size", "finite", "type", "storage", "output", "yaml", "morphology",
                                                   "address", "command"}


#: Inputs that start a real Ray probe (``ray.init`` in a process of its own, a few seconds): ``-m slow``.
PROBES = {"address:--address 127.0.0.1:9"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c.id in PROBES else c for c in IN_PROCESS],
                         ids=[c.id for c in IN_PROCESS])
def test_spec_inputs_are_refused_in_one_line(case, tmp_path, monkeypatch, capsys):
    battery.sandbox(tmp_path, case)
    monkeypatch.chdir(tmp_path)
    for key, value in case.env:
        monkeypatch.setenv(key, value)
    before = battery.listing(tmp_path)
    rc = main(list(case.argv))  # a traceback fails the test
    err = capsys.readouterr().err
    after = battery.listing(tmp_path)
    wrote = sorted(set(after) - set(before)) + sorted(k for k in before if after.get(k) != before[k]
                                                       and not (tmp_path / k).is_dir())
    handled, why = battery.judge(case, rc, err, wrote)
    assert handled, (why, err)


@pytest.mark.slow
def test_the_whole_battery_is_handled_within_the_memory_goal(tmp_path):
    rc = battery.main([str(tmp_path)])
    summary = (tmp_path / "summary.txt").read_text()
    assert rc == 0, summary
    assert os.path.getsize(tmp_path / "results.json") > 0
