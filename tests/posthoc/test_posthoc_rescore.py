"""Re-scoring a finished study with another controller: rows added next to the study's, in parts,
resumable, in a fixed order, and refused in one line when the request cannot be honoured."""

from __future__ import annotations

import optuna
import pandas as pd
import pytest

from codesign.errors import UserError
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.executors import SerialExecutor
from codesign.posthoc.rescore import curves_from_artefacts, rescore, rescore_plan
from codesign.study.spec import load_spec

from study_fixtures import write_spec

optuna.logging.set_verbosity(optuna.logging.WARNING)

BODY = """\
seed: 11
n_trials: 8
tasks: [flat, leg_failure]
objectives: [{metric: tracking_error_mps, task: flat, direction: minimize}]
training: {sim_steps: 3000}
evaluation: {episodes: 4}
"""


@pytest.fixture
def study(tmp_path):
    spec = load_spec(write_spec(tmp_path, BODY))
    run_study(spec, FakeEvaluator(), progress=False)
    return spec


def _fake(**kw):
    return rescore(executor=SerialExecutor(FakeEvaluator()), **kw)


def _rows(root, name=None):
    evals = pd.read_parquet(root / "evaluations.parquet")
    return evals if name is None else evals[evals.controller == name]


def test_rescoring_adds_one_row_per_body_and_task_and_leaves_the_study_rows_alone(study):
    import pyarrow.parquet as pq

    root = study.output_dir
    schema = pq.read_schema(root / "evaluations.parquet")
    before = _rows(root).sort_values(["trial", "task"]).reset_index(drop=True)
    summary = _fake(results_dir=root, controller="prior")
    after = _rows(root)
    mine = after[after.controller == "prior"]
    assert summary.bodies_left == 0 and summary.rows_written == len(mine) == len(before)
    assert set(zip(mine.trial, mine.task)) == set(zip(before.trial, before.task))
    assert set(mine.controller_type) == {"prior"}
    study_rows = after[after.controller == "cmaes"].sort_values(["trial", "task"]).reset_index(drop=True)
    # Same values; pandas reads an integer column that now has nulls (other controllers' rows) as float.
    pd.testing.assert_frame_equal(study_rows[before.columns], before, check_dtype=False)
    assert pq.read_schema(root / "evaluations.parquet").equals(schema)
    # Nothing left to do: a second run scores nothing and writes nothing.
    again = _fake(results_dir=root, controller="prior")
    assert (again.bodies_done, again.rows_written) == (0, 0) and len(_rows(root)) == len(after)


def test_a_run_in_parts_resumes_where_it_stopped(study):
    root = study.output_dir
    bodies = _rows(root).trial.nunique()
    first = _fake(results_dir=root, controller="prior", limit=2)
    assert (first.bodies_done, first.bodies_left) == (2, bodies - 2)
    assert _rows(root, "prior").trial.nunique() == 2
    rest = _fake(results_dir=root, controller="prior")
    assert rest.bodies_done == bodies - 2
    mine = _rows(root, "prior")
    assert mine.trial.nunique() == bodies and not mine.duplicated(["trial", "task"]).any()


