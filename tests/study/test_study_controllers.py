"""Studies name their controllers: ``controllers:`` in the spec, one row per body, task and
controller, objectives that name a controller, and older specs that load (and hash) as before."""

from __future__ import annotations

import json

import optuna
import pandas as pd
import pytest
import yaml

from codesign.errors import SpecError
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec

from study_fixtures import write_spec

optuna.logging.set_verbosity(optuna.logging.WARNING)


@pytest.fixture
def spec_file(tmp_path):
    return lambda body="", **kw: write_spec(tmp_path, body, **kw)

# The design hashes the committed studies were run under (meta.json and the journals' study
# attributes), computed by the code that ran them: a spec with ``training:`` must keep its hash.
COMMITTED = {
    "results/redundancy-small-v2/spec.yaml": "6195570d516eba266d840623d7d0b405522d2f60ac978d68fde5e17acb7251be",
    "results/redundancy-powered/spec.yaml": "aa67b6d1946c56afc564c1271b4cbf142e088b83aa183477f75f5417ede23e68",
    "results/symmetric/spec.yaml": "e121b4e6ec6cb54aacfe4da222a0f7f19dc21d89168292ae858d61d2a1df418d",
}

BODY = """\
seed: 5
n_trials: 6
tasks: [flat, leg_failure]
objectives:
  - {metric: tracking_error_mps, task: flat, direction: minimize}
  - {metric: tracking_error_mps, task: flat, controller: plan, direction: minimize}
controllers:
  - {type: cmaes, sim_steps: 3000}
  - {type: planner, name: plan, samples: 8}
evaluation: {episodes: 8}
"""


@pytest.mark.parametrize("path", sorted(COMMITTED))
def test_committed_studies_load_as_one_cmaes_controller_with_unchanged_hashes(path):
    spec = load_spec(path)
    assert [(c.type, c.name) for c in spec.controllers] == [("cmaes", "cmaes")]
    assert spec.controllers[0].settings == spec.training and spec.legacy_controllers
    assert spec.design_hash() == COMMITTED[path]
    assert "controllers" not in spec.to_dict()


def test_a_cmaes_entry_is_the_same_design_as_a_training_section(spec_file):
    old = load_spec(spec_file("training: {sim_steps: 3000}\n"))
    new = load_spec(spec_file("controllers: [{type: cmaes, sim_steps: 3000}]\n"))
    assert new.design_hash() == old.design_hash() and new.training == old.training
    assert new.to_dict() == old.to_dict()


def test_a_bare_cmaes_entry_takes_the_training_section(spec_file):
    spec = load_spec(spec_file("training: {sim_steps: 3000}\n"), ["controllers=[{type: cmaes}, {type: planner}]"])
    assert spec.controller("cmaes").settings.sim_steps == 3000 == spec.training.sim_steps
    same = load_spec(spec_file("controllers: [{type: cmaes, sim_steps: 3000}, {type: planner}]\n"))
    assert spec.design_hash() == same.design_hash()


def test_a_spec_with_several_controllers_round_trips_through_spec_yaml(tmp_path):
    spec = load_spec(write_spec(tmp_path, BODY))
    assert [(c.type, c.name) for c in spec.controllers] == [("cmaes", "cmaes"), ("planner", "plan")]
    assert spec.training.sim_steps == 3000 and spec.controller("plan").settings.samples == 8
    plain = spec.to_dict()
    assert "training" not in plain and plain["controllers"][1]["name"] == "plan"
    again = tmp_path / "again.yaml"
    again.write_text(yaml.safe_dump({**plain, "search_space": str(tmp_path / "space.yaml")}))
    assert load_spec(again).design_hash() == spec.design_hash()
    # Another planner setting is another design.
    other = load_spec(write_spec(tmp_path, BODY.replace("samples: 8", "samples: 9"), name="u"))
    assert other.design_hash() != spec.design_hash()
    assert [o.label for o in spec.objectives] == ["flat.tracking_error_mps", "plan:flat.tracking_error_mps"]


@pytest.mark.parametrize("body, message", [
    ("controllers: [{type: planer}]\n",
     "t.yaml: controllers[0].type: a registered controller type, one of cmaes, prior, rule, planner, planner-full, passive, student "
     "(did you mean 'planner'?), got 'planer'"),
    ("controllers: [{type: planner, samples: 1}]\n",
     "t.yaml: controllers[0]: valid settings, got planner samples must be an integer >= 2, got 1"),
    ("controllers: [{type: planner, sampels: 8}]\n",
     "t.yaml: controllers[0].sampels: a planner setting, one of the keys type, name, samples, "),
    ("controllers: [{type: cmaes, population: 6}]\ntraining: {sim_steps: 5}\n",
     "t.yaml: training: no training: section when a cmaes entry of controllers: has settings of its own"),
    ("controllers: [{type: planner}]\ntraining: {sim_steps: 5}\n", "t.yaml: training: no training: section (it holds"),
    ("controllers: [{type: planner}, {type: planner}]\n", "t.yaml: controllers[1].name: a name no other controller has"),
    ("controllers: [{type: planner}]\nobjectives: [{metric: success_rate, controller: plan}]\n",
     "t.yaml: objectives[0].controller: one of the study's controllers (planner) (did you mean 'planner'?), got 'plan'"),
])
def test_bad_controllers_are_refused_in_one_line(spec_file, body, message):
    with pytest.raises(SpecError) as err:
        load_spec(spec_file(body))
    text = str(err.value)
    assert text[text.index("t.yaml: "):].startswith(message), text
    assert "\n" not in text


