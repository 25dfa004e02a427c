"""The built-in controllers (:mod:`codesign.control.base`), registered on import.

- ``cmaes``: per-body CMA-ES training of the shared-leg policy from the packaged prior, the
  study protocol of :mod:`codesign.control.training` (its settings, :class:`CMAESSettings`, are
  what a study sets of :class:`TrainConfig`; a spec's ``training:`` section is this entry).
- ``prior``: the packaged prior, zero shot (no simulation spent learning).
- ``rule``: the hand-written rolling rule (:func:`~codesign.control.training.rule_params`).
- ``planner``: predictive sampling at study scale (:mod:`codesign.control.planner`) on the
  nominal model, with the prior's and the rule's own plans among its candidates.
- ``planner-full``: the audit's yardstick, planning on each episode's own model.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np

from codesign.control.base import (
    Agent, Controller, ControllerSettings, Learned, read_settings, register_controller, write_settings,
)
from codesign.control.estimation import PlanningRanges
from codesign.control.planner import Planner, PlannerSettings
from codesign.control.policy import OBSERVATIONS, FeatureMap, SharedLegPolicy
from codesign.control.training import ADAPT, FITNESS, TRAIN_COMMANDS, TrainConfig, rule_params
from codesign.config import Check, check_seed
from codesign.errors import UserError
from codesign.control.prior import load_prior_policy
from codesign.sim.tasks import default_config as task_config

__all__ = ["LEGACY_CONTROLLER", "PolicyAgent", "PlannerAgent", "PlannerSettings", "FULL_PLANNER_DEFAULTS", "PriorSettings",
           "CMAESSettings", "CMAESController", "PriorController", "RuleController", "PlannerController", "FullPlannerController",
           "PassiveSettings", "PassiveController"]


class PolicyAgent(Agent):
    """A shared-leg policy: parameters, architecture and observation mode (a ``.npz`` artefact)."""

    def __init__(self, params: np.ndarray, architecture: SharedLegPolicy, observation: str = "proprio",
                 meta: dict[str, Any] | None = None) -> None:
        self.params = np.asarray(params, dtype=float)
        self.architecture = architecture
        self.observation = observation
        self.meta = dict(meta or {})
        if self.params.shape != (architecture.n_params,):
            raise UserError(f"policy parameters of shape {self.params.shape} do not fit {architecture}")
        self._features: FeatureMap | None = None

    def begin(self, session, runner) -> None:
        self._features = FeatureMap(self.observation)

    def act(self, session) -> np.ndarray:
        return self.architecture.act(self.params, self._features(session.observe()))

    def save(self, path: str | Path) -> Path:
        from codesign.control.io import save_policy

        return save_policy(path, self.params, self.architecture.hidden, {"observation": self.observation, **self.meta},
                           branch=self.architecture.branch)

    @classmethod
    def load(cls, path: str | Path) -> "PolicyAgent":
        from codesign.control.io import load_policy

        saved = load_policy(path)
        return cls(saved.params, saved.architecture, saved.observation, saved.meta)

    def describe(self) -> dict[str, Any]:
        return {"hidden": list(self.architecture.hidden), "branch": self.architecture.branch,
                "observation": self.observation}

    def payload(self) -> dict[str, Any]:
        """The policy as plain data (what a study worker hands back to the driver)."""
        return {"params": self.params.tolist(), "hidden": list(self.architecture.hidden),
                "branch": self.architecture.branch, "observation": self.observation}


def _prior_policy(observation: str = "proprio") -> tuple[SharedLegPolicy, np.ndarray]:

    saved = load_prior_policy(observation)
    if saved is None:
        raise UserError(f"this installation ships no {observation} prior (run codesign train-prior)")
    return saved.architecture, saved.params


#: The one home of the training defaults: :class:`CMAESSettings` reads them from ``TrainConfig``.
_TRAIN = TrainConfig()


def _at_least(low: float):
    return lambda v: None if v >= low else f"an integer >= {low:g}"


def _positive(v: float) -> str | None:
    return None if v > 0 else "a number > 0"


def _fitness(what: str):
    return lambda v: None if v in FITNESS else f"{what}, one of {', '.join(FITNESS)}"


@dataclass(frozen=True)
class CMAESSettings(ControllerSettings):
    """What a study sets of :class:`TrainConfig` (a spec's ``training:`` section, or the keys of a
    ``{type: cmaes}`` entry), the same for every body of the study; the defaults are ``TrainConfig``'s.

    ``sim_steps`` is the budget in physics steps (5 ms), so every body gets the same compute;
    ``max_wall_s`` is only a safety cap, and a trial that hits it is marked. ``seed`` null: one
    training seed per trial, derived from the study's.
    """

    sim_steps: Annotated[int, Check(_at_least(1))] = _TRAIN.sim_steps
    max_wall_s: Annotated[float, Check(_positive)] = _TRAIN.max_wall_s
    population: Annotated[int, Check(_at_least(4))] = _TRAIN.population
    episodes: Annotated[int, Check(_at_least(1))] = _TRAIN.episodes
    episode_s: Annotated[float, Check(lambda v: None if v > 1 else "a number of seconds > 1")] = _TRAIN.episode_s
    train_commands: Literal[TRAIN_COMMANDS] = _TRAIN.train_commands
    sigma0: Annotated[float, Check(_positive)] = _TRAIN.sigma0
    adapt: Literal[ADAPT] = _TRAIN.adapt
    branch: Annotated[int, Check(_at_least(0))] = _TRAIN.branch
    observation: Literal[OBSERVATIONS] = _TRAIN.observation
    fitness: Annotated[str | None, Check(_fitness("a fitness"))] = _TRAIN.fitness
    val_episodes: Annotated[int, Check(_at_least(0))] = _TRAIN.val_episodes
    val_every: Annotated[int, Check(_at_least(1))] = _TRAIN.val_every
    val_metric: Annotated[str | None, Check(_fitness("a validation metric"))] = _TRAIN.val_metric
    confirm_episodes: Annotated[int, Check(_at_least(0))] = _TRAIN.confirm_episodes
    warm_start: bool = _TRAIN.warm_start
    seed: Annotated[int | None, Check(check_seed)] = None

    def spec_problem(self, where: str) -> tuple[str, str, Any] | None:
        """(key, expected, got) of a combination a study spec must not hold (checked when it loads)."""
        if self.branch and self.adapt != "full":
            return "adapt", f"full ({where}.branch is {self.branch}: the gains searches adapt a linear policy)", self.adapt
        return None

    def train_config(self, seed: int, nthread: int | None = None) -> TrainConfig:
        """The ``TrainConfig`` of one body's run (its train seed given)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "seed"}
        return TrainConfig(**values, seed=int(seed), nthread=nthread)


