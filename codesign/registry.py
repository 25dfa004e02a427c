"""One registry idiom for every named, pluggable component: name -> factory.

Controllers, tasks, search-space families, executors, evaluators, task metrics and morphology
generators each keep one :class:`Registry` next to their concept, and their public entry points
(``register_controller``, ``register_task``, ``register_family``, ...) are thin wrappers over it.
Every registry behaves the same way:

- :meth:`Registry.register` adds ``name -> factory`` (a class, a function, or a definition the
  layer builds from) and records where it came from (its *origin*);
- a name is registered once: registering it again is refused, unless ``replace=True`` and the new
  registration comes from the same origin as the old one, so a plug-in may redefine its own names
  but never a built-in's or another plug-in's (both are named in the refusal);
- :meth:`Registry.get` returns the factory, or raises one :class:`~codesign.errors.UserError` line
  with a close match and the list of registered names;
- :data:`REGISTRIES` indexes every registry by kind, so :mod:`codesign.plugins` lists them all
  without importing the layers that own them.

A registration's origin is, first match wins: the plug-in being loaded (:func:`loading`, which
:func:`codesign.plugins.load_plugins` wraps around each entry point), the ``origin=`` argument, or
the module that called the public wrapper (:func:`calling_module`). Origins in the ``codesign``
package are built-ins, and only the package itself can register as one.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

from codesign.errors import UserError, did_you_mean

__all__ = ["Registry", "REGISTRIES", "BUILTIN", "loading", "current_plugin", "is_builtin", "calling_module"]

T = TypeVar("T")

#: What ``codesign plugins`` shows as the origin of a built-in.
BUILTIN = "codesign"

#: Every registry, by kind (in the order their modules were imported).
REGISTRIES: dict[str, "Registry[Any]"] = {}

_LOADING: list[str] = []  # the plug-in whose entry point is running (a stack: entry points may nest)
_PLUGINS: set[str] = set()  # every plug-in loaded in this process


@contextlib.contextmanager
def loading(plugin: str) -> Iterator[None]:
    """Credit every registration made inside to ``plugin`` (a plug-in's display name)."""
    _LOADING.append(plugin)
    _PLUGINS.add(plugin)
    try:
        yield
    finally:
        _LOADING.pop()


def current_plugin() -> str | None:
    """The plug-in being loaded now, or ``None``."""
    return _LOADING[-1] if _LOADING else None


def is_builtin(origin: str) -> bool:
    """Whether ``origin`` is the codesign package itself."""
    return origin == BUILTIN or origin.startswith(BUILTIN + ".")


def calling_module(depth: int = 1) -> str:
    """The module of the code ``depth`` calls above the caller of this function (1: its caller's caller).

    A public wrapper passes ``calling_module()`` as ``caller=``, so an entry is credited to the module
    that registered it (a class's own module when the wrapper decorates it), whatever the entry is.
    """
    frame = sys._getframe(depth + 1)
    name = frame.f_globals.get("__name__")
    return name if isinstance(name, str) and name else "?"


class Registry(Generic[T]):
    """Names -> factories of one kind of component (module docs).

    Args:
      kind: what one entry is, as a message names it (``"controller"``, ``"task"``, ...).
      plural: the heading ``codesign plugins`` prints (default ``kind + "s"``).
      describe: what ``codesign plugins`` adds about an entry (default: its ``description``).
    """

    def __init__(self, kind: str, *, plural: str | None = None,
                 describe: Callable[[T], dict[str, Any]] | None = None) -> None:
        if kind in REGISTRIES:
            raise UserError(f"a registry of {kind}s exists already")
        self.kind = kind
        self.plural = plural or f"{kind}s"
        self._describe = describe
        self._entries: dict[str, T] = {}
        self._origins: dict[str, str] = {}
        REGISTRIES[kind] = self

    def register(self, name: str, factory: T, *, origin: str | None = None, replace: bool = False,
                 check: Callable[[T], None] | None = None, caller: str | None = None) -> T:
        """Add ``name -> factory``; returns ``factory`` (so a wrapper can be a class decorator).

        ``caller`` is the module that called the public wrapper (:func:`calling_module`; default: the
        module calling this method). ``origin``, if given, names where the entry comes from instead
        (a test, a script); a plug-in being loaded cannot name another origin, no other code can name a
        plug-in, and only the codesign package can name itself. ``check``, if given, runs with the entry in place (for checks that
        look the name up, such as a task building its default config); if it raises, the registry is
        left as it was.
        """
        if not isinstance(name, str) or not name.strip() or name != name.strip():
            raise UserError(f"a {self.kind} name is a non-empty string without surrounding spaces, got {name!r}")
        caller = caller or calling_module(1)
        plugin = current_plugin()
        if origin is not None:
            if not isinstance(origin, str) or not origin.strip():
                raise UserError(f"{self.kind} {name!r}: origin is a non-empty string, got {origin!r}")
            if plugin is not None and origin != plugin:
                raise UserError(f"{plugin} cannot register {self.kind} {name!r} as coming from {origin!r}")
            if is_builtin(origin) and not is_builtin(caller):
                raise UserError(f"{caller} cannot register {self.kind} {name!r} as built in ({origin!r})")
            if plugin is None and origin in _PLUGINS:
                # Otherwise any module could pass a plug-in's name as its origin and replace its entries.
                raise UserError(f"{caller} cannot register {self.kind} {name!r} as coming from {origin} (only that "
                                "plug-in's entry point registers as it)")
        where = plugin or origin or caller
        old = self._entries.get(name)
        if name in self._entries:
            old_where = self._origins[name]
            if old is factory:
                # The same object again (a plug-in's module imported before its entry point ran):
                # nothing changes, except that a plug-in now loading is credited with its own entry.
                if plugin is not None and not is_builtin(old_where) and old_where not in _PLUGINS:
                    self._origins[name] = plugin
                return factory
            if old_where != where:
                raise UserError(f"{self.kind} {name!r} is already registered, {self._credit(old_where)}; "
                                f"{where} cannot replace it (choose another name)")
            if not replace:
                raise UserError(f"{self.kind} {name!r} is already registered, {self._credit(old_where)} "
                                "(replace=True redefines it from there)")
        self._entries[name] = factory
        old_origin = self._origins.get(name)
        self._origins[name] = where
        if check is not None:
            try:
                check(factory)
            except BaseException:
                if old is None:
                    del self._entries[name], self._origins[name]
                else:
                    self._entries[name], self._origins[name] = old, old_origin  # type: ignore[assignment]
                raise
        return factory

    @staticmethod
    def _credit(origin: str) -> str:
        return f"built in ({origin})" if is_builtin(origin) else f"by {origin}"

    def get(self, name: str) -> T:
        """The factory registered as ``name``; a miss names a close match and every registered name."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise UserError(f"{self.kind} {name!r} not found; available: {', '.join(self.names()) or 'none'}"
                            f"{did_you_mean(name, self.names())}") from None

    __getitem__ = get

    def find(self, name: object) -> T | None:
        """The factory registered as ``name``, or ``None`` (for messages that only name it if it exists)."""
        return self._entries.get(name) if isinstance(name, str) else None

    def names(self) -> tuple[str, ...]:
        """Every registered name: the built-ins, then the others, each in registration order (a plug-in
        imported before the module that registers the built-ins still comes after them)."""
        return tuple(sorted(self._entries, key=lambda name: not is_builtin(self._origins[name])))

    def origin(self, name: str) -> str:
        """Where ``name`` was registered from: a plug-in, an ``origin=`` given, or a module."""
        self.get(name)
        return self._origins[name]

    def shown_origin(self, name: str) -> str:
        """:meth:`origin` as ``codesign plugins`` shows it (``codesign`` for every built-in)."""
        where = self.origin(name)
        return BUILTIN if is_builtin(where) else where

    def describe(self, name: str) -> dict[str, Any]:
        """What ``codesign plugins --json`` says about ``name`` besides its kind, name and origin."""
        entry = self.get(name)
        if self._describe is not None:
            return dict(self._describe(entry))
        text = getattr(entry, "description", None)
        return {"description": text} if isinstance(text, str) else {}

    def items(self) -> tuple[tuple[str, T], ...]:
        return tuple((name, self._entries[name]) for name in self.names())

    def values(self) -> tuple[T, ...]:
        return tuple(self._entries[name] for name in self.names())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self.names())})"

    @contextlib.contextmanager
    def scope(self) -> Iterator["Registry[T]"]:
        """Registrations made inside are undone on exit (a test, or a script that registers for one run)."""
        entries, origins = dict(self._entries), dict(self._origins)
        try:
            yield self
        finally:
            self._entries.clear()
            self._entries.update(entries)
            self._origins.clear()
            self._origins.update(origins)
