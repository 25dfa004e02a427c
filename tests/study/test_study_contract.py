"""One contract, every implementation (after Optuna's ``parametrize_sampler``): each executor,
evaluator, storage and sampler drives the same four-trial study, and the study must keep the
same promises whichever one it is: every trial told once, tables that match the storage, equal
training compute per body, and a resume that redoes nothing.
"""

from __future__ import annotations

import math
import os

import numpy as np
import optuna
import pandas as pd
import pytest

from codesign.study.driver import open_storage, run_study
from codesign.study.evaluators import FakeEvaluator, SimEvaluator
from codesign.study.spec import SAMPLERS, load_spec

from study_fixtures import write_spec

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # as test_study_ray: a loopback-only instance

CONTRACT = """\
seed: 11
n_trials: 4
tasks: [flat]
objectives: [{metric: tracking_error_mps, direction: minimize}]
training: {sim_steps: 3000, population: 4, episodes: 1, episode_s: 3.0, val_episodes: 1, val_every: 1}
evaluation: {episodes: 2}
task_overrides: {flat: {duration_s: 1.5, metric_start_s: 0.5}}
"""
# (training: one generation of 5 x 3 s episodes, 3000 physics steps: the budget the sim contract checks.)
GRID_SPACE = "leg_counts: [8, 12]\nfamilies:\n  - type: polyhedra\n    names: [cube, octahedron, icosahedron]\n"

parametrize_executor = pytest.mark.parametrize("executor", ["serial", "ray"])
parametrize_evaluator = pytest.mark.parametrize("evaluator", ["fake", "sim"])
parametrize_storage = pytest.mark.parametrize("storage", ["journal", "sqlite"])
parametrize_sampler = pytest.mark.parametrize("sampler", SAMPLERS)


def _study(tmp_path, *, executor="serial", evaluator="fake", storage="journal", sampler="random", make=None):
    """The contract study run once; ``make(spec, evaluator)``, when given, builds the executor the run uses
    (None: the driver makes the one the spec names and closes it after)."""
    body = CONTRACT + f"executor: {{type: {executor}, workers: 2}}\nsampler: {{type: {sampler}}}\n"
    if storage == "sqlite":
        body += f"storage: sqlite:///{tmp_path / 'study.db'}\n"
    kw = {"space": GRID_SPACE} if sampler == "grid" else {}
    spec = load_spec(write_spec(tmp_path, body, **kw))
    ev = FakeEvaluator() if evaluator == "fake" else SimEvaluator()
    ex = None if make is None else make(spec, ev)
    return spec, ev, run_study(spec, ev, executor=ex, progress=False), ex


def _check_contract(spec, evaluator, summary, executor=None):
    trials = pd.read_parquet(spec.output_dir / "trials.parquet")
    evaluations = pd.read_parquet(spec.output_dir / "evaluations.parquet")
    stored = optuna.load_study(study_name=spec.name, storage=open_storage(spec)).get_trials(deepcopy=False)
    # Every trial told exactly once, and the tables are a view of the storage.
    assert summary.told == len(trials) == len([t for t in stored if t.state.is_finished()])
    assert trials["trial"].is_unique and set(trials["state"]) <= {"COMPLETE", "PRUNED"}, trials["error"].dropna().tolist()
    done = trials[trials["state"] == "COMPLETE"]
    assert len(done) >= 1
    assert sorted(evaluations["trial"]) == sorted(done["trial"]) and (evaluations["task"] == "flat").all()
    assert np.isfinite(evaluations["tracking_error_mps"]).all()
    assert np.isfinite(done["objective_tracking_error_mps"]).all()
    # Equal compute: the same training budget for every body, whatever its leg count.
    steps = evaluations["train_sim_steps"].dropna().unique()
    assert len(steps) <= 1 and (evaluator.fake or (len(steps) == 1 and steps[0] >= 3000))
    # A resumed run redoes nothing.
    again = run_study(spec, evaluator, executor=executor, progress=False)
    assert again.told == 0 and len(pd.read_parquet(spec.output_dir / "trials.parquet")) == len(trials)


@parametrize_executor
def test_executor_contract(tmp_path, executor):
    if executor == "serial":
        _check_contract(*_study(tmp_path, executor=executor))
        return
    ray = pytest.importorskip("ray")
    from codesign.study.executors import make_executor

    # The executor the spec names, made as the driver makes it; the run and its resume share it, so
    # the test starts one local Ray instance, not two (about 10 s each on 2 cores). That the driver
    # closes an executor it made itself, and Ray with it, is test_study_ray's slow test.
    spec, ev, summary, ex = _study(tmp_path, executor=executor, make=lambda s, e: make_executor(s.executor, e))
    try:
        assert type(ex).__name__ == "RayExecutor" and ray.is_initialized()
        _check_contract(spec, ev, summary, ex)
        trials = pd.read_parquet(spec.output_dir / "trials.parquet")
        assert trials.loc[trials["state"] == "COMPLETE", "worker"].str.fullmatch(r"[0-9a-f]{56}").all()  # Ray node ids
    finally:
        ex.close()
    assert not ray.is_initialized()  # the executor started Ray, so it shut it down


@parametrize_evaluator
def test_evaluator_contract(tmp_path, evaluator):
    spec, ev, summary, _ = _study(tmp_path, evaluator=evaluator)
    _check_contract(spec, ev, summary)
    if evaluator == "sim":
        e = pd.read_parquet(spec.output_dir / "evaluations.parquet")
        assert (e["observation"] == "proprio").all() and not e["train_hit_wall_cap"].any()
        assert all(math.isfinite(v) for v in e["core_seconds"])


@parametrize_storage
def test_storage_contract(tmp_path, storage):
    _check_contract(*_study(tmp_path, storage=storage))


@parametrize_sampler
def test_sampler_contract(tmp_path, sampler):
    _check_contract(*_study(tmp_path, sampler=sampler))


def test_executors_and_evaluators_are_registries_that_name_what_exists():
    from codesign.errors import UserError
    from codesign.study.evaluators import evaluator_names, make_evaluator
    from codesign.study.executors import executor_types, make_executor
    from codesign.study.spec import ExecutorSpec

    assert set(executor_types()) >= {"serial", "ray"} and set(evaluator_names()) >= {"sim", "fake"}
    assert make_evaluator("fake").fake and make_executor(ExecutorSpec(type="serial"), FakeEvaluator()).capacity == 1
    with pytest.raises(UserError, match=r"evaluator 'sym' not found; available: sim, fake.*did you mean 'sim'"):
        make_evaluator("sym")
    with pytest.raises(UserError, match=r"executor 'serail' not found; available: serial, ray.*did you mean 'serial'"):
        make_executor(type("Spec", (), {"type": "serail"})(), FakeEvaluator())  # what a spec refuses at load
