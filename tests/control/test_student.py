"""The universal student (issue 34): any leg count, its features, its artefact, and a tiny expert
iteration that lowers its training loss. The controller contract is test_control_controllers.py's."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from codesign.control.base import evaluate_agent
from codesign.control.registry import make_controller
from codesign.control.student import StudentArch, StudentFeatures, StudentSettings
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.sim.tasks import default_config

TASK = default_config("flat").replace(duration_s=0.8, metric_start_s=0.2)


def test_importing_codesign_and_its_controllers_loads_no_torch():
    code = ("import sys, codesign, codesign.control.registry, codesign.control.student, codesign.cli.main; "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_settings_refuse_bad_values():
    with pytest.raises(UserError, match="replan_every must be an integer >= 1"):
        StudentSettings(replan_every=0)
    with pytest.raises(UserError, match="weights must be"):
        StudentSettings(weights="")
    with pytest.raises(UserError, match="width .* multiple of heads"):
        StudentArch(width=30, heads=4)


def test_missing_weights_are_one_user_error(tmp_path):
    with pytest.raises(UserError, match="no such student weights"):
        make_controller("student", {"weights": str(tmp_path / "none.npz")}).learn(parse("octahedron"), TASK, seed=0)


def test_tokens_carry_the_history_newest_first_and_no_linear_velocity():
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import sample_episodes

    arch = StudentArch(history=3)
    morph = parse("octahedron")
    session = EpisodeRunner(morph, nthread=1).start(sample_episodes(TASK, 6, 0, range(2), "eval"))
    features = StudentFeatures(arch)
    first = features.update(session.observe())
    assert first.shape == (2, 6, arch.n_inputs) and first.dtype == np.float32
    session.step(np.full((2, 6), 0.5))
    obs = session.observe()
    tokens = features.update(obs)
    legs = tokens[..., 3:3 + 4 * arch.history].reshape(2, 6, arch.history, 4)
    np.testing.assert_allclose(legs[:, :, 0, 3], obs.prev_action, rtol=1e-6)  # newest first
    np.testing.assert_allclose(legs[:, :, 1:, :], first[..., 3:3 + 4 * arch.history].reshape(2, 6, 3, 4)[:, :, :2],
                               rtol=1e-6)
    # The same observation with another true linear velocity gives the same tokens.
    again = StudentFeatures(arch)
    a = again.update(obs)
    b = StudentFeatures(arch).update(dataclasses.replace(obs, lin_vel=obs.lin_vel + 1.0))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("n_legs", [6, 12, 20, 32, 50])
def test_one_network_takes_any_leg_count(n_legs):
    pytest.importorskip("torch")
    morph = parse("octahedron") if n_legs == 6 else parse(f"thomson:{n_legs}")
    agent = make_controller("student", {"weights": "random", "replan_every": 2}).learn(morph, TASK, seed=0).agent
    res = evaluate_agent(agent, morph, TASK, episodes=2, seed=1, nthread=1)
    assert np.isfinite(res.tracking_error_mps).all() and res.planning_sim_steps == 0


def test_a_chunk_is_followed_between_replans():
    pytest.importorskip("torch")
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import sample_episodes

    morph = parse("octahedron")
    runner = EpisodeRunner(morph, nthread=1)
    agent = make_controller("student", {"weights": "random", "replan_every": 3}).learn(morph, TASK, seed=0).agent
    session = runner.start(sample_episodes(TASK, 6, 0, range(1), "eval"))
    view = session.view()
    agent.begin(view, runner)
    chunks, targets = [], []
    for _ in range(3):
        targets.append(agent.targets(view))
        chunks.append(agent._chunk.copy())
        session.step(view.targets_to_actions(targets[-1]))
    h = runner.config.half_stroke_m
    assert all(c is chunks[0] or np.array_equal(c, chunks[0]) for c in chunks)
    np.testing.assert_allclose(np.stack(targets)[:, 0], h * chunks[0][0, :, :3].T)


def test_the_teachers_centre_is_the_students_chunk():
    pytest.importorskip("torch")
    from codesign.control.distill import WarmPlanner
    from codesign.control.planner import PlannerSettings
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import sample_episodes

    morph = parse("octahedron")
    runner = EpisodeRunner(morph, nthread=1, backend="loop")
    session = runner.start(sample_episodes(TASK, 6, 0, range(1), "train"))
    cfg = PlannerSettings(samples=4, horizon_s=0.4, knots=3, model="episode", candidates=(), timestep_s=None, estimate=(),
                          rounds=1, replan_every=1)
    planner = WarmPlanner(session.view(True), runner, cfg, seed=0)
    chunk = np.full((4, 6), 0.02)
    centre, base = planner.centre(0, chunk, 0)
    assert base is None and centre.shape == (10, 6)
    np.testing.assert_array_equal(centre[:4], chunk)
    np.testing.assert_array_equal(centre[4:], 0.02)  # held at the chunk's last targets
    plan, pick = planner.propose(0, chunk, 0, np.random.default_rng(0))
    planner.commit(0, plan, 0)
    centre, base = planner.centre(0, chunk, 2)
    np.testing.assert_array_equal(base[:-2], plan[2:])  # the previous plan, shifted to now
    np.testing.assert_array_equal(centre[:4], chunk)
    np.testing.assert_array_equal(centre[4:], base[4:])
    assert planner.sim_steps == 4 * 10 * 8


def test_a_tiny_expert_iteration_lowers_the_training_loss(tmp_path):
    pytest.importorskip("torch")
    from codesign.control.distill import Labels, collect, fit, r_squared
    from codesign.control.planner import PlannerSettings
    from codesign.control.student import StudentAgent, random_weights

    arch = StudentArch(history=2, chunk=3, width=16, layers=1, heads=2)
    morph = parse("octahedron")
    teacher = PlannerSettings(samples=4, horizon_s=0.2, knots=2, model="episode", candidates=(), timestep_s=None, estimate=(),
                              rounds=1, replan_every=1)
    weights = random_weights(arch, 0)
    labels = collect(morph, TASK, 0, range(2), student=StudentAgent(weights, arch), arch=arch, teacher=teacher,
                     drive="teacher", label_every=2, repeat_every=3)
    assert labels.tokens.shape == (2 * 10, 6, arch.n_inputs) and labels.chunks.shape == (20, 6, 3)
    assert labels.repeat.shape[1:] == (2, 6, 3) and len(labels.repeat) == 7
    assert labels.sim_steps > 2 * 20 * 8 and np.isfinite(labels.tracking_error_mps).all()
    labels.save(tmp_path / "labels.npz")
    again = Labels.load(tmp_path / "labels.npz")
    np.testing.assert_array_equal(again.chunks, labels.chunks)
    new, losses = fit(weights, arch, [labels], epochs=8, batch=8, lr=3e-3)
    assert losses[-1] < losses[0]
    before = r_squared(labels.chunks, StudentAgent(weights, arch).predict(labels.tokens)[0])
    after = r_squared(labels.chunks, StudentAgent(new, arch).predict(labels.tokens)[0])
    assert after > before
    # The next round is driven by the student (DAgger) and records its chunk beside each label.
    dagger = collect(morph, TASK, 0, range(2, 3), student=StudentAgent(new, arch), arch=arch, teacher=teacher,
                     drive="student", label_every=2, repeat_every=0)
    assert len(dagger.repeat) == 0 and np.abs(dagger.student).sum() > 0


def test_saved_weights_reload_to_identical_actions(tmp_path):
    pytest.importorskip("torch")
    morph = parse("octahedron")
    controller = make_controller("student", {"weights": "random", "replan_every": 2, "seed": 4})
    agent = controller.learn(morph, TASK, seed=0).agent
    path = agent.save(tmp_path / "student.npz")
    again = make_controller("student", {"weights": str(path)}).learn(morph, TASK, seed=0).agent
    assert again.replan_every == 1  # the settings' own, not the artefact's
    reloaded = controller.load(path)
    assert reloaded.replan_every == 2
    a = evaluate_agent(agent, morph, TASK, episodes=2, seed=3, nthread=1)
    b = evaluate_agent(reloaded, morph, TASK, episodes=2, seed=3, nthread=1)
    np.testing.assert_array_equal(a.displacement_m, b.displacement_m)
    with pytest.raises(UserError, match="are an .npz file"):
        agent.save(tmp_path / "student.json")