#: The controller a spec's ``training:`` section configures, and the one that ran rows which name
#: none (results written before controllers were plug-ins): its one home.
LEGACY_CONTROLLER = "cmaes"


@register_controller
class CMAESController(Controller):
    """Per-body CMA-ES from the packaged prior within ``sim_steps`` (the study protocol)."""

    name = LEGACY_CONTROLLER
    Settings = CMAESSettings
    learned = True
    description = "per-body CMA-ES training of the shared-leg policy (the study protocol)"

    def recorded_settings(self) -> dict[str, Any]:
        # The TrainConfig a body runs with (its seed aside), as the study's rows have recorded it.
        return self.settings_dict(self.settings.train_config(0))

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None, runner=None) -> Learned:
        from codesign.control.training import train

        cfg = self.settings.train_config(int(seed), None if nthread is None else int(nthread))
        if sim_steps is not None:
            cfg = cfg.replace(sim_steps=int(sim_steps), generations=None)
        c0 = time.process_time()
        result = train(morphology, task, cfg, runner=runner, progress=progress)
        agent = PolicyAgent(result.params, cfg.architecture, cfg.observation)
        return Learned(agent, int(result.sim_steps), time.process_time() - c0, result.record(), list(result.curve))

    def load(self, path) -> PolicyAgent:
        return PolicyAgent.load(path)

    @classmethod
    def agent_from_result(cls, result, meta) -> PolicyAgent:
        pol = result["policy"]
        arch = SharedLegPolicy(tuple(pol["hidden"]), int(pol.get("branch", 0)))
        return PolicyAgent(np.asarray(pol["params"], dtype=float), arch, pol["observation"], meta)


