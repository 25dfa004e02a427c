"""Frozen dataclass configs read from YAML and validated by pydantic, with one-line :class:`SpecError` messages.

Every config section is a frozen dataclass whose fields carry their defaults (as in MuJoCo
Playground's ``default_config``), so a YAML file only names what it changes. :func:`build`
validates a mapping against a section with pydantic (strict types, ``extra="forbid"``): field
types, nested sections, unknown keys and the per-field :class:`Check` s. Its first error becomes
``SpecError("<file>: <key.path>: <expected>, got <value>")``, with a close-match suggestion for a
misspelt key or choice.

Field types understood: ``bool``, ``int``, ``float``, ``str``, ``X | None``, ``Literal[...]``,
``tuple[X, ...]``, ``tuple[X, Y]``, ``Mapping[str, Any]`` (frozen on read), nested sections,
``Annotated[X, Check(...)]``, and any class with its own ``__get_pydantic_core_schema__`` (a
shorthand such as :class:`~codesign.study.search_space.Range`, or a registry dispatch such as
:class:`~codesign.study.search_space.Family`); such a class describes itself in messages with
``yaml_expected`` and may name the type its keys are read as with ``config_type(raw)``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import re
import types
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from codesign.errors import SpecError, did_you_mean
from codesign.errors import UserError
from codesign.limits import LIMITS
from pydantic import TypeAdapter
from pydantic import ValidationError
from pydantic_core import PydanticCustomError
from pydantic_core import core_schema
import stat

__all__ = ["Check", "Context", "YAMLRefusal", "LOADER_ONLY", "NOTHING", "Raw", "RelativeContext", "SEED_MAX", "SECTION_CONFIG", "build", "check_seed",
           "expected", "invalid", "load_yaml_text", "read_yaml", "section", "show", "thaw", "to_plain", "unknown_key",
           "validate", "python_input",
           "yaml_fields"]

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


@dataclasses.dataclass(frozen=True)
class RelativeContext(Context):
    """The context a cross-field check sees inside validation: its errors are relative to the value
    being validated (pydantic adds where that value is)."""

    file: str = ""
    base_dir: Path = Path(".")

    def error(self, path: str, expected: str, value: Any = NOTHING) -> Exception:
        return invalid(expected, path.lstrip("."), value)


#: pydantic settings of every config section: no type coercion (``1`` is not ``true``, ``"3"`` is not
#: ``3``), no unknown keys.
SECTION_CONFIG = {"extra": "forbid", "strict": True}
#: Field metadata of keys filled by the loader (``source``), which YAML may not set.
LOADER_ONLY = MappingProxyType({"yaml": False})


def section(cls: type) -> type:
    """Mark a frozen dataclass as a config section (pydantic validates it with :data:`SECTION_CONFIG`)."""
    cls.__pydantic_config__ = SECTION_CONFIG
    return cls


def invalid(expected: str, key: str = "", value: Any = NOTHING) -> Exception:
    """The error a validator raises: what was ``expected`` at ``key`` below the value being validated
    (``""``: the value itself), and the ``value`` to show (default: the input there)."""

    return PydanticCustomError("codesign", "{expected}", {"expected": expected, "key": key, "value": value})


@dataclasses.dataclass(frozen=True)
class Check:
    """``Annotated`` metadata: ``test(value)`` returns what was expected, or ``None`` when the value is fine.

    ``describe()``, when given, is how the type is named in messages (e.g. the registered task names).
    """

    test: Callable[[Any], str | None]
    describe: Callable[[], str] | None = None

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:

        def run(value: Any) -> Any:
            if value is not None:
                want = self.test(value)
                if want:
                    raise invalid(want)
            return value

        return core_schema.no_info_after_validator_function(run, handler(source))


def _float_resolver(loader: type) -> type:
    # YAML 1.1 needs a dot in a float, so PyYAML reads 1e-3 as a string; a config means the number.
    loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
        list("-+0123456789"))
    return loader


#: Tag of the plain scalars YAML 1.1 and 1.2 read differently: ``012`` (octal 10 in 1.1, 12 in 1.2)
#: and ``1:00`` (60 in 1.1, text in 1.2). They are refused rather than read either way.
_AMBIGUOUS_TAG = "tag:codesign,2025:ambiguous-number"
_AMBIGUOUS = re.compile(r"^[-+]?0[0-9_]+$|^[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?$")
#: YAML 1.2 core integers (and 0b binary), with 1.1's digit separators: no leading zeros, no base 60.
_INT = re.compile(r"^(?:[-+]?(?:0|[1-9][0-9_]*)|[-+]?0b[01_]+|[-+]?0x[0-9a-fA-F_]+|[-+]?0o[0-7_]+)$")


def _yaml12_integers(loader: type) -> type:
    """Integers read as YAML 1.2 reads them; the forms 1.1 reads otherwise refused (module docs)."""
    digits = list("-+0123456789")
    table = {ch: [(tag, rx) for tag, rx in rules if tag != "tag:yaml.org,2002:int"]
             for ch, rules in loader.yaml_implicit_resolvers.items()}
    for ch in digits:
        # First: PyYAML tries the rules of a first character in order, and 1:30.5 is a 1.1 float too.
        table[ch] = [(_AMBIGUOUS_TAG, _AMBIGUOUS), *table.get(ch, []), ("tag:yaml.org,2002:int", _INT)]
    loader.yaml_implicit_resolvers = table
    return loader


class YAMLRefusal(yaml.YAMLError):
    """A YAML document the loader refuses before building it: a duplicate key, nesting or alias
    expansion over its limit (``line``: 1-based, or None)."""

    def __init__(self, line: int | None, expected: str, got: str) -> None:
        super().__init__(f"{expected}, got {got}")
        self.line, self.expected, self.got = line, expected, got


@_yaml12_integers
@_float_resolver
class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``1e-3`` as a number, refusing duplicate keys and bounding the
    document's size: nesting depth while composing (the composer recurses per level) and the node
    count with every alias expanded, before anything is built (an alias bomb is a few hundred bytes
    that expand to billions of nodes in every consumer that walks the data)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:

        self._depth += 1
        try:
            lim = LIMITS["yaml_depth"]
            if self._depth > lim.value:
                mark = self.peek_event().start_mark
                raise YAMLRefusal(mark.line + 1, f"at most {lim.value} levels of nesting ({lim.how()})",
                                  "deeper nesting")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self) -> Any:
        node = super().get_single_node()
        if node is not None:
            _check_expanded_size(node)
        return node

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # merged keys may be overridden: that is what a merge is for
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # an unhashable key: the base constructor reports it
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise YAMLRefusal(line, "each key once in a mapping", f"{key!r} again (first on line {first})")
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def _refuse_ambiguous(loader: Any, node: Any) -> Any:
    text = node.value
    if ":" in text:
        want = "a number in base 10 (YAML 1.1 reads 1:00 as 60, YAML 1.2 as text); quote it for text"
    else:
        want = (f"an integer without leading zeros (YAML 1.1 reads {text} as octal, YAML 1.2 as decimal); write "
                f"{text.lstrip('+-0_') or '0'} for decimal, 0o{text.lstrip('+-0_') or '0'} for octal, or quote it for text")
    raise YAMLRefusal(node.start_mark.line + 1, want, repr(text))


_Loader.add_constructor(_AMBIGUOUS_TAG, _refuse_ambiguous)


def _check_expanded_size(root: Any) -> None:
    """Refuse a document with more nodes than the limit once aliases are expanded, or a recursive alias."""

    lim = LIMITS["yaml_nodes"]
    top = lim.value
    sizes: dict[int, int] = {}
    busy: set[int] = set()

    def size(node: Any) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in busy:
            raise YAMLRefusal(node.start_mark.line + 1, "data without recursive aliases", "an alias inside its own anchor")
        busy.add(key)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            for item in node.value:
                total += size(item)
                if total > top:
                    break
        elif isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                total += size(k) + size(v)
                if total > top:
                    break
        busy.discard(key)
        sizes[key] = total
        if total > top:
            raise YAMLRefusal(node.start_mark.line + 1, f"at most {top} YAML nodes with aliases expanded ({lim.how()})",
                              "more")
        return total

    size(root)


def load_yaml_text(text: str) -> Any:
    """YAML text as data (the safe loader; ``1e-3`` is a number; duplicate keys, deep nesting and
    alias bombs refused with :class:`YAMLRefusal`)."""
    try:
        return yaml.load(text, Loader=_Loader)
    except ValueError as exc:  # e.g. an integer over Python's 4300-digit conversion limit
        raise YAMLRefusal(None, "values Python can read", str(exc).split(";")[0]) from None


def read_yaml(path: Path, ctx: Context) -> Any:
    """Parse one YAML file; syntax errors name the line."""


    lim = LIMITS["file_bytes"]
    try:
        with open(path, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise SpecError(f"{ctx.file}: a regular YAML file, got a {_file_kind(path)}")
            data = fh.read(lim.value + 1)
    except OSError as exc:
        raise SpecError(f"{ctx.file}: a readable YAML file, got {exc.strerror or exc}") from None
    if len(data) > lim.value:
        raise SpecError(f"{ctx.file}: a YAML file of at most {lim.value} bytes ({lim.how()}), got a larger one")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(f"{ctx.file}: a UTF-8 text file, got byte {data[exc.start]:#04x} at offset {exc.start}") from None
    try:
        return load_yaml_text(text)
    except YAMLRefusal as exc:
        where = f"line {exc.line}" if exc.line is not None else "(top level)"
        raise SpecError(f"{ctx.file}: {where}: {exc.expected}, got {exc.got}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}" if mark is not None else "(top level)"
        raise SpecError(f"{ctx.file}: {where}: valid YAML, got {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{ctx.file}: (top level): valid YAML, got {exc}") from None


def _file_kind(path: Path) -> str:

    mode = os.stat(path).st_mode
    return "folder" if stat.S_ISDIR(mode) else "FIFO" if stat.S_ISFIFO(mode) else "device" if \
        stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "special file"


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    if not key:
        return path
    if key.startswith("["):
        return f"{path}{key}"
    return f"{path}.{key}" if path else key


def yaml_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.metadata.get("yaml", True)]


@functools.lru_cache(maxsize=None)
def _adapter(tp: Any) -> Any:

    return TypeAdapter(tp)


def _json(data: Any) -> str:
    # Validation runs on JSON, where pydantic's strict mode reads objects as sections and arrays as
    # tuples (YAML values JSON lacks were refused by _plain_data first).
    return json.dumps(data, allow_nan=True)


def _plain_data(value: Any, path: str, ctx: Context) -> None:
    """Refuse YAML values JSON has no type for (a date, a set, a binary), naming their key."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, (str, int, float, bool)) and key is not None:
                raise ctx.error(_join(path, str(key)), "a plain key (text or a number)", Raw(type(key).__name__))
            _plain_data(item, _join(path, str(key)), ctx)
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _plain_data(item, _join(path, i), ctx)
    elif value is not None and not isinstance(value, (str, int, float, bool)):
        raise ctx.error(path, "a number, text, true/false, a list or a mapping", value)
    elif isinstance(value, float) and not math.isfinite(value):
        # YAML reads .inf, .nan and 1e400 as floats; no setting means them, and they fail later
        # (int(inf) overflows, a NaN floor compares false and prunes every trial).
        raise ctx.error(path, "a finite number", Raw(_yaml_float(value)))
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > _INT_MAX:
        raise ctx.error(path, "an integer of at most 300 digits", Raw(f"{len(str(abs(value)))} digits"))


