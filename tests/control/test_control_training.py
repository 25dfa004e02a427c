"""CMA-ES training protocol: equal step budgets, three disjoint streams, val checkpoints, learning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codesign.control.training import (
    TrainConfig,
    evaluate,
    planned_generations,
    rule_params,
    steps_per_generation,
    train,
)
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import body_stream, default_config, sample_episodes

TASK = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)


@pytest.fixture(scope="module")
def runner():
    return EpisodeRunner(parse("icosahedron"), nthread=2)


def _tiny(**kw) -> TrainConfig:
    base = dict(sim_steps=None, generations=2, population=4, episodes=2, sigma0=0.3, episode_s=None, warm_start=False,
                seed=1, val_episodes=2, val_every=1, max_wall_s=None)
    return TrainConfig(**{**base, **kw})


def test_budgets_in_steps_are_equal_across_leg_counts_and_layouts():
    cfg = _tiny(sim_steps=40_000, generations=None)
    per_gen = steps_per_generation(TASK, cfg)
    assert per_gen == (4 + 1) * 2 * 50 * 8  # (population + mean) x episodes x control steps x substeps
    assert planned_generations(TASK, cfg) == 40_000 // per_gen == 10
    small = train(parse("octahedron"), TASK, cfg.replace(sim_steps=3 * per_gen, val_episodes=0))
    big = train(parse("perturbed:thomson:32:0.2:3"), TASK, cfg.replace(sim_steps=3 * per_gen, val_episodes=0))
    for r in (small, big):
        assert r.generations == 3
        assert r.planned_sim_steps == 3 * per_gen
        # Nothing diverged, so the steps simulated are exactly the budget, for 6 and for 32 legs.
        assert r.sim_steps == 3 * per_gen
        assert r.core_seconds > 0 and not r.hit_wall_cap


def test_the_three_streams_never_share_an_episode_and_val_is_drawn_like_eval():
    draws = {split: sample_episodes(TASK, 12, 4, range(16), split) for split in ("train", "val", "eval")}
    seeds = {split: set(b.noise_seeds.tolist()) for split, b in draws.items()}
    assert not seeds["train"] & seeds["val"] and not seeds["train"] & seeds["eval"] and not seeds["val"] & seeds["eval"]
    for a, b in (("train", "val"), ("val", "eval"), ("train", "eval")):
        assert not np.allclose(draws[a].rotation, draws[b].rotation)
    # Validation commands have the evaluation speed (choices made on val transfer to eval).
    np.testing.assert_allclose(np.linalg.norm(draws["val"].command_mps, axis=1), TASK.eval_speed_mps)


def test_training_validation_and_evaluation_use_their_own_streams(runner, monkeypatch):
    import codesign.control.training as training

    seen = []
    real = training.sample_episodes

    def spy(task, n, seed, indices, split="eval", body=()):
        seen.append((split, seed, tuple(indices)) + ((body,) if body else ()))
        return real(task, n, seed, indices, split, body)

    monkeypatch.setattr(training, "sample_episodes", spy)
    result = train(runner.morphology, TASK, _tiny(seed=4), runner=runner)
    evaluate(runner.morphology, TASK, result.params, episodes=3, seed=4, runner=runner)
    assert seen == [("val", 4, (0, 1)), ("train", 4, (0, 1)), ("train", 4, (2, 3)), ("eval", 4, (0, 1, 2))]
    evaluate(runner.morphology, TASK, result.params, episodes=2, seed=4, runner=runner, draw="per_body")
    assert seen[-1] == ("eval", 4, (0, 1), body_stream(runner.morphology))  # held out, and the body's own


def test_the_returned_policy_is_the_best_validation_checkpoint(runner):
    result = train(runner.morphology, TASK, _tiny(generations=3), runner=runner)
    vals = [row["val"] for row in result.curve]
    assert all(math.isfinite(v) for v in vals)
    assert result.val == max([result.init_val, *vals])
    assert result.val >= result.init_val
    if result.chosen_generation < 0:
        np.testing.assert_array_equal(result.params, rule_params())
    # Re-scoring the returned parameters on the same validation episodes gives the recorded score.
    again = evaluate(runner.morphology, TASK, result.params, episodes=2, seed=1, split="val", runner=runner)
    assert -float(np.nanmean(again.relative_distance_error)) == pytest.approx(result.val)


def test_training_is_deterministic_for_a_seed(runner):
    a = train(runner.morphology, TASK, _tiny(), runner=runner)
    b = train(runner.morphology, TASK, _tiny(), runner=runner)
    c = train(runner.morphology, TASK, _tiny(seed=2), runner=runner)
    np.testing.assert_array_equal(a.params, b.params)
    assert [r["best"] for r in a.curve] == [r["best"] for r in b.curve]
    assert a.sim_steps == b.sim_steps
    assert [r["best"] for r in a.curve] != [r["best"] for r in c.curve]


def test_a_short_run_on_an_asymmetric_body_improves_its_validation_score():
    """A perturbed 12-leg layout (eta 0.72) the prior does not roll: six generations of the default
    search (the prior's gains plus the rule's direction) do better on val."""
    morph = parse("perturbed:thomson:12:0.3:1")
    task = default_config("flat").replace(duration_s=3.0, metric_start_s=1.0)
    cfg = TrainConfig(sim_steps=None, generations=6, population=6, episodes=3, episode_s=None, val_episodes=6,
                      val_every=2, seed=0, max_wall_s=None)
    assert cfg.adapt == "gains+rule"
    result = train(morph, task, cfg)
    assert result.init == "prior"
    assert result.chosen_generation >= 0
    assert result.val > result.init_val + 0.02


def test_a_branch_starts_silent_on_the_prior_and_needs_the_full_search():
    from codesign.control.policy import FeatureMap, SharedLegPolicy
    from codesign.control.prior import load_prior
    from codesign.control.training import start_params

    cfg = TrainConfig(adapt="full", branch=16, seed=3)
    x0, init = start_params(cfg.architecture, cfg)
    assert init == "prior" and x0.shape == (cfg.architecture.n_params,)
    prior = load_prior(SharedLegPolicy(()))
    np.testing.assert_array_equal(x0[:prior.size], prior)
    rng = np.random.default_rng(0)
    from test_control_policy import _obs  # the policy tests' random observations

    feats = FeatureMap()(_obs(2, 12, rng))
    np.testing.assert_array_equal(cfg.architecture.act(x0, feats), SharedLegPolicy(()).act(prior, feats))
    # The branch's input weights come from the training seed.
    assert not np.array_equal(start_params(cfg.architecture, cfg.replace(seed=4))[0], x0)
    with pytest.raises(UserError, match='branch=16 needs adapt="full" \\(the gains searches adapt a linear policy\\), '
                                        "got adapt='gains\\+rule'"):
        TrainConfig(branch=16)


@pytest.mark.slow  # trains for 12 s on 2 cores; run with -m slow
def test_a_short_branch_run_on_an_asymmetric_body_improves_its_validation_score():
    """The same body as above, with the nonlinear branch and every weight searched (the study default)."""
    morph = parse("perturbed:thomson:12:0.3:1")
    task = default_config("flat").replace(duration_s=3.0, metric_start_s=1.0)
    cfg = TrainConfig(sim_steps=None, generations=8, population=16, episodes=3, episode_s=None, val_episodes=6,
                      val_every=2, seed=0, max_wall_s=None, adapt="full", branch=16)
    result = train(morph, task, cfg)
    assert result.init == "prior" and result.params.shape == (cfg.architecture.n_params,)
    assert result.chosen_generation >= 0
    assert result.val > result.init_val + 0.02
    again = evaluate(morph, task, result.params, episodes=6, seed=0, split="val", branch=16)
    assert -float(np.nanmean(again.relative_distance_error)) == pytest.approx(result.val)


def test_train_config_validation_messages():
    with pytest.raises(UserError, match="training needs a sim_steps budget or a number of generations"):
        TrainConfig(sim_steps=None, generations=None)
    with pytest.raises(UserError, match="sim_steps must be a positive integer, got -1"):
        TrainConfig(sim_steps=-1)
    with pytest.raises(UserError, match="population must be an integer >= 4, got 2"):
        TrainConfig(population=2)
    with pytest.raises(UserError, match="unknown fitness .speed.; expected one of return, return\\+success, tracking_error"):
        TrainConfig(fitness="speed")
    with pytest.raises(UserError, match="unknown observation 'lidar'; expected one of proprio, privileged"):
        TrainConfig(observation="lidar")
    with pytest.raises(UserError, match="unknown training key 'sim_step' \\(did you mean 'sim_steps'\\?\\)"):
        TrainConfig().replace(sim_step=3)


def test_given_initial_parameters_are_checked(runner):
    with pytest.raises(UserError, match="init_params must have 60 values, got shape \\(3,\\)"):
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
