"""Search spaces: which morphologies a study may ask for (``search_spaces/*.yaml``).

A search space gives the leg counts and one or more *direction families*; when there are several,
a categorical Optuna parameter ``family`` picks one per trial. Each family turns Optuna parameters
(named ``<family name>_<parameter>``) and a per-trial seed into a :class:`Morphology`:

- ``free``: two angles per leg, the polar angle through its cosine ``free_z_<i>`` in [-1, 1]
  (so that uniform sampling is uniform on the sphere) and the azimuth ``free_azimuth_<i>`` in
  [-pi, pi] radians;
- ``thomson``: the Thomson layout of the leg count (no parameters besides ``n_legs``);
- ``polyhedra``: a categorical choice among named polyhedra (the leg count is the polyhedron's);
- ``perturbed``: a base layout with Gaussian angular noise of ``scale_rad`` radians;
- ``squashed``: a base layout (optionally perturbed) with z scaled by ``factor`` and
  re-normalised, which crowds legs towards the equator and lowers isotropy;
- ``band``: a base layout (optionally perturbed) whose z is compressed linearly into
  ``|z| <= height`` (see :func:`band`); unlike ``squashed`` it keeps the legs spread out, so it
  reaches low isotropy with many legs without the feet touching.

Continuous parameters are a number (fixed, no Optuna parameter), ``[low, high]`` or
``{low, high, log}``. ``constraints.min_leg_angle_deg`` is the smallest angle allowed between two
legs; the default, :data:`FOOT_CONTACT_ANGLE_DEG`, is where the feet of a retracted Argus touch.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np

from codesign.errors import SpecError, UserError, did_you_mean
from codesign.registry import Registry, calling_module
from codesign.morphology import (
    band,
    MIN_LEGS,
    POLYHEDRA,
    Morphology,
    fibonacci,
    perturbed,
    polyhedron,
    random_directions,
    squashed,
    thomson,
)
from codesign.config import (
    LOADER_ONLY, NOTHING, SECTION_CONFIG, Check, Context, RelativeContext, build, check_seed, invalid, python_input, read_yaml,
    section, to_plain, unknown_key, validate, yaml_fields,
)
from pydantic_core import core_schema
import os

__all__ = [
    "FOOT_RADIUS_M", "RETRACTED_FOOT_CENTRE_M", "FOOT_CONTACT_ANGLE_DEG", "BASES", "FAMILIES",
    "Range", "LegCounts", "Constraints", "Family", "SearchSpace", "band", "load_search_space", "register_family",
]

#: Radius of the Argus foot ball (argus-facts: "Foot: ball of radius 0.06 m").
FOOT_RADIUS_M = 0.06
#: Distance of a fully retracted foot's centre from the body centre (0.95 m retracted span / 2 - 0.06 m).
RETRACTED_FOOT_CENTRE_M = 0.415
#: Below this angle between two legs the retracted feet overlap: 2 asin(r / R), about 16.6 degrees.
FOOT_CONTACT_ANGLE_DEG = 2.0 * math.degrees(math.asin(FOOT_RADIUS_M / RETRACTED_FOOT_CENTRE_M))

#: Base layouts for the perturbed, squashed and band families.
BASES = ("thomson", "fibonacci", "random", *POLYHEDRA)


@section
@dataclass(frozen=True)
class Range:
    """A continuous parameter: fixed when ``low == high``, else an Optuna float parameter."""

    low: float
    high: float
    log: bool = False

    yaml_expected: ClassVar[str] = "a number, [low, high] or {low: .., high: .., log: ..}"

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: Any) -> Any:

        # A plain validator over a separate bounds section: pydantic reuses a class's schema by
        # reference, which would skip a wrapper around this class's own schema the second time.
        def shorthand(value: Any) -> "Range":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                value = {"low": value, "high": value}
            elif isinstance(value, (list, tuple)) and len(value) == 2:
                value = {"low": value[0], "high": value[1]}
            elif not isinstance(value, Mapping):
                raise invalid(cls.yaml_expected)
            b = validate(_Bounds, dict(value))
            if not (math.isfinite(b.low) and math.isfinite(b.high) and b.low <= b.high):
                raise invalid("finite bounds with low <= high")
            if b.log and b.low <= 0:
                raise invalid("low > 0 for a log range")
            return cls(b.low, b.high, b.log)

        return core_schema.no_info_plain_validator_function(shorthand)

    @staticmethod
    def config_type(raw: Any) -> Any:
        return _Bounds

    @property
    def fixed(self) -> bool:
        return self.low == self.high

    def within(self, low: float, high: float, low_open: bool = False) -> bool:
        above = self.low > low if low_open else self.low >= low
        return above and self.high <= high

    def suggest(self, trial: Any, name: str) -> float:
        return self.low if self.fixed else float(trial.suggest_float(name, self.low, self.high, log=self.log))

    def to_yaml(self) -> Any:
        if self.fixed:
            return self.low
        return {"low": self.low, "high": self.high, "log": True} if self.log else [self.low, self.high]


@section
@dataclass(frozen=True)
class _Bounds:
    low: float
    high: float
    log: bool = False


@section
@dataclass(frozen=True)
class LegCounts:
    """Leg counts: a list of choices (categorical ``n_legs``) or ``{low, high, step}`` (integer ``n_legs``)."""

    values: tuple[int, ...]
    step: int | None = None  # None: categorical choices

    yaml_expected: ClassVar[str] = f"a list of leg counts >= {MIN_LEGS} or {{low: .., high: .., step: ..}}"

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: Any) -> Any:

        def read(value: Any) -> "LegCounts":
            if isinstance(value, (list, tuple)):
                counts = validate(tuple[int, ...], list(value))
                if not counts or min(counts) < MIN_LEGS or len(set(counts)) != len(counts):
                    raise invalid(f"a non-empty list of distinct leg counts >= {MIN_LEGS}")
                return cls(counts)
            if isinstance(value, Mapping):
                r = validate(_IntRange, dict(value))
                if r.low < MIN_LEGS or r.high < r.low or r.step < 1:
                    raise invalid(f"{MIN_LEGS} <= low <= high and step >= 1")
                return cls(tuple(range(r.low, r.high + 1, r.step)), r.step)
            raise invalid(cls.yaml_expected)

        return core_schema.no_info_plain_validator_function(read)

    @staticmethod
    def config_type(raw: Any) -> Any:
        """The type the YAML value is read as (for messages)."""
        return tuple[int, ...] if isinstance(raw, (list, tuple)) else _IntRange

    def suggest(self, trial: Any) -> int:
        if self.step is None:
            return int(trial.suggest_categorical("n_legs", list(self.values)))
        return int(trial.suggest_int("n_legs", self.values[0], self.values[-1], step=self.step))

    def to_yaml(self) -> Any:
        if self.step is None:
            return list(self.values)
        return {"low": self.values[0], "high": self.values[-1], "step": self.step}


@section
@dataclass(frozen=True)
class _IntRange:
    low: int
    high: int
    step: int = 1


@section
@dataclass(frozen=True)
class Constraints:
    """Physical limits every morphology of the space must meet (else the trial is PRUNED)."""

    min_leg_angle_deg: Annotated[float, Check(lambda v: None if 0 <= v < 180 else "a number in [0, 180)")] = FOOT_CONTACT_ANGLE_DEG


class Family(ABC):
    """One way of turning Optuna parameters and a seed into leg directions."""

    # Registered families from outside the package are validated like the built-in ones.
    __pydantic_config__ = SECTION_CONFIG
    type: ClassVar[str]
    name: str

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: Any) -> Any:

        if source is not Family:
            return handler(source)  # a registered family: its own fields

        def dispatch(value: Any) -> "Family":
            if not isinstance(value, Mapping):
                raise invalid(f"a mapping with a type ({', '.join(FAMILIES)})")
            kind = value.get("type", NOTHING)
            if not isinstance(kind, str) or kind not in FAMILIES:
                raise invalid(f"one of {', '.join(FAMILIES)}{did_you_mean(kind, list(FAMILIES))}", "type", kind)
            family = validate(FAMILIES[kind], dict(value))
            family.check("", RelativeContext(), value)
            return family

        return core_schema.no_info_plain_validator_function(dispatch)

    @staticmethod
    def config_type(raw: Any) -> Any:
        """The registered family a YAML mapping names (for messages)."""
        return FAMILIES.find(raw.get("type")) if isinstance(raw, Mapping) else None

    def check(self, path: str, ctx: Context, raw: Mapping) -> None:
        """Cross-field checks, after pydantic has checked each field: ``raise ctx.error(f"{path}.key",
        expected, value)``."""

    def fixed_leg_counts(self) -> tuple[int, ...] | None:
        """The leg counts this family makes by itself, or ``None`` when it takes the ``n_legs`` parameter."""
        return None

    def param_types(self, leg_counts: tuple[int, ...]) -> dict[str, str]:
        """Optuna parameters this family may suggest: name -> ``"float"``, ``"int"`` or ``"str"``."""
        return {f"{self.name}_{k}": "float" for k, r in self._ranges().items() if not r.fixed}

    def grid(self) -> dict[str, list]:
        """Grid-sampler values of this family's parameters (only for families without continuous ones)."""
        free = [k for k, r in self._ranges().items() if not r.fixed]
        if free:
            raise ValueError(f"family {self.name!r} has continuous parameters ({', '.join(free)})")
        return {}

    def _ranges(self) -> dict[str, Range]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if isinstance(getattr(self, f.name), Range)}

    @abstractmethod
    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        """The morphology for this trial; ``seed`` drives any random draw."""

    def to_yaml(self) -> dict[str, Any]:
        return {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _base_layout(name: str, n_legs: int | None, seed: int) -> Morphology:
    if name == "thomson":
        return thomson(n_legs)
    if name == "fibonacci":
        return fibonacci(n_legs)
    if name == "random":
        return random_directions(n_legs, seed)
    return polyhedron(name)


def _check_base(base: str, path: str, ctx: Context) -> None:
    if base not in BASES:
        hint = did_you_mean(base, list(BASES))
        raise ctx.error(f"{path}.base", f"one of {', '.join(BASES)}{hint}", base)


def _noisy(base: Morphology, scale: Range, trial: Any, name: str, seed: int) -> Morphology:
    s = scale.suggest(trial, name)
    return perturbed(base, s, seed) if s > 0 else base


@section
@dataclass(frozen=True, kw_only=True)
class FreeFamily(Family):
    type: Literal["free"] = "free"
    name: str = "free"

    def param_types(self, leg_counts: tuple[int, ...]) -> dict[str, str]:
        n = max(leg_counts)
        return {**{f"{self.name}_z_{i}": "float" for i in range(n)}, **{f"{self.name}_azimuth_{i}": "float" for i in range(n)}}

    def grid(self) -> dict[str, list]:
        raise ValueError(f"family {self.name!r} has continuous parameters (two angles per leg)")

    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        z = np.array([trial.suggest_float(f"{self.name}_z_{i}", -1.0, 1.0) for i in range(n_legs)])
        phi = np.array([trial.suggest_float(f"{self.name}_azimuth_{i}", -math.pi, math.pi) for i in range(n_legs)])
        r = np.sqrt(np.maximum(1.0 - z**2, 0.0))
        d = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        return Morphology(d, name=f"free-{n_legs}", generator="free", params={"spec": f"free:{n_legs}"})


@section
@dataclass(frozen=True, kw_only=True)
class ThomsonFamily(Family):
    type: Literal["thomson"] = "thomson"
    name: str = "thomson"
    seed: Annotated[int, Check(check_seed)] = 0  # the Thomson generator's start seed; the layout does not depend on the trial

    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        return thomson(n_legs, seed=self.seed)


@section
@dataclass(frozen=True, kw_only=True)
class PolyhedraFamily(Family):
    type: Literal["polyhedra"] = "polyhedra"
    name: str = "polyhedra"
    names: tuple[str, ...] = tuple(POLYHEDRA)

    def check(self, path: str, ctx: Context, raw: Mapping) -> None:
        if not self.names:
            raise ctx.error(f"{path}.names", "a non-empty list of polyhedra", raw.get("names"))
        for i, n in enumerate(self.names):
            if n not in POLYHEDRA:
                hint = did_you_mean(n, list(POLYHEDRA))
                raise ctx.error(f"{path}.names[{i}]", f"one of {', '.join(POLYHEDRA)}{hint}", n)

    def fixed_leg_counts(self) -> tuple[int, ...] | None:
        return tuple(sorted({polyhedron(n).n_legs for n in self.names}))

    def param_types(self, leg_counts: tuple[int, ...]) -> dict[str, str]:
        return {f"{self.name}_polyhedron": "str"}

    def grid(self) -> dict[str, list]:
        return {f"{self.name}_polyhedron": list(self.names)}

    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        return polyhedron(trial.suggest_categorical(f"{self.name}_polyhedron", list(self.names)))


@section
@dataclass(frozen=True, kw_only=True)
class PerturbedFamily(Family):
    type: Literal["perturbed"] = "perturbed"
    name: str = "perturbed"
    base: str = "thomson"
    scale_rad: Range

    def check(self, path: str, ctx: Context, raw: Mapping) -> None:
        _check_base(self.base, path, ctx)
        if not self.scale_rad.within(0.0, math.pi):
            raise ctx.error(f"{path}.scale_rad", "radians in [0, pi]", raw.get("scale_rad"))

    def fixed_leg_counts(self) -> tuple[int, ...] | None:
        return (polyhedron(self.base).n_legs,) if self.base in POLYHEDRA else None

    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        base = _base_layout(self.base, n_legs, seed)
        return perturbed(base, self.scale_rad.suggest(trial, f"{self.name}_scale_rad"), seed)


class _ReshapedFamily(Family):
    """A base layout, optionally perturbed, then reshaped by one parameter in (0, 1]."""

    _param: ClassVar[str]
    _what: ClassVar[str]

    def _reshape(self, base: Morphology, value: float) -> Morphology:
        raise NotImplementedError

    def check(self, path: str, ctx: Context, raw: Mapping) -> None:
        _check_base(self.base, path, ctx)
        if not getattr(self, self._param).within(0.0, 1.0, low_open=True):
            raise ctx.error(f"{path}.{self._param}", f"{self._what} in (0, 1]", raw.get(self._param))
        if not self.scale_rad.within(0.0, math.pi):
            raise ctx.error(f"{path}.scale_rad", "radians in [0, pi]", raw.get("scale_rad"))

    fixed_leg_counts = PerturbedFamily.fixed_leg_counts

    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        base = _noisy(_base_layout(self.base, n_legs, seed), self.scale_rad, trial, f"{self.name}_scale_rad", seed)
        return self._reshape(base, getattr(self, self._param).suggest(trial, f"{self.name}_{self._param}"))


@section
@dataclass(frozen=True, kw_only=True)
class SquashedFamily(_ReshapedFamily):
    type: Literal["squashed"] = "squashed"
    name: str = "squashed"
    base: str = "fibonacci"
    factor: Range
    scale_rad: Range = Range(0.0, 0.0)
    _param: ClassVar[str] = "factor"
    _what: ClassVar[str] = "factors"

    def _reshape(self, base: Morphology, value: float) -> Morphology:
        return squashed(base, value)


@section
@dataclass(frozen=True, kw_only=True)
class BandFamily(_ReshapedFamily):
    type: Literal["band"] = "band"
    name: str = "band"
    base: str = "fibonacci"
    height: Range
    scale_rad: Range = Range(0.0, 0.0)
    _param: ClassVar[str] = "height"
    _what: ClassVar[str] = "heights"

    def _reshape(self, base: Morphology, value: float) -> Morphology:
        return band(base, value)


#: The search-space family registry: ``type:`` name -> class (:func:`register_family` adds one).
FAMILIES: Registry[type[Family]] = Registry("family", plural="families")


def register_family(cls: type[Family], *, replace: bool = False, origin: str | None = None) -> type[Family]:
    """Add a :class:`Family` subclass under its ``type`` (usable as a class decorator).

    The class is a frozen keyword-only dataclass like the built-in ones, with ``type`` and ``name``
    fields defaulting to its ``type:`` string, and implements :meth:`Family.build` (and
    :meth:`Family.check` or :meth:`Family.param_types` when it needs them). Search spaces read after
    registration accept it; a Ray worker on another process must import the module that registers
    it too (the same holds for tasks). ``replace=True`` redefines a type registered from the same
    plug-in or module (:mod:`codesign.registry`).
    """
    if not (isinstance(cls, type) and issubclass(cls, Family) and dataclasses.is_dataclass(cls)):
        raise UserError(f"register_family needs a dataclass subclass of Family, got {cls!r}")
    kind = next((f.default for f in dataclasses.fields(cls) if f.name == "type"), None)
    if not isinstance(kind, str) or not kind:
        raise UserError(f"{cls.__name__}: a 'type' field with a string default names the family")
    return FAMILIES.register(kind, cls, origin=origin, replace=replace, caller=calling_module())


for _family in (FreeFamily, ThomsonFamily, PolyhedraFamily, PerturbedFamily, SquashedFamily, BandFamily):
    register_family(_family)


@section
@dataclass(frozen=True, kw_only=True)
class SearchSpace:
    """Leg counts, direction families and constraints; :meth:`sample` makes one trial's morphology."""

    description: str = ""
    leg_counts: LegCounts | None = None
    families: tuple[Family, ...]
    constraints: Constraints = field(default_factory=Constraints)
    source: str = field(default="(inline)", metadata=LOADER_ONLY)

    def check(self, ctx: Context, path: str = "") -> None:
        prefix = f"{path}." if path else ""
        if not self.families:
            raise ctx.error(f"{prefix}families", "a non-empty list of families", [])
        seen: set[str] = set()
        for i, fam in enumerate(self.families):
            if fam.name in seen or fam.name in ("n_legs", "family"):
                raise ctx.error(f"{prefix}families[{i}].name", "a name no other family uses (nor n_legs, family)", fam.name)
            seen.add(fam.name)
            if fam.fixed_leg_counts() is None and self.leg_counts is None:
                raise ctx.error(f"{prefix}leg_counts", f"leg counts for the {fam.name} family", NOTHING)

    @property
    def needs_leg_count(self) -> bool:
        return any(f.fixed_leg_counts() is None for f in self.families)

    def leg_count_values(self) -> tuple[int, ...]:
        """Every leg count this space can produce."""
        counts: set[int] = set(self.leg_counts.values) if self.needs_leg_count else set()
        for fam in self.families:
            counts.update(fam.fixed_leg_counts() or ())
        return tuple(sorted(counts))

    def family_names(self) -> list[str]:
        return [f.name for f in self.families]

    def sample(self, trial: Any, seed: int) -> Morphology:
        """Suggest this trial's parameters and build its morphology (``seed``: the per-trial seed)."""
        if len(self.families) == 1:
            fam = self.families[0]
        else:
            chosen = trial.suggest_categorical("family", self.family_names())
            fam = next(f for f in self.families if f.name == chosen)
        n = None if fam.fixed_leg_counts() else self.leg_counts.suggest(trial)
        return fam.build(trial, n, seed)

    def param_types(self) -> dict[str, str]:
        """Every Optuna parameter name this space may suggest, with its kind (for table columns)."""
        out: dict[str, str] = {}
        if len(self.families) > 1:
            out["family"] = "str"
        if self.needs_leg_count:
            out["n_legs"] = "int"
        counts = self.leg_count_values()
        for fam in self.families:
            out.update(fam.param_types(counts))
        return out

    def grid(self) -> dict[str, list]:
        """The search space for Optuna's GridSampler; ``ValueError`` when it has continuous parameters."""
        out: dict[str, list] = {}
        if len(self.families) > 1:
            out["family"] = self.family_names()
        if self.needs_leg_count:
            out["n_legs"] = list(self.leg_counts.values)
        for fam in self.families:
            out.update(fam.grid())
        return out

    def to_yaml(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.description:
            out["description"] = self.description
        if self.leg_counts is not None:
            out["leg_counts"] = self.leg_counts.to_yaml()
        out["families"] = [f.to_yaml() for f in self.families]
        out["constraints"] = to_plain(self.constraints)
        return out

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: Any) -> Any:

        def read(value: Any, inner: Any, info: Any) -> "SearchSpace":
            ctx = (info.context or {}).get("ctx")
            if isinstance(value, str) and ctx is not None:
                target = ctx.base_dir / value
                if not target.is_file():
                    if Path(value).is_absolute():
                        raise invalid("an existing search-space file", value=value)
                    # A relative path is the spec's, not the working directory's: say so, and where it led.
                    raise invalid(f"an existing search-space file; a relative path is read from the spec's folder "
                                  f"({_display(ctx.base_dir)}), and {os.path.abspath(_display(target))} does not "
                                  "exist", value=value)
                return load_search_space(target, display=_display(target))
            if not isinstance(value, Mapping):
                raise invalid(cls.yaml_expected)
            names = [f.name for f in yaml_fields(cls)]
            for key in value:
                if key not in names:
                    expected, got = unknown_key(key, names)
                    raise invalid(expected, str(key), got)
            space = inner(python_input(value))
            space.check(RelativeContext())
            return space if ctx is None else dataclasses.replace(space, source=f"{ctx.file} (search_space)")

        return core_schema.with_info_wrap_validator_function(read, handler(source))

    yaml_expected: ClassVar[str] = "a search-space file (relative to the spec) or a mapping"


def _display(path: Path) -> str:

    return os.path.normpath(str(path))


def load_search_space(path: str | Path, display: str | None = None) -> SearchSpace:
    """Read and validate one search-space YAML file."""
    path = Path(path)
    shown = display or str(path)
    if not path.is_file():
        raise SpecError(f"{shown}: an existing search-space file, got no such file")
    ctx = Context(shown, path.parent)
    data = read_yaml(path, ctx)
    if not isinstance(data, Mapping):
        raise ctx.error("", "a mapping with keys " + ", ".join(f.name for f in yaml_fields(SearchSpace)), data)
    return dataclasses.replace(build(SearchSpace, data, "", ctx), source=shown)
