"""Replaying a study's saved policies on their own held-out episodes (``episodes.parquet``): the
replay is the study's evaluation (its means match the rows), it resumes, and it refuses what it
cannot honour."""

from __future__ import annotations

import optuna
import pandas as pd
import pytest

from codesign.errors import UserError
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.posthoc.episodes import replay_episodes, replay_plan
from codesign.study.spec import load_spec

from study_fixtures import write_spec

optuna.logging.set_verbosity(optuna.logging.WARNING)

# A fake study of this shape saves no policies (test_refusals); the replays read the session's
# trained study (tests/posthoc/conftest.py), whose episodes are as short.
BODY = """\
seed: 11
n_trials: 3
tasks: [flat, leg_failure]
objectives: [{metric: tracking_error_mps, task: flat, direction: minimize}]
training: {sim_steps: 3000, val_episodes: 1, val_every: 1}
evaluation: {episodes: 3}
task_overrides: {flat: {duration_s: 1.5, metric_start_s: 0.5}, leg_failure: {duration_s: 1.5, metric_start_s: 0.5}}
"""


@pytest.fixture
def folder(trained_study, tmp_path):
    """A copy of the session's trained study (tests/posthoc/conftest.py)."""
    import shutil

    shutil.copytree(trained_study, tmp_path / "r")
    return tmp_path / "r"


def test_replayed_episodes_are_the_study_evaluation(folder):
    from codesign.results.reader import load, load_episodes

    summary = replay_episodes(folder)
    _, evals = load(folder)
    eps = load_episodes(folder)
    assert summary.bodies_left == 0 and summary.episodes_written == len(eps) == int(evals.episodes.sum())
    assert set(eps.controller) == {"cmaes"} and eps.episode.max() == 2
    means = eps.groupby(["trial", "task"]).tracking_error_mps.mean()
    stored = evals.set_index(["trial", "task"]).tracking_error_mps
    pd.testing.assert_series_equal(means.sort_index(), stored.loc[means.index].sort_index(), check_names=False,
                                   check_index_type=False,
                                   rtol=1e-9)
    success = eps.groupby(["trial", "task"]).success.mean().sort_index()
    rate = evals.set_index(["trial", "task"]).success_rate.loc[success.index].sort_index()
    assert list(success) == list(rate)
    # Nothing left: a rerun replays nothing.
    assert replay_episodes(folder).bodies_done == 0 and len(load_episodes(folder)) == len(eps)


def test_a_replay_in_parts_resumes(folder):
    from codesign.results.reader import load_episodes

    bodies = replay_plan(folder)[3].trial.nunique()
    first = replay_episodes(folder, limit=1)
    assert (first.bodies_done, first.bodies_left) == (1, bodies - 1)
    replay_episodes(folder)
    eps = load_episodes(folder)  # a duplicate (trial, task, controller, episode) would be refused here
    assert eps.trial.nunique() == bodies


def test_a_replay_that_differs_from_the_study_row_stops_and_writes_nothing(folder):
    evals = pd.read_parquet(folder / "evaluations.parquet")
    evals.loc[evals.index[0], "tracking_error_mps"] += 0.01
    evals.to_parquet(folder / "evaluations.parquet")
    with pytest.raises(RuntimeError, match="the replay is not the evaluation it stands for"):
        replay_episodes(folder)
    assert not (folder / "episodes.parquet").exists()


def test_the_mixed_model_reads_replayed_episodes(folder):
    from codesign.analysis.conclusions import episode_rows
    from codesign.results.reader import load, load_episodes

    _, evals = load(folder)
    without = episode_rows(evals.assign(controller_record=None))
    assert without.empty
    replay_episodes(folder)
    rows = episode_rows(evals.assign(controller_record=None), replayed=load_episodes(folder))
    assert len(rows) == int(evals.episodes.sum())


def test_refusals(folder, tmp_path):
    with pytest.raises(UserError, match="no rows of controller 'planer'"):
        replay_episodes(folder, "planer")
    with pytest.raises(UserError, match="not a results folder"):
        replay_episodes(tmp_path / "nowhere")
    with pytest.raises(UserError, match="limit must be a positive integer"):
        replay_episodes(folder, limit=0)
    # A study run by the fake evaluator saved no policies: nothing to replay, said in one line.
    spec = load_spec(write_spec(tmp_path, BODY.replace("n_trials: 3", "n_trials: 2"), output="fake"))
    run_study(spec, FakeEvaluator(), progress=False)
    with pytest.raises(UserError, match="no saved artefact") as err:
        replay_episodes(spec.output_dir)
    assert "\n" not in str(err.value)


def test_the_episodes_command(folder, capsys):
    from codesign.cli.main import main

    assert main(["episodes", str(folder), "--limit", "1"]) == 0
    assert "1 bodies replayed" in capsys.readouterr().out
    assert main(["episodes", str(folder), "--controller", "planer"]) == 2
    assert "no rows of controller 'planer'" in capsys.readouterr().err
