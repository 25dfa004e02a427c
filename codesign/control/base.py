"""Controllers are plug-ins: one interface, one registry, many controllers.

In the style of Optuna's ``BaseSampler`` (a small base class with lifecycle hooks) and
Stable-Baselines3's ``BaseAlgorithm`` (``learn`` within a budget, an artefact saved and loaded by
the algorithm that owns it), and of MuJoCo MPC's planners (one interface, many planners):

- A :class:`Controller` *type* is registered by name (:func:`register_controller`) with its
  settings, a frozen dataclass whose defaults are :meth:`Controller.default_config` (a study
  spec names what it changes). :meth:`Controller.learn` gets a body, a task, the seed of the
  task's episode streams (``train`` for learning, ``val`` for choices) and a budget of simulated
  steps, and returns a :class:`Learned`: an :class:`Agent` and what learning cost.
- An :class:`Agent` acts in a :class:`~codesign.sim.runner.Session` (:meth:`Agent.begin`, then
  :meth:`Agent.act` once per control step), counts every physics step it simulates itself
  (planning rollouts), and saves and loads its own artefact (:meth:`Agent.save`,
  :meth:`Controller.load`).
- :meth:`Controller.resources` declares the CPUs and GPUs one body's run needs; the Ray executor
  asks for them.

:func:`evaluate_agent` runs an agent on held-out episodes and counts its planning steps in the
results' ``sim_steps``. Plug-ins from outside the package register through the same functions
(:mod:`codesign.plugins`). This module only registers: lookups (:func:`~codesign.control.registry.get_controller`,
``make_controller``, ``controller_types``) live in :mod:`codesign.control.registry`, which imports the
built-in controllers first, so that this module never imports the controllers that import it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np

from codesign.errors import UserError, did_you_mean
from codesign.registry import Registry, calling_module
from codesign import __version__
from codesign.fileio import atomic_write_bytes
from codesign.sim.tasks import EVAL_DRAWS, body_stream, default_config, sample_episodes

__all__ = ["Controller", "ControllerSettings", "Agent", "Learned", "Resources", "CONTROLLERS", "DEFAULT_EVAL_EPISODES",
           "register_controller", "evaluate_agent", "read_settings", "write_settings"]


#: Held-out episodes a body is scored on where neither the study nor the controller says.
DEFAULT_EVAL_EPISODES = 32


class ControllerSettings:
    """Base of every controller's settings dataclass: study specs validate them strictly (no type
    coercion, no unknown keys), as they validate every other section."""

    __pydantic_config__ = {"extra": "forbid", "strict": True}


@dataclass(frozen=True)
class Resources:
    """What one body's run of a controller needs from a worker."""

    cpus: float = 1.0
    gpus: float = 0.0

    def __post_init__(self) -> None:
        for key in ("cpus", "gpus"):
            v = getattr(self, key)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise UserError(f"controller resources: {key} must be a finite number >= 0, got {v!r}")


class Agent(ABC):
    """What a controller made for one body and one task: it acts in a session, of which it is
    handed a :class:`~codesign.sim.runner.AgentView` (observations and ``targets_to_actions``).

    Attributes:
      backend: the session backend it needs (``"loop"`` where it reads each episode's MuJoCo state).
      true_state: whether it sees the true state too (a copy of each episode's MuJoCo state, its model).
      sim_steps: physics steps it has simulated itself (planning rollouts), all sessions together.
    """

    backend: ClassVar[str] = "batch"
    true_state: ClassVar[bool] = False
    sim_steps: int = 0

    def begin(self, session, runner) -> None:
        """Called when a session starts (reset any per-episode state here)."""

    def end(self) -> None:
        """Called when the session :meth:`begin` started is over: release what only it needed (an
        agent kept for more sessions, as a robot evaluation keeps one per unit, must not hold every
        episode's models until the next one). What :meth:`describe` reports of it stays."""

    @abstractmethod
    def act(self, session) -> np.ndarray:
        """(B, n) actions in [-1, 1] for the session's current control step."""

    @abstractmethod
    def save(self, path: str | Path) -> Path:
        """Write the artefact (atomically) so that :meth:`Controller.load` gives an agent acting the same."""

    def describe(self) -> dict[str, Any]:
        """What a results row records about this agent (JSON-ready)."""
        return {}