@dataclass(frozen=True)
class PriorSettings(ControllerSettings):
    """Which packaged prior: the observation mode it was trained on."""

    observation: str = "proprio"

    def __post_init__(self) -> None:
        if self.observation not in OBSERVATIONS:
            raise UserError(f"prior observation must be one of {', '.join(OBSERVATIONS)}, got {self.observation!r}")


@register_controller
class PriorController(Controller):
    """The packaged prior, zero shot."""

    name = "prior"
    Settings = PriorSettings
    description = "the packaged prior, zero shot"

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None) -> Learned:
        arch, params = _prior_policy(self.settings.observation)
        return Learned(PolicyAgent(params, arch, self.settings.observation, {"controller": self.name}))

    def load(self, path) -> PolicyAgent:
        return PolicyAgent.load(path)


@dataclass(frozen=True)
class RuleSettings(ControllerSettings):
    """The rolling rule has no settings."""


@register_controller
class RuleController(Controller):
    """The hand-written rolling rule: push with the legs that point down and back."""

    name = "rule"
    Settings = RuleSettings
    description = "the hand-written rolling rule"

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None) -> Learned:
        return Learned(PolicyAgent(rule_params(), SharedLegPolicy(()), "proprio", {"controller": self.name}))

    def load(self, path) -> PolicyAgent:
        return PolicyAgent.load(path)


#: ``planner-full``'s defaults, the audit's yardstick: 64 plans over 1.2 s every control step, on
#: the episode's own model at the robot's step, no policy candidates, seed 0, scored on the audit's
#: 4 episodes.
FULL_PLANNER_DEFAULTS: dict[str, Any] = {
    "samples": 64, "horizon_s": 1.2, "knots": 6, "noise": 0.5, "replan_every": 1, "rounds": 1, "shrink": 0.5,
    "model": "episode", "candidates": (), "timestep_s": None, "ensemble": 1, "identify": 0, "estimate": (),
    "legs_fit_ratio": 0.0, "legs_threshold": 100.0, "probe_m": 0.0, "probe_side": "plan", "episodes": 4, "seed": 0}


class PlannerAgent(Agent):
    """Predictive sampling on each session it acts in; its artefact is its settings (JSON)."""

    backend = "loop"
    true_state = True  # it plans from each episode's MuJoCo state

    def __init__(self, controller: str, settings: PlannerSettings, seed: int, nthread: int | None = None,
                 ranges=None) -> None:
        self.controller, self.settings, self.seed, self.nthread = controller, settings, int(seed), nthread
        # What the estimator's banks span: the ranges of the task it learnt on (None: each session's task).
        self.ranges = ranges
        self.planner: Planner | None = None  # the running session's (None once it ended)
        self._steps_before = 0  # physics steps of earlier sessions' planners
        self._estimation_before = 0  # ... of which their estimators'
        self._picks: dict[str, int] = {}
        self._estimates: dict | None = None  # the last ended session's, episode by episode

    @property
    def sim_steps(self) -> int:
        return self._steps_before + (self.planner.sim_steps if self.planner is not None else 0)

    @property
    def estimation_sim_steps(self) -> int:
        """Physics steps its estimators predicted with, all sessions together (part of :attr:`sim_steps`)."""
        est = self.planner.estimator if self.planner is not None else None
        return self._estimation_before + (est.sim_steps if est is not None else 0)

    @property
    def picks(self) -> dict[str, int]:
        """How many plans came from sampling and from each policy candidate, all sessions together."""
        out = dict(self._picks)
        for k, v in (self.planner.picks if self.planner is not None else {}).items():
            out[k] = out.get(k, 0) + v
        return out

    def _policies(self) -> dict:
        out = {}
        for name in self.settings.candidates:
            if name == "prior":
                arch, params = _prior_policy("proprio")
                out[name] = (arch, params, "proprio")
            else:
                out[name] = (SharedLegPolicy(()), rule_params(), "proprio")
        return out

    def begin(self, session, runner) -> None:
        self.end()  # a session its caller never ended: its planner goes before the next one is built
        self.planner = Planner(session, runner, self.settings, self._policies(), seed=self.seed, nthread=self.nthread,
                               ranges=self.ranges)

    def end(self) -> None:
        if self.planner is None:
            return
        est = self.planner.estimator
        self._estimates = est.record() if est is not None else None
        self._picks, self._steps_before = self.picks, self.sim_steps
        self._estimation_before = self.estimation_sim_steps
        # The planner holds the session (every episode's model and data) and its own models and data
        # for each of them: tens of MiB an episode.
        self.planner = None

    def act(self, session) -> np.ndarray:
        return self.planner.act()

    def save(self, path) -> Path:
        return write_settings(path, self.controller, self.settings,
                              {"seed": self.seed, "ranges": None if self.ranges is None else self.ranges.to_dict()})

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"seed": self.seed, "plans_from": self.picks}
        est = self.planner.estimator if self.planner is not None else None
        estimates = est.record() if est is not None else self._estimates
        if estimates is not None:
            out["estimates"] = estimates  # of its last session, episode by episode
        return out


