"""``codesign rescore``: its flags reach the rescoring, and a request it cannot honour is one line."""

from __future__ import annotations

import json

import optuna
import pandas as pd
import pytest

from codesign.cli.main import main
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec

from study_fixtures import write_spec

optuna.logging.set_verbosity(optuna.logging.WARNING)

BODY = """\
seed: 5
n_trials: 4
tasks: [flat]
objectives: [{metric: tracking_error_mps, task: flat, direction: minimize}]
training: {sim_steps: 3000}
evaluation: {episodes: 2, draw: shared}
task_overrides: {flat: {duration_s: 1.0, metric_start_s: 0.5}}
"""


@pytest.fixture
def study(tmp_path):
    spec = load_spec(write_spec(tmp_path, BODY))
    run_study(spec, FakeEvaluator(), progress=False)
    return spec.output_dir


@pytest.mark.parametrize("argv, message", [
    ([], "rescore needs a controller type (--controller), a study controller's saved artefacts (--saved) or its"),
    (["--saved", "cmaes", "--like", "cmaes"], "give one"),
    (["--controller", "prior", "--task", "flatt"], "no task 'flatt' (did you mean 'flat'?)"),
])
def test_a_request_it_cannot_honour_is_one_line(study, capsys, argv, message):
    assert main(["rescore", str(study), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_draw_episodes_and_a_new_task_reach_the_rows(study, capsys):
    assert main(["rescore", str(study), "--controller", "prior", "--name", "prior-own", "--draw", "per_body",
                 "--episodes", "3", "--task", "leg_failure", "--limit", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["controller"] == "prior-own" and summary["bodies_done"] == 1
    rows = pd.read_parquet(study / "evaluations.parquet")
    mine = rows[rows.controller == "prior-own"]
    assert list(mine.task) == ["leg_failure"] and list(mine.episodes) == [3] and list(mine.eval_draw) == ["per_body"]
