"""``codesign bench protocol``: protocol variants compared body by body on a study's bodies."""

from __future__ import annotations

import json

import pytest

from codesign.cli.main import main
from codesign.errors import UserError
from codesign.study.driver import run_study
from codesign.study.evaluators import SimEvaluator
from codesign.study.spec import load_spec

BODY = """\
name: t
search_space: {leg_counts: [8, 12], families: [{type: perturbed, base: fibonacci, scale_rad: [0.0, 0.3]}]}
seed: 4
n_trials: 3
tasks: [flat]
objectives: [{metric: tracking_error_mps, direction: minimize}]
training: {sim_steps: 3000, val_episodes: 1, val_every: 1, adapt: gains}
evaluation: {episodes: 2}
task_overrides: {flat: {duration_s: 1.5, metric_start_s: 0.5}}
executor: {type: serial}
"""


@pytest.mark.slow  # trains on two bodies (7 s on 2 cores); run with -m slow
def test_bench_protocol_compares_the_study_protocol_with_a_variant_on_val(tmp_path, capsys):
    (tmp_path / "t.yaml").write_text(BODY + f"output: {tmp_path / 'out'}\n")
    spec = load_spec(tmp_path / "t.yaml")
    run_study(spec, SimEvaluator(), progress=False)
    capsys.readouterr()
    rc = main(["bench", "protocol", str(spec.output_dir), "--fails-above", "0", "--eta", "0", "1", "--size", "1",
               "--episodes", "2", "--sim-steps", "2000", "--variant", "study", "--variant", "adapt=gains+rule",
               "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["split"] == "val" and out["seed"] == 99
    variants = {r["variant"] for r in out["rows"]}
    assert variants == {"study", "adapt=gains+rule"}
    assert len(out["rows"]) == 2 * len(out["trials"]) >= 2
    steps = {r["train_sim_steps"] for r in out["rows"]}
    assert len(steps) == 1  # equal compute for every body and variant
    assert [s["variant"] for s in out["summary"]] == ["study", "adapt=gains+rule"]


def test_bench_protocol_variants_are_parsed_by_the_one_parser():
    from codesign.bench.protocol import _variant

    assert _variant("adapt=gains,confirm_episodes=12") == ("adapt=gains,confirm_episodes=12",
                                                             {"adapt": "gains", "confirm_episodes": 12})
    assert _variant("current") == ("current", {})
    with pytest.raises(UserError, match="--variant: expected KEY=VALUE, got 'adapt'"):
        _variant("adapt")
