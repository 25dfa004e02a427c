"""Task definitions: the paper's defaults, validation messages, seed streams and what they draw."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from codesign.errors import UserError
from codesign.sim.tasks import (
    SPLITS,
    TASK_NAMES,
    DomainRandomization,
    EpisodeBatch,
    TaskConfig,
    body_stream,
    default_config,
    episode_rng,
    sample_episodes,
)

N = 20
ARRAY_FIELDS = [f.name for f in dataclasses.fields(EpisodeBatch)
                if f.name not in ("task", "split", "seed", "n_legs", "blocks", "body")]


def _raises(message: str):
    return pytest.raises(UserError, match=f"^{re.escape(message)}$")


def _assert_same_episodes(a: EpisodeBatch, b: EpisodeBatch) -> None:
    for name in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.blocks == b.blocks


# -- defaults -----------------------------------------------------------------------------

def test_task_names():
    assert TASK_NAMES == ("flat", "leg_failure", "payload", "terrain", "stabilization", "flat_paper", "legs_off",
                          "payload_fixed")
    assert SPLITS == ("train", "val", "eval")
    for name in TASK_NAMES:
        assert default_config(name).name == name


def test_flat_defaults():
    t = default_config("flat")
    assert t.duration_s == 5.0
    assert t.eval_speed_mps == 0.8 and t.train_command_mps == 0.8
    assert t.random_orientation is True
    assert t.metric_start_s == 1.0 and t.success_fraction == 0.5
    assert t.leg_failure_prob == 0.0 and t.payload_kg == (0.0, 0.0) and t.terrain_blocks == 0
    assert t.drop_height_m == 0.0 and t.is_locomotion


def test_leg_failure_defaults():
    t = default_config("leg_failure")
    assert t.duration_s == 10.0 and t.eval_speed_mps == 0.8
    assert t.leg_failure_prob == 0.1 and t.success_fraction == 0.5


def test_payload_defaults():
    t = default_config("payload")
    assert t.duration_s == 10.0 and t.eval_speed_mps == 0.8
    assert t.payload_kg == (0.0, 20.0) and t.payload_offset_m == 0.0
    # Configurable up to the robot study's 40 kg, lists accepted as ranges.
    assert t.replace(payload_kg=[0, 40]).payload_kg == (0, 40)


def test_terrain_defaults():
    t = default_config("terrain")
    assert t.duration_s == 10.0 and t.eval_speed_mps == 0.8
    assert t.terrain_max_height_m == 0.10 and t.terrain_blocks > 0
    # Paper: success = 4 m travelled at 0.8 m/s for 10 s.
    assert t.success_fraction * t.eval_speed_mps * t.duration_s == pytest.approx(4.0)


def test_stabilization_defaults():
    t = default_config("stabilization")
    assert not t.is_locomotion
    assert t.drop_height_m == 0.5 and t.drop_lin_vel_mps == 2.0 and t.drop_ang_vel_rps == 2.0
    assert t.eval_speed_mps == 0.0 and t.train_command_mps == 0.0
    assert t.duration_s > 0


def test_domain_randomization_defaults_are_table_s2():
    dr = default_config("flat").randomization
    assert dr == DomainRandomization()
    assert dr.enabled
    assert dr.friction == (0.1, 0.8)
    assert dr.core_com_m == 0.05 and dr.core_mass_kg == 0.5
    assert dr.link_mass_scale == (0.95, 1.05)
    assert dr.joint_offset_m == 0.01 and dr.joint_pos_noise_m == 0.005 and dr.joint_vel_noise_mps == 0.2
    assert dr.motor_strength == (0.98, 1.02)
    assert dr.obs_delay_s == (0.0, 0.040)
    assert dr.ang_vel_noise_rps == 0.2
    assert dr.pd_scale == (0.9, 1.1)


def test_configs_are_frozen():
    t = default_config("flat")
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.duration_s = 1.0  # type: ignore[misc]
    t2 = t.replace(duration_s=2.0)
    assert t.duration_s == 5.0 and t2.duration_s == 2.0


# -- validation messages ------------------------------------------------------------------

def test_unknown_task():
    with _raises("task 'walk' not found; available: flat, leg_failure, payload, terrain, stabilization, flat_paper, legs_off, "
                 "payload_fixed"):
        default_config("walk")
    with _raises("task 'walk' not found; available: flat, leg_failure, payload, terrain, stabilization, flat_paper, legs_off, "
                 "payload_fixed"):
        TaskConfig("walk")


@pytest.mark.parametrize(("overrides", "message"), [
    ({"duraton_s": 3}, "task flat: unknown key 'duraton_s' (did you mean 'duration_s'?)"),
    ({"payload": (0, 1)}, "task flat: unknown key 'payload' (did you mean 'payload_kg'?)"),
    ({"zzz": 1}, "task flat: unknown key 'zzz'"),
    ({"name": "terrain"}, "task flat: unknown key 'name'"),
    ({"randomization": {"frction": (0.1, 0.2)}},
     "task flat: unknown key randomization.frction (did you mean 'friction'?)"),
    ({"duration_s": -1}, "task flat: duration_s is out of range: -1"),
    ({"duration_s": math.nan}, "task flat: duration_s is out of range: nan"),
    ({"duration_s": 0.5}, "task flat: metric_start_s is out of range: 1.0"),
    ({"payload_kg": (5, 1)}, "task flat: payload_kg is out of range: (5, 1)"),
    ({"leg_failure_prob": 1.0}, "task flat: leg_failure_prob is out of range: 1.0"),
    ({"success_fraction": 0.0}, "task flat: success_fraction is out of range: 0.0"),
    ({"terrain_blocks": 2.5}, "task flat: terrain_blocks must be an integer, got 2.5"),
    ({"eval_speed_mps": -0.1}, "task flat: eval_speed_mps is out of range: -0.1"),
])
def test_replace_messages(overrides, message):
    with _raises(message):
        default_config("flat").replace(**overrides)


def test_replace_randomization_dict():
    t = default_config("flat").replace(randomization={"enabled": False, "friction": [0.2, 0.3]})
    assert t.randomization.enabled is False and t.randomization.friction == (0.2, 0.3)
    assert t.randomization.pd_scale == (0.9, 1.1)


@pytest.mark.parametrize("overrides", [{"duration_s": "5"}, {"payload_kg": 5}])
def test_replace_wrong_type_is_a_user_error(overrides):
    with pytest.raises(UserError):
        default_config("flat").replace(**overrides)


def test_replace_infinite_duration_is_rejected():
    with _raises("task flat: duration_s is out of range: inf"):
        default_config("flat").replace(duration_s=math.inf)


def test_replace_negative_friction_range_is_rejected():
    with pytest.raises(UserError):
        default_config("flat").replace(randomization={"friction": (-1.0, -0.5)})


def test_sampling_errors():
    t = default_config("flat")
    with _raises("unknown split 'test'; expected one of train, val, eval"):
        sample_episodes(t, N, 0, [0], split="test")
    with _raises("indices must be a non-empty 1-D sequence of episode numbers"):
        sample_episodes(t, N, 0, [])
    with _raises("unknown split 'dev'; expected one of train, val, eval"):
        episode_rng("flat", "dev", 0, 0)


# -- determinism --------------------------------------------------------------------------

@pytest.mark.parametrize("name", TASK_NAMES)
def test_same_seed_same_episodes(name):
    t = default_config(name)
    a = sample_episodes(t, N, 3, range(6))
    b = sample_episodes(t, N, 3, range(6))
    _assert_same_episodes(a, b)
    c = sample_episodes(t, N, 4, range(6))
    assert not np.array_equal(a.rotation, c.rotation)
    assert not np.array_equal(a.noise_seeds, c.noise_seeds)


@pytest.mark.parametrize("name", TASK_NAMES)
def test_episode_is_the_same_alone_or_in_a_batch(name):
    t = default_config(name)
    batch = sample_episodes(t, N, 11, [0, 5, 2, 9])
    for pos, i in enumerate([0, 5, 2, 9]):
        alone = sample_episodes(t, N, 11, [i])
        _assert_same_episodes(alone, batch.subset([pos]))
        _assert_same_episodes(alone, sample_episodes(t, N, 11, i))  # a bare int works too


def test_subset_allows_repeats():
    batch = sample_episodes(default_config("flat"), N, 0, range(3))
    rep = batch.subset([1, 1, 2])
    assert rep.size == 3
    np.testing.assert_array_equal(rep.indices, [1, 1, 2])
    np.testing.assert_array_equal(rep.noise_seeds[0], rep.noise_seeds[1])
    np.testing.assert_array_equal(rep.rotation[2], batch.rotation[2])


@pytest.mark.parametrize("name", TASK_NAMES)
def test_train_and_eval_streams_differ(name):
    t = default_config(name)
    tr = sample_episodes(t, N, 0, range(8), "train")
    ev = sample_episodes(t, N, 0, range(8), "eval")
    assert tr.split == "train" and ev.split == "eval"
    assert not np.array_equal(tr.rotation, ev.rotation)
    assert len(set(tr.noise_seeds.tolist()) & set(ev.noise_seeds.tolist())) == 0


def test_tasks_have_their_own_streams():
    a = sample_episodes(default_config("flat"), N, 0, range(4))
    b = sample_episodes(default_config("leg_failure"), N, 0, range(4))
    assert not np.array_equal(a.rotation, b.rotation)


def test_sampling_does_not_touch_global_random_state():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    sample_episodes(default_config("terrain"), N, 0, range(3))
    np.testing.assert_array_equal(np.random.get_state()[1], before)


# -- what the tasks draw ------------------------------------------------------------------

def test_eval_commands_are_0_8_in_a_random_heading():
    ev = sample_episodes(default_config("flat"), N, 0, range(200), "eval")
    np.testing.assert_allclose(np.linalg.norm(ev.command_mps, axis=1), 0.8, rtol=1e-12)
    heading = np.arctan2(ev.command_mps[:, 1], ev.command_mps[:, 0])
    counts = np.histogram(heading, bins=4, range=(-math.pi, math.pi))[0]
    assert counts.min() >= 30  # every quadrant (expected 50 each)
    assert np.linalg.norm(ev.command_mps.mean(axis=0)) < 0.15


def test_train_commands_fill_the_box():
    tr = sample_episodes(default_config("flat"), N, 0, range(200), "train")
    c = tr.command_mps
    assert np.abs(c).max() <= 0.8
    assert c.min(axis=0).max() < -0.6 and c.max(axis=0).min() > 0.6
    assert np.std(np.linalg.norm(c, axis=1)) > 0.1  # not on a circle


def test_orientations_are_rotations_and_random():
    ep = sample_episodes(default_config("flat"), N, 0, range(50))
    r = ep.rotation
    np.testing.assert_allclose(np.einsum("bij,bkj->bik", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    assert np.abs(r[:, 2, 2].mean()) < 0.3  # body z axis not fixed
    fixed = sample_episodes(default_config("flat").replace(random_orientation=False), N, 0, range(3))
    np.testing.assert_array_equal(fixed.rotation, np.broadcast_to(np.eye(3), (3, 3, 3)))


def test_flat_has_no_failures_payload_blocks_or_drop():
    ep = sample_episodes(default_config("flat"), N, 0, range(10))
    assert not ep.disabled.any() and ep.disabled.shape == (10, N)
    np.testing.assert_array_equal(ep.payload_kg, 0.0)
    assert ep.blocks == ((),) * 10
    np.testing.assert_array_equal(ep.lift_m, 0.0)
    np.testing.assert_array_equal(ep.lin_vel_mps, 0.0)
    np.testing.assert_array_equal(ep.ang_vel_rps, 0.0)


def test_leg_failure_disables_about_ten_percent():
    ep = sample_episodes(default_config("leg_failure"), N, 0, range(500))
    frac = ep.disabled.mean()
    assert 0.085 < frac < 0.115  # 10,000 legs: sd 0.003
    assert ep.disabled.any(axis=1).mean() > 0.8  # 1 - 0.9^20 = 0.88 of episodes lose a leg


def test_payload_range():
    ep = sample_episodes(default_config("payload"), N, 0, range(300))
    assert ep.payload_kg.min() >= 0.0 and ep.payload_kg.max() <= 20.0
    assert ep.payload_kg.min() < 2.0 and ep.payload_kg.max() > 18.0
    np.testing.assert_array_equal(ep.payload_offset_m, 0.0)
    off = sample_episodes(default_config("payload").replace(payload_offset_m=0.1), N, 0, range(20))
    np.testing.assert_allclose(np.linalg.norm(off.payload_offset_m, axis=1)[off.payload_kg > 0], 0.1)


def test_terrain_blocks_lie_along_the_command():
    t = default_config("terrain")
    ep = sample_episodes(t, N, 0, range(20))
    for e in range(ep.size):
        blocks = np.array(ep.blocks[e])
        assert blocks.shape == (t.terrain_blocks, 6)
        heights = blocks[:, 4]
        assert heights.max() <= 0.10 + 1e-12 and heights.min() > 0.0
        u = ep.command_mps[e] / np.linalg.norm(ep.command_mps[e])
        along = blocks[:, :2] @ u
        across = blocks[:, :2] @ np.array([-u[1], u[0]])
        assert along.min() >= 1.0 - 1e-9 and along.max() <= 10.0 + 1e-9
        assert np.abs(across).max() <= 1.5 + 1e-9
        lo, hi = t.terrain_block_size_m
        assert (blocks[:, 2:4] >= lo / 2 - 1e-12).all() and (blocks[:, 2:4] <= hi / 2 + 1e-12).all()
    heights = np.concatenate([np.array(b)[:, 4] for b in ep.blocks])
    assert heights.max() > 0.09


def test_stabilization_draws():
    ep = sample_episodes(default_config("stabilization"), N, 0, range(200))
    np.testing.assert_array_equal(ep.command_mps, 0.0)
    np.testing.assert_array_equal(ep.lift_m, 0.5)
    for v in (ep.lin_vel_mps, ep.ang_vel_rps):
        assert np.abs(v).max() <= 2.0 and np.abs(v).max() > 1.9
        assert v.min(axis=0).max() < -1.5 and v.max(axis=0).min() > 1.5  # every axis, both signs


def test_domain_randomization_draws_within_table_s2():
    ep = sample_episodes(default_config("flat"), N, 0, range(100))
    assert ((ep.friction >= 0.1) & (ep.friction <= 0.8)).all()
    assert np.abs(ep.core_mass_delta_kg).max() <= 0.5 and np.abs(ep.core_com_m).max() <= 0.05
    assert ep.link_mass_scale.shape == (100, N + 1)
    assert ((ep.link_mass_scale >= 0.95) & (ep.link_mass_scale <= 1.05)).all()
    assert np.abs(ep.joint_offset_m).max() <= 0.01
    assert ((ep.motor_strength >= 0.98) & (ep.motor_strength <= 1.02)).all()
    assert ((ep.pd_scale >= 0.9) & (ep.pd_scale <= 1.1)).all()
    assert ((ep.obs_delay_s >= 0.0) & (ep.obs_delay_s <= 0.04)).all()
    assert np.std(ep.friction) > 0.1  # actually random


def test_disabled_randomization_is_nominal():
    t = default_config("flat").replace(randomization={"enabled": False})
    ep = sample_episodes(t, N, 0, range(5))
    assert np.isnan(ep.friction).all()  # nan: keep the model's friction (0.7)
    np.testing.assert_array_equal(ep.core_mass_delta_kg, 0.0)
    np.testing.assert_array_equal(ep.core_com_m, 0.0)
    np.testing.assert_array_equal(ep.link_mass_scale, 1.0)
    np.testing.assert_array_equal(ep.joint_offset_m, 0.0)
    np.testing.assert_array_equal(ep.motor_strength, 1.0)
    np.testing.assert_array_equal(ep.pd_scale, 1.0)
    np.testing.assert_array_equal(ep.obs_delay_s, 0.0)


# -- per-body draws -----------------------------------------------------------------------

def _bodies(n_legs: int, count: int = 2):
    """Bodies of one family: leg i points about the same way in each (as in the committed studies)."""
    from codesign.morphology import fibonacci, perturbed

    return [perturbed(fibonacci(n_legs), 0.1, seed=s) for s in range(count)]


def test_two_bodies_of_one_leg_count_get_scenarios_of_their_own_and_a_rerun_the_same_ones():
    task = default_config("leg_failure")
    a, b = _bodies(20)
    ea, eb = (sample_episodes(task, 20, 7, range(32), "eval", body_stream(m)) for m in (a, b))
    assert ea.draw == eb.draw == "per_body"
    # Each episode's failed legs (and its starting rotation) are the body's own: no episode pairs up.
    assert not any(np.array_equal(x, y) and x.any() for x, y in zip(ea.disabled, eb.disabled))
    assert not np.allclose(ea.rotation, eb.rotation)
    assert 0.05 < ea.disabled.mean() < 0.20  # the task's 10% per leg, whatever the stream
    _assert_same_episodes(ea, sample_episodes(task, 20, 7, range(32), "eval", body_stream(a)))
    # A body's stream is its fingerprint's: the same legs listed in another order give the same key.
    assert body_stream(a) == body_stream(type(a)(a.directions[::-1], a.force_limits[::-1]))


def test_per_body_draws_do_not_nest_across_leg_counts():
    task = default_config("leg_failure")
    (small,), (large,) = _bodies(12, 1), _bodies(20, 1)
    shared_12, shared_20 = (sample_episodes(task, n, 7, range(32)) for n in (12, 20))
    # The shared stream nests: the first 12 legs of a 20-leg body fail as a 12-leg body's do.
    np.testing.assert_array_equal(shared_12.disabled, shared_20.disabled[:, :12])
    own_12 = sample_episodes(task, 12, 7, range(32), body=body_stream(small))
    own_20 = sample_episodes(task, 20, 7, range(32), body=body_stream(large))
    assert not np.array_equal(own_12.disabled, own_20.disabled[:, :12])


def test_the_shared_draw_is_the_stream_without_a_body():
    task = default_config("leg_failure")
    batch = sample_episodes(task, N, 3, range(4))
    assert batch.draw == "shared" and batch.body == ()
    rng = np.random.default_rng(np.random.SeedSequence([task_code("leg_failure"), 202, 3, 0]))
    np.testing.assert_array_equal(episode_rng("leg_failure", "eval", 3, 0).random(4), rng.random(4))


def task_code(name: str) -> int:
    from codesign.sim.tasks import task_definition

    return task_definition(name).code