#: Above a float's range: such an integer in a number setting would overflow on conversion.
_INT_MAX = 10**300


def _yaml_float(value: float) -> str:
    return ".nan" if value != value else ".inf" if value > 0 else "-.inf"


def validate(tp: Any, data: Any, ctx: Context | None = None) -> Any:
    """``data`` validated as ``tp`` by pydantic; a ``pydantic.ValidationError`` when it is not
    (validators inside other validators raise it; :func:`build` turns it into a SpecError)."""
    return _adapter(tp).validate_json(_json(data), context={"ctx": ctx} if ctx is not None else None)


def python_input(value: Any) -> Any:
    """YAML data as pydantic's strict Python mode takes it: lists become tuples (inside a validator,
    which runs in Python mode even when the validation started from JSON)."""
    if isinstance(value, Mapping):
        return {k: python_input(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return tuple(python_input(v) for v in value)
    return value


def unknown_key(key: Any, names: list[str]) -> tuple[str, Raw]:
    """(what was expected, what was got) for a key that is not one of ``names``, with a close match."""
    if not names:  # e.g. a mapping where a plain value belongs
        return "no keys here", Raw(f"unknown key {str(key)!r}")
    return f"one of the keys {', '.join(names)}{did_you_mean(str(key), names)}", Raw(f"unknown key {str(key)!r}")


def build(cls: type, data: Any, path: str, ctx: Context, **extra: Any) -> Any:
    """An instance of section ``cls`` from the mapping ``data`` (``extra``: loader-filled fields),
    frozen; a one-line SpecError naming ``path`` and the key when ``data`` does not validate."""

    if isinstance(data, Mapping):
        names = [f.name for f in yaml_fields(cls)]
        for key in data:
            if key not in names:  # loader-only fields too, which pydantic would take
                raise ctx.error(_join(path, str(key)), *unknown_key(key, names))
        data = {**data, **extra}
    _plain_data(data, path, ctx)
    try:
        obj = validate(cls, data, ctx)
    except ValidationError as exc:
        raise spec_error(exc, cls, data, path, ctx) from None
    return _freeze_fields(obj)


def _freeze_fields(obj: Any) -> Any:
    """Mappings read-only and lists tuples inside a validated section, recursively (in place: the
    section was just made)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            object.__setattr__(obj, f.name, _freeze_fields(getattr(obj, f.name)))
        return obj
    if isinstance(obj, tuple):
        return tuple(_freeze_fields(v) for v in obj)
    return freeze(obj) if isinstance(obj, (Mapping, list)) else obj


_UNKNOWN_KEY = ("unexpected_keyword_argument", "extra_forbidden")


def spec_error(exc: Any, root: Any, data: Any, path: str, ctx: Context) -> SpecError:
    """pydantic's first error (an unknown key first, as a reader expects) as one SpecError line."""
    errors = exc.errors(include_url=False)
    err = next((e for e in errors if e["type"] in _UNKNOWN_KEY), errors[0])
    loc = tuple(err["loc"])
    where = path
    for key in loc:
        where = _join(where, key)
    info = err.get("ctx") or {}
    kind = err["type"]
    if kind == "value_error" and isinstance(info.get("error"), SpecError):
        return info["error"]  # from another file (a search space), already located
    if kind == "codesign":
        value = info.get("value", NOTHING)
        if value is NOTHING:
            value = _raw_at(err.get("input", NOTHING), info.get("key", ""))
        return ctx.error(_join(where, info.get("key", "")), info["expected"], value)
    if kind in _UNKNOWN_KEY:
        parent = _strip(_type_at(root, data, loc[:-1]))
        names = [f.name for f in yaml_fields(parent)] if dataclasses.is_dataclass(parent) else []
        return ctx.error(where, *unknown_key(loc[-1], names))
    tp = _type_at(root, data, loc)
    if kind.startswith("missing"):
        return ctx.error(where, expected(tp))
    value = err.get("input", NOTHING)
    if kind == "value_error":  # a section's own __post_init__ check
        return ctx.error(where, "valid settings", Raw(str(info.get("error"))))
    if kind == "literal_error":
        choices = [str(c) for c in get_args(_strip(tp))]
        return ctx.error(where, expected(tp) + did_you_mean(value, choices), value)
    return ctx.error(where, expected(tp), value)


def _raw_at(value: Any, key: str) -> Any:
    if key and isinstance(value, Mapping) and "." not in key and "[" not in key:
        return value.get(key, NOTHING)
    return value if not key else NOTHING


def _strip(tp: Any) -> Any:
    """``tp`` without ``Annotated`` metadata and without ``| None``."""
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            tp = get_args(tp)[0]
        elif origin in (Union, types.UnionType):
            inner = [a for a in get_args(tp) if a is not type(None)]
            if len(inner) != 1:
                return tp
            tp = inner[0]
        else:
            return tp


def _type_at(tp: Any, data: Any, loc: tuple) -> Any:
    """The declared type at ``loc`` below ``tp`` (``data``: the raw value there, to resolve registry types)."""
    for key in loc:
        tp = _strip(tp)
        resolve = getattr(tp, "config_type", None)
        if callable(resolve):
            tp = _strip(resolve(data))
        if dataclasses.is_dataclass(tp) and isinstance(key, str):
            tp = get_type_hints(tp, include_extras=True).get(key, Any)
        elif get_origin(tp) is tuple and isinstance(key, int):
            args = get_args(tp)
            tp = args[0] if len(args) == 2 and args[1] is Ellipsis else (args[key] if key < len(args) else Any)
        else:
            return Any
        if isinstance(data, Mapping):
            data = data.get(key)
        elif isinstance(data, (list, tuple)) and isinstance(key, int) and key < len(data):
            data = data[key]
        else:
            data = None
    return tp


def expected(tp: Any) -> str:
    """How a type is described in messages."""
    origin = get_origin(tp)
    if origin is Annotated:
        for meta in get_args(tp)[1:]:
            if isinstance(meta, Check) and meta.describe is not None:
                return meta.describe()
        return expected(get_args(tp)[0])
    if origin in (Union, types.UnionType):
        inner = [a for a in get_args(tp) if a is not type(None)]
        return " or ".join(expected(a) for a in inner) + " or null"
    if origin is Literal:
        return "one of " + ", ".join(str(c) for c in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item = _strip(args[0]) if get_origin(args[0]) is not Annotated else args[0]
            if get_origin(item) is Literal or get_origin(item) is Annotated or hasattr(item, "yaml_expected"):
                return f"a list, each {expected(args[0])}"
            return f"a list of {_plural(item)}"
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
    if dataclasses.is_dataclass(tp) or hasattr(tp, "__get_pydantic_core_schema__"):
        return "mappings"
    return {int: "integers", float: "numbers", str: "strings", bool: "booleans"}.get(tp, "items")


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


#: A value typed on the command line that YAML would read as less than was typed: a comment
#: (`` #`` or a leading ``#``), an anchor (``&``) or a tag (``!``) outside quotes.
_DROPPED = re.compile(r"(?:^|\s)#|^[&!]")


def read_value(key: str, text: str, flag: str = "--set") -> Any:
    """One command-line ``KEY=VALUE``'s VALUE read as YAML, or a one-line
    :class:`~codesign.errors.SpecError` naming ``flag`` and ``key``: a form YAML 1.1 and 1.2 read
    differently, text YAML cannot parse, or text of which YAML would silently drop a part."""
    typed = text.strip()
    if typed[:1] not in ("'", '"') and _DROPPED.search(typed):
        raise SpecError(f"{flag} {key}: a value YAML reads as typed (a '#' starts a comment, '&' an anchor, '!' a "
                        f"tag); quote it, e.g. {key}='{typed}', got {text!r}")
    try:
        return load_yaml_text(text)
    except YAMLRefusal as exc:
        raise SpecError(f"{flag} {key}: {exc.expected}, got {exc.got}") from None
    except yaml.YAMLError:
        raise SpecError(f"{flag} {key}: a YAML value, got {text!r}") from None


def parse_assignments(items, flag: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` strings (VALUE read as YAML) as a dict; a malformed one raises a one-line
    :class:`~codesign.errors.UserError` naming ``flag``. The one parser behind every command-line
    ``KEY=VALUE`` option (dotted spec keys go through :func:`codesign.study.spec.apply_overrides`)."""

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise UserError(f"{flag}: expected KEY=VALUE, got {item!r}")
        out[key.strip()] = read_value(key.strip(), value, flag)
    return out
