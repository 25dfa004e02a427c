"""Study specs (``studies/*.yaml``): read once into frozen, validated dataclasses.

Every section has defaults (:func:`default_config` lists them all); a spec names what it
changes. :func:`load_spec` applies ``--set key.sub=value`` overrides, validates everything a
run needs (including the Optuna sampler and its options) and raises :class:`SpecError` with
one line ``<file>: <key.path>: <expected>, got <value>`` otherwise. See docs/study-spec.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np

from codesign.control.base import DEFAULT_EVAL_EPISODES, ControllerSettings
from codesign.control.controllers import LEGACY_CONTROLLER
from codesign.control.registry import controller_types, get_controller, make_controller
from codesign.errors import SpecError, UserError, did_you_mean
from codesign.isotropy import DEFAULT_DIRECTIONS, SURROGATE_METRICS
from codesign.sim.metrics import METRICS
from codesign.sim.tasks import TASK_NAMES  # imports without MuJoCo, so validating a spec stays light
from codesign.config import (
    LOADER_ONLY, NOTHING, SEED_MAX, Check, Context, Raw, build, check_seed, invalid, read_value, read_yaml, section,
    thaw, to_plain, unknown_key, validate,
)
from codesign.study.search_space import SearchSpace
from codesign.sim.tasks import TaskConfig, task_names
from codesign.sim.tasks import default_config as task_defaults
from pydantic_core import core_schema

__all__ = [
    "TASK_NAMES", "EVALUATION_METRICS", "OBJECTIVE_METRICS", "SAMPLERS", "StudySpec", "SamplerSpec",
    "ObjectiveSpec", "SurrogateSpec", "PruneSpec", "QuotaSpec", "EvaluationSpec", "AuditSpec",
    "ExecutorSpec", "ControllerSpec", "LEGACY_CONTROLLER", "load_spec", "default_config", "apply_overrides", "make_sampler", "derive_seed",
    "SEED_STREAMS", "SEED_MAX", "REFERENCE_DESIGNS",
]


#: Per-task metrics of ``evaluate_morphology`` usable as objectives (each also has _lo and _hi bounds).
EVALUATION_METRICS = METRICS
#: Surrogate metrics usable as objectives (no simulation needed).
SURROGATE_OBJECTIVES = (*SURROGATE_METRICS, "n_legs")
OBJECTIVE_METRICS = (*EVALUATION_METRICS, *SURROGATE_OBJECTIVES)
#: Surrogate metrics recorded by default: all but eta_mvee, whose convex solve (cvxpy) costs about
#: 0.1 s per trial, a hundred times the rest, and fails for some layouts (then the trial FAILs).
DEFAULT_SURROGATE_METRICS = tuple(m for m in SURROGATE_METRICS if m != "eta_mvee")

SAMPLERS = ("random", "tpe", "cmaes", "nsga2", "qmc", "grid")
_SAMPLER_CLASSES = {
    "random": "RandomSampler", "tpe": "TPESampler", "cmaes": "CmaEsSampler",
    "nsga2": "NSGAIISampler", "qmc": "QMCSampler", "grid": "GridSampler",
}
_SINGLE_OBJECTIVE_SAMPLERS = ("cmaes",)

#: Keys of :func:`derive_seed`'s first argument after the root seed: one stream per purpose.
SEED_STREAMS = {"sampler": 0, "morphology": 1, "train": 2, "eval": 3, "rescore": 4}

# Keys that may change between runs of one study without changing its results.
_RUN_ONLY_KEYS = ("n_trials", "executor", "storage", "output", "audit")
# Settings added after studies were committed, with the value that reproduces those studies: left
# out of the design hash at that value, so the studies' recorded hashes still match their specs.
# ``evaluation.draw: shared`` is how every study before it was drawn: their hashes stay as they were.
_LATER_KEYS = {"training": {"branch": 0}, "evaluation": {"draw": "shared"}}


def derive_seed(root: int, stream: str, *keys: int) -> int:
    """A 31-bit seed for ``stream`` ("sampler", "morphology", "train", "eval", "rescore") and ``keys``, from ``root``."""
    seq = np.random.SeedSequence(int(root), spawn_key=(SEED_STREAMS[stream], *map(int, keys)))
    return int(seq.generate_state(1, np.uint32)[0] >> 1)


def _at_least(low: float, what: str = "an integer"):
    return lambda v: None if v >= low else f"{what} >= {low:g}"


def _positive(v: float) -> str | None:
    return None if v > 0 else "a number > 0"


def _one_of(choices: Sequence[str], what: str):
    def check(v: str) -> str | None:
        if v in choices:
            return None
        hint = did_you_mean(v, list(choices))
        return f"{what}, one of {', '.join(choices)}{hint}"
    return check


def _executor_types() -> tuple[str, ...]:
    from codesign.study.executors import executor_types

    return executor_types()


def _task_names_expected() -> str:

    return "one of " + ", ".join(task_names())


def _registered_task(value: str) -> str | None:

    names = task_names()
    return None if value in names else f"{_task_names_expected()}{did_you_mean(value, list(names))}"


#: A registered task's name, checked against the registry when the spec is read (so tasks that
#: users register with :func:`codesign.sim.tasks.register_task` are accepted).
TaskName = Annotated[str, Check(_registered_task, describe=_task_names_expected)]


def _each_of(choices: Sequence[str], what: str):
    def check(values: tuple[str, ...]) -> str | None:
        for v in values:
            if v not in choices:
                hint = did_you_mean(v, list(choices))
                return f"{what}, each one of {', '.join(choices)}{hint}"
        if len(set(values)) != len(values):
            return f"{what} without repeats"
        return None
    return check


@section
@dataclass(frozen=True)
class SamplerSpec:
    """The Optuna sampler; ``options`` are passed to its constructor (the seed comes from the study)."""

    type: Literal[SAMPLERS] = "random"
    options: Mapping[str, Any] = field(default_factory=dict)


@section
@dataclass(frozen=True, kw_only=True)
class ObjectiveSpec:
    """One objective: a metric, the task it is read from (null: mean over the tasks, or a surrogate metric)."""

    metric: Annotated[str, Check(_one_of(OBJECTIVE_METRICS, "a metric"))]
    task: str | None = None
    direction: Literal["maximize", "minimize"] = "maximize"
    #: The controller whose score this is (a name in ``controllers``; null: the first one).
    controller: str | None = None

    @property
    def label(self) -> str:
        base = self.metric if self.task is None else f"{self.task}.{self.metric}"
        return base if self.controller is None else f"{self.controller}:{base}"

    @property
    def key(self) -> str:
        """What names the objective's column (``objective_<key>``): the metric, with its controller when named."""
        return self.metric if self.controller is None else f"{self.controller}.{self.metric}"

    def to_yaml(self) -> dict[str, Any]:
        # An objective without a controller reads as it did before controllers were named, so the
        # committed studies keep their spec files and design hashes.
        out = {"metric": self.metric, "task": self.task, "direction": self.direction}
        if self.controller is not None:
            out["controller"] = self.controller
        return out

    @property
    def surrogate(self) -> bool:
        return self.metric in SURROGATE_OBJECTIVES


