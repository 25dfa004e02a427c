"""The sensing planner's estimates (codesign.control.estimation): from measured states and sent targets only."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from codesign.control.registry import make_controller
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

SMALL = {"samples": 8, "horizon_s": 0.4, "knots": 3}


def _run(morph, batch, settings, *, at_step=None, leg=None):
    """Run a sensing planner on ``batch``; at control step ``at_step`` leg ``leg`` of episode 0 fails."""
    planner, session = _run_planner(morph, batch, settings, at_step=at_step, leg=leg)
    return planner.estimator, session


def _run_planner(morph, batch, settings, *, at_step=None, leg=None):
    runner = EpisodeRunner(morph, backend="loop", nthread=1)
    agent = make_controller("planner", **settings).learn(morph, batch.task, seed=0).agent
    session = runner.start(batch)
    view = session.view(agent.true_state)
    agent.begin(view, runner)
    while not session.done:
        if session.k == at_step:
            session.episode_model(0).actuator_forcerange[leg] = 0.0  # the motor gives out
        session.step(agent.act(view))
    return agent.planner, session


def test_a_leg_that_fails_mid_episode_is_flagged_soon_after_and_no_healthy_leg_is():
    morph = parse("icosahedron")
    task = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)
    batch = sample_episodes(task, morph.n_legs, 3, range(2), "val")
    est, _ = _run(morph, batch, {**SMALL, "estimate": ["legs"]}, at_step=25, leg=4)
    assert est.flagged[0].tolist() == [i == 4 for i in range(morph.n_legs)]
    assert 1.0 < est.flagged_at_s[0, 4] <= 1.0 + 0.2 + 1e-9  # failed at 1.0 s (control step 25)
    assert not est.flagged[1].any()  # the other episode kept every leg
    rec = est.record()
    assert rec["flagged_legs"] == [[4], []] and math.isclose(rec["flagged_at_s"][0][0], est.flagged_at_s[0, 4])
    # The threshold is the setting's: past what no evidence reaches, nothing is flagged.
    est, _ = _run(morph, batch, {**SMALL, "estimate": ["legs"], "legs_threshold": 1e12}, at_step=25, leg=4)
    assert not est.flagged.any()


def test_a_planner_holds_data_only_for_the_models_it_plans_on_now():
    # Every moved estimate is a new planning model; the candidates' data for the old ones must go, or a
    # level of many long episodes holds two MjData per estimate (a 16-episode level held gigabytes).
    morph = parse("icosahedron")
    task = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)
    batch = sample_episodes(task, morph.n_legs, 3, range(2), "val")
    batch = dataclasses.replace(batch, friction=np.array([0.12, 0.75]))
    planner, _ = _run_planner(morph, batch, {**SMALL}, at_step=25, leg=4)
    assert planner.estimator.flagged[0, 4]  # so episode 0's model moved at least once
    assert set(planner.shadow) == {id(m) for m in planner.models}
    assert all(planner.shadow[id(m)][0] is m for m in planner.models)


def test_the_friction_estimate_moves_toward_the_episodes_friction():
    morph = parse("icosahedron")
    task = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)
    batch = sample_episodes(task, morph.n_legs, 3, range(2), "val")
    batch = dataclasses.replace(batch, friction=np.array([0.12, 0.75]))
    est, _ = _run(morph, batch, {**SMALL, "estimate": ["friction"]})
    got = est.record()["estimated_friction"]
    nominal = 0.7
    assert abs(got[0] - 0.12) < abs(nominal - 0.12) / 2  # it left the nominal value for the icy episode
    assert abs(got[1] - 0.75) < 0.2


def test_with_a_start_probe_a_failed_leg_is_flagged_within_0_1_s_whether_it_rests_on_top_or_bears_load():
    morph = parse("icosahedron")
    task = default_config("flat").replace(duration_s=0.3, metric_start_s=0.1)
    batch = sample_episodes(task, morph.n_legs, 3, range(2), "val")
    world_z = np.einsum("bij,nj->bni", batch.rotation, morph.directions)[:, :, 2]
    top, bottom = int(np.argmax(world_z[0])), int(np.argmin(world_z[1]))
    disabled = np.zeros_like(batch.disabled)
    disabled[0, top] = disabled[1, bottom] = True
    batch = dataclasses.replace(batch, disabled=disabled)
    settings = {**SMALL, "estimate": ["legs"], "legs_fit_ratio": 0.05, "probe_m": 0.04}
    est, _ = _run(morph, batch, settings)
    rec = est.record()
    assert rec["flagged_legs"] == [[top], [bottom]]  # never a working leg
    assert max(t for times in rec["flagged_at_s"] for t in times) <= 0.1 + 1e-9
    # The loaded leg is missed in that time without the probe and the relative fit.
    est, _ = _run(morph, batch, {**settings, "legs_fit_ratio": 0.0, "probe_m": 0.0})
    assert bottom not in est.record()["flagged_legs"][1] or est.flagged_at_s[1, bottom] > 0.1


@pytest.mark.parametrize("side", ["plan", "out"])
def test_the_probe_sends_every_leg_at_least_its_distance_from_where_it_is(side):
    morph = parse("icosahedron")
    task = default_config("flat").replace(duration_s=0.2, metric_start_s=0.1)
    batch = sample_episodes(task, morph.n_legs, 3, range(1), "val")
    runner = EpisodeRunner(morph, backend="loop", nthread=1)
    agent = make_controller("planner", **SMALL, probe_m=0.03, probe_side=side).learn(morph, task, seed=0).agent
    session = runner.start(batch)
    view = session.view(agent.true_state)
    agent.begin(view, runner)
    moved, outward = [], []
    while not session.done:
        q = session.mujoco_state(0)[1 + 7:1 + 7 + morph.n_legs]
        targets = agent.planner.targets()
        moved.append(np.abs(targets[0] - q).min())
        outward.append((targets[0] - q).min())
        session.step(agent.planner.action(targets))
    half = agent.planner.h
    assert all(m >= 0.03 - 1e-12 for m in moved[:3])  # 0, 0.04 and 0.08 s: before 0.1 s
    assert np.all(np.abs(targets) <= half)
    # "out" sends every leg outward; the plan's side sends some inward.
    assert all(o >= 0.03 - 1e-12 for o in outward[:3]) == (side == "out")


def test_the_centre_of_mass_estimate_moves_toward_the_episodes_offset():
    morph = parse("icosahedron")
    task = default_config("flat").replace(duration_s=2.0, metric_start_s=0.5)
    batch = sample_episodes(task, morph.n_legs, 3, range(2, 4), "val")
    truth = np.array([[-0.04, 0.0, 0.03], [0.0, 0.045, -0.04]])
    batch = dataclasses.replace(batch, core_com_m=truth)
    est, session = _run(morph, batch, {**SMALL, "estimate": ["com"]})
    np.testing.assert_allclose(session.results().core_com_m, truth, atol=1e-12)  # the truth is what ran
    got = np.array(est.record()["estimated_com_m"])
    assert np.all(np.abs(got) <= task.randomization.core_com_m + 1e-12)  # it stays in the drawn box
    # Each episode's estimate is far nearer its own offset than the nominal model (and the other's).
    err = np.linalg.norm(got - truth, axis=1)
    assert np.all(err < 0.3 * np.linalg.norm(truth, axis=1)), err
    assert np.all(err < np.linalg.norm(got - truth[::-1], axis=1))
    assert est.record()["flagged_legs"] == [[], []]  # nothing else was estimated


def test_estimate_settings_are_checked():
    with pytest.raises(UserError, match="planner estimate must be among legs, friction, com, payload, got 'mass'"):
        make_controller("planner", estimate=["mass"])
    with pytest.raises(UserError, match="planner estimate needs model: nominal"):
        make_controller("planner", estimate=["legs"], ensemble=2)
    with pytest.raises(UserError, match="planner estimate must be a list of quantities, got 'legs'"):
        make_controller("planner", estimate="legs")
    with pytest.raises(UserError, match=r"planner probe_m must be a number >= 0 \(m\), got -0.01"):
        make_controller("planner", probe_m=-0.01)
    with pytest.raises(UserError, match=r"planner legs_fit_ratio must be a number in \[0, 1\), got 1.5"):
        make_controller("planner", legs_fit_ratio=1.5)
    with pytest.raises(UserError, match="planner probe_side must be one of plan, out, got 'in'"):
        make_controller("planner", probe_side="in")
    with pytest.raises(UserError, match="planner legs_threshold must be a positive number, got 0"):
        make_controller("planner", legs_threshold=0)


def test_the_planner_senses_by_default_and_rows_recorded_before_read_as_the_nominal_planner():
    from codesign.control.registry import get_controller

    planner = get_controller("planner")
    sensing = ("legs", "friction", "com", "payload")
    assert make_controller("planner").settings.estimate == sensing
    assert make_controller("planner", {}).settings.estimate == sensing  # a user's empty settings
    assert planner.settings_from({}).estimate == sensing
    assert (planner.settings_from({}).probe_m, planner.settings_from({}).legs_fit_ratio) == (0.04, 0.02)
    # Rows recorded before the probe and the relative fit existed read as the detector they ran.
    old = planner.recorded_settings_from({"estimate": ["legs", "friction"]})
    assert (old.estimate, old.probe_m, old.legs_fit_ratio) == (("legs", "friction"), 0.0, 0.0)
    probed = planner.recorded_settings_from({"estimate": ["legs"], "probe_m": 0.04})  # before the probe had a side
    assert (probed.probe_m, probed.probe_side) == (0.04, "plan")
    assert planner.recorded_settings_from({"estimate": ["legs"]}).legs_threshold == 100.0  # before it was a setting
    nominal = make_controller("planner", estimate=[], probe_side="out", legs_threshold=5).settings  # no detector
    assert (nominal.probe_m, nominal.legs_fit_ratio, nominal.probe_side, nominal.legs_threshold) == (0.0, 0.0, "plan", 100.0)
    assert planner.recorded_settings_from({}).estimate == ()  # a record without the key: the planner it was then
    assert planner.recorded_settings_from({"estimate": ["legs"]}).estimate == ("legs",)
    assert make_controller("planner-full").settings.estimate == ()  # the yardstick knows the episode


def test_estimating_a_payload_changes_nothing_on_a_task_without_one():
    """``payload`` is in the default: on a task whose payload range is zero there is no bank to
    score, so the planner's steps and scores are those it had without the key."""
    from codesign.control.base import evaluate_agent

    body = parse("octahedron")
    task = default_config("flat").replace(duration_s=0.6, metric_start_s=0.2)
    tiny = {"samples": 4, "horizon_s": 0.2, "knots": 2}
    runs = []
    for estimate in (["legs", "friction", "com"], ["legs", "friction", "com", "payload"]):
        planner = make_controller("planner", {**tiny, "estimate": estimate})
        res = evaluate_agent(planner.learn(body, task, seed=0).agent, body, task, episodes=1, seed=3, nthread=1)
        runs.append((res.sim_steps, res.tracking_error_mps.tolist()))
    assert runs[0] == runs[1]
    assert task.payload_kg[1] == 0 and default_config("payload").payload_kg[1] > 0