@dataclass
class Learned:
    """What :meth:`Controller.learn` returns.

    Attributes:
      agent: the agent for this body and task.
      sim_steps: physics steps spent learning (training and validation rollouts).
      core_seconds: CPU time spent learning (this process, all threads).
      record: the controller's own record of the run (JSON-ready; e.g. CMA-ES's generations).
      curve: learning curve rows (``learning_curves.parquet``), if any.
    """

    agent: Agent
    sim_steps: int = 0
    core_seconds: float = 0.0
    record: dict[str, Any] = field(default_factory=dict)
    curve: list[dict[str, Any]] = field(default_factory=list)


class Controller(ABC):
    """A registered way of controlling a body (module docs).

    Subclasses set ``name``, ``Settings`` (a frozen dataclass deriving from
    :class:`ControllerSettings`, every field with a default) and implement :meth:`learn` and
    :meth:`load`. ``learned`` says whether its artefact holds something learned per body (a
    study keeps those under ``policies/``).
    """

    name: ClassVar[str]
    Settings: ClassVar[type]
    learned: ClassVar[bool] = False
    description: ClassVar[str] = ""
    #: Settings added after rows recorded their settings, each with the value those rows ran with
    #: (:meth:`recorded_settings_from` fills it in where a record lacks it, whatever the default is now).
    LATER_SETTINGS: ClassVar[dict[str, Any]] = {}

    def __init__(self, settings: Any = None, **overrides: Any) -> None:
        if settings is None:
            settings = self.default_config()
        elif isinstance(settings, dict):
            settings = self.settings_from(settings)
        if not isinstance(settings, self.Settings):
            raise UserError(f"controller {self.name!r} takes {self.Settings.__name__} settings, got "
                            f"{type(settings).__name__}")
        if overrides:
            settings = self.settings_from({**self.settings_dict(settings), **overrides})
        self.settings = settings

    @classmethod
    def default_config(cls) -> Any:
        """The settings every unset key takes."""
        return cls.Settings()

    @classmethod
    def settings_from(cls, data: dict[str, Any]) -> Any:
        """Settings from plain data (unknown keys refused with a close match; unset keys: the defaults)."""
        names = [f.name for f in dataclasses.fields(cls.Settings)]
        for key in data:
            if key not in names:
                raise UserError(f"controller {cls.name!r}: unknown setting {key!r}{did_you_mean(str(key), names)}; "
                                f"settings are {', '.join(names)}")
        hints = {f.name: f.type for f in dataclasses.fields(cls.Settings)}
        fixed = {k: tuple(v) if isinstance(v, list) and "tuple" in str(hints[k]) else v for k, v in data.items()}
        return dataclasses.replace(cls.default_config(), **fixed)  # unset keys: this controller's defaults

    @classmethod
    def recorded_settings_from(cls, data: dict[str, Any]) -> Any:
        """The settings a row or an artefact recorded: as :meth:`settings_from`, except that a key of
        :attr:`LATER_SETTINGS` the record lacks takes the value it ran with before the key existed
        (not today's default)."""
        return cls.settings_from({**cls.LATER_SETTINGS, **data})

    @staticmethod
    def settings_dict(settings: Any) -> dict[str, Any]:
        """Settings as plain JSON-ready data."""
        return json.loads(json.dumps(dataclasses.asdict(settings)))

    def resources(self) -> Resources:
        """CPUs and GPUs one body's run needs (default: one CPU)."""
        return Resources()

    def default_episodes(self) -> int | None:
        """Held-out episodes to score a body on where the study spec sets no ``evaluation.episodes``
        (None: no default of its own, :data:`DEFAULT_EVAL_EPISODES`)."""
        return None

    def eval_episodes(self, requested: int | None) -> int:
        """Held-out episodes to score a body on: ``requested`` (a spec's ``evaluation.episodes``) when
        given, else :meth:`default_episodes`, else :data:`DEFAULT_EVAL_EPISODES`."""
        if requested is not None:
            return int(requested)
        own = self.default_episodes()
        return int(own) if own is not None else DEFAULT_EVAL_EPISODES

    def recorded_settings(self) -> dict[str, Any]:
        """The settings as run, as a result row records them (JSON-ready; default: the settings)."""
        return self.settings_dict(self.settings)

    @abstractmethod
    def learn(self, morphology, task, *, seed: int, sim_steps: int | None = None, nthread: int | None = None,
              progress: Callable[[str], None] | None = None) -> Learned:
        """An agent for ``morphology`` on ``task`` (a TaskConfig), learnt from the ``train`` and ``val``
        streams of ``seed`` within ``sim_steps`` physics steps (None: the settings' own budget)."""

    @abstractmethod
    def load(self, path: str | Path) -> Agent:
        """The agent an earlier :meth:`Agent.save` wrote."""

    @classmethod
    def agent_from_result(cls, result: dict[str, Any], meta: dict[str, Any]) -> Agent:
        """The learned agent a study worker handed back in a result row (``learned`` controllers
        put what it needs there), so that the driver can have it saved; ``meta`` goes in its artefact."""
        raise UserError(f"controller {cls.name!r} hands back no learned artefact")


