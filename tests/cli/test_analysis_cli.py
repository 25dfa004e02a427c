from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

from codesign.cli.main import main


def _factory():
    # The results-folder builder lives with the analysis tests; tests/ is not a package.
    path = Path(__file__).resolve().parents[1] / "analysis" / "analysis_results_factory.py"
    spec = importlib.util.spec_from_file_location("analysis_results_factory", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return _factory().write_results(tmp_path_factory.mktemp("cli") / "study", per_count=10)


@pytest.mark.parametrize("argv", [["analyze"], ["figures"]])
def test_missing_folder_is_one_line_and_exit_2(argv, tmp_path, capsys):
    missing = tmp_path / "nothing"
    assert main([*argv, str(missing)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err == f"codesign {argv[0]}: error: results folder {str(missing)!r} does not exist\n"


def test_missing_table_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["analyze", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"codesign analyze: error: {tmp_path / 'trials.parquet'}: file not found\n"


def test_analyze_prints_and_writes_tables(study, capsys):
    assert main(["analyze", str(study), "--boot", "50"]) == 0
    out = capsys.readouterr().out
    for header in ("== correlations ==", "== pareto_front ==", "== redundancy_tests ==", "== bin_summary =="):
        assert header in out
    assert out.splitlines()[0].startswith(f"{study}: ") and "COMPLETE" in out.splitlines()[0]
    written = sorted(p.name for p in (study / "analysis").iterdir())
    assert written == ["bin_summary.parquet", "bin_summary_paper_bins.parquet", "correlations.parquet",
                       "leg_effects.parquet", "pareto_front.parquet", "predictors.parquet", "redundancy_tests.parquet",
                       "redundancy_tests_paper_bins.parquet"]
    corr = pd.read_parquet(study / "analysis" / "correlations.parquet")
    assert set(corr["task"]) == {"flat", "leg_failure"} and set(corr["group"]) == {"12", "20", "32", "all"}
    tests = pd.read_parquet(study / "analysis" / "redundancy_tests.parquet")
    assert len(tests) == 2 * 10 * 3  # tasks x bins x pairs, none dropped
    front = pd.read_parquet(study / "analysis" / "pareto_front.parquet")
    assert {"task", "metric", "trial", "eta", "value", "symmetric"} <= set(front.columns)


def test_analyze_json_matches_written_tables(study, tmp_path, capsys):
    out_dir = tmp_path / "tables"
    assert main(["analyze", str(study), "--json", "--boot", "50", "--bins", "4", "--output", str(out_dir)]) == 0
    doc = json.loads(capsys.readouterr().out)
    names = ("correlations", "pareto_front", "redundancy_tests", "bin_summary", "redundancy_tests_paper_bins",
             "bin_summary_paper_bins", "leg_effects", "predictors")
    assert set(doc["tables"]) == set(names)
    assert doc["written"] == [str(out_dir / f"{n}.parquet") for n in names]
    red = pd.read_parquet(out_dir / "redundancy_tests.parquet")
    assert len(doc["tables"]["redundancy_tests"]) == len(red) == 2 * 4 * 3
    # The paper's 10 bins over [0.25, 0.93] beside the 4 asked for.
    paper = pd.read_parquet(out_dir / "redundancy_tests_paper_bins.parquet")
    assert len(paper) == 2 * 10 * 3 and paper.bin_low.min() == pytest.approx(0.25)
    assert paper.bin_high.max() == pytest.approx(0.93)
    first = doc["tables"]["redundancy_tests"][0]
    assert first["bin"] == 0 and first["task"] == "flat" and (first["p"] is None or 0 <= first["p"] <= 1)


def test_analyze_custom_front_and_no_write(study, tmp_path, capsys):
    copy = tmp_path / "s"
    copy.mkdir()
    for name in ("trials.parquet", "evaluations.parquet"):
        (copy / name).write_bytes((study / name).read_bytes())
    argv = ["analyze", str(copy), "--json", "--no-write", "--boot", "20", "--maximize", "eta", "--minimize", "n_legs"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["written"] == [] and not (copy / "analysis").exists()
    front = doc["tables"]["pareto_front"]
    # Fewest legs with the best eta at that count, and more legs only where eta is higher.
    assert [r["n_legs"] for r in front] == sorted(r["n_legs"] for r in front)
    assert [r["eta"] for r in front] == sorted(r["eta"] for r in front)


def test_analyze_bad_column_is_one_line(study, capsys):
    assert main(["analyze", str(study), "--no-write", "--minimize", "weight_kg"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("codesign analyze: error: pareto_front: no column 'weight_kg'; columns are trial, state,")
    assert err.count("\n") == 1


@pytest.mark.slow  # draws every figure (25 s on 2 cores; write_all's own test draws them too); run with -m slow
def test_figures_command_lists_what_it_wrote(study, tmp_path, capsys):
    out_dir = tmp_path / "figs"
    assert main(["figures", str(study), "--output", str(out_dir), "--format", "png", "--directions", "128"]) == 0
    lines = capsys.readouterr().out.splitlines()
    wrote = [line.split()[1] for line in lines if line.startswith("wrote ")]
    assert sorted(Path(p).name for p in wrote) == sorted(p.name for p in out_dir.iterdir())
    assert len(wrote) == 9 and all(Path(p).suffix == ".png" for p in wrote)
    assert not [line for line in lines if line.startswith("skipped ")]


def test_plot_cloud(tmp_path, capsys):
    target = tmp_path / "cloud.png"
    assert main(["plot", "cloud", "octahedron", "thomson:12", "-o", str(target), "--directions", "256"]) == 0
    assert capsys.readouterr().out == f"wrote {target}\n"
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv,message", [
    (["plot", "cloud", "octahedron", "-o", "F.svg"], "codesign plot: error: F.svg: unsupported figure format '.svg'; "
                                                    "expected .png or .pdf\n"),
    (["plot", "cloud", "heptagon", "-o", "F.png"], "codesign plot: error: unknown morphology 'heptagon'; accepted: "),
    (["plot", "eta-legs", "-o", "F.png", "--legs", "10", "8"], "codesign plot: error: --legs must satisfy "
                                                               "4 <= MIN < MAX, got 10 8\n"),
])
def test_plot_errors(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def test_plot_eta_legs(tmp_path, capsys):
    target = tmp_path / "eta.pdf"
    assert main(["plot", "eta-legs", "-o", str(target), "--legs", "6", "20", "--directions", "512"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("plateau onset: ") and out[1] == f"wrote {target}"
    assert target.read_bytes().startswith(b"%PDF-")


def test_analyze_without_completed_trials(study, tmp_path, capsys):
    import pyarrow.parquet as pq

    copy = tmp_path / "s"
    copy.mkdir()
    (copy / "trials.parquet").write_bytes((study / "trials.parquet").read_bytes())
    pq.write_table(pq.read_table(study / "evaluations.parquet").slice(0, 0), copy / "evaluations.parquet")
    assert main(["analyze", str(copy)]) == 0
    out = capsys.readouterr().out
    assert "== correlations ==\n(empty)" in out and "== redundancy_tests ==\n(empty)" in out
    assert "note: no evaluations (no COMPLETE trials): correlations and redundancy tests are empty" in out
    assert len(pd.read_parquet(copy / "analysis" / "redundancy_tests.parquet")) == 0


def test_analyze_bad_bins_fail_fast(study, capsys):
    assert main(["analyze", str(study), "--no-write", "--bins", "0"]) == 2
    assert capsys.readouterr().err == "codesign analyze: error: bins must be a positive integer, got 0\n"


def test_results_of_the_fake_evaluator_are_flagged(study, tmp_path, capsys):
    import shutil

    fake = tmp_path / "fake"
    shutil.copytree(study, fake)
    (fake / "meta.json").write_text(json.dumps({"evaluator": {"name": "fake", "fake": True}}))
    # Few bootstrap resamples: this checks the flag, not the statistics.
    assert main(["analyze", str(fake), "--no-write", "--json", "--boot", "20"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["fake_evaluator"] is True
    assert captured.err.startswith(f"codesign analyze: warning: {fake} was made with the FAKE evaluator")
    assert main(["analyze", str(study), "--no-write", "--json", "--boot", "20"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["fake_evaluator"] is False and "FAKE" not in captured.err
