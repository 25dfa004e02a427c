"""The predictive-sampling reference (planner-full): it moves a small body where a zero policy does not."""

from __future__ import annotations

import numpy as np
import pytest

from codesign.control.base import evaluate_agent
from codesign.control.registry import make_controller
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner
from codesign.sim.scripted import passive
from codesign.sim.tasks import default_config, sample_episodes

TASK = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)


def test_mpc_beats_a_zero_policy_on_a_small_body():
    morph = parse("icosahedron")
    agent = make_controller("planner-full", samples=8, horizon_s=0.4).learn(morph, TASK, seed=0).agent
    mpc = evaluate_agent(agent, morph, TASK, episodes=2, seed=3, nthread=2)
    still = EpisodeRunner(morph, nthread=2).run(sample_episodes(TASK, 12, 3, range(2), "eval"), passive)
    assert mpc.indices.tolist() == still.indices.tolist() == [0, 1]
    assert not mpc.diverged.any()
    # Standing still leaves the whole 0.8 m/s command as error; the planner rolls towards it.
    assert np.mean(mpc.tracking_error_mps) < np.mean(still.tracking_error_mps) - 0.2
    along = np.einsum("bi,bi->b", mpc.displacement_m, sample_episodes(TASK, 12, 3, range(2), "eval").command_mps)
    assert (along > 0).all()
    # Every planning rollout is counted beside the episodes' own steps.
    assert mpc.planning_sim_steps == agent.sim_steps > 0


def test_mpc_settings_are_validated():
    with pytest.raises(UserError, match="planner samples must be an integer >= 2, got 1"):
        make_controller("planner-full", samples=1)
    with pytest.raises(UserError, match="planner horizon_s must be a positive number, got 0"):
        make_controller("planner-full", horizon_s=0)
