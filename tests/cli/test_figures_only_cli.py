"""``codesign audit --figures-only`` and ``codesign calibrate --figures-only``: redraw from stored tables and
simulate nothing; the audit writes no table, the calibration its summary (derived from its stored rows)."""
from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from codesign.cli.main import main

V2 = Path(__file__).resolve().parents[2] / "results" / "redundancy-small-v2"


@pytest.mark.skipif(not (V2 / "audit.parquet").is_file(), reason="no v2 audit in this checkout")
def test_audit_figures_only_redraws_from_the_stored_audit_and_writes_no_table(tmp_path, capsys, monkeypatch):
    import codesign.posthoc.audit as audit

    monkeypatch.setattr(audit, "run_audit", lambda *a, **k: pytest.fail("simulated"))
    shutil.copy(V2 / "audit.parquet", tmp_path / "audit.parquet")
    assert main(["audit", str(tmp_path), "--figures-only"]) == 0
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["audit_flat.png", "audit_flat_eta.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["audit.parquet", "figures"]
    assert "wrote" in capsys.readouterr().out


def test_figures_only_without_the_stored_table_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["audit", str(tmp_path), "--figures-only"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no audit.parquet" in err
    assert main(["calibrate", str(tmp_path), "--figures-only"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no calibration_planner_bodies.parquet" in err


@pytest.mark.skipif(not (V2 / "calibration_planner_bodies.parquet").is_file(), reason="no v2 calibration")
def test_calibrate_figures_only_draws_the_calibration_and_the_studys_rows(tmp_path, capsys):
    for name in ("trials.parquet", "evaluations.parquet", "rescored.parquet", "meta.json", "spec.yaml",
                 "calibration_planner_bodies.parquet"):
        shutil.copy(V2 / name, tmp_path / name)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["calibrate", str(tmp_path), "--figures-only"]) == 0
    assert (tmp_path / "figures" / "calibration_planner.png").stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*before, "calibration_planner.parquet", "figures"])
    # The summary a stopped run did not get to write: the one the finished run wrote, from the same rows.
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "calibration_planner.parquet"),
                                  pd.read_parquet(V2 / "calibration_planner.parquet"))
