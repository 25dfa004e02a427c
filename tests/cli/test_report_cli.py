"""``codesign report``: the command line around codesign.analysis.report (the report itself: tests/analysis)."""

from __future__ import annotations

from pathlib import Path

import pytest

from codesign.cli.main import main
from fake_study import make_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return make_study(tmp_path_factory.mktemp("report-cli"), n_trials=6)


def test_cli_report_and_its_errors(study, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["report", str(study), "-o", str(out), "--no-videos", "--n-directions", "64", "--quiet"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote {out} (") and line.endswith(" MB)") and out.is_file()
    assert main(["report", str(study), "-o", str(tmp_path / "r.pdf")]) == 2
    assert capsys.readouterr().err == f"codesign report: error: --output: expected an .html file, got {tmp_path / 'r.pdf'}\n"
    assert main(["report", str(tmp_path / "nowhere"), "-o", str(tmp_path / "x.html")]) == 2
    assert capsys.readouterr().err == f"codesign report: error: results folder '{tmp_path / 'nowhere'}' does not exist\n"
    assert not (tmp_path / "x.html").exists() and not (tmp_path / "r.pdf").exists()
    assert not list(Path(tmp_path).glob(".*"))