@section
@dataclass(frozen=True)
class QuotaSpec:
    """At most ``per_bin`` trials (COMPLETE or running) per bin of ``metric`` and group ``by``."""

    metric: Annotated[str, Check(_one_of(SURROGATE_METRICS, "a surrogate metric"))] = "eta"
    by: Literal["n_legs"] | None = "n_legs"
    bins: Annotated[int, Check(_at_least(1))] = 8
    range: tuple[float, float] = (0.25, 0.93)
    per_bin: Annotated[int, Check(_at_least(1))] = 64


@section
@dataclass(frozen=True)
class PruneSpec:
    """Rules that stop a trial before simulation (told PRUNED with the reason)."""

    eta_min: float | None = None
    eta_exact_min: float | None = None
    min_leg_angle_deg: Annotated[float | None, Check(lambda v: None if 0 <= v < 180 else "a number in [0, 180) or null")] = None
    duplicates: bool = True
    quotas: QuotaSpec | None = None


@section
@dataclass(frozen=True)
class SurrogateSpec:
    """Which isotropy metrics to record for every trial and how to prune on them."""

    metrics: Annotated[tuple[str, ...], Check(_each_of(SURROGATE_METRICS, "surrogate metrics"))] = DEFAULT_SURROGATE_METRICS
    n_directions: Annotated[int, Check(_at_least(2))] = DEFAULT_DIRECTIONS
    prune: PruneSpec = field(default_factory=PruneSpec)


