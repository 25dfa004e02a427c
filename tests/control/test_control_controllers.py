"""One contract for every registered controller (after Optuna's ``parametrize_sampler``): the budget
is counted and reported, the artefact reloads to identical actions, a seed fixes the result.

The contract runs over the registry as the command line sees it (plug-ins loaded), so a controller a
plug-in registers is held to it without a line here naming it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from codesign.control.base import Agent, Controller, ControllerSettings, Learned, evaluate_agent, register_controller
from codesign.control.registry import CONTROLLERS, controller_types, get_controller, make_controller
from codesign.control.controllers import PolicyAgent
from codesign.control.student import StudentAgent
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.plugins import load_plugins
from codesign.sim.tasks import default_config

load_plugins()  # before the parametrization below reads the registry

# 15 control periods of 0.04 s: the planners' episodes are the contract's cost.
TASK = default_config("flat").replace(duration_s=0.6, metric_start_s=0.2)
CONTROL_STEPS = 15
MORPH = parse("octahedron")
BUILTIN = ("cmaes", "prior", "rule", "planner", "planner-full", "passive")
# Each controller made small enough for a test: a tiny CMA-ES budget, a planner of few short plans.
SMALL = {
    "cmaes": ("cmaes", {"sim_steps": 4_000, "population": 4, "episodes": 1, "episode_s": None, "val_episodes": 1,
                        "val_every": 1, "max_wall_s": None}),
    "planner": ("planner", {"samples": 4, "horizon_s": 0.2, "replan_every": 3, "episodes": 2}),
    "planner-ensemble": ("planner", {"samples": 4, "horizon_s": 0.2, "replan_every": 3, "episodes": 2, "ensemble": 3,
                                     "timestep_s": None, "estimate": []}),
    "planner-nominal": ("planner", {"samples": 4, "horizon_s": 0.2, "replan_every": 3, "episodes": 2, "estimate": []}),
    "planner-full": ("planner-full", {"samples": 4, "horizon_s": 0.2, "episodes": 2}),
    # A seeded untrained network: the packaged student ships only once a pilot passes its gate.
    "student": ("student", {"weights": "random", "replan_every": 2}),
}
#: Controllers that run on a library of an extra (pip install codesign[learn]): skipped without it.
NEEDS = {"student": "torch"}


def small(name: str) -> Controller:
    kind, settings = SMALL.get(name, (name, {}))
    if kind in NEEDS:
        pytest.importorskip(NEEDS[kind])
    return make_controller(kind, settings)


def controllers():
    """Every registered controller, and the variants of SMALL that are not one."""
    return pytest.mark.parametrize("name", (*controller_types(), *(k for k in SMALL if k not in controller_types())))


def test_the_built_ins_are_registered_first():
    assert controller_types()[:len(BUILTIN)] == BUILTIN


@controllers()
def test_settings_have_defaults_and_refuse_unknown_keys(name):
    name = SMALL.get(name, (name,))[0]
    cls = get_controller(name)
    assert isinstance(cls.default_config(), cls.Settings)
    assert dataclasses.is_dataclass(cls.Settings)
    field = dataclasses.fields(cls.Settings)[0].name if dataclasses.fields(cls.Settings) else "x"
    with pytest.raises(UserError, match=rf"controller '{name}': unknown setting '{field}z' \(did you mean '{field}'\?\)"
                       if dataclasses.fields(cls.Settings) else rf"controller '{name}': unknown setting 'xz'"):
        make_controller(name, {f"{field}z": 1})


@controllers()
def test_the_budget_is_counted_and_reported(name):
    controller = small(name)
    learned = controller.learn(MORPH, TASK, seed=3)
    assert isinstance(learned, Learned) and isinstance(learned.agent, Agent)
    if name == "cmaes":
        # Every physics step of training and validation, within the budget.
        assert 0 < learned.sim_steps <= 4_000 + 2 * 50 * 8 * 2  # + the start's and the last check's val episodes
    elif not controller.learned:
        assert learned.sim_steps == 0  # nothing learned per body, nothing spent learning
    else:
        assert learned.sim_steps > 0
    res = evaluate_agent(learned.agent, MORPH, TASK, episodes=2, seed=5)
    episode_steps = 2 * CONTROL_STEPS * 8  # episodes x control steps x substeps
    assert res.sim_steps == episode_steps + res.planning_sim_steps
    if controller.name in ("planner", "planner-full"):
        s = controller.settings
        plans = 2 * -(-CONTROL_STEPS // s.replan_every)  # episodes x replans (no episode diverged)
        assert not res.diverged.any()
        # With estimation, each control step after the first also predicts its hypotheses one period.
        sensed = learned.agent.estimation_sim_steps
        assert (sensed > 0) == bool(s.estimate)
        # The session is over: its planner (every episode's models and data) is gone, its record is not.
        assert learned.agent.planner is None
        assert ("estimates" in learned.agent.describe()) == bool(s.estimate)
        assert 0 <= sensed <= 2 * (CONTROL_STEPS - 1) * (2 + 2 * 8) * 8
        assert res.planning_sim_steps == plans * s.physics_steps_per_plan(0.04, 0.005) + sensed
    else:
        assert res.planning_sim_steps == 0


@controllers()
def test_the_artefact_reloads_to_identical_actions(name, tmp_path):
    controller = small(name)
    agent = controller.learn(MORPH, TASK, seed=3).agent
    path = agent.save(tmp_path / ("agent.npz" if isinstance(agent, (PolicyAgent, StudentAgent)) else "agent.json"))
    again = controller.load(path)
    a = evaluate_agent(agent, MORPH, TASK, episodes=2, seed=7)
    b = evaluate_agent(again, MORPH, TASK, episodes=2, seed=7)
    np.testing.assert_array_equal(a.tracking_error_mps, b.tracking_error_mps)
    np.testing.assert_array_equal(a.displacement_m, b.displacement_m)


@controllers()
def test_a_seed_fixes_the_result(name):
    runs = [evaluate_agent(small(name).learn(MORPH, TASK, seed=11).agent, MORPH, TASK, episodes=2, seed=2)
            for _ in range(2)]
    np.testing.assert_array_equal(runs[0].tracking_error_mps, runs[1].tracking_error_mps)


def test_a_misspelt_controller_gets_a_close_match_and_the_list():
    with pytest.raises(UserError, match=r"controller 'planer' not found; available: cmaes, prior, rule, planner, "
                                        r"planner-full.* \(did you mean 'planner'\?\)"):
        get_controller("planer")


def test_a_controller_from_outside_the_package_registers_like_the_built_ins():
    @dataclasses.dataclass(frozen=True)
    class Zero(ControllerSettings):
        gain: float = 0.0

    class ZeroAgent(Agent):
        def act(self, session):
            return np.zeros((session.size, session.n))

        def save(self, path):
            return path

    class ZeroController(Controller):
        name = "test-zero"
        Settings = Zero

        def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None):
            return Learned(ZeroAgent())

        def load(self, path):
            return ZeroAgent()

    with CONTROLLERS.scope():
        register_controller(ZeroController, origin="tests")
        res = evaluate_agent(make_controller("test-zero").learn(MORPH, TASK, seed=0).agent, MORPH, TASK, episodes=1,
                             seed=0)
        assert res.planning_sim_steps == 0 and res.sim_steps == CONTROL_STEPS * 8
        with pytest.raises(UserError, match="already registered"):
            register_controller(type("ZeroController", (ZeroController,), {}))
    assert "test-zero" not in controller_types()


def test_planner_full_is_the_audit_planner():
    # The yardstick's defaults are the audit's (64 plans over 1.2 s, 6 knots, every step, the
    # episode's own model, seed 0), so calibration compares against the stored audit rows.
    from codesign.control.controllers import PlannerSettings

    s = get_controller("planner-full").default_config()
    assert (s.samples, s.horizon_s, s.knots, s.noise, s.replan_every, s.rounds, s.model, s.candidates, s.timestep_s,
            s.episodes, s.seed) == (64, 1.2, 6, 0.5, 1, 1, "episode", (), None, 4, 0)
    # One settings class serves both planners; planner-full is a set of defaults, which unset keys take.
    assert type(s) is type(get_controller("planner").default_config()) is PlannerSettings
    assert make_controller("planner-full", {"samples": 8}).settings == s.__class__(**{**vars(s), "samples": 8})
    with pytest.raises(UserError, match="planner-full plans on the episode's model"):
        make_controller("planner-full", {"model": "nominal"})


def test_the_planner_beats_the_prior_on_a_body_the_prior_fails_on():
    # The packaged prior barely rolls the 8-leg cube; planning from the true state moves it.
    cube = parse("cube")
    task = default_config("flat").replace(duration_s=3.0, metric_start_s=1.0)
    prior = evaluate_agent(make_controller("prior").learn(cube, task, seed=0).agent, cube, task, episodes=2, seed=1)
    planner = make_controller("planner", {"samples": 8, "horizon_s": 0.6, "replan_every": 2})
    res = evaluate_agent(planner.learn(cube, task, seed=0).agent, cube, task, episodes=2, seed=1)
    assert np.mean(prior.tracking_error_mps) > 0.7
    assert np.mean(res.tracking_error_mps) < np.mean(prior.tracking_error_mps) - 0.05


def test_an_agent_sees_observations_and_the_true_state_only_where_it_declares_it():
    from codesign.control.base import Agent, evaluate_agent

    seen = {}

    class Peek(Agent):
        backend = "loop"

        def act(self, session):
            seen[type(self).true_state] = session
            obs = session.observe()
            assert obs.leg_pos.shape == (session.size, session.n) and len(session.alive) == session.size
            return session.targets_to_actions(np.zeros((session.size, session.n)))

        def save(self, path):
            return path

    class PeekTrue(Peek):
        true_state = True

    task = default_config("flat").replace(duration_s=0.2, metric_start_s=0.1)
    for agent in (Peek(), PeekTrue()):
        evaluate_agent(agent, parse("octahedron"), task, episodes=1, seed=0, nthread=1)
    with pytest.raises(AttributeError, match="true_state = True"):
        seen[False].mujoco_state(0)
    for hidden in ("backend", "a_filt", "alpha", "offsets", "step"):
        with pytest.raises(AttributeError, match="an agent sees no session"):
            getattr(seen[True], hidden)
    assert seen[True].mujoco_state(0).ndim == 1 and seen[True].filtered_action(0).shape == (6,)
    seen[False].commands[:] = 99.0  # a copy: the session's commands stay as drawn
    assert (seen[False].commands != 99.0).all()
