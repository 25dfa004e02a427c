"""The paper's tasks as configurable episode definitions (no MuJoCo import here).

Each task has a frozen :class:`TaskConfig` from :func:`default_config` with the paper's
defaults ("Policy training, tasks and evaluations"); :meth:`TaskConfig.replace` overrides
fields with validation. :func:`sample_episodes` turns a config, a seed and episode indices into
an :class:`EpisodeBatch`: episode ``i`` of ``(seed, split)`` is drawn from its own
``SeedSequence([task code, split code, seed, i])`` stream, so the same seed gives the same
episodes whatever the batch size. The three streams (``split``) never share an episode: ``train``
for optimisation, ``val`` (drawn like ``eval``) for every choice made during or about training,
``eval`` for reported numbers only.

Tasks live in a registry (after MuJoCo Playground's ``registry.load(name, config, overrides)``):
:class:`TaskDefinition` holds a task's default config, its training fitness and validation score,
whether it is locomotion, and its seed-stream ``code``, which is explicit so that registering a
task never changes another task's episodes. :func:`register_task` adds one from outside the
package (``examples/custom_task_and_family.py``); :func:`load` builds a config by name.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from collections.abc import Mapping
from typing import Any

import numpy as np

from codesign.errors import UserError, did_you_mean
from codesign.registry import Registry, calling_module
from codesign.sim.reward import REWARD_WEIGHTS
from codesign.sim.reward import TERMS as REWARD_TERMS

__all__ = [
    "TASK_NAMES",
    "SPLITS",
    "EVAL_DRAWS",
    "body_stream",
    "TaskDefinition",
    "TASKS",
    "register_task",
    "task_definition",
    "task_names",
    "load",
    "DomainRandomization",
    "TaskConfig",
    "default_config",
    "EpisodeBatch",
    "sample_episodes",
    "episode_rng",
]

SPLITS = ("train", "val", "eval")
#: How evaluation commands are drawn (``TaskConfig.eval_command``).
EVAL_COMMANDS = ("heading", "box")
_SPLIT_CODE = {"train": 101, "eval": 202, "val": 303}
#: How a study's held-out episodes are drawn across its bodies (``evaluation.draw``): ``shared``, every
#: body of a leg count plays the same episodes (paired comparisons on flat ground); ``per_body``, each
#: body's episodes come from a stream keyed by the body too (its own failure scenarios, rotations and
#: physics draws).
EVAL_DRAWS = ("shared", "per_body")


@dataclass(frozen=True)
class DomainRandomization:
    """Per-episode randomisation ranges (paper, Table S2). ``enabled=False`` gives nominal physics."""

    # How a study spec's task_overrides are validated (pydantic reads it; plain data, so this
    # module does not import pydantic): strict types, no unknown keys.
    __pydantic_config__ = {"extra": "forbid", "strict": True}
    enabled: bool = True
    friction: tuple[float, float] = (0.1, 0.8)
    core_com_m: float = 0.05  # additive, per axis
    core_mass_kg: float = 0.5  # additive
    link_mass_scale: tuple[float, float] = (0.95, 1.05)  # masses and inertias of every body
    joint_offset_m: float = 0.01  # encoder calibration offset per leg
    joint_pos_noise_m: float = 0.005
    joint_vel_noise_mps: float = 0.2
    motor_strength: tuple[float, float] = (0.98, 1.02)
    obs_delay_s: tuple[float, float] = (0.0, 0.040)
    ang_vel_noise_rps: float = 0.2
    pd_scale: tuple[float, float] = (0.9, 1.1)

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise UserError(f"randomization.enabled must be true or false, got {self.enabled!r}")
        ranges = {"friction": 0.0, "link_mass_scale": 1e-9, "motor_strength": 1e-9, "obs_delay_s": 0.0,
                  "pd_scale": 1e-9}
        for key, floor in ranges.items():
            lo, hi = _pair(getattr(self, key), f"randomization.{key}")
            if not (math.isfinite(lo) and math.isfinite(hi) and floor <= lo <= hi):
                raise UserError(f"randomization.{key} must be a range [lo, hi] with {floor:g} <= lo <= hi, "
                                f"got {getattr(self, key)!r}")
        for key in ("core_com_m", "core_mass_kg", "joint_offset_m", "joint_pos_noise_m", "joint_vel_noise_mps",
                    "ang_vel_noise_rps"):
            if not (_number(getattr(self, key), f"randomization.{key}") >= 0) or not math.isfinite(getattr(self, key)):
                raise UserError(f"randomization.{key} must be >= 0, got {getattr(self, key)!r}")


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise UserError(f"{key} must be a number, got {value!r}")
    return float(value)


def _pair(value: Any, key: str) -> tuple[float, float]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise UserError(f"{key} must be a range [lo, hi], got {value!r}")
    return _number(value[0], key), _number(value[1], key)


@dataclass(frozen=True)
class TaskConfig:
    """One task's episode definition. Times in s, speeds in m/s, masses in kg, lengths in m.

    Attributes:
      name: a registered task (:func:`task_names`).
      duration_s: episode length.
      eval_speed_mps: evaluation command speed, in a uniformly random horizontal heading
        (``eval_command: heading``), or the bound of a command uniform in ``[-v, v]^2``
        (``eval_command: box``, the paper's flat-ground evaluation).
      eval_command: ``heading`` or ``box`` (above).
      train_command_mps: training commands are uniform in ``[-v, v]^2``.
      metric_start_s: tracking error ignores the first ``metric_start_s`` (acceleration).
      metric_at_s: when set, the tracking error is the one of the control period ending at this
        time instead of the mean after ``metric_start_s`` (the paper's flat protocol: 3 s).
      success_fraction: success = displacement along the command >= this fraction of the
        commanded distance (the paper's criterion; 4 m of 8 m on terrain).
      random_orientation: start in a uniformly random orientation.
      leg_failure_prob: each leg is disabled (exerts no force) with this probability.
      legs_disabled: exactly this many legs are disabled, a uniformly random set per episode. It is
        drawn after every other draw of the episode, so the episodes of one seed differ between
        values of k only in which legs fail (a paired design for retention against k).
      payload_kg: payload mass range added to the core, uniform; ``payload_offset_m`` puts it
        at that distance from the centre in a random direction (0: centred).
      terrain_blocks, terrain_max_height_m, terrain_block_size_m, terrain_corridor_m: random
        rectangular blocks in a corridor along the command (length, half width) from 1 m ahead.
      drop_height_m, drop_lin_vel_mps, drop_ang_vel_rps, rest_speed_mps, rest_hold_s:
        stabilisation: dropped with the lowest foot this high, random velocities in +-range
        per axis, zero command; at rest once the core is slower than ``rest_speed_mps`` for
        ``rest_hold_s``.
      randomization: domain randomisation ranges.
    """

    __pydantic_config__ = {"extra": "forbid", "strict": True}  # as DomainRandomization's

    name: str
    duration_s: float = 5.0
    eval_speed_mps: float = 0.8
    eval_command: str = "heading"
    train_command_mps: float = 0.8
    metric_start_s: float = 1.0
    metric_at_s: float | None = None
    success_fraction: float = 0.5
    random_orientation: bool = True
    leg_failure_prob: float = 0.0
    legs_disabled: int = 0
    payload_kg: tuple[float, float] = (0.0, 0.0)
    payload_offset_m: float = 0.0
    terrain_blocks: int = 0
    terrain_max_height_m: float = 0.10
    terrain_block_size_m: tuple[float, float] = (0.2, 0.6)
    terrain_corridor_m: tuple[float, float] = (9.0, 1.5)
    drop_height_m: float = 0.0
    drop_lin_vel_mps: float = 0.0
    drop_ang_vel_rps: float = 0.0
    rest_speed_mps: float = 0.05
    rest_hold_s: float = 0.2
    randomization: DomainRandomization = field(default_factory=DomainRandomization)

    def __post_init__(self) -> None:
        task_definition(self.name)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            key = f"task {self.name}: {f.name}"
            if f.type in ("float", float):
                if not math.isfinite(_number(value, key)):
                    raise UserError(f"{key} is out of range: {value!r}")
            elif f.type in ("tuple[float, float]",):
                _pair(value, key)
            elif f.type in ("bool",) and not isinstance(value, bool):
                raise UserError(f"{key} must be true or false, got {value!r}")
            elif f.type in ("int",) and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
                raise UserError(f"{key} must be an integer, got {value!r}")
        if not isinstance(self.randomization, DomainRandomization):
            raise UserError(f"task {self.name}: randomization must be a mapping of ranges")
        checks = {
            "duration_s": math.isfinite(self.duration_s) and self.duration_s > 0,
            "eval_speed_mps": self.eval_speed_mps >= 0,
            "train_command_mps": self.train_command_mps >= 0,
            "metric_start_s": 0 <= self.metric_start_s < self.duration_s,
            "success_fraction": 0 < self.success_fraction <= 1,
            "leg_failure_prob": 0 <= self.leg_failure_prob < 1,
            "legs_disabled": self.legs_disabled >= 0 and not (self.legs_disabled and self.leg_failure_prob),
            "eval_command": self.eval_command in EVAL_COMMANDS,
            "metric_at_s": self.metric_at_s is None or (
                not isinstance(self.metric_at_s, bool) and isinstance(self.metric_at_s, (int, float))
                and 0 < self.metric_at_s <= self.duration_s),
            "payload_kg": 0 <= self.payload_kg[0] <= self.payload_kg[1],
            "payload_offset_m": self.payload_offset_m >= 0,
            "terrain_blocks": isinstance(self.terrain_blocks, int) and self.terrain_blocks >= 0,
            "terrain_max_height_m": self.terrain_max_height_m >= 0,
            "drop_height_m": self.drop_height_m >= 0,
        }
        for key, ok in checks.items():
            if not ok:
                raise UserError(f"task {self.name}: {key} is out of range: {getattr(self, key)!r}")

    @property
    def is_locomotion(self) -> bool:
        return task_definition(self.name).locomotion

    def replace(self, **overrides: Any) -> "TaskConfig":
        """A copy with fields changed; unknown keys raise with a close-match suggestion."""
        names = {f.name for f in dataclasses.fields(self)}
        dr_names = {f.name for f in dataclasses.fields(DomainRandomization)}
        changes: dict[str, Any] = {}
        for key, value in overrides.items():
            if key == "randomization" and isinstance(value, dict):
                bad = set(value) - dr_names
                if bad:
                    k = sorted(bad)[0]
                    raise UserError(f"task {self.name}: unknown key randomization.{k}{_suggest(k, dr_names)}")
                value = dataclasses.replace(self.randomization, **{k: _coerce(v) for k, v in value.items()})
            elif key not in names or key == "name":
                raise UserError(f"task {self.name}: unknown key {key!r}{_suggest(key, names - {'name'})}")
            changes[key] = _coerce(value)
        return dataclasses.replace(self, **changes)


def _coerce(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def _suggest(key: str, names) -> str:
    return did_you_mean(key, sorted(names))


@dataclass(frozen=True)
class TaskDefinition:
    """One registered task.

    Attributes:
      name: the task's name (``TaskConfig.name``, study ``tasks:`` entries, result rows).
      code: its seed-stream code (episode ``i`` of a seed comes from ``SeedSequence([code, split,
        seed, i])``): explicit and never reused, so adding a task changes no other task's episodes.
      defaults: the default :class:`TaskConfig` fields other than ``name``.
      fitness: training fitness name (``codesign.control.training.FITNESS``).
      score: validation score name (the same names), read on the ``val`` stream.
      locomotion: commanded locomotion (tracking metrics, distance success) rather than
        stabilisation (come to rest).
      reward_weights: weight of each reward term (:mod:`codesign.sim.reward`; the paper's Table
        S3 by default); a term left out counts zero.
      description: one line.
    """

    name: str
    code: int
    defaults: Mapping[str, Any]
    fitness: str = "relative_distance_error"
    score: str = "relative_distance_error"
    locomotion: bool = True
    description: str = ""
    reward_weights: Mapping[str, float] = field(default_factory=lambda: dict(REWARD_WEIGHTS))

    def default_config(self) -> TaskConfig:
        return TaskConfig(self.name, **dict(self.defaults))


#: The task registry: name -> :class:`TaskDefinition` (:func:`register_task` adds one).
TASKS: Registry[TaskDefinition] = Registry("task")


def register_task(definition: TaskDefinition, *, replace: bool = False, origin: str | None = None) -> TaskDefinition:
    """Add a task to the registry (``replace=True`` redefines one registered from the same plug-in or
    module, :mod:`codesign.registry`; its code must stay the same).

    Raises :class:`~codesign.errors.UserError` for a taken name or code, or defaults that do not
    make a valid :class:`TaskConfig`."""
    if not isinstance(definition, TaskDefinition):
        raise UserError(f"register_task needs a TaskDefinition, got {type(definition).__name__}")
    if isinstance(definition.code, bool) or not isinstance(definition.code, int) or definition.code < 1:
        raise UserError(f"task {definition.name!r}: code must be a positive integer, got {definition.code!r}")
    taken = {d.code: d.name for d in TASKS.values() if d.name != definition.name}
    if definition.code in taken:
        raise UserError(f"task {definition.name!r}: code {definition.code} is task {taken[definition.code]!r}'s")
    bad = [k for k, w in dict(definition.reward_weights).items()
           if k not in REWARD_TERMS or isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w)]
    if bad:
        raise UserError(f"task {definition.name!r}: reward_weights: finite weights of {', '.join(REWARD_TERMS)}, "
                        f"got {bad[0]!r}: {dict(definition.reward_weights)[bad[0]]!r}")
    old = TASKS.get(definition.name) if definition.name in TASKS else None

    def fits(d: TaskDefinition) -> None:
        # Run once the registry has accepted the name (so a refused impersonation is named as such),
        # and with the definition in place, since TaskConfig looks its name up.
        if old is not None and old.code != d.code:
            raise UserError(f"task {d.name!r}: code {old.code} cannot change (to {d.code}): it names the task's "
                            "episode streams")
        try:
            d.default_config()
        except (UserError, TypeError) as exc:
            raise UserError(f"task {d.name!r}: defaults do not make a TaskConfig: {exc}") from None

    return TASKS.register(definition.name, definition, origin=origin, replace=replace, check=fits,
                          caller=calling_module())


def task_definition(name: str) -> TaskDefinition:
    """The registered :class:`TaskDefinition` called ``name``."""
    return TASKS.get(name)


def task_names() -> tuple[str, ...]:
    """Every registered task, built-in ones first."""
    return TASKS.names()


def load(name: str, config: TaskConfig | None = None, overrides: Mapping[str, Any] | None = None) -> TaskConfig:
    """Task ``name``'s config: ``config`` (default: the registered defaults) with ``overrides`` applied."""
    base = config if config is not None else task_definition(name).default_config()
    if base.name != name:
        raise UserError(f"load({name!r}): the config given is task {base.name!r}'s")
    return base.replace(**overrides) if overrides else base


def default_config(name: str) -> TaskConfig:
    """The registered defaults of task ``name`` (the paper's for the built-in tasks; module docs)."""
    return task_definition(name).default_config()


for _definition in (
    TaskDefinition("flat", 1, {"duration_s": 5.0}, description="track 0.8 m/s on flat ground"),
    TaskDefinition("leg_failure", 2, {"duration_s": 10.0, "leg_failure_prob": 0.1},
                   description="flat ground, each leg disabled with probability 0.1"),
    TaskDefinition("payload", 3, {"duration_s": 10.0, "payload_kg": (0.0, 20.0)},
                   description="flat ground with 0-20 kg added to the core"),
    TaskDefinition("terrain", 4, {"duration_s": 10.0, "terrain_blocks": 30},
                   description="random blocks up to 0.10 m high along the command"),
    TaskDefinition("stabilization", 5, {"duration_s": 5.0, "drop_height_m": 0.5, "drop_lin_vel_mps": 2.0,
                                        "drop_ang_vel_rps": 2.0, "eval_speed_mps": 0.0, "train_command_mps": 0.0,
                                        "metric_start_s": 0.0},
                   fitness="return", score="stabilization_distance", locomotion=False,
                   description="dropped with random velocities; come to rest quickly"),
    # The paper's evaluation protocols beside its training tasks (codesign robot-eval sweeps them).
    TaskDefinition("flat_paper", 6, {"duration_s": 3.0, "eval_command": "box", "metric_at_s": 3.0},
                   description="the paper's flat protocol: command uniform in [-0.8, 0.8]^2 m/s, error at 3 s"),
    TaskDefinition("legs_off", 7, {"duration_s": 10.0, "legs_disabled": 2},
                   description="flat ground, exactly legs_disabled legs disabled (a random set per episode)"),
    TaskDefinition("payload_fixed", 8, {"duration_s": 10.0, "payload_kg": (20.0, 20.0)},
                   description="flat ground with a fixed payload_kg added to the core"),
):
    register_task(_definition)
del _definition
#: The built-in tasks (the paper's), as registered above; :func:`task_names` lists users' tasks too.
TASK_NAMES = task_names()


def body_stream(morphology) -> tuple[int, ...]:
    """The extra key of a body's own episode stream (``per_body`` draws): four 32-bit words of the
    SHA-256 of its fingerprint (:meth:`~codesign.morphology.Morphology.key`: its leg directions and
    force limits, whatever their order), so the same body gets the same episodes in any study or run."""
    digest = hashlib.sha256(morphology.key()).digest()
    return tuple(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))


def episode_rng(task: str, split: str, seed: int, index: int, body: tuple[int, ...] = ()) -> np.random.Generator:
    """The generator of one episode (initial conditions, then per-step noise); ``body``
    (:func:`body_stream`) keys a body's own stream, ``()`` the stream every body shares."""
    if split not in SPLITS:
        raise UserError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    code = task_definition(task).code
    return np.random.default_rng(np.random.SeedSequence([code, _SPLIT_CODE[split], int(seed), int(index), *body]))


@dataclass(frozen=True, eq=False)
class EpisodeBatch:
    """Initial conditions and per-episode parameters of B episodes of one task (n legs).

    Arrays: ``rotation`` (B, 3, 3) initial body-to-world rotation; ``lin_vel_mps``,
    ``ang_vel_rps`` (B, 3) initial world-frame velocities; ``lift_m`` (B,) height of the lowest
    foot above the ground at the start; ``command_mps`` (B, 2) world-frame velocity command;
    ``disabled`` (B, n) legs that exert no force; ``payload_kg`` (B,), ``payload_offset_m``
    (B, 3) in the body frame; ``blocks`` per episode (tuple of terrain block tuples
    ``(x, y, hx, hy, height, yaw)``, or empty); DR draws: ``friction`` (B,), ``core_mass_delta_kg``
    (B,), ``core_com_m`` (B, 3), ``link_mass_scale`` (B, n + 1) (core first), ``joint_offset_m``,
    ``motor_strength``, ``pd_scale`` (B, n), ``obs_delay_s`` (B,). ``noise_seeds`` (B,) seed
    each episode's per-step draws (filter alpha, sensor noise), so an episode repeated in a
    batch (one copy per candidate policy) sees the same noise in every copy. ``body``: the body's
    stream key (:func:`body_stream`) for ``per_body`` draws, ``()`` for the shared stream.
    """

    task: TaskConfig
    split: str
    seed: int
    indices: np.ndarray
    n_legs: int
    rotation: np.ndarray
    lin_vel_mps: np.ndarray
    ang_vel_rps: np.ndarray
    lift_m: np.ndarray
    command_mps: np.ndarray
    disabled: np.ndarray
    payload_kg: np.ndarray
    payload_offset_m: np.ndarray
    blocks: tuple
    friction: np.ndarray
    core_mass_delta_kg: np.ndarray
    core_com_m: np.ndarray
    link_mass_scale: np.ndarray
    joint_offset_m: np.ndarray
    motor_strength: np.ndarray
    pd_scale: np.ndarray
    obs_delay_s: np.ndarray
    noise_seeds: np.ndarray
    body: tuple[int, ...] = ()

    @property
    def draw(self) -> str:
        """``"per_body"`` or ``"shared"`` (:data:`EVAL_DRAWS`)."""
        return "per_body" if self.body else "shared"

    @property
    def size(self) -> int:
        return int(len(self.indices))

    def subset(self, idx) -> "EpisodeBatch":
        """Episodes ``idx`` (positions in this batch; repeats allowed)."""
        idx = np.asarray(idx, dtype=int)
        arrays = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                arrays[f.name] = v[idx]
            elif f.name == "blocks":
                arrays[f.name] = tuple(v[i] for i in idx)
            else:
                arrays[f.name] = v
        return EpisodeBatch(**arrays)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (Shoemake's quaternion method)."""
    u1, u2, u3 = rng.random(3)
    q = np.array([math.sqrt(1 - u1) * math.sin(2 * math.pi * u2), math.sqrt(1 - u1) * math.cos(2 * math.pi * u2),
                  math.sqrt(u1) * math.sin(2 * math.pi * u3), math.sqrt(u1) * math.cos(2 * math.pi * u3)])
    w, x, y, z = q[3], q[0], q[1], q[2]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    """A uniform draw in [lo, hi]; no draw at all for a fixed value (lo == hi)."""
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def sample_episodes(task: TaskConfig, n_legs: int, seed: int, indices, split: str = "eval",
                    body: tuple[int, ...] = ()) -> EpisodeBatch:
    """Draw the episodes ``indices`` (ints) of ``(task, split, seed)`` for an ``n_legs`` robot, from the
    stream every body shares or, with ``body`` (:func:`body_stream`), from that body's own."""
    idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
    if idx.ndim != 1 or len(idx) == 0:
        raise UserError("indices must be a non-empty 1-D sequence of episode numbers")
    dr = task.randomization
    cols: dict[str, list] = {k: [] for k in (
        "rotation", "lin_vel_mps", "ang_vel_rps", "lift_m", "command_mps", "disabled", "payload_kg", "payload_offset_m",
        "blocks", "friction", "core_mass_delta_kg", "core_com_m", "link_mass_scale", "joint_offset_m",
        "motor_strength", "pd_scale", "obs_delay_s", "noise_seeds")}
    for i in idx:
        rng = episode_rng(task.name, split, seed, int(i), tuple(body))
        rot = _random_rotation(rng) if task.random_orientation else np.eye(3)
        if not task.is_locomotion:
            cmd = np.zeros(2)
        elif split in ("eval", "val") and task.eval_command == "box":
            cmd = rng.uniform(-task.eval_speed_mps, task.eval_speed_mps, 2)
        elif split in ("eval", "val"):
            # Validation episodes are drawn like evaluation ones (so choices made on them
            # transfer) from their own stream (so they never are evaluation episodes).
            heading = rng.uniform(0, 2 * math.pi)
            cmd = task.eval_speed_mps * np.array([math.cos(heading), math.sin(heading)])
        else:
            cmd = rng.uniform(-task.train_command_mps, task.train_command_mps, 2)
        lin = rng.uniform(-task.drop_lin_vel_mps, task.drop_lin_vel_mps, 3) if task.drop_lin_vel_mps else np.zeros(3)
        ang = rng.uniform(-task.drop_ang_vel_rps, task.drop_ang_vel_rps, 3) if task.drop_ang_vel_rps else np.zeros(3)
        disabled = rng.random(n_legs) < task.leg_failure_prob if task.leg_failure_prob > 0 else np.zeros(n_legs, bool)
        payload = _uniform(rng, task.payload_kg) if task.payload_kg[1] > 0 else 0.0
        if task.payload_offset_m > 0 and payload > 0:
            v = rng.standard_normal(3)
            offset = task.payload_offset_m * v / np.linalg.norm(v)
        else:
            offset = np.zeros(3)
        blocks = _blocks(task, rng, cmd) if task.terrain_blocks else ()
        if dr.enabled:
            friction = rng.uniform(*dr.friction)
            mass_delta = rng.uniform(-dr.core_mass_kg, dr.core_mass_kg)
            com = rng.uniform(-dr.core_com_m, dr.core_com_m, 3)
            link_scale = rng.uniform(*dr.link_mass_scale, n_legs + 1)
            offsets = rng.uniform(-dr.joint_offset_m, dr.joint_offset_m, n_legs)
            strength = rng.uniform(*dr.motor_strength, n_legs)
            pd = rng.uniform(*dr.pd_scale, n_legs)
            delay = rng.uniform(*dr.obs_delay_s)
        else:
            friction, mass_delta, com = math.nan, 0.0, np.zeros(3)
            link_scale, offsets = np.ones(n_legs + 1), np.zeros(n_legs)
            strength, pd, delay = np.ones(n_legs), np.ones(n_legs), 0.0
        for key, value in (("rotation", rot), ("lin_vel_mps", lin), ("ang_vel_rps", ang), ("lift_m", task.drop_height_m),
                           ("command_mps", cmd), ("disabled", disabled), ("payload_kg", payload),
                           ("payload_offset_m", offset), ("blocks", blocks), ("friction", friction),
                           ("core_mass_delta_kg", mass_delta), ("core_com_m", com), ("link_mass_scale", link_scale),
                           ("joint_offset_m", offsets), ("motor_strength", strength), ("pd_scale", pd),
                           ("obs_delay_s", delay), ("noise_seeds", int(rng.integers(2**62)))):
            cols[key].append(value)
        if task.legs_disabled:
            if task.legs_disabled > n_legs:
                raise UserError(f"task {task.name}: legs_disabled is {task.legs_disabled}, more than the robot's "
                                f"{n_legs} legs")
            cols["disabled"][-1] = np.zeros(n_legs, bool)
            cols["disabled"][-1][rng.choice(n_legs, task.legs_disabled, replace=False)] = True
    arrays = {k: np.array(v) for k, v in cols.items() if k != "blocks"}
    return EpisodeBatch(task=task, split=split, seed=int(seed), indices=idx, n_legs=n_legs,
                        blocks=tuple(cols["blocks"]), body=tuple(int(w) for w in body), **arrays)


def _blocks(task: TaskConfig, rng: np.random.Generator, cmd: np.ndarray) -> tuple:
    """Blocks in a corridor along the command (or along a random heading for zero command)."""
    speed = float(np.linalg.norm(cmd))
    heading = math.atan2(cmd[1], cmd[0]) if speed > 1e-9 else rng.uniform(0, 2 * math.pi)
    length, half_width = task.terrain_corridor_m
    c, s = math.cos(heading), math.sin(heading)
    out = []
    for _ in range(task.terrain_blocks):
        along = rng.uniform(1.0, 1.0 + length)
        across = rng.uniform(-half_width, half_width)
        hx, hy = rng.uniform(*task.terrain_block_size_m, 2) / 2.0
        height = rng.uniform(0.2, 1.0) * task.terrain_max_height_m
        yaw = heading + rng.uniform(-math.pi / 4, math.pi / 4)
        out.append((along * c - across * s, along * s + across * c, hx, hy, height, yaw))
    return tuple(out)