def test_the_banks_span_the_task_the_planner_learnt_on_not_the_episode_it_is_scored_on(tmp_path):
    """Learnt on the payload task (0-20 kg) and scored at a fixed 40 kg, its payload bank spans
    0-20 kg: the episode's mass is not among its candidates for free. Learnt on the task it is scored
    on (a study), the banks are that task's, and the episodes play as with no ranges given."""
    from codesign.control.base import evaluate_agent
    from codesign.control.estimation import PlanningRanges

    body = parse("octahedron")
    tiny = {"samples": 4, "horizon_s": 0.2, "knots": 2}
    fixed = default_config("payload_fixed").replace(payload_kg=(40.0, 40.0), duration_s=0.6, metric_start_s=0.2)
    trained = default_config("payload")
    planner = make_controller("planner", tiny)
    batch = sample_episodes(fixed, body.n_legs, 3, range(1), "eval")
    learnt_on_range, _ = _run_agent(planner.learn(body, trained, seed=0).agent, body, batch)
    assert learnt_on_range.payloads.tolist() == pytest.approx(np.linspace(0.0, 20.0, 7).tolist())  # 0-20 kg, not 40
    learnt_on_fixed, _ = _run_agent(planner.learn(body, fixed, seed=0).agent, body, batch)
    assert learnt_on_fixed.payloads.tolist() == [0.0, 40.0]
    # A study learns and scores on one task: the same episodes as an agent that takes each session's ranges.
    agent = planner.learn(body, fixed, seed=0).agent
    assert agent.ranges == PlanningRanges.of(fixed)
    runs = []
    for ranges in (agent.ranges, None):
        agent.ranges = ranges
        res = evaluate_agent(agent, body, fixed, episodes=1, seed=3, nthread=1)
        runs.append((res.sim_steps, res.tracking_error_mps.tolist()))
    assert runs[0] == runs[1]
    # The artefact keeps them.
    agent.ranges = PlanningRanges.of(trained)
    assert planner.load(agent.save(tmp_path / "planner.json")).ranges == PlanningRanges.of(trained)


def _run_agent(agent, morph, batch):
    runner = EpisodeRunner(morph, backend="loop", nthread=1)
    session = runner.start(batch)
    view = session.view(agent.true_state)
    agent.begin(view, runner)
    while not session.done:
        session.step(agent.act(view))
    return agent.planner.estimator, session