def _controller_types() -> tuple[str, ...]:
    return controller_types()


def _settings_type(kind: str) -> type:
    """The dataclass a controller's settings are validated as (its registered ``Settings``)."""
    return get_controller(kind).Settings


@dataclass(frozen=True)
class ControllerSpec:
    """One entry of ``controllers:``: a registered controller ``type``, an optional ``name`` (default:
    the type; objectives and result rows use it) and the type's settings, validated by its own
    settings dataclass (a ``training:`` section is the settings of a ``cmaes`` entry)."""

    type: str
    name: str
    settings: Any

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: Any) -> Any:

        def dispatch(value: Any) -> "ControllerSpec":
            if isinstance(value, ControllerSpec):
                return value
            types = _controller_types()
            if not isinstance(value, Mapping):
                raise invalid(f"a mapping with a controller type ({', '.join(types)})")
            kind = value.get("type", NOTHING)
            if not isinstance(kind, str) or kind not in types:
                raise invalid(f"a registered controller type, one of {', '.join(types)}"
                              f"{did_you_mean(kind if isinstance(kind, str) else '', list(types))}", "type", kind)
            name = value.get("name", kind)
            if not isinstance(name, str) or not _NAME.match(name):
                raise invalid("a name of letters, digits, '.', '_' or '-'", "name", name)
            rest = {k: v for k, v in value.items() if k not in ("type", "name")}
            names = ["type", "name", *(f.name for f in dataclasses.fields(_settings_type(kind)))]
            for key in rest:
                if key not in names:
                    want, got = unknown_key(key, names)
                    raise invalid(f"a {kind} setting, {want}", str(key), got)
            try:
                # Unset keys take the controller's own defaults (planner-full's are not its class's).
                settings = validate(_settings_type(kind), {**to_plain(get_controller(kind).default_config()), **rest})
            except UserError as exc:
                raise invalid(f"valid {kind} settings ({exc})", "", Raw(str(rest))) from None
            return cls(kind, name, settings)

        return core_schema.no_info_plain_validator_function(dispatch)

    @staticmethod
    def config_type(raw: Any) -> Any:
        """The settings dataclass a YAML mapping's type names (for messages)."""
        if isinstance(raw, Mapping) and isinstance(raw.get("type"), str) and raw["type"] in _controller_types():
            return _settings_type(raw["type"])
        return None

    yaml_expected = "a mapping with a registered controller type and its settings"

    def to_yaml(self) -> dict[str, Any]:
        head = {"type": self.type, **({"name": self.name} if self.name != self.type else {})}
        return {**head, **to_plain(self.settings)}

    def plain(self) -> dict[str, Any]:
        """What a worker gets: ``{"type", "name", "settings"}`` as plain data."""
        return {"type": self.type, "name": self.name, "settings": thaw(to_plain(self.settings))}