#: The controller registry: ``type:`` name -> :class:`Controller` subclass (:func:`register_controller`
#: adds one). Read it through :mod:`codesign.control.registry`, which registers the built-ins first.
CONTROLLERS: Registry[type[Controller]] = Registry(
    "controller", describe=lambda cls: {"description": cls.description, "learned": cls.learned})


def register_controller(cls: type[Controller], *, replace: bool = False, origin: str | None = None) -> type[Controller]:
    """Add a :class:`Controller` subclass under its ``name`` (usable as a class decorator).

    ``replace=True`` redefines a name registered from the same plug-in or module
    (:mod:`codesign.registry`); a built-in's or another plug-in's name is refused."""
    if not (isinstance(cls, type) and issubclass(cls, Controller)) or not isinstance(getattr(cls, "name", None), str) \
            or not cls.name:
        raise UserError(f"register_controller needs a Controller subclass with a name, got {cls!r}")
    settings = getattr(cls, "Settings", None)
    if not (isinstance(settings, type) and dataclasses.is_dataclass(settings)):
        raise UserError(f"controller {cls.name!r}: Settings must be a dataclass, got {settings!r}")
    return CONTROLLERS.register(cls.name, cls, origin=origin, replace=replace, caller=calling_module())


def evaluate_agent(agent: Agent, morphology, task, *, episodes: int, seed: int, split: str = "eval",
                   runner=None, nthread: int | None = None, robot=None, draw: str = "shared"):
    """Run ``agent`` on episodes ``0..episodes-1`` of the ``split`` stream of ``seed``: the stream
    every body shares (``draw="shared"``) or the body's own (``"per_body"``,
    :func:`~codesign.sim.tasks.body_stream`).

    Returns :class:`~codesign.sim.runner.EpisodeResults` whose ``sim_steps`` counts every physics
    step: the episodes' own and the agent's planning rollouts (``planning_sim_steps``).
    """
    from codesign.sim.runner import EpisodeRunner

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    if draw not in EVAL_DRAWS:
        raise UserError(f"draw must be one of {', '.join(EVAL_DRAWS)}, got {draw!r}")
    task_cfg = default_config(task) if isinstance(task, str) else task
    if runner is None or runner.backend != agent.backend:
        runner = EpisodeRunner(morphology, robot, nthread=nthread, backend=agent.backend)
    body = body_stream(morphology) if draw == "per_body" else ()
    batch = sample_episodes(task_cfg, morphology.n_legs, seed, range(episodes), split, body)
    before = agent.sim_steps
    session = runner.start(batch, reward=True)
    view = session.view(agent.true_state)
    agent.begin(view, runner)
    while not session.done:
        session.step(agent.act(view))
    results = session.results()
    agent.end()
    results.planning_sim_steps = int(agent.sim_steps - before)
    results.sim_steps += results.planning_sim_steps
    return results


def write_settings(path: str | Path, controller: str, settings: Any, extra: dict[str, Any] | None = None) -> Path:
    """An agent artefact that is only settings: ``{"controller", "settings", ...}`` as JSON, atomically."""

    path = Path(path)
    if path.suffix != ".json":
        raise UserError(f"{path}: a {controller} artefact is a .json file")
    data = {"controller": controller, "settings": Controller.settings_dict(settings), "package_version": __version__,
            **(extra or {})}
    return atomic_write_bytes(path, (json.dumps(data, indent=2, sort_keys=True) + "\n").encode())


def read_settings(path: str | Path, controller: type[Controller]) -> tuple[Any, dict[str, Any]]:
    """(settings, the whole record) of an artefact :func:`write_settings` wrote for ``controller``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such {controller.name} artefact") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: a {controller.name} artefact (JSON), got {exc}") from None
    if not isinstance(data, dict) or data.get("controller") != controller.name:
        got = data.get("controller") if isinstance(data, dict) else type(data).__name__
        raise UserError(f"{path}: an artefact of controller {controller.name!r}, got {got!r}")
    return controller.recorded_settings_from(data.get("settings") or {}), data

