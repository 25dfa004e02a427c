"""Frozen dataclass configs read from YAML, with one-line :class:`SpecError` messages.

Every config section is a frozen dataclass whose fields carry their defaults (as in MuJoCo
Playground's ``default_config``), so a YAML file only names what it changes. :func:`build`
walks a mapping against a dataclass: unknown keys (with a close-match suggestion), wrong types
and failed per-field checks raise ``SpecError("<file>: <key.path>: <expected>, got <value>")``.

Field types understood: ``bool``, ``int``, ``float``, ``str``, ``X | None``, ``Literal[...]``,
``tuple[X, ...]``, ``tuple[X, Y]``, ``Mapping[str, Any]`` (frozen on read), nested
dataclasses, and any class with a ``from_yaml(value, path, ctx)`` classmethod.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from codesign.errors import SpecError, did_you_mean

__all__ = ["Context", "NOTHING", "Raw", "SEED_MAX", "build", "check_seed", "convert", "option", "read_yaml", "show",
           "thaw", "to_plain"]

#: Seeds are kept to what every consumer takes: numpy's legacy RandomState (inside Optuna's
#: samplers) and uint32 seed arrays stop at 2**32 - 1, and the tables store seeds as int64;
#: SeedSequence alone would take any size.
SEED_MAX = 2**32 - 1


def check_seed(value: int) -> str | None:
    """An :func:`option` check for seeds."""
    return None if 0 <= value <= SEED_MAX else f"a seed, an integer in [0, {SEED_MAX}]"


class _Nothing:
    def __repr__(self) -> str:
        return "nothing"


#: Marks a key that is absent (``got nothing`` in messages).
NOTHING = _Nothing()


class Raw(str):
    """Text shown as is after ``got`` (not quoted like a value)."""


def show(value: Any, width: int = 60) -> str:
    """A value as a short YAML-like literal for error messages."""
    if value is NOTHING:
        return "nothing"
    if isinstance(value, Raw):
        return str(value)
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (Mapping, list, tuple)):
        text = yaml.safe_dump(thaw(value), default_flow_style=True, width=10_000, sort_keys=False).strip()
    else:
        text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


@dataclasses.dataclass(frozen=True)
class Context:
    """Where values come from: the file shown in messages and the folder relative paths start in."""

    file: str
    base_dir: Path

    def error(self, path: str, expected: str, value: Any = NOTHING) -> SpecError:
        return SpecError(f"{self.file}: {path or '(top level)'}: {expected}, got {show(value)}")


def option(default: Any = dataclasses.MISSING, *, check: Callable[[Any], str | None] | None = None,
           factory: Callable[[], Any] | None = None, yaml_key: bool = True) -> Any:
    """A dataclass field with a validity ``check`` (returns what was expected, or ``None`` when fine).

    ``yaml_key=False`` marks fields filled by the loader, not read from YAML.
    """
    meta = {"check": check, "yaml": yaml_key}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def read_yaml(path: Path, ctx: Context) -> Any:
    """Parse one YAML file; syntax errors name the line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"{ctx.file}: a readable YAML file, got {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}" if mark is not None else "(top level)"
        raise SpecError(f"{ctx.file}: {where}: valid YAML, got {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{ctx.file}: (top level): valid YAML, got {exc}") from None


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def yaml_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.metadata.get("yaml", True)]


def build(cls: type, data: Any, path: str, ctx: Context, **extra: Any) -> Any:
    """An instance of dataclass ``cls`` from the mapping ``data`` (``extra``: loader-filled fields)."""
    fields = yaml_fields(cls)
    names = [f.name for f in fields]
    if not isinstance(data, Mapping):
        raise ctx.error(path, f"a mapping with keys {', '.join(names)}", data)
    for key in data:
        if key not in names:
            hint = did_you_mean(str(key), names)
            raise ctx.error(_join(path, str(key)), f"one of the keys {', '.join(names)}{hint}", Raw(f"unknown key {key!r}"))
    hints = get_type_hints(cls)
    kwargs: dict[str, Any] = dict(extra)
    for f in fields:
        sub = _join(path, f.name)
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ctx.error(sub, expected(hints[f.name]))
            continue
        raw = data[f.name]
        value = convert(hints[f.name], raw, sub, ctx)
        check = f.metadata.get("check")
        if check is not None and value is not None:
            want = check(value)
            if want:
                raise ctx.error(sub, want, raw)
        kwargs[f.name] = value
    return cls(**kwargs)


