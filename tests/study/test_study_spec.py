"""Study specs: defaults, overrides, frozen values and every validation error (its file, key and value)."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from codesign.errors import SpecError
from codesign.study.search_space import FOOT_CONTACT_ANGLE_DEG
from codesign.study.spec import (
    DEFAULT_SURROGATE_METRICS,
    TASK_NAMES,
    apply_overrides,
    default_config,
    derive_seed,
    load_spec,
    make_sampler,
)

from study_fixtures import assert_names_key_and_value, write_spec

KEYS = ("name, seed, search_space, n_trials, sampler, objectives, surrogate, tasks, references, training, controllers, "
        "evaluation, task_overrides, executor, audit, storage, output")
TASKS = ", ".join(TASK_NAMES)
METRICS = ("tracking_error_mps, relative_distance_error, success_rate, cot, stabilization_distance_m, eta, "
           "eta_exact, a_min, a_max, a_min_exact, a_max_exact, eta_ellipsoid, eta_mvee, thomson_energy, "
           "min_leg_angle_deg, disturbance_bound_n, n_legs")
SURROGATE = ("eta, eta_exact, a_min, a_max, a_min_exact, a_max_exact, eta_ellipsoid, eta_mvee, thomson_energy, "
             "min_leg_angle_deg, disturbance_bound_n")


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def load(tmp_path: Path, body: str, overrides=()):
    write_spec(tmp_path, body, output=None)
    return load_spec("t.yaml", overrides)


def test_defaults_fill_every_section(tmp_path):
    spec = load(tmp_path, "")
    assert spec.n_trials == 100 and spec.seed == 0
    assert spec.sampler.type == "random" and dict(spec.sampler.options) == {}
    assert [(o.metric, o.task, o.direction) for o in spec.objectives] == [("eta", None, "maximize")]
    assert spec.surrogate.metrics == DEFAULT_SURROGATE_METRICS and "eta_mvee" not in spec.surrogate.metrics
    assert spec.surrogate.prune.quotas is None and spec.surrogate.prune.duplicates is True
    assert spec.tasks == ("flat",)
    assert (spec.training.sim_steps, spec.training.warm_start, spec.training.seed) == (500_000, True, None)
    assert (spec.training.observation, spec.training.adapt, spec.training.max_wall_s) == ("proprio", "gains+rule", 600.0)
    assert (spec.evaluation.episodes, spec.evaluation.seed) == (None, None)  # each controller's default
    assert spec.to_dict()["evaluation"]["episodes"] == 32  # written as the count every controller then scores
    assert (spec.executor.type, spec.executor.address, spec.executor.workers, spec.executor.cpus_per_trial) == ("serial", None, None, 1.0)
    assert spec.storage is None and spec.output_dir == Path("results") / "t"
    assert spec.min_leg_angle_deg == pytest.approx(16.6257, abs=1e-4) == FOOT_CONTACT_ANGLE_DEG


def test_default_config_lists_every_key_with_its_default():
    cfg = default_config()
    assert ", ".join(cfg) == KEYS
    assert cfg["executor"] == {"type": "ray", "address": None, "workers": None, "cpus_per_trial": 1.0,
                               "connect_timeout_s": None}
    assert cfg["surrogate"]["prune"] == {"eta_min": None, "eta_exact_min": None, "min_leg_angle_deg": None,
                                         "duplicates": True, "quotas": None}


def test_spec_is_frozen_deeply(tmp_path):
    spec = load(tmp_path, "sampler: {type: tpe, options: {n_startup_trials: 3}}\ntask_overrides: {flat: {payload_kg: [1, 2]}}\n")
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.n_trials = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        spec.sampler.options["n_startup_trials"] = 4  # type: ignore[index]
    assert spec.task_overrides["flat"]["payload_kg"] == (1, 2)


def test_overrides_set_nested_and_indexed_keys_as_yaml(tmp_path):
    spec = load(tmp_path, "objectives: [{metric: eta}, {metric: n_legs, direction: minimize}]\n", [
        "surrogate.prune.eta_min=0.7", "training.max_wall_s=1e-3", "tasks=[flat, payload]",
        "objectives.1.direction=maximize", "executor.type=ray", "sampler.options.n_startup_trials=5", "sampler.type=tpe",
    ])
    assert spec.surrogate.prune.eta_min == 0.7
    assert spec.training.max_wall_s == 0.001  # YAML reads 1e-3 as text; numbers in text are accepted
    assert spec.tasks == ("flat", "payload")
    assert [o.direction for o in spec.objectives] == ["maximize", "maximize"]
    assert spec.executor.type == "ray" and spec.sampler.options["n_startup_trials"] == 5


def test_apply_overrides_leaves_the_input_alone(tmp_path):
    from codesign.config import Context

    data = {"a": {"b": 1}}
    out = apply_overrides(data, ["a.b=2", "c.d=x"], Context("f.yaml", tmp_path))
    assert out == {"a": {"b": 2}, "c": {"d": "x"}} and data == {"a": {"b": 1}}


def test_design_hash_ignores_run_only_keys(tmp_path):
    a = load(tmp_path, "")
    b = load(tmp_path, "", ["n_trials=5", "executor.type=ray", "output=elsewhere", "storage=sqlite:///x.db"])
    c = load(tmp_path, "", ["training.sim_steps=5"])
    assert a.design_hash() == b.design_hash() != c.design_hash()


def test_a_setting_added_later_keeps_old_hashes_at_its_old_value(tmp_path):
    """training.branch arrived after studies were committed: at 0 (what those studies ran) it leaves
    the design hash as it was, so they still resume; any other value is a new design."""
    import hashlib
    import json

    plain = load(tmp_path, "")
    design = {k: v for k, v in plain.to_dict().items() if k not in ("n_trials", "executor", "storage", "output", "audit")}
    del design["training"]["branch"]
    assert plain.design_hash() == hashlib.sha256(json.dumps(design, sort_keys=True).encode()).hexdigest()
    assert load(tmp_path, "", ["training.branch=0"]).design_hash() == plain.design_hash()
    wide = load(tmp_path, "", ["training.branch=16", "training.adapt=full"])
    assert wide.design_hash() != plain.design_hash() and wide.training.train_config(0).branch == 16


def test_derived_seeds_are_stable_and_distinct():
    assert derive_seed(0, "morphology", 3) == derive_seed(0, "morphology", 3)
    seeds = {derive_seed(s, k, n) for s in (0, 1) for k in ("sampler", "morphology", "train", "eval") for n in range(5)}
    assert len(seeds) == 40 and all(0 <= s < 2**31 for s in seeds)


def test_every_sampler_type_is_built(tmp_path):
    import optuna

    classes = {"random": optuna.samplers.RandomSampler, "tpe": optuna.samplers.TPESampler,
               "cmaes": optuna.samplers.CmaEsSampler, "nsga2": optuna.samplers.NSGAIISampler,
               "qmc": optuna.samplers.QMCSampler}
    for kind, cls in classes.items():
        assert isinstance(make_sampler(load(tmp_path, f"sampler: {{type: {kind}}}\n"), 1), cls)
    space = "leg_counts: [6, 8]\nfamilies:\n  - type: thomson\n"
    write_spec(tmp_path, "sampler: {type: grid}\n", space=space, output=None)
    sampler = make_sampler(load_spec("t.yaml"), 1)
    assert isinstance(sampler, optuna.samplers.GridSampler)


def test_loading_a_spec_does_not_import_heavy_modules(tmp_path):
    write_spec(tmp_path, "tasks: [flat, payload]\n", output=None)
    # The controller registry (codesign.control.base) is light and validates controllers: sections;
    # the simulation is not.
    code = ("import sys; from codesign.study.spec import load_spec; load_spec('t.yaml'); "
            "print(sorted(m for m in ('mujoco', 'ray', 'pyarrow', 'codesign.sim.runner', 'cmaes') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


ERRORS = [
    ("syntax", "seed: [1, 2\nn_trials: 3\n", "t.yaml: line 5: valid YAML, got expected ',' or ']', but got ':'"),
    ("unknown_key", "n_trail: 5\n",
     f"t.yaml: n_trail: one of the keys {KEYS} (did you mean 'n_trials'?), got unknown key 'n_trail'"),
    ("unknown_nested_key", "sampler: {tpye: tpe}\n",
     "t.yaml: sampler.tpye: one of the keys type, options (did you mean 'type'?), got unknown key 'tpye'"),
    ("section_not_mapping", "training: 20\n", "t.yaml: training: a mapping with keys sim_steps, max_wall_s, population, episodes, episode_s, train_commands, sigma0, adapt, observation, fitness, val_episodes, val_every, val_metric, confirm_episodes, warm_start, seed, got 20"),
    ("int_type", "n_trials: ten\n", "t.yaml: n_trials: an integer, got 'ten'"),
    ("int_float", "n_trials: 12.0\n", "t.yaml: n_trials: an integer, got 12.0"),
    ("int_bool", "n_trials: true\n", "t.yaml: n_trials: an integer, got true"),
    ("int_range", "n_trials: 0\n", "t.yaml: n_trials: an integer >= 1, got 0"),
    ("seed_negative", "seed: -1\n", "t.yaml: seed: a seed, an integer in [0, 4294967295], got -1"),
    ("float_type", "training: {max_wall_s: fast}\n", "t.yaml: training.max_wall_s: a number, got 'fast'"),
    ("float_range", "training: {max_wall_s: 0}\n", "t.yaml: training.max_wall_s: a number > 0, got 0"),
    ("bool_type", "training: {warm_start: 1}\n", "t.yaml: training.warm_start: true or false, got 1"),
    ("optional_float", "surrogate: {prune: {eta_min: high}}\n", "t.yaml: surrogate.prune.eta_min: a number or null, got 'high'"),
    ("unknown_task", "tasks: [flat, terain]\n", f"t.yaml: tasks[1]: one of {TASKS} (did you mean 'terrain'?), got 'terain'"),
    ("tasks_not_list", "tasks: flat\n", f"t.yaml: tasks: a list, each one of {TASKS}, got 'flat'"),
    ("tasks_repeated", "tasks: [flat, flat]\n", "t.yaml: tasks: a list of tasks without repeats, got [flat, flat]"),
    ("unknown_sampler", "sampler: {type: tpee}\n",
     "t.yaml: sampler.type: one of random, tpe, cmaes, nsga2, qmc, grid (did you mean 'tpe'?), got 'tpee'"),
    ("sampler_option", "sampler: {type: tpe, options: {n_startup: 3}}\n",
     "t.yaml: sampler.options.n_startup: an option of optuna's TPESampler (did you mean 'n_startup_trials'?), got unknown option 'n_startup'"),
    ("sampler_seed", "sampler: {type: tpe, options: {seed: 3}}\n",
     "t.yaml: sampler.options.seed: an option other than seed and search_space (the study sets them), got 3"),
    ("sampler_value", "sampler: {type: qmc, options: {qmc_type: lattice}}\n",
     "t.yaml: sampler.options: options optuna's QMCSampler accepts (The `qmc_type='lattice'` is invalid. "
     "Choose either `halton` or `sobol`.), got {qmc_type: lattice}"),
    ("single_objective_sampler", "sampler: {type: cmaes}\nobjectives: [{metric: eta}, {metric: n_legs, direction: minimize}]\n",
     "t.yaml: sampler.type: a multi-objective sampler (random, tpe, nsga2, qmc, grid) for 2 objectives, got 'cmaes'"),
    ("grid_continuous", "sampler: {type: grid}\n",
     "t.yaml: sampler.type: a search space without continuous parameters for grid (family 'perturbed' has "
     "continuous parameters (scale_rad)), got 'grid'"),
    ("missing_space_file", "search_space: nope.yaml\n",
     "t.yaml: search_space: an existing search-space file (relative to the spec), got 'nope.yaml'"),
    ("space_wrong_type", "search_space: 3\n",
     "t.yaml: search_space: a search-space file (relative to the spec) or a mapping, got 3"),
    ("bad_name", "name: 'a b'\n", "t.yaml: name: a name of letters, digits, '.', '_' or '-', got 'a b'"),
    ("unknown_metric", "objectives: [{metric: succes_rate}]\n",
     f"t.yaml: objectives[0].metric: a metric, one of {METRICS} (did you mean 'success_rate'?), got 'succes_rate'"),
    ("missing_metric", "objectives: [{task: flat}]\n", "t.yaml: objectives[0].metric: a string, got nothing"),
    ("surrogate_with_task", "objectives: [{metric: eta, task: flat}]\n",
     "t.yaml: objectives[0].task: null for the surrogate metric eta, got 'flat'"),
    ("task_not_in_study", "objectives: [{metric: cot, task: payload}]\n",
     "t.yaml: objectives[0].task: one of the study's tasks (flat) or null, got 'payload'"),
    ("repeated_metric", "tasks: [flat, payload]\nobjectives: [{metric: cot, task: flat}, {metric: cot, task: payload}]\n",
     "t.yaml: objectives[1].metric: a metric no other objective uses (columns are objective_<metric>), got 'cot'"),
    ("stabilization_metric", "objectives: [{metric: stabilization_distance_m}]\n",
     "t.yaml: objectives[0].task: stabilization (stabilization_distance_m is NaN for other tasks), got null"),
    ("evaluation_metric_without_tasks", "tasks: []\nobjectives: [{metric: cot}]\n",
     "t.yaml: objectives[0].metric: a surrogate metric (the study has no tasks), got 'cot'"),
    ("no_objectives", "objectives: []\n", "t.yaml: objectives: at least one objective, got []"),
    ("direction", "objectives: [{metric: eta, direction: max}]\n",
     "t.yaml: objectives[0].direction: one of maximize, minimize, got 'max'"),
    ("objective_metric_not_computed", "surrogate: {metrics: [eta]}\nobjectives: [{metric: eta_exact}]\n",
     "t.yaml: objectives[0].metric: a metric listed in surrogate.metrics, got 'eta_exact'"),
    ("unknown_surrogate_metric", "surrogate: {metrics: [eta, eta_mve]}\n",
     f"t.yaml: surrogate.metrics: surrogate metrics, each one of {SURROGATE} (did you mean 'eta_mvee'?), got [eta, eta_mve]"),
    ("rule_metric_not_computed", "surrogate: {metrics: [eta_exact], prune: {eta_min: 0.5}}\nobjectives: [{metric: n_legs}]\n",
     "t.yaml: surrogate.prune.eta_min: eta in surrogate.metrics, got 0.5"),
    ("quota_range", "surrogate: {prune: {quotas: {range: [0.9, 0.3]}}}\n",
     "t.yaml: surrogate.prune.quotas.range: [low, high] with low < high, got [0.9, 0.3]"),
    ("quota_bins", "surrogate: {prune: {quotas: {bins: 0}}}\n", "t.yaml: surrogate.prune.quotas.bins: an integer >= 1, got 0"),
    ("quota_by", "surrogate: {prune: {quotas: {by: family}}}\n",
     "t.yaml: surrogate.prune.quotas.by: one of n_legs or null, got 'family'"),
    ("quota_metric_not_computed", "surrogate: {metrics: [eta], prune: {quotas: {metric: eta_exact}}}\n",
     "t.yaml: surrogate.prune.quotas.metric: a metric listed in surrogate.metrics, got 'eta_exact'"),
    ("angle_rule", "surrogate: {prune: {min_leg_angle_deg: 190}}\n",
     "t.yaml: surrogate.prune.min_leg_angle_deg: a number in [0, 180) or null, got 190"),
    ("storage", "storage: study.db\n", "t.yaml: storage: an Optuna storage URL (e.g. sqlite:///study.db) or null, got 'study.db'"),
    ("workers", "executor: {type: ray, workers: 0}\n", "t.yaml: executor.workers: an integer >= 1, got 0"),
    ("cpus", "executor: {type: ray, cpus_per_trial: -1}\n", "t.yaml: executor.cpus_per_trial: a number > 0, got -1"),
    ("executor_type", "executor: {type: dask}\n", "t.yaml: executor.type: one of serial, ray, got 'dask'"),
    ("task_overrides_task", "task_overrides: {payload: {mass_kg: [0, 20]}}\n",
     "t.yaml: task_overrides.payload: one of the study's tasks (flat), got 'payload'"),
    ("task_overrides_value", "task_overrides: {flat: 3}\n", "t.yaml: task_overrides.flat: a mapping of task settings, got 3"),
    ("task_overrides_key", "task_overrides: {flat: {duraton_s: 3}}\n",
     "t.yaml: task_overrides.flat.duraton_s: one of the keys (did you mean 'duration_s'?), got unknown key 'duraton_s'"),
    ("task_overrides_nested_key", "task_overrides: {flat: {randomization: {frction: [0.5, 1]}}}\n",
     "t.yaml: task_overrides.flat.randomization.frction: one of the keys (did you mean 'friction'?), "
     "got unknown key 'frction'"),
    ("task_overrides_type", "task_overrides: {flat: {terrain_blocks: 2.5}}\n",
     "t.yaml: task_overrides.flat.terrain_blocks: an integer, got 2.5"),
    ("branch_needs_full_search", "training: {branch: 16}\n",
     "t.yaml: training.adapt: full (training.branch is 16), got 'gains+rule'"),
    ("task_overrides_bad_value", "task_overrides: {flat: {duration_s: -1}}\n",
     "t.yaml: task_overrides.flat: valid settings, got task flat: duration_s is out of range: -1.0"),
]


@pytest.mark.parametrize("body, message", [e[1:] for e in ERRORS], ids=[e[0] for e in ERRORS])
def test_errors_name_file_key_expectation_and_value(tmp_path, body, message):
    with pytest.raises(SpecError) as info:
        load(tmp_path, body)
    assert_names_key_and_value(str(info.value), message)




def test_missing_required_keys(tmp_path):
    (tmp_path / "space.yaml").write_text("leg_counts: [12]\nfamilies: [{type: thomson}]\n")
    (tmp_path / "a.yaml").write_text("search_space: space.yaml\n")
    (tmp_path / "b.yaml").write_text("name: b\n")
    with pytest.raises(SpecError, match=r"^a\.yaml: name: a string, got nothing$"):
        load_spec("a.yaml")
    with pytest.raises(SpecError, match=r"^b\.yaml: search_space: a search-space file \(relative to the spec\) or a mapping, got nothing$"):
        load_spec("b.yaml")


def test_file_level_errors(tmp_path):
    with pytest.raises(SpecError) as info:
        load_spec("missing.yaml")
    assert str(info.value) == "missing.yaml: an existing study spec file, got no such file"
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    with pytest.raises(SpecError) as info:
        load_spec("list.yaml")
    assert str(info.value) == "list.yaml: (top level): a mapping of study keys, got [a, b]"


def test_search_space_errors_name_the_search_space_file(tmp_path):
    write_spec(tmp_path, "", space="leg_counts: [12]\nfamilies:\n  - type: perturbd\n", output=None)
    with pytest.raises(SpecError) as info:
        load_spec("t.yaml")
    assert str(info.value) == ("space.yaml: families[0].type: one of free, thomson, polyhedra, perturbed, squashed, band "
                               "(did you mean 'perturbed'?), got 'perturbd'")


def test_search_space_relative_to_the_spec_and_inline(tmp_path):
    sub = tmp_path / "studies"
    sub.mkdir()
    (tmp_path / "spaces").mkdir()
    (tmp_path / "spaces" / "s.yaml").write_text("leg_counts: [12]\nfamilies: [{type: thomson}]\n")
    (sub / "a.yaml").write_text("name: a\nsearch_space: ../spaces/s.yaml\n")
    assert load_spec("studies/a.yaml").search_space.source == "spaces/s.yaml"
    (sub / "b.yaml").write_text("name: b\nsearch_space: {leg_counts: [12], families: [{type: thomsn}]}\n")
    with pytest.raises(SpecError) as info:
        load_spec("studies/b.yaml")
    assert str(info.value) == ("studies/b.yaml: search_space.families[0].type: one of free, thomson, polyhedra, perturbed, "
                               "squashed, band (did you mean 'thomson'?), got 'thomsn'")


OVERRIDE_ERRORS = [
    (["n_trials"], "--set: KEY.SUB=VALUE, got 'n_trials'"),
    (["=3"], "--set: KEY.SUB=VALUE, got '=3'"),
    (["a..b=3"], "--set: KEY.SUB=VALUE, got 'a..b=3'"),
    (["training.sim_steps=[1"], "--set training.sim_steps: a YAML value, got '[1'"),
    (["sampler.tpye=tpe"], "t.yaml: sampler.tpye: one of the keys type, options (did you mean 'type'?), got unknown key 'tpye'"),
    (["objectives.3.metric=eta"], "t.yaml: objectives: a list index below 1 (--set objectives.3.metric), got '3'"),
    (["search_space.leg_counts=[4]"],
     "t.yaml: search_space: a mapping to set leg_counts in (--set search_space.leg_counts), got 'space.yaml'"),
    (["n_trials=many"], "t.yaml: n_trials: an integer, got 'many'"),
    (["objectives=eta"], "t.yaml: objectives: a list of mappings, got 'eta'"),
]


@pytest.mark.parametrize("overrides, message", OVERRIDE_ERRORS, ids=[o[0][0] for o in OVERRIDE_ERRORS])
def test_override_errors(tmp_path, overrides, message):
    with pytest.raises(SpecError) as info:
        load(tmp_path, "objectives: [{metric: eta}]\n", overrides)
    assert str(info.value) == message


@pytest.mark.parametrize("key", ["seed", "training.seed", "evaluation.seed", "thomson"])
@pytest.mark.parametrize("value", ["99999999999999999999999", "4294967296", "-1"])
def test_seeds_outside_what_every_consumer_takes_are_refused_at_load(tmp_path, key, value):
    # 2**32 - 1 is the most numpy's RandomState (Optuna's samplers) takes; the tables hold int64.
    thomson = value if key == "thomson" else "0"
    write_spec(tmp_path, "", output=None, space=f"leg_counts: [12]\nfamilies: [{{type: thomson, seed: {thomson}}}]\n")
    with pytest.raises(SpecError) as err:
        load_spec("t.yaml", [] if key == "thomson" else [f"{key}={value}"])
    where = "space.yaml: families[0].seed" if key == "thomson" else f"t.yaml: {key}"
    assert str(err.value) == f"{where}: a seed, an integer in [0, 4294967295], got {value}"


def test_the_largest_seed_loads_and_seeds_a_sampler(tmp_path):
    spec = load(tmp_path, "seed: 4294967295\ntraining: {seed: 4294967295}\nevaluation: {seed: 4294967295}\n")
    assert spec.eval_seed == spec.train_seed == 4294967295
    make_sampler(spec, spec.eval_seed)


def _mapping_paths(data, path=""):
    """Every mapping inside ``data`` with its key path (``a.b``, ``a[0]``)."""
    if isinstance(data, dict):
        yield path, data
        for key, value in data.items():
            yield from _mapping_paths(value, f"{path}.{key}" if path else key)
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from _mapping_paths(value, f"{path}[{i}]")


def _full_spec() -> dict:
    """A spec that sets every section, so every nested mapping is present."""
    data = default_config()
    data.update(name="every", tasks=["flat", "payload"], objectives=[{"metric": "eta"}, {"metric": "cot", "task": "flat"}],
                search_space={"leg_counts": {"low": 12, "high": 20, "step": 8},
                              "families": [{"type": "perturbed", "base": "fibonacci", "scale_rad": {"low": 0.0, "high": 0.2}},
                                           {"type": "band", "height": [0.3, 0.9]}],
                              "constraints": {"min_leg_angle_deg": 10.0}},
                task_overrides={"flat": {"duration_s": 4.0, "randomization": {"friction": [0.5, 0.8]}}, "payload": {}},
                audit={"size": 2, "tasks": ["flat"]})
    data["sampler"] = {"type": "tpe", "options": {"n_startup_trials": 3}}
    data["surrogate"]["prune"]["quotas"] = {"metric": "eta", "bins": 2, "range": [0.3, 0.9], "per_bin": 4}
    return data


def test_full_spec_loads(tmp_path):
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(_full_spec()))
    spec = load_spec(tmp_path / "t.yaml")
    assert spec.search_space.families[0].scale_rad.high == 0.2 and spec.task_overrides["flat"]["duration_s"] == 4.0


def test_a_misspelt_key_anywhere_is_refused_at_load_with_its_path(tmp_path):
    """Add a key no section has to every mapping of a full spec in turn: each is refused when the spec
    is read (not in a worker), naming the file and the key's whole path."""
    paths = [p for p, _ in _mapping_paths(_full_spec())]
    assert len(paths) >= 15  # the walk reached the nested sections
    for path in paths:
        data = _full_spec()
        node = data
        for part in re.findall(r"[^.\[\]]+|\[\d+\]", path):
            node = node[int(part[1:-1])] if part.startswith("[") else node[part]
        node["durationn_s"] = 1
        (tmp_path / "t.yaml").write_text(yaml.safe_dump(data))
        with pytest.raises(SpecError) as info:
            load_spec(tmp_path / "t.yaml")
        key = f"{path}.durationn_s" if path else "durationn_s"
        assert str(info.value).startswith(f"{tmp_path / 't.yaml'}: {key}: "), str(info.value)
        assert "durationn_s" in str(info.value).rpartition(", got ")[2]


def test_a_yaml_date_is_not_taken_for_text(tmp_path):
    with pytest.raises(SpecError) as info:
        load(tmp_path, "name: 2026-12-15\n")
    assert str(info.value).startswith("t.yaml: name: ") and "2026" in str(info.value)


def test_scientific_notation_is_a_number(tmp_path):
    spec = load(tmp_path, "training: {sigma0: 2e-1}\n")
    assert spec.training.sigma0 == 0.2
