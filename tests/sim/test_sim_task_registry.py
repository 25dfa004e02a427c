"""The task registry: stable seed codes, clear refusals, load(name, config, overrides)."""

from __future__ import annotations

import numpy as np
import pytest

from codesign.errors import UserError
from codesign.sim.tasks import TaskDefinition, default_config, episode_rng, load, register_task, task_definition


def test_builtin_task_codes_are_the_ones_every_committed_result_was_drawn_with():
    # Episode streams are SeedSequence([code, split, seed, i]); these codes may never change.
    assert {n: task_definition(n).code for n in ("flat", "leg_failure", "payload", "terrain", "stabilization")} == {
        "flat": 1, "leg_failure": 2, "payload": 3, "terrain": 4, "stabilization": 5}
    a = episode_rng("terrain", "eval", 7, 2).random(3)
    b = np.random.default_rng(np.random.SeedSequence([4, 202, 7, 2])).random(3)
    np.testing.assert_array_equal(a, b)


def test_unknown_task_names_what_is_available():
    with pytest.raises(UserError, match=r"task 'flta' not found; available: flat, leg_failure, .* \(did you mean 'flat'\?\)"):
        default_config("flta")


def test_registration_refuses_taken_names_and_codes_and_bad_defaults():
    with pytest.raises(UserError, match="already registered"):
        register_task(TaskDefinition("flat", 1, {}))
    with pytest.raises(UserError, match="code 2 is task 'leg_failure'"):
        register_task(TaskDefinition("mine", 2, {}))
    with pytest.raises(UserError, match="defaults do not make a TaskConfig"):
        register_task(TaskDefinition("mine", 977, {"duraton_s": 3.0}))
    with pytest.raises(UserError, match="not found"):
        task_definition("mine")  # a refused registration leaves nothing behind


def test_load_applies_overrides_to_the_registered_defaults():
    cfg = load("payload", overrides={"payload_kg": [5, 5]})
    assert cfg.payload_kg == (5, 5) and cfg.duration_s == default_config("payload").duration_s
    assert load("flat", default_config("flat").replace(duration_s=2.0)).duration_s == 2.0
    with pytest.raises(UserError, match="is task 'flat'"):
        load("terrain", default_config("flat"))


def test_reward_terms_are_kept_one_by_one_and_weighted_by_the_task():
    from codesign.morphology import parse
    from codesign.sim import tasks
    from codesign.sim.reward import REWARD_WEIGHTS, TERMS
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import sample_episodes

    with tasks.TASKS.scope():  # the registry is process-wide: what this test registers must not leak
        runner = EpisodeRunner(parse("octahedron"))
        cfg = default_config("flat").replace(duration_s=0.6, metric_start_s=0.2)
        batch = sample_episodes(cfg, 6, 0, range(2))
        res = runner.run(batch, lambda obs: np.zeros((2, 6)), reward=True)
        assert set(res.reward_terms) == set(TERMS)
        # The return is the weighted sum of the per-period terms, so of their means too.
        total = sum(REWARD_WEIGHTS[t] * res.reward_terms[t] for t in TERMS)
        np.testing.assert_allclose(res.returns, total, rtol=1e-12)
        register_task(TaskDefinition("speed_only", 990, {"duration_s": 0.6, "metric_start_s": 0.2},
                                     reward_weights={"lin_vel": 1.0}))
        only = runner.run(sample_episodes(default_config("speed_only"), 6, 0, range(2)), lambda obs: np.zeros((2, 6)),
                          reward=True)
        np.testing.assert_allclose(only.returns, only.reward_terms["lin_vel"], rtol=1e-12)
        with pytest.raises(UserError, match="reward_weights: finite weights of lin_vel"):
            register_task(TaskDefinition("typo", 991, {}, reward_weights={"lin_vell": 1.0}))
    assert "speed_only" not in tasks.task_names()