def test_a_stop_between_the_two_tables_waits_and_a_kill_there_is_repaired_by_the_next_run(study, monkeypatch, ctrl_c):
    """rescored.parquet and evaluations.parquet are written one after the other: Ctrl-C (or SIGTERM)
    between them waits for both; rows a SIGKILL left in rescored.parquet alone are merged in by the
    next run."""
    import os
    import signal

    import codesign.results.store as store

    root = study.output_dir
    real = store.write_table

    def interrupted(table, path):
        real(table, path)
        if path.name == "rescored.parquet":
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(store, "write_table", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _fake(results_dir=root, controller="prior", limit=3)
    monkeypatch.setattr(store, "write_table", real)
    rescored = pd.read_parquet(root / "rescored.parquet")
    assert rescored.trial.nunique() == 1 and set(_rows(root, "prior").trial) == set(rescored.trial)
    # A kill between the writes, made by hand: evaluations.parquet without the body's rows.
    evals = pd.read_parquet(root / "evaluations.parquet")
    evals[evals.controller != "prior"].to_parquet(root / "evaluations.parquet")
    notes = []
    _fake(results_dir=root, controller="prior", limit=1, progress=notes.append)
    assert any("merged in again" in n for n in notes)
    mine = _rows(root, "prior")
    assert mine.trial.nunique() == 2 and not mine.duplicated(["trial", "task"]).any()
    assert set(mine.trial) == set(pd.read_parquet(root / "rescored.parquet").trial)


def test_the_random_order_is_one_permutation_fixed_by_the_spec_seed_and_kept_on_resume(study):
    root = study.output_dir
    trial_order = [int(t.trial) for t, _ in rescore_plan(root, "prior")[2]]
    random_order = [int(t.trial) for t, _ in rescore_plan(root, "prior", order="random")[2]]
    assert trial_order == sorted(trial_order) and sorted(random_order) == trial_order
    assert random_order != trial_order  # 8 trials: a permutation equal to the identity is a 1 in 40,320 draw
    assert random_order == [int(t.trial) for t, _ in rescore_plan(root, "prior", order="random")[2]]
    _fake(results_dir=root, controller="prior", limit=3, order="random")
    assert set(_rows(root, "prior").trial) == set(random_order[:3])
    assert [int(t.trial) for t, _ in rescore_plan(root, "prior", order="random")[2]] == random_order[3:]


def test_only_the_tasks_asked_for(study):
    root = study.output_dir
    _fake(results_dir=root, controller="prior", tasks=("leg_failure",))
    assert set(_rows(root, "prior").task) == {"leg_failure"}
    left = rescore_plan(root, "prior")[2]
    assert {t for _, rows in left for t in rows.task} == {"flat"}


def test_the_rows_survive_the_study_writing_its_tables_again(study, tmp_path):
    root = study.output_dir
    _fake(results_dir=root, controller="prior")
    n = len(_rows(root, "prior"))
    more = load_spec(write_spec(tmp_path, BODY.replace("n_trials: 8", "n_trials: 10")))
    run_study(more, FakeEvaluator(), progress=False)
    assert len(_rows(root, "prior")) == n
    # The study's new bodies are what a rerun of the rescoring does next.
    assert rescore_plan(root, "prior")[2]


@pytest.mark.parametrize("kwargs, message", [
    ({"controller": "cmaes"}, "the study runs a controller named 'cmaes' itself"),
    ({"controller": "prior", "tasks": ("payloa",)}, "no task 'payloa' (did you mean 'payload'?)"),
    ({"like": "cmaes", "saved": "cmaes"}, "give one"),
    ({"like": "cmaes", "settings": {"population": 4}}, "--like cmaes runs with the study's settings"),
    ({"saved": "cmaes", "tasks": ("payload",)}, "did not run task 'payload', so 'cmaes' saved no policy for it"),
    ({"controller": "prior", "order": "shuffle"}, "order must be one of trial, random, got 'shuffle'"),
    ({"controller": "prior", "limit": 0}, "limit must be a positive integer, got 0"),
    ({"controller": "planer"}, "did you mean 'planner'"),
])
def test_requests_that_cannot_be_honoured_are_refused_in_one_line(study, kwargs, message):
    root = study.output_dir
    before = (root / "evaluations.parquet").read_bytes()
    with pytest.raises(UserError) as err:
        _fake(results_dir=root, controller=kwargs.pop("controller", None), **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert (root / "evaluations.parquet").read_bytes() == before and not (root / "rescored.parquet").exists()


def test_a_task_the_study_did_not_run_is_added_with_the_study_controller_s_settings(study):
    """--like: the study's trained controller learns anew on a new task, each body with its own
    training and evaluation seeds; the study's rows stay as they were."""
    import json

    root = study.output_dir
    before = _rows(root, "cmaes")
    summary = _fake(results_dir=root, controller=None, like="cmaes", tasks=("payload", "flat"), name="cmaes-more")
    mine = _rows(root, "cmaes-more")
    assert summary.bodies_left == 0 and set(mine.task) == {"payload", "flat"}
    assert len(mine) == 2 * before.trial.nunique() and set(mine.controller_type) == {"cmaes"}
    seeds = before.drop_duplicates("trial").set_index("trial")[["train_seed", "eval_seed"]]
    got = mine.set_index("trial")[["train_seed", "eval_seed"]]
    pd.testing.assert_frame_equal(got.groupby(level=0).first().sort_index(), seeds.sort_index(), check_dtype=False)
    from codesign.control.registry import make_controller

    ran = {json.dumps(json.loads(s), sort_keys=True) for s in mine.controller_settings}
    own = make_controller("cmaes", study.controller().plain()["settings"])
    assert ran == {json.dumps(own.settings_dict(own.settings), sort_keys=True)}
    pd.testing.assert_frame_equal(_rows(root, "cmaes").reset_index(drop=True), before.reset_index(drop=True))
    assert rescore_plan(root, None, like="cmaes", tasks=("payload",), name="cmaes-more")[2] == []


def test_a_name_is_never_reused_with_other_settings(study):
    root = study.output_dir
    _fake(results_dir=root, controller="planner", settings={"samples": 8}, limit=1)
    with pytest.raises(UserError, match="was run with other settings"):
        _fake(results_dir=root, controller="planner", settings={"samples": 16})
    # Under another name the same controller with other settings is a separate set of rows.
    _fake(results_dir=root, controller="planner", name="planner-16", settings={"samples": 16}, limit=1)
    assert set(_rows(root).controller) == {"cmaes", "planner", "planner-16"}


def test_a_rescoring_on_per_body_draws_records_them_and_never_mixes_draws_under_one_name(study):
    root = study.output_dir
    assert set(_rows(root).eval_draw) == {"per_body"}  # the fixture study's own (the default)
    _fake(results_dir=root, controller="prior", draw="shared", limit=1)
    assert set(_rows(root, "prior").eval_draw) == {"shared"}
    with pytest.raises(UserError, match="was rescored with the shared draw; a name never mixes draws"):
        _fake(results_dir=root, controller="prior", draw="per_body")
    _fake(results_dir=root, controller="prior", name="prior-own", draw="per_body", limit=1)
    assert set(_rows(root, "prior-own").eval_draw) == {"per_body"}


def test_not_a_results_folder(tmp_path):
    with pytest.raises(UserError, match="not a results folder"):
        rescore_plan(tmp_path, "prior")


def test_a_real_controller_scores_the_study_bodies_in_simulation(study):
    """The default executor simulates: the packaged prior on two bodies' flat episodes."""
    root = study.output_dir
    summary = rescore(root, "prior", tasks=("flat",), limit=2)
    mine = _rows(root, "prior")
    assert summary.bodies_done == 2 and len(mine) == 2
    assert mine.tracking_error_mps.between(0.0, 5.0).all() and (mine.sim_steps > 0).all()
    assert (mine.episodes == 4).all()


def test_each_run_is_recorded_in_meta_with_its_environment_and_body_count(study, monkeypatch):
    import json

    root = study.output_dir
    bodies = _rows(root).trial.nunique()
    _fake(results_dir=root, controller="prior", limit=2)
    meta = json.loads((root / "meta.json").read_text())
    assert meta["runs"] and meta["spec_hash"] == study.design_hash()  # the study's own keys are kept
    (entry,) = meta["rescores"]
    assert entry["controller"] == "prior" and (entry["bodies_done"], entry["bodies_left"]) == (2, bodies - 2)
    assert entry["environment"]["packages"]["numpy"] and entry["started"] <= entry["updated"]
    other = {**entry["environment"], "cpu": "another CPU"}
    monkeypatch.setattr("codesign.posthoc.rescore.numerical_environment", lambda: other)
    said = []
    rescore(results_dir=root, controller="prior", executor=SerialExecutor(FakeEvaluator()), progress=said.append)
    assert any("another numerical environment" in s and "cpu: " in s for s in said)
    runs = json.loads((root / "meta.json").read_text())["rescores"]
    assert [r["bodies_done"] for r in runs] == [2, bodies - 2] and runs[-1]["environment"] == other
    # Nothing to do: nothing recorded.
    _fake(results_dir=root, controller="prior")
    assert len(json.loads((root / "meta.json").read_text())["rescores"]) == 2


def test_each_rescored_row_names_the_environment_that_computed_it(study):
    import json

    from codesign.environment import environment_id, numerical_environment

    root = study.output_dir
    _fake(results_dir=root, controller="prior")
    here = environment_id(numerical_environment())
    assert set(_rows(root, "prior").environment) == {here}
    assert json.loads((root / "meta.json").read_text())["environments"][here] == numerical_environment()


def test_a_folder_another_process_writes_is_refused_and_left_alone(study):
    from codesign.posthoc.episodes import replay_episodes
    from codesign.study.storage import DriverLock

    root = study.output_dir
    before = (root / "evaluations.parquet").read_bytes()
    with DriverLock(root):
        with pytest.raises(UserError, match=r"another codesign process \(pid \d+\) is writing this results folder"):
            _fake(results_dir=root, controller="prior")
        with pytest.raises(UserError, match="is writing this results folder"):
            replay_episodes(root)
    assert (root / "evaluations.parquet").read_bytes() == before and not (root / "rescored.parquet").exists()


@pytest.fixture
def saved_study(trained_study, tmp_path):
    """A copy of the session's trained study, which keeps its policies (tests/posthoc/conftest.py)."""
    import shutil

    shutil.copytree(trained_study, tmp_path / "r")
    return tmp_path / "r"


def _never_learn(monkeypatch):
    from codesign.control.controllers import CMAESController

    def learn(*args, **kwargs):
        raise AssertionError("a replay of saved policies trained a policy")

    monkeypatch.setattr(CMAESController, "learn", learn)


def test_saved_policies_replayed_on_their_own_draw_are_the_study_rows(saved_study, monkeypatch):
    """The slow reference: on the study's draw and count the replay is the study's evaluation, row
    for row, and its rows state the policy's learning cost as the study's did (no training)."""
    _never_learn(monkeypatch)
    summary = rescore(saved_study, None, saved="cmaes", name="again")
    study, mine = _rows(saved_study, "cmaes"), _rows(saved_study, "again")
    assert summary.bodies_left == 0 and summary.rows_written == len(mine) == len(study)
    key = ["trial", "task"]
    a, b = study.sort_values(key).reset_index(drop=True), mine.sort_values(key).reset_index(drop=True)
    for col in ("tracking_error_mps", "relative_distance_error", "success_rate", "cot", "tracking_error_mps_hi",
                "episodes", "eval_sim_steps", "sim_steps", "train_sim_steps", "train_generations", "train_val",
                "train_seconds", "eval_draw", "controller_type", "controller_settings"):
        pd.testing.assert_series_equal(a[col], b[col], check_names=False, rtol=1e-9)
    assert (b.core_seconds >= a.core_seconds - a.eval_seconds).all()  # the learning's share is counted


def test_saved_policies_on_each_body_s_own_scenarios_with_more_episodes(saved_study, monkeypatch):
    import json

    _never_learn(monkeypatch)
    rescore(saved_study, None, saved="cmaes", name="cmaes-own", draw="per_body", episodes=5, tasks=("leg_failure",))
    mine = _rows(saved_study, "cmaes-own")
    assert set(mine.task) == {"leg_failure"} and set(mine.eval_draw) == {"per_body"} and set(mine.episodes) == {5}
    disabled = [tuple(map(tuple, json.loads(r)["per_episode"]["disabled_legs"])) for r in mine.controller_record]
    assert all(len(d) == 5 for d in disabled) and len(set(disabled)) == len(disabled)  # scenarios of each body's own
    assert all(json.loads(r)["replayed_from"].startswith("policies/trial-") for r in mine.controller_record)
    # One name never mixes counts (nor draws): continuing asks for the same.
    with pytest.raises(UserError, match="was scored on 5 episodes per body, asked for 3"):
        rescore(saved_study, None, saved="cmaes", name="cmaes-own", draw="per_body")


@pytest.mark.parametrize("kwargs, message", [
    ({"saved": "planner"}, "the study has no controller 'planner' whose artefacts could be replayed"),
    ({"saved": "cmaes", "settings": {"popsize": 4}}, "--saved cmaes runs with the study's settings of that controller"),
    ({"saved": "cmaes", "controller": "prior"}, "is of type 'cmaes', not 'prior'"),
    ({"saved": "cmaes", "episodes": 0}, "episodes must be a positive integer, got 0"),
    ({}, "rescore needs a controller type (--controller), a study controller's saved artefacts (--saved) or its"),
])
def test_replays_that_cannot_be_honoured_are_refused_in_one_line(saved_study, kwargs, message):
    before = (saved_study / "evaluations.parquet").read_bytes()
    with pytest.raises(UserError) as err:
        rescore(saved_study, kwargs.pop("controller", None), **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert (saved_study / "evaluations.parquet").read_bytes() == before


def test_a_replay_without_its_artefacts_names_the_missing_file(saved_study):
    next((saved_study / "policies").glob("*.npz")).unlink()
    with pytest.raises(UserError, match="no saved artefact for trial"):
        rescore(saved_study, None, saved="cmaes")


def test_a_policy_learnt_on_a_new_task_is_saved_and_is_the_one_scored(saved_study):
    from codesign.control.base import evaluate_agent
    from codesign.control.pipeline import task_config
    from codesign.control.registry import get_controller
    from codesign.results.paths import policy_path
    from codesign.results.reader import ALL, load, morphology_of

    rescore(saved_study, None, like="cmaes", name="cmaes-more", tasks=("payload",), limit=1, episodes=2)
    row = _rows(saved_study, "cmaes-more").iloc[0]
    assert row.task == "payload" and row.episodes == 2 and row.train_sim_steps > 0
    path = policy_path(saved_study, int(row.trial), "payload", "cmaes-more")
    agent = get_controller("cmaes")().load(path)
    trials, _ = load(saved_study, ALL)
    morph = morphology_of(trials[trials.trial == row.trial].iloc[0])
    again = evaluate_agent(agent, morph, task_config("payload"), episodes=2, seed=int(row.eval_seed), nthread=1,
                           draw=row.eval_draw).summary()
    assert again["tracking_error_mps"] == pytest.approx(row.tracking_error_mps, rel=1e-9)
    # Its learning curve is in learning_curves.parquet beside the study's own, as the artefact keeps it.
    curves = pd.read_parquet(saved_study / "learning_curves.parquet")
    mine = curves[curves.controller == "cmaes-more"].sort_values("generation")
    assert len(mine) > 0 and set(mine.trial) == {int(row.trial)} and set(mine.task) == {"payload"}
    assert (mine.sim_steps.diff().dropna() > 0).all() and mine.sim_steps.iloc[-1] <= row.train_sim_steps
    assert mine.best.tolist() == pytest.approx([g["best"] for g in agent.meta["curve"]])
    assert set(curves.controller) == {"cmaes", "cmaes-more"} and set(curves[curves.controller == "cmaes"].task) <= {
        "flat", "leg_failure"}
    pd.testing.assert_frame_equal(pd.read_parquet(saved_study / "rescored_learning_curves.parquet"),
                                  mine.reset_index(drop=True), check_dtype=False)
    # Rows rescored before curves were tabled get them from the saved policies, once.
    (saved_study / "rescored_learning_curves.parquet").unlink()
    curves[curves.controller != "cmaes-more"].to_parquet(saved_study / "learning_curves.parquet")
    assert curves_from_artefacts(saved_study, "cmaes-more") == 1
    assert curves_from_artefacts(saved_study, "cmaes-more") == 0
    back = pd.read_parquet(saved_study / "learning_curves.parquet")
    pd.testing.assert_frame_equal(back[back.controller == "cmaes-more"].reset_index(drop=True),
                                  mine.reset_index(drop=True), check_dtype=False)
    with pytest.raises(UserError, match="no rows of controller 'cmaes-less'"):
        curves_from_artefacts(saved_study, "cmaes-less")


def test_rescored_curves_survive_the_study_writing_its_tables_and_a_kill_before_their_merge(study, tmp_path):
    """learning_curves.parquet is the study's curves plus rescored_learning_curves.parquet's: a study
    that writes its tables again keeps them, and curves a SIGKILL left in the rescored file alone are
    merged in by the next rescore."""
    import pyarrow as pa

    from codesign.results.schema import LEARNING_CURVES_SCHEMA
    from codesign.results.store import write_table

    root = study.output_dir
    trial = int(_rows(root).trial.iloc[0])
    rows = [{"trial": trial, "task": "payload", "generation": g, "best": -1.0 + 0.1 * g, "mean": None, "policy": None,
             "val": None, "sim_steps": 1000 * (g + 1), "evaluations": None, "seconds": 0.5, "controller": "cmaes-more"}
            for g in range(3)]
    write_table(pa.Table.from_pylist(rows, schema=LEARNING_CURVES_SCHEMA), root / "rescored_learning_curves.parquet")
    before = pd.read_parquet(root / "learning_curves.parquet")
    assert "cmaes-more" not in set(before.controller)  # as a kill between the two writes leaves it
    notes = []
    _fake(results_dir=root, controller="prior", limit=1, progress=notes.append)
    assert any("learning_curves.parquet: curves of rescored_learning_curves.parquet" in n for n in notes)
    after = pd.read_parquet(root / "learning_curves.parquet")
    assert after[after.controller == "cmaes-more"].best.tolist() == pytest.approx([-1.0, -0.9, -0.8])
    pd.testing.assert_frame_equal(after[after.controller != "cmaes-more"].reset_index(drop=True),
                                  before.reset_index(drop=True), check_dtype=False)
    more = load_spec(write_spec(tmp_path, BODY.replace("n_trials: 8", "n_trials: 10")))
    run_study(more, FakeEvaluator(), progress=False)
    again = pd.read_parquet(root / "learning_curves.parquet")
    assert again[again.controller == "cmaes-more"].best.tolist() == pytest.approx([-1.0, -0.9, -0.8])


def test_rescorings_of_two_names_share_a_folder_and_keep_each_other_s_rows(study):
    """Each body's rows are written under a brief hold of the folder that re-reads the tables: two
    runs at once (as a planner and a trained controller would be) lose none of each other's rows."""
    import json
    import threading

    root = study.output_dir
    bodies = _rows(root).trial.nunique()
    errors = []

    def run(name):
        try:
            rescore(root, "prior", name=name, executor=SerialExecutor(FakeEvaluator(delay_s=0.02)))
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(n,)) for n in ("prior-a", "prior-b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    rows = _rows(root)
    for name in ("prior-a", "prior-b"):
        assert len(rows[rows.controller == name]) == 2 * bodies
        assert len(pd.read_parquet(root / "rescored.parquet").query("controller == @name")) == 2 * bodies
    runs = json.loads((root / "meta.json").read_text())["rescores"]
    assert sorted((r["controller"], r["bodies_done"]) for r in runs) == [("prior-a", bodies), ("prior-b", bodies)]
    assert not list(root.glob("rescore-*.lock"))


def test_a_second_run_of_one_name_is_refused_while_the_first_runs(study):
    from codesign.study.storage import DriverLock

    root = study.output_dir
    with DriverLock(root, file="rescore-prior.lock"):
        with pytest.raises(UserError, match="another codesign process"):
            _fake(results_dir=root, controller="prior")
    assert not (root / "rescored.parquet").exists()