@section
@dataclass(frozen=True)
class EvaluationSpec:
    """Held-out evaluation. ``episodes``: what every controller is scored on (null: each controller's
    own default, :meth:`~codesign.control.base.Controller.default_episodes`, else 32). ``draw``
    (:data:`~codesign.sim.tasks.EVAL_DRAWS`): ``per_body``, each body plays episodes of its own
    (failure scenarios, starting rotations, physics draws); ``shared``, every body of a leg count
    plays the same ones (how studies were drawn before ``draw`` existed)."""

    episodes: Annotated[int | None, Check(_at_least(1))] = None
    seed: Annotated[int | None, Check(check_seed)] = None
    draw: Literal["per_body", "shared"] = "per_body"


@section
@dataclass(frozen=True)
class AuditSpec:
    """``codesign audit`` run at the end of the study (see ``codesign.posthoc.audit``)."""

    size: Annotated[int, Check(_at_least(1))] = 3
    seed: Annotated[int, Check(check_seed)] = 0
    budget_factor: Annotated[float, Check(lambda v: None if v >= 1 else "a number >= 1")] = 10.0
    mpc_episodes: Annotated[int, Check(_at_least(0))] = 4
    # None: the planner-full controller's own default (codesign.control.controllers.FULL_PLANNER_DEFAULTS).
    mpc_samples: Annotated[int | None, Check(_at_least(2))] = None
    mpc_horizon_s: Annotated[float | None, Check(_positive)] = None
    mpc_knots: Annotated[int | None, Check(_at_least(2))] = None
    tasks: tuple[TaskName, ...] | None = None
    leg_counts: tuple[int, ...] | None = None


@section
@dataclass(frozen=True)
class ExecutorSpec:
    type: Annotated[str, Check(lambda v: None if v in _executor_types() else
                               f"one of {', '.join(_executor_types())}{did_you_mean(v, _executor_types())}")] = "ray"
    address: str | None = None
    workers: Annotated[int | None, Check(_at_least(1))] = None
    cpus_per_trial: Annotated[float, Check(_positive)] = 1.0
    #: Seconds ``address`` has to answer ``ray.init`` (null: 10, or ``CODESIGN_RAY_CONNECT_TIMEOUT_S``).
    connect_timeout_s: Annotated[float | None, Check(_positive)] = None