@register_controller
class PlannerController(Controller):
    """Predictive sampling on the nominal model with what it senses (failed legs, friction), cheap
    enough to score every body of a study; ``estimate: []`` is the nominal planner."""

    name = "planner"
    Settings = PlannerSettings
    description = ("predictive sampling on the nominal model with the legs and friction it senses (the prior's and "
                   "the rule's plans among its candidates)")
    # How planner rows recorded before each key existed ran: on the nominal model before estimation,
    # without the relative fit or the start probe before those, and probed on the plan's side before
    # the probe had a side to choose, and flagging past 100 before the threshold was a setting.
    LATER_SETTINGS = {"estimate": (), "legs_fit_ratio": 0.0, "legs_threshold": 100.0, "probe_m": 0.0,
                      "probe_side": "plan"}

    def default_episodes(self) -> int | None:
        return self.settings.episodes

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None) -> Learned:
        task_cfg = task_config(task) if isinstance(task, str) else task
        return Learned(PlannerAgent(self.name, self.settings, seed, nthread, ranges=PlanningRanges.of(task_cfg)))

    def load(self, path) -> PlannerAgent:
        settings, data = read_settings(path, type(self))
        ranges = data.get("ranges")  # an artefact saved before ranges were kept: each session's task's
        return PlannerAgent(self.name, settings, int(data.get("seed", 0)),
                            ranges=None if ranges is None else PlanningRanges.from_dict(ranges))


@register_controller
class FullPlannerController(PlannerController):
    """The audit's yardstick: it plans on each episode's own model (its physics and failed legs)."""

    name = "planner-full"
    Settings = PlannerSettings
    description = "predictive sampling on each episode's own model (the audit's yardstick; slow)"

    @classmethod
    def default_config(cls) -> PlannerSettings:
        # The planner's settings class; only the defaults are the yardstick's.
        return PlannerSettings(**FULL_PLANNER_DEFAULTS)

    def __init__(self, settings: Any = None, **overrides: Any) -> None:
        super().__init__(settings, **overrides)
        if self.settings.model != "episode":
            raise UserError(f"planner-full plans on the episode's model (model: episode), got {self.settings.model!r}; "
                            "use the planner controller for another model")



@dataclass(frozen=True)
class PassiveSettings(ControllerSettings):
    """The passive robot has no settings."""


@register_controller
class PassiveController(Controller):
    """Every leg held at home: the passive robot, the baseline the paper compares recovery against."""

    name = "passive"
    Settings = PassiveSettings
    description = "every leg held at home (the passive robot)"

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None) -> Learned:
        architecture = SharedLegPolicy(())
        return Learned(PolicyAgent(np.zeros(architecture.n_params), architecture, "proprio",
                                   {"controller": self.name}))

    def load(self, path) -> PolicyAgent:
        return PolicyAgent.load(path)