def expected(tp: Any) -> str:
    """How a type is described in messages."""
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        inner = [a for a in get_args(tp) if a is not type(None)]
        return " or ".join(expected(a) for a in inner) + " or null"
    if origin is Literal:
        return "one of " + ", ".join(str(c) for c in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            if get_origin(args[0]) is Literal or hasattr(args[0], "yaml_expected"):
                return f"a list, each {expected(args[0])}"
            return f"a list of {_plural(args[0])}"
        return f"a list of {len(args)} {_plural(args[0])}"
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if hasattr(tp, "yaml_expected"):
        return tp.yaml_expected() if callable(tp.yaml_expected) else tp.yaml_expected
    if dataclasses.is_dataclass(tp):
        return "a mapping with keys " + ", ".join(f.name for f in yaml_fields(tp))
    return "a mapping"


def _plural(tp: Any) -> str:
    if dataclasses.is_dataclass(tp) or (hasattr(tp, "from_yaml") and not hasattr(tp, "yaml_expected")):
        return "mappings"
    return {int: "integers", float: "numbers", str: "strings", bool: "booleans"}.get(tp, "items")


def convert(tp: Any, value: Any, path: str, ctx: Context) -> Any:
    """``value`` read from YAML as type ``tp`` (frozen), or a SpecError naming ``path``."""
    origin = get_origin(tp)
    if tp is Any:
        return freeze(value)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) != 1:
            raise TypeError(f"unsupported union {tp}")
        try:
            return convert(inner[0], value, path, ctx)
        except SpecError:
            if type(None) in args and not dataclasses.is_dataclass(inner[0]) and not hasattr(inner[0], "from_yaml"):
                raise ctx.error(path, expected(tp), value) from None
            raise
    if origin is Literal:
        choices = get_args(tp)
        if isinstance(value, str) and value in choices:
            return value
        hint = did_you_mean(str(value), [str(c) for c in choices])
        raise ctx.error(path, expected(tp) + hint, value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ctx.error(path, "true or false", value)
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return int(value)
        raise ctx.error(path, "an integer", value)
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        # PyYAML reads 1e-3 (no dot) as a string; accept what Python reads as a finite number.
        if isinstance(value, str):
            try:
                number = float(value)
            except ValueError:
                number = math.nan
            if math.isfinite(number):
                return number
        raise ctx.error(path, "a number", value)
    if tp is str:
        if isinstance(value, str):
            return value
        raise ctx.error(path, "a string", value)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ctx.error(path, expected(tp), value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, _join(path, i), ctx) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ctx.error(path, expected(tp), value)
        return tuple(convert(a, v, _join(path, i), ctx) for i, (a, v) in enumerate(zip(args, value)))
    if hasattr(tp, "from_yaml"):
        return tp.from_yaml(value, path, ctx)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, path, ctx)
    if origin is Mapping or tp is Mapping:
        if not isinstance(value, Mapping):
            raise ctx.error(path, "a mapping", value)
        for key in value:
            if not isinstance(key, str):
                raise ctx.error(_join(path, str(key)), "string keys", key)
        return freeze(value)
    raise TypeError(f"unsupported config type {tp!r} at {path}")


def freeze(value: Any) -> Any:
    """Lists become tuples and mappings read-only, recursively."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """The inverse of :func:`freeze`: plain dicts and lists (for YAML, JSON, pickling)."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [thaw(v) for v in value]
    return value


def to_plain(obj: Any) -> Any:
    """A config dataclass as plain YAML-ready data (loader-only fields left out)."""
    if hasattr(obj, "to_yaml"):
        return obj.to_yaml()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in yaml_fields(type(obj))}
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, Mapping):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    return obj


def parse_assignments(items, flag: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` strings (VALUE read as YAML) as a dict; a malformed one raises a one-line
    :class:`~codesign.errors.UserError` naming ``flag``. The one parser behind every command-line
    ``KEY=VALUE`` option (dotted spec keys go through :func:`codesign.study.spec.apply_overrides`)."""
    from codesign.errors import UserError

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise UserError(f"{flag}: expected KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise UserError(f"{flag} {key}: cannot parse value {value!r}") from None
    return out