#: Reference designs a study can add (``references:``): for each leg count of its search space, the
#: Thomson layout, trained and evaluated like every trial but kept out of the quotas and the
#: redundancy statistics (figures label them, as the paper labels its symmetric "Argus" designs).
REFERENCE_DESIGNS = ("thomson",)


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@section
@dataclass(frozen=True, kw_only=True)
class StudySpec:
    """A whole study. ``source`` (the file) and ``output_dir`` (resolved) are filled by the loader."""

    name: Annotated[str, Check(lambda v: None if _NAME.match(v) else "a name of letters, digits, '.', '_' or '-'")]
    seed: Annotated[int, Check(check_seed)] = 0
    search_space: SearchSpace
    n_trials: Annotated[int, Check(_at_least(1))] = 100
    sampler: SamplerSpec = field(default_factory=SamplerSpec)
    objectives: tuple[ObjectiveSpec, ...] = (ObjectiveSpec(metric="eta", direction="maximize"),)
    surrogate: SurrogateSpec = field(default_factory=SurrogateSpec)
    tasks: tuple[TaskName, ...] = ("flat",)
    references: tuple[Literal[REFERENCE_DESIGNS], ...] = ()
    #: How every body is controlled and scored (empty: one ``cmaes`` controller with its defaults; a
    #: ``training:`` section is read as that controller's settings, see :func:`load_spec`).
    controllers: tuple[ControllerSpec, ...] = ()
    evaluation: EvaluationSpec = field(default_factory=EvaluationSpec)
    task_overrides: Mapping[str, Any] = field(default_factory=dict)
    executor: ExecutorSpec = field(default_factory=ExecutorSpec)
    audit: AuditSpec | None = None
    storage: Annotated[str | None, Check(lambda v: None if "://" in v else "an Optuna storage URL (e.g. sqlite:///study.db) or null")] = None
    output: str | None = None
    source: str = field(default="(inline)", metadata=LOADER_ONLY)
    output_dir: Path = field(default=Path("."), metadata=LOADER_ONLY)

    def reference_specs(self) -> tuple[str, ...]:
        """Generator specs of the reference designs, e.g. ``("thomson:12", "thomson:20")``."""
        counts = self.search_space.leg_count_values()
        return tuple(f"{kind}:{n}" for kind in self.references for n in counts)

    @property
    def needs_simulation(self) -> bool:
        return bool(self.tasks)

    @property
    def min_leg_angle_deg(self) -> float:
        """The prune rule if set, else the search space's constraint."""
        rule = self.surrogate.prune.min_leg_angle_deg
        return self.search_space.constraints.min_leg_angle_deg if rule is None else rule

    @property
    def train_seed(self) -> int | None:
        """The training seed shared by every trial, or ``None`` for one derived per trial: the ``seed``
        setting of the study's one learning controller, where it has one."""
        seeds = [getattr(c.settings, "seed", None) for c in self.controllers if get_controller(c.type).learned
                 and hasattr(c.settings, "seed")]
        return seeds[0] if len(seeds) == 1 else None

    @property
    def training(self) -> ControllerSettings:
        """What a ``training:`` section spells (the legacy reading): the settings of the study's one
        ``cmaes`` entry, else that controller's defaults."""
        mine = [c.settings for c in self.controllers if c.type == LEGACY_CONTROLLER]
        return mine[0] if len(mine) == 1 else get_controller(LEGACY_CONTROLLER).default_config()

    @property
    def eval_seed(self) -> int:
        """Every trial is evaluated on the same held-out episodes, so morphologies compare fairly."""
        return self.evaluation.seed if self.evaluation.seed is not None else derive_seed(self.seed, "eval")

    @property
    def legacy_controllers(self) -> bool:
        """Whether the controllers are those of a spec written before ``controllers:``: one ``cmaes``
        (its settings a ``training:`` section; such a spec is written, and hashed, as it was)."""
        return (len(self.controllers) <= 1 and all(c.type == LEGACY_CONTROLLER and c.name == LEGACY_CONTROLLER
                                                   for c in self.controllers))

    def controller(self, name: str | None = None) -> ControllerSpec:
        """The controller called ``name`` (None: the first, whose scores objectives read by default)."""
        if name is None:
            return self.controllers[0]
        for c in self.controllers:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        """The resolved spec as plain data (the search space inlined), as written to spec.yaml."""
        out = to_plain(self)
        if self.evaluation.episodes is None and all(
                make_controller(c.type, c.settings).default_episodes() is None for c in self.controllers):
            # Every controller scores the default count: written as that count, as specs were before
            # controllers could declare one, so their design hashes hold.
            out["evaluation"] = {**out["evaluation"], "episodes": DEFAULT_EVAL_EPISODES}
        if self.legacy_controllers:
            # A spec of one cmaes controller is written as it was before controllers existed: its
            # settings as ``training:``, where ``controllers:`` would be, so its design hash holds.
            out = {("training" if k == "controllers" else k): (to_plain(self.training) if k == "controllers" else v)
                   for k, v in out.items()}
        return out

    def design_hash(self) -> str:
        """SHA-256 of everything that changes results (not n_trials, executor, storage, output)."""
        design = {k: v for k, v in self.to_dict().items() if k not in _RUN_ONLY_KEYS}
        for part, keys in _LATER_KEYS.items():
            if part in design:
                design[part] = {k: v for k, v in design[part].items() if not (k in keys and v == keys[k])}
        return hashlib.sha256(json.dumps(design, sort_keys=True).encode()).hexdigest()


