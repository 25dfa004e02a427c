"""CMA-ES training: improves on its start, deterministic per seed, held-out seeds disjoint."""

from __future__ import annotations

import numpy as np
import pytest

from codesign.control.training import TrainConfig, evaluate, train
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

TASK = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)


@pytest.fixture(scope="module")
def runner():
    return EpisodeRunner(parse("icosahedron"), nthread=2)


def _tiny(**kw) -> TrainConfig:
    base = dict(budget_s=None, generations=4, population=8, episodes=4, sigma0=0.5, episode_s=None,
                warm_start=False, seed=1)
    return TrainConfig(**{**base, **kw})


def test_a_tiny_run_improves_on_its_starting_point(runner):
    cfg = _tiny(generations=10, population=12, fitness="tracking_error")
    result = train(runner.morphology, TASK, cfg, runner=runner)
    assert result.generations == 10 and result.init == "random"
    x0 = result.policy.init_params(np.random.default_rng(cfg.seed), scale=0.5)
    before = evaluate(runner.morphology, TASK, x0, episodes=8, seed=5, runner=runner)
    after = evaluate(runner.morphology, TASK, result.params, episodes=8, seed=5, runner=runner)
    # Held-out episodes: the trained policy tracks the command clearly better than its start.
    assert np.nanmean(after.tracking_error_mps) < 0.8 * np.nanmean(before.tracking_error_mps)
    curve = result.curve
    assert [row["generation"] for row in curve] == list(range(10))
    assert all(row["evaluations"] == (row["generation"] + 1) * 13 * 4 for row in curve)
    assert all(np.isfinite(row["best"]) and row["best"] >= row["mean"] for row in curve)


def test_training_is_deterministic_for_a_seed(runner):
    a = train(runner.morphology, TASK, _tiny(generations=2), runner=runner)
    b = train(runner.morphology, TASK, _tiny(generations=2), runner=runner)
    c = train(runner.morphology, TASK, _tiny(generations=2, seed=2), runner=runner)
    np.testing.assert_array_equal(a.params, b.params)
    assert [r["best"] for r in a.curve] == [r["best"] for r in b.curve]
    assert not np.array_equal(a.params, c.params)


def test_training_and_evaluation_draw_from_disjoint_episode_streams(runner, monkeypatch):
    import codesign.control.training as training

    seen = []
    real = training.sample_episodes

    def spy(task, n, seed, indices, split="eval"):
        seen.append((split, seed, tuple(indices)))
        return real(task, n, seed, indices, split)

    monkeypatch.setattr(training, "sample_episodes", spy)
    result = train(runner.morphology, TASK, _tiny(generations=2, seed=4), runner=runner)
    evaluate(runner.morphology, TASK, result.params, episodes=3, seed=4, runner=runner)
    assert seen == [("train", 4, (0, 1, 2, 3)), ("train", 4, (4, 5, 6, 7)), ("eval", 4, (0, 1, 2))]
    # Same seed and indices, different split: different episodes.
    tr = real(TASK, 12, 4, range(4), "train")
    ev = real(TASK, 12, 4, range(4), "eval")
    assert not np.allclose(tr.rotation, ev.rotation)
    assert len(set(tr.noise_seeds.tolist()) & set(ev.noise_seeds.tolist())) == 0


def test_train_config_validation_messages():
    with pytest.raises(UserError, match="training needs a budget_s or a number of generations"):
        TrainConfig(budget_s=None, generations=None)
    with pytest.raises(UserError, match="budget_s must be a positive number of seconds, got -1"):
        TrainConfig(budget_s=-1)
    with pytest.raises(UserError, match="population must be an integer >= 4, got 2"):
        TrainConfig(population=2)
    with pytest.raises(UserError, match="unknown fitness .speed.; expected one of return, return\\+success, tracking_error"):
        TrainConfig(fitness="speed")


def test_given_initial_parameters_are_checked(runner):
    with pytest.raises(UserError, match="init_params must have 59 values, got shape \\(3,\\)"):
        train(runner.morphology, TASK, _tiny(generations=1), init_params=np.zeros(3), runner=runner)


def test_fitness_puts_diverged_and_undefined_episodes_below_the_worst():
    from types import SimpleNamespace

    from codesign.control.training import _fitness

    res = SimpleNamespace(tracking_error_mps=np.array([0.2, np.nan, 0.4, 0.3]),
                          diverged=np.array([False, False, False, True]),
                          returns=np.array([1.0, 1.2, 0.8, 5.0]), success=np.array([True, False, True, True]))
    # Two policies x two episodes; worst defined tracking fitness is -0.4.
    np.testing.assert_allclose(_fitness(res, "tracking_error", 2, 2), [(-0.2 - 1.4) / 2, (-0.4 - 1.4) / 2])
    np.testing.assert_allclose(_fitness(res, "return", 2, 2), [1.1, (0.8 - 0.2) / 2])
    np.testing.assert_allclose(_fitness(res, "success", 2, 2), [0.5, 0.0])