def test_a_study_scores_every_body_under_every_controller(tmp_path):
    spec = load_spec(write_spec(tmp_path, BODY))
    run_study(spec, FakeEvaluator(), progress=False)
    evals = pd.read_parquet(spec.output_dir / "evaluations.parquet")
    trials = pd.read_parquet(spec.output_dir / "trials.parquet")
    done = trials[trials.state == "COMPLETE"]
    assert len(done) >= 2 and set(evals.trial) == set(done.trial)
    assert (evals.groupby(["trial", "task"]).controller.apply(sorted) == pd.Series(
        [["cmaes", "plan"]] * (2 * len(done)), index=evals.groupby(["trial", "task"]).size().index)).all()
    assert set(evals.controller_type) == {"cmaes", "planner"}
    # Each objective reads its own controller's score.
    flat = evals[evals.task == "flat"].pivot(index="trial", columns="controller", values="tracking_error_mps")
    got = done.set_index("trial")
    assert (got["objective_tracking_error_mps"] == flat["cmaes"].loc[got.index]).all()
    assert (got["objective_plan.tracking_error_mps"] == flat["plan"].loc[got.index]).all()
    assert not (flat["cmaes"] == flat["plan"]).all()
    # The analysis loader gives the first controller's rows by default, any other by name.
    from codesign.results.reader import ALL, load

    assert set(load(spec.output_dir)[1].controller) == {"cmaes"}
    assert set(load(spec.output_dir, "plan")[1].controller) == {"plan"}
    assert len(load(spec.output_dir, ALL)[1]) == len(evals)
    meta = json.loads((spec.output_dir / "meta.json").read_text())
    assert meta["spec_hash"] == spec.design_hash()


def test_evaluation_episodes_is_what_every_controller_is_scored_on_and_each_row_records_its_count(tmp_path):
    # The spec sets it: the planner's own default (4) gives way.
    spec = load_spec(write_spec(tmp_path, BODY))
    run_study(spec, FakeEvaluator(), progress=False)
    evals = pd.read_parquet(spec.output_dir / "evaluations.parquet")
    assert len(evals) and (evals.episodes == 8).all()
    # The spec says nothing: each controller its own default, cmaes the default of every controller.
    quiet = load_spec(write_spec(tmp_path, BODY.replace("evaluation: {episodes: 8}\n", ""), name="q", output="quiet"))
    assert quiet.evaluation.episodes is None and quiet.to_dict()["evaluation"]["episodes"] is None
    run_study(quiet, FakeEvaluator(), progress=False)
    evals = pd.read_parquet(quiet.output_dir / "evaluations.parquet")
    assert evals.groupby("controller").episodes.unique().apply(list).to_dict() == {"cmaes": [32], "plan": [4]}


def test_tables_without_a_controller_column_are_cmaes_rows(tmp_path):
    from codesign.results.reader import load

    trials, evals = load("results/redundancy-small-v2")
    assert set(evals.controller) == {"cmaes"} and len(evals) == evals.groupby(["trial", "task"]).ngroups


def test_the_resources_a_controller_declares_reach_every_job(tmp_path):
    import dataclasses

    import numpy as np

    from codesign.control.base import Agent, Controller, ControllerSettings, Learned, Resources, register_controller
    from codesign.control.registry import CONTROLLERS
    from codesign.study.executors import SerialExecutor

    @dataclasses.dataclass(frozen=True)
    class Nothing(ControllerSettings):
        pass

    class Still(Agent):
        def act(self, session):
            return np.zeros((session.size, session.n))

        def save(self, path):
            return path

    class GpuController(Controller):
        name = "test-gpu"
        Settings = Nothing

        def resources(self):
            return Resources(cpus=2.0, gpus=0.5)

        def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None):
            return Learned(Still())

        def load(self, path):
            return Still()

    class Recording(SerialExecutor):
        jobs: list = []

        def submit(self, job):
            Recording.jobs.append(job)
            super().submit(job)

    with CONTROLLERS.scope():
        register_controller(GpuController)
        body = BODY.replace("  - {type: planner, name: plan, samples: 8}\n", "  - {type: test-gpu}\n").replace(
            "controller: plan", "controller: test-gpu")
        spec = load_spec(write_spec(tmp_path, body))
        run_study(spec, FakeEvaluator(), executor=Recording(FakeEvaluator()), progress=False)
        assert Recording.jobs and all(j.resources == {"cpus": 2.0, "gpus": 0.5} for j in Recording.jobs)
        assert all([c["type"] for c in j.controllers] == ["cmaes", "test-gpu"] for j in Recording.jobs)