def _check_task_overrides(task: str, overrides: Mapping[str, Any], ctx: Context) -> None:
    """Refuse at load what would fail every trial in the worker: the task's config with the overrides
    applied is validated like a section (unknown keys, types, then the task's own range checks)."""
    where = f"task_overrides.{task}"
    if "name" in overrides:
        raise ctx.error(f"{where}.name", "settings other than the task's name", overrides["name"])
    data = to_plain(task_defaults(task))
    for key, value in thaw(overrides).items():
        if key == "randomization" and isinstance(value, Mapping) and isinstance(data.get(key), Mapping):
            value = {**data[key], **value}
        data[key] = value
    build(TaskConfig, data, where, ctx)


def default_config() -> dict[str, Any]:
    """Every key with its default (``name`` and ``search_space`` have none)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(StudySpec):
        if not f.metadata.get("yaml", True):
            continue
        if f.name == "controllers":
            out["training"] = to_plain(get_controller(LEGACY_CONTROLLER).default_config())  # the legacy spelling
        if f.default is not dataclasses.MISSING:
            out[f.name] = to_plain(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = to_plain(f.default_factory())
        else:
            out[f.name] = None
    return out


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str], ctx: Context) -> dict[str, Any]:
    """``data`` with each ``KEY.SUB=VALUE`` set (VALUE read as YAML; integer parts index lists)."""
    out = thaw(data)
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise SpecError(f"--set: KEY.SUB=VALUE, got {item!r}")
        value = read_value(key, text)
        parts = key.split(".")
        node: Any = out
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[:depth]) or "(top level)"
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ctx.error(where, f"a list index below {len(node)} (--set {key})", part)
                index: Any = int(part)
            elif isinstance(node, dict):
                index = part
                if not last and not isinstance(node.get(part), (dict, list)):
                    if node.get(part) is not None:
                        raise ctx.error(".".join(parts[: depth + 1]), f"a mapping to set {'.'.join(parts[depth + 1:])} in (--set {key})", node[part])
                    node[part] = {}
            else:  # pragma: no cover - guarded above
                raise ctx.error(where, "a mapping", node)
            if last:
                node[index] = value
            else:
                node = node[index]
    return out


def load_spec(path: str | Path, overrides: Sequence[str] = ()) -> StudySpec:
    """Read, override and validate a study spec; nothing is written."""
    path = Path(path)
    shown = str(path)
    if not path.is_file():
        raise SpecError(f"{shown}: an existing study spec file, got no such file")
    ctx = Context(shown, path.parent)
    data = read_yaml(path, ctx)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ctx.error("", "a mapping of study keys", data)
    data = apply_overrides(data, overrides, ctx)
    data, training = _take_training(data, ctx, {item.partition("=")[0].split(".")[0] for item in overrides})
    spec = build(StudySpec, data, "", ctx, source=shown)
    output = Path(spec.output) if spec.output is not None else Path("results") / spec.name
    spec = dataclasses.replace(spec, output_dir=output)
    spec = _resolve_controllers(spec, ctx, training)
    _check(spec, ctx, data)
    return spec


def _take_training(data: Mapping[str, Any], ctx: Context, overridden: set[str]) -> tuple[dict[str, Any], Any]:
    """The legacy ``training:`` section normalised: ``data`` without it, with the ``controllers:``
    entry it holds the settings of, and ``(index of that entry, its settings)`` (None: no section).

    A spec without ``controllers:`` gets ``[{type: cmaes}]``; a bare ``{type: cmaes}`` entry takes the
    section (a spec that adds a planner to a study written with ``training:`` needs no other
    change). ``training: null`` is no section, and a ``controllers`` list set with ``--set`` that
    names no cmaes replaces the one the section configured; either way such a spec is switched to
    other controllers from the command line."""
    out = dict(data)
    raw = out.pop("training", None)
    if raw is None:
        return out, None
    settings = build(_settings_type(LEGACY_CONTROLLER), raw, "training", ctx)
    entries = out.get("controllers")
    if not entries:
        out["controllers"] = [{"type": LEGACY_CONTROLLER}]
        return out, (0, settings)
    mine = [i for i, e in enumerate(entries) if isinstance(e, Mapping) and e.get("type") == LEGACY_CONTROLLER]
    if not mine:
        if "controllers" in overridden:
            return out, None
        raise ctx.error("training", f"no training: section (it holds the {LEGACY_CONTROLLER} controller's settings; "
                        f"with controllers:, add {{type: {LEGACY_CONTROLLER}, ...}} there)", raw)
    if len(mine) > 1 or set(entries[mine[0]]) - {"type", "name"}:
        raise ctx.error("training", f"no training: section when a {LEGACY_CONTROLLER} entry of controllers: has "
                        "settings of its own (give them in one place)", raw)
    return out, (mine[0], settings)


def _resolve_controllers(spec: StudySpec, ctx: Context, training: tuple[int, Any] | None) -> StudySpec:
    """``controllers`` filled in: the ``training:`` section's settings in the entry it names, and
    one ``cmaes`` with its defaults where the spec names none."""
    if training is not None:
        i, settings = training
        entry = dataclasses.replace(spec.controllers[i], settings=settings)
        spec = dataclasses.replace(spec, controllers=spec.controllers[:i] + (entry,) + spec.controllers[i + 1:])
    if not spec.controllers:
        default = get_controller(LEGACY_CONTROLLER).default_config()
        return dataclasses.replace(spec, controllers=(ControllerSpec(LEGACY_CONTROLLER, LEGACY_CONTROLLER, default),))
    names = [c.name for c in spec.controllers]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ctx.error(f"controllers[{i}].name", "a name no other controller has (give two controllers of one "
                            "type a name each)", name)
    return spec


def _check(spec: StudySpec, ctx: Context, raw: Mapping[str, Any]) -> None:
    """Checks that span several keys (each field's own type and range are checked while reading)."""
    if not spec.objectives:
        raise ctx.error("objectives", "at least one objective", [])
    seen: set[str] = set()
    metrics = set(spec.surrogate.metrics)
    for i, obj in enumerate(spec.objectives):
        key = f"objectives[{i}]"
        if obj.surrogate:
            if obj.task is not None:
                raise ctx.error(f"{key}.task", f"null for the surrogate metric {obj.metric}", obj.task)
            if obj.metric != "n_legs" and obj.metric not in metrics:
                raise ctx.error(f"{key}.metric", "a metric listed in surrogate.metrics", obj.metric)
        else:
            if not spec.tasks:
                raise ctx.error(f"{key}.metric", "a surrogate metric (the study has no tasks)", obj.metric)
            if obj.task is not None and obj.task not in spec.tasks:
                raise ctx.error(f"{key}.task", f"one of the study's tasks ({', '.join(spec.tasks)}) or null", obj.task)
            if obj.metric == "stabilization_distance_m" and (obj.task or spec.tasks) not in ("stabilization", ("stabilization",)):
                raise ctx.error(f"{key}.task", "stabilization (stabilization_distance_m is NaN for other tasks)", obj.task)
        if obj.controller is not None:
            names = [c.name for c in spec.controllers]
            if obj.surrogate:
                raise ctx.error(f"{key}.controller", f"null for the surrogate metric {obj.metric}", obj.controller)
            if obj.controller not in names:
                raise ctx.error(f"{key}.controller", f"one of the study's controllers ({', '.join(names)})"
                                f"{did_you_mean(obj.controller, names)}", obj.controller)
        if obj.key in seen:
            raise ctx.error(f"{key}.metric", "a metric no other objective of this controller uses (columns are "
                            "objective_<metric> or objective_<controller>.<metric>)", obj.metric)
        seen.add(obj.key)
    if len(spec.tasks) != len(set(spec.tasks)):
        raise ctx.error("tasks", "a list of tasks without repeats", list(spec.tasks))
    for i, c in enumerate(spec.controllers):
        where = "training" if spec.legacy_controllers else f"controllers[{i}]"
        problem = c.settings.spec_problem(where) if hasattr(c.settings, "spec_problem") else None
        if problem is not None:
            key, want, got = problem
            raise ctx.error(f"{where}.{key}", want, got)
    for task, overrides in spec.task_overrides.items():
        if task not in spec.tasks:
            raise ctx.error(f"task_overrides.{task}", f"one of the study's tasks ({', '.join(spec.tasks)})", task)
        if not isinstance(overrides, Mapping):
            raise ctx.error(f"task_overrides.{task}", "a mapping of task settings", overrides)
        _check_task_overrides(task, overrides, ctx)
    prune = spec.surrogate.prune
    for rule, metric in (("eta_min", "eta"), ("eta_exact_min", "eta_exact")):
        value = getattr(prune, rule)
        if value is not None and metric not in metrics:
            raise ctx.error(f"surrogate.prune.{rule}", f"{metric} in surrogate.metrics", value)
    quotas = prune.quotas
    if quotas is not None:
        low, high = quotas.range
        if not low < high:
            raise ctx.error("surrogate.prune.quotas.range", "[low, high] with low < high", list(quotas.range))
        if quotas.metric not in metrics:
            raise ctx.error("surrogate.prune.quotas.metric", "a metric listed in surrogate.metrics", quotas.metric)
    if len(spec.objectives) > 1 and spec.sampler.type in _SINGLE_OBJECTIVE_SAMPLERS:
        multi = ", ".join(s for s in SAMPLERS if s not in _SINGLE_OBJECTIVE_SAMPLERS)
        raise ctx.error("sampler.type", f"a multi-objective sampler ({multi}) for {len(spec.objectives)} objectives", spec.sampler.type)
    make_sampler(spec, 0, ctx)
    from codesign.study.checks import check_run_values

    check_run_values(spec, ctx)


def make_sampler(spec: StudySpec, seed: int, ctx: Context | None = None) -> Any:
    """The Optuna sampler of ``spec``, seeded with ``seed``; bad options raise SpecError."""
    import optuna

    ctx = ctx or Context(spec.source, Path("."))
    cls = getattr(optuna.samplers, _SAMPLER_CLASSES[spec.sampler.type])
    reserved = {"self", "seed", "search_space"}
    accepted = [p for p in inspect.signature(cls.__init__).parameters if p not in reserved]
    options = thaw(spec.sampler.options)
    for key in options:
        if key in reserved:
            raise ctx.error(f"sampler.options.{key}", "an option other than seed and search_space (the study sets them)", options[key])
        if key not in accepted:
            hint = did_you_mean(key, accepted)
            raise ctx.error(f"sampler.options.{key}", f"an option of optuna's {cls.__name__}{hint}", Raw(f"unknown option {key!r}"))
        from codesign.study.checks import check_option_type

        check_option_type(cls, key, options[key], ctx)
    kwargs: dict[str, Any] = dict(options, seed=seed)
    if spec.sampler.type == "grid":
        cls = _ask_tell_grid_sampler()
        try:
            kwargs["search_space"] = spec.search_space.grid()
        except ValueError as exc:
            raise ctx.error("sampler.type", f"a search space without continuous parameters for grid ({exc})", "grid") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ctx.error("sampler.options", f"options optuna's {cls.__name__} accepts ({exc})", options) from None


def _ask_tell_grid_sampler() -> type:
    import optuna

    class AskTellGridSampler(optuna.samplers.GridSampler):
        """GridSampler without its ``study.stop()`` after the last grid point, which only works inside
        ``study.optimize``; the driver asks ``is_exhausted`` itself."""

        def after_trial(self, study, trial, state, values) -> None:
            return None

    return AskTellGridSampler
