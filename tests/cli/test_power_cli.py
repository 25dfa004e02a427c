from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import yaml

from codesign.cli.main import main


def _factory():
    path = Path(__file__).resolve().parents[1] / "analysis" / "analysis_results_factory.py"
    spec = importlib.util.spec_from_file_location("analysis_results_factory", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def pilot(tmp_path_factory):
    root = _factory().write_results(tmp_path_factory.mktemp("power") / "pilot", per_count=12)
    (root / "spec.yaml").write_text("name: pilot\nsurrogate:\n  prune:\n    quotas:\n      metric: eta\n"
                                    "      by: n_legs\n      bins: 2\n      range: [0.45, 1.0]\n      per_bin: 8\n")
    return root


def test_power_uses_the_quota_bins_and_writes_quotas(pilot, tmp_path, capsys):
    out = tmp_path / "quotas.yaml"
    assert main(["power", str(pilot), "--sims", "200", "--write-quotas", "-o", str(out), "--eta-range", "0.45",
                 "1.0"]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0].startswith(f"{pilot}: relative_distance_error of controller cmaes, 2 bins of eta over "
                                           "[0.45, 1] (the study quota bins)")
    q = yaml.safe_load(out.read_text())["surrogate"]["prune"]["quotas"]
    assert q["bins"] == 2 and q["range"] == [0.45, 1.0] and q["metric"] == "eta"
    assert main(["power", str(pilot), "--sims", "200", "--json", "--bins", "3"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["note"].startswith("analysis bins (3 bins of eta over [0.45, 1]) differ from the study's quota bins")
    assert {r["bin"] for r in doc["table"]} == {0, 1, 2}


def test_power_bad_input_is_one_line(pilot, tmp_path, capsys):
    assert main(["power", str(pilot), "--sims", "0"]) == 2
    assert capsys.readouterr().err == "codesign power: error: --sims must be a positive integer, got 0\n"
    assert main(["power", str(pilot), "-o", str(tmp_path / "q.yaml")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert main(["power", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err
