"""What ``--check`` refuses: sizes over their limits, non-finite numbers, storage URLs,
output folders, sampler option types, duplicate keys; the masked password; the time-left estimate."""

from __future__ import annotations

import io
import math

import pytest

from codesign.cli.main import main
from codesign.errors import SpecError, UserError
from codesign.study.progress import Costs, Counts, Progress
from codesign.study.spec import load_spec
from study.study_fixtures import write_spec


FAMILY = "families: [{type: perturbed, base: fibonacci, scale_rad: [0.0, 0.4]}]"


@pytest.fixture
def spec(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return write_spec(tmp_path, "tasks: [flat]\n")


def test_a_study_without_cmaes_is_not_held_to_the_cmaes_defaults(spec, monkeypatch):
    import codesign.study.checks as checks

    # Only the evaluation batch is left to check: the prior learns nothing, in no population.
    seen = []
    monkeypatch.setattr(checks, "batch_bytes", lambda episodes, *a: seen.append(episodes) or 0.0)
    load_spec(spec, ["controllers=[{type: prior}]", "evaluation.episodes=7"])
    assert seen == [7]


@pytest.mark.parametrize("item,want", [
    ("evaluation.episodes=1000000000", "evaluation.episodes: at most 16384 episodes of one training, validation or "
                                       "evaluation batch (the limit CODESIGN_MAX_EPISODES=16384; raise it with "
                                       "CODESIGN_MAX_EPISODES=N in the environment), got 1000000000"),
    ("surrogate.n_directions=1000000000", "surrogate.n_directions: at most 1000000 sampled directions"),
    ("training.population=100000000", "training.population: at most 4096 CMA-ES population"),
    ("controllers=[{type: prior}, {type: cmaes, population: 100000000}]",
     "controllers[1].population: at most 4096 CMA-ES population"),
    ("controllers=[{type: planner, episodes: 100000000}]", "controllers[0].episodes: at most 16384 episodes"),
    (f"search_space={{leg_counts: [1000], {FAMILY}}}", "search_space: at most 128 legs of one morphology"),
    ("executor.cpus_per_trial=.inf", "executor.cpus_per_trial: a finite number, got .inf"),
    ("executor.cpus_per_trial=1e400", "executor.cpus_per_trial: a finite number, got .inf"),
    ("surrogate.prune.eta_min=.nan", "surrogate.prune.eta_min: a finite number, got .nan"),
    ("storage=foo://bar", "storage: an Optuna storage URL with a database scheme SQLAlchemy knows"),
    ('storage="postgresql://u:secret@127.0.0.1:1/db"', "got postgresql://***@127.0.0.1:1/db"),
    ("output=../../etc", "output: a folder inside the working directory"),
    ("output=/proc/nope", "output: a folder that can be written"),
    ("surrogate.prune.quotas.foo=1", "one of the keys metric, by, bins, range, per_bin, got unknown key 'foo'"),
    ("task_overrides.flat.duration_s=1000000", "batches that fit in memory"),
])
def test_check_refuses_what_the_run_would_crash_on(spec, item, want):
    with pytest.raises(SpecError) as err:
        load_spec(spec, [item])
    assert want in str(err.value)
    assert "secret" not in str(err.value)


def test_a_limit_is_set_by_its_environment_variable(spec, monkeypatch):
    monkeypatch.setenv("CODESIGN_MAX_EPISODES", "16")
    with pytest.raises(SpecError, match=r"at most 16 episodes .*the limit CODESIGN_MAX_EPISODES=16"):
        load_spec(spec, ["evaluation.episodes=32"])
    monkeypatch.setenv("CODESIGN_MAX_EPISODES", "64")
    assert load_spec(spec, ["evaluation.episodes=32"]).evaluation.episodes == 32
    monkeypatch.setenv("CODESIGN_MAX_EPISODES", "many")
    with pytest.raises(UserError, match="CODESIGN_MAX_EPISODES: an integer limit"):
        load_spec(spec, ["evaluation.episodes=32"])


def test_a_paper_scale_study_passes(spec):
    out = load_spec(spec, [f"search_space={{leg_counts: [12, 20, 32], {FAMILY}}}", "evaluation.episodes=256", "n_trials=20000"])
    assert out.evaluation.episodes == 256


def test_an_existing_file_as_output_is_refused_and_left_alone(spec, tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SpecError, match="output: a results folder, not an existing file"):
        load_spec(spec, ["output=afile"])
    assert (tmp_path / "afile").read_text() == "x"


def test_sampler_options_are_checked_by_type(spec):
    with pytest.raises(SpecError, match=r"sampler.options.n_startup_trials: an integer \(optuna's TPESampler"):
        load_spec(spec, ["sampler.type=tpe", "sampler.options={n_startup_trials: abc}"])
    assert load_spec(spec, ["sampler.type=tpe", "sampler.options={n_startup_trials: 5}"]).sampler.options[
        "n_startup_trials"] == 5


def test_duplicate_keys_are_refused_with_both_lines(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = write_spec(tmp_path, "training:\n  episodes: 2\n  episodes: 3\n")
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert "each key once in a mapping, got 'episodes' again (first on line" in str(err.value)


def test_check_masks_the_storage_password(spec, capsys, tmp_path):
    url = f"sqlite:///{tmp_path}/s.db?password=hunter2"
    assert main(["run", str(spec), "--check", "--set", f"storage={url}"]) == 0
    out = capsys.readouterr().out
    assert "hunter2" not in out and "password=***" in out
    assert not (tmp_path / "s.db").exists()  # --check writes nothing


def test_time_left_counts_quota_slots_not_n_trials():
    # The main study: 1535 open slots, a body costs 75 s of a worker, two workers, pruning at 2 ms a trial
    # with one cell in nine hit (the rarest decides how many trials are still to ask).
    costs = Costs(capacity=2)
    for _ in range(10):
        costs.body(75.0)
    for _ in range(90):
        costs.pruned(0.002)
        costs.submitted()
    costs.to_fill = lambda: (1535 * 9.0, False)
    left, bound = costs.left(open_slots=1535, trials_left=20000 - 100, running=2)
    assert not bound
    bodies = (1535 + 1) * 75.0 / 2
    assert left == pytest.approx(bodies + (1535 * 9 - 1535) * 0.002)
    assert 15 * 3600 < left < 17 * 3600  # about 16 h, not the ~500 h that counting n_trials gave


def test_time_left_is_a_lower_bound_before_any_body_finishes():
    p = Progress("s", 100, stream=io.StringIO())
    p.costs.submitted()
    line = p.line(Counts(running=1), open_slots=10)
    assert "left >" in line
    p2 = Progress("s", 100, stream=io.StringIO())
    assert p2.costs.left(10, 100, 0) == (math.inf, False)
