"""The tasks of the paper's evaluation protocols: exactly k legs off, a fixed payload, obstacles
within their bound, the flat error taken at 3 s; each a paired sweep of one setting."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from codesign.errors import UserError
from codesign.morphology import thomson
from codesign.sim.randomization import apply_physics_draws
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import load, sample_episodes

N = 20
EPISODES = range(40)


@pytest.mark.parametrize("k", [0, 1, 2, 3, 4])
def test_exactly_k_legs_are_disabled_in_every_episode(k):
    batch = sample_episodes(load("legs_off", overrides={"legs_disabled": k}), N, 3, EPISODES, "eval")
    np.testing.assert_array_equal(batch.disabled.sum(axis=1), k)


def test_which_legs_fail_is_random_across_episodes():
    batch = sample_episodes(load("legs_off", overrides={"legs_disabled": 2}), N, 3, range(200), "eval")
    assert batch.disabled.any(axis=0).all()  # every leg fails somewhere
    assert len({tuple(np.flatnonzero(d)) for d in batch.disabled}) > 100


def test_levels_of_k_differ_only_in_the_failed_legs():
    a = sample_episodes(load("legs_off", overrides={"legs_disabled": 0}), N, 3, EPISODES, "eval")
    b = sample_episodes(load("legs_off", overrides={"legs_disabled": 4}), N, 3, EPISODES, "eval")
    arrays = [f.name for f in dataclasses.fields(a) if isinstance(getattr(a, f.name), np.ndarray)]
    assert len(arrays) > 10
    for name in arrays:
        if name != "disabled":
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not a.disabled.any() and b.disabled.any()


def test_more_legs_disabled_than_the_robot_has_is_refused():
    with pytest.raises(UserError, match="legs_disabled is 5, more than the robot's 4 legs"):
        sample_episodes(load("legs_off", overrides={"legs_disabled": 5}), 4, 0, range(2), "eval")


def test_random_and_fixed_leg_failures_are_exclusive():
    with pytest.raises(UserError, match="legs_disabled is out of range"):
        load("legs_off", overrides={"leg_failure_prob": 0.1})


@pytest.mark.parametrize("kg", [0.0, 5.0, 10.0, 20.0, 40.0])
def test_the_payload_mass_is_what_was_asked(kg):
    """The simulated core weighs exactly ``kg`` more than the same episode's core without payload."""
    morph = thomson(12)
    runner = EpisodeRunner(morph, nthread=1)
    none = sample_episodes(load("payload_fixed", overrides={"payload_kg": (0.0, 0.0)}), 12, 5, range(3), "eval")
    some = sample_episodes(load("payload_fixed", overrides={"payload_kg": (kg, kg)}), 12, 5, range(3), "eval")
    np.testing.assert_array_equal(some.payload_kg, kg)
    for e in range(3):
        m0, m1 = copy.copy(runner.base_model(0)), copy.copy(runner.base_model(0))
        apply_physics_draws(m0, none, e)
        apply_physics_draws(m1, some, e)
        assert m1.body_mass.sum() - m0.body_mass.sum() == pytest.approx(kg, abs=1e-9)


@pytest.mark.parametrize("height", [0.02, 0.06, 0.10])
def test_obstacle_heights_stay_within_the_bound(height):
    """Drawn and simulated: every block of the episode's MuJoCo world tops out at most ``height``."""
    import mujoco

    task = load("terrain", overrides={"terrain_max_height_m": height})
    batch = sample_episodes(task, N, 0, range(10), "eval")
    heights = np.concatenate([np.array(b)[:, 4] for b in batch.blocks])
    assert heights.max() <= height + 1e-12 and heights.min() > 0 and heights.max() > 0.9 * height
    runner = EpisodeRunner(thomson(N), nthread=1)
    for e in range(3):
        m = runner.world_model(batch, e)
        tops = [m.geom_pos[g, 2] + m.geom_size[g, 2] for g in range(m.ngeom)
                if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) and
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g).startswith("block")]
        assert len(tops) == task.terrain_blocks
        assert max(tops) <= height + 1e-9


def test_the_flat_protocol_measures_at_3_s():
    """The row's error is |v - v*| of the control period ending at 3 s, not a mean over the episode."""
    from codesign.sim import scripted

    task = load("flat_paper")
    assert task.metric_at_s == 3.0 and task.duration_s == 3.0 and task.eval_command == "box"
    batch = sample_episodes(task, 12, 0, range(3), "eval")
    res = EpisodeRunner(thomson(12), nthread=1).run(batch, scripted.roll_toward_command, record=True)
    vel = res.trajectories["vel_xy"]
    at_3_s = np.linalg.norm(vel[:, -1] - batch.command_mps, axis=1)
    np.testing.assert_allclose(res.tracking_error_mps, at_3_s, rtol=1e-12)
    mean_after_1_s = np.linalg.norm(vel[:, vel.shape[1] // 3:] - batch.command_mps[:, None], axis=2).mean(axis=1)
    assert not np.allclose(res.tracking_error_mps, mean_after_1_s, rtol=1e-3)


def test_the_flat_protocol_commands_fill_the_box():
    batch = sample_episodes(load("flat_paper"), N, 0, range(400), "eval")
    cmd = batch.command_mps
    assert np.abs(cmd).max() <= 0.8 and (np.abs(cmd) > 0.7).any(axis=0).all()
    assert abs(np.corrcoef(cmd[:, 0], cmd[:, 1])[0, 1]) < 0.15
