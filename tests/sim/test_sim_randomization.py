"""Per-episode randomisation: draws belong to the episode, not to the batch it runs in."""

from __future__ import annotations

import copy

import numpy as np

from codesign.morphology import fibonacci
from codesign.sim.config import RobotConfig
from codesign.sim.randomization import apply_physics_draws, draw_step_noise, point_inertia
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes


def test_step_noise_of_an_episode_does_not_depend_on_its_batch():
    task = default_config("flat")
    cfg = RobotConfig()
    both = draw_step_noise(sample_episodes(task, 12, 3, [0, 1], "train"), cfg, 10, 12)
    alone = draw_step_noise(sample_episodes(task, 12, 3, [1], "train"), cfg, 10, 12)
    assert np.array_equal(both.alpha[1], alone.alpha[0]) and np.array_equal(both.joint_pos[1], alone.joint_pos[0])
    assert not np.array_equal(both.alpha[0], both.alpha[1])
    lo, hi = cfg.filter_alpha
    assert (both.alpha >= lo).all() and (both.alpha <= hi).all()
    dr = task.randomization
    assert np.abs(both.ang_vel).max() <= dr.ang_vel_noise_rps and np.abs(both.ang_vel).max() > 0


def test_step_noise_is_zero_without_randomization():
    task = default_config("flat").replace(randomization={"enabled": False})
    noise = draw_step_noise(sample_episodes(task, 12, 0, [0, 1], "eval"), RobotConfig(), 5, 12)
    assert not noise.ang_vel.any() and not noise.joint_pos.any() and not noise.joint_vel.any()


def test_payload_keeps_total_mass_and_moves_the_centre_of_mass():
    """The payload is added to the core body: total mass grows by it, the core's centre of mass moves
    towards it, and the inertia stays symmetric positive definite (a parallel-axis sum)."""
    morph = fibonacci(12)
    runner = EpisodeRunner(morph, nthread=1)
    task = default_config("payload").replace(payload_offset_m=0.1)
    batch = sample_episodes(task, 12, 1, [0], "eval")
    base = runner.base_model(0)
    m = copy.copy(base)
    apply_physics_draws(m, batch, 0)
    scale = batch.link_mass_scale[0]
    core_before = (base.body_mass[1] + batch.core_mass_delta_kg[0]) * scale[0]
    assert np.isclose(m.body_mass[1], core_before + batch.payload_kg[0])
    assert batch.payload_kg[0] > 0 and np.linalg.norm(m.body_ipos[1] - batch.core_com_m[0]) > 0
    assert (m.body_inertia[1] > 0).all()
    assert np.allclose(point_inertia(2.0, np.array([1.0, 0.0, 0.0])), np.diag([0.0, 2.0, 2.0]))
