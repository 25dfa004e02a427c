"""Plug-ins: installed packages that register controllers, tasks or search-space families.

A package declares an entry point in the group ``codesign.plugins``::

    [project.entry-points."codesign.plugins"]
    mine = "my_package:register"     # a function called with no arguments, or a module to import

and registers through the registries the built-ins use
(:func:`codesign.control.base.register_controller`, :func:`codesign.sim.tasks.register_task`,
:func:`codesign.study.search_space.register_family`). The command line loads every plug-in
before it runs a command, and so does every Ray worker before it runs a trial, so a study can
name a plug-in's controller, task or family on any machine where the package is installed.
:func:`registered` says what is registered and where it came from (``codesign plugins``).

A plug-in that fails to load stops the command with one line naming it (a study must not run
without a component its spec may name); uninstall it or fix it.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any

from codesign.errors import UserError

__all__ = ["ENTRY_POINT_GROUP", "load_plugins", "registered", "Registered", "loaded_plugins"]

ENTRY_POINT_GROUP = "codesign.plugins"

_LOADED: dict[str, str] = {}  # entry point name -> "distribution (value)"
_ORIGINS: dict[tuple[str, str], str] = {}  # (kind, name) -> where it was registered from


@dataclass(frozen=True)
class Registered:
    """One registered component."""

    kind: str  # "controller", "task" or "family"
    name: str
    origin: str  # "codesign" (built in), "plugin NAME (DIST VERSION)", or the module that registered it


def _names() -> dict[str, set[str]]:
    from codesign.control.base import controller_types
    from codesign.sim.tasks import task_names
    from codesign.study.search_space import FAMILIES

    return {"controller": set(controller_types()), "task": set(task_names()), "family": set(FAMILIES)}


def load_plugins() -> dict[str, str]:
    """Load every ``codesign.plugins`` entry point not loaded yet; returns name -> where it came from."""
    before = _names()
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _LOADED:
            continue
        dist = getattr(ep, "dist", None)
        where = f"plugin {ep.name} ({dist.name} {dist.version})" if dist is not None else f"plugin {ep.name}"
        try:
            obj = ep.load()
            if callable(obj):
                obj()
        except UserError as exc:
            raise UserError(f"{where} ({ep.value}) failed to register: {exc}") from None
        except Exception as exc:  # noqa: BLE001 (a broken plug-in is named in one line, its traceback chained)
            raise UserError(f"{where} ({ep.value}) failed to load: {type(exc).__name__}: {exc}") from exc
        after = _names()
        for kind, names in after.items():
            for name in names - before[kind]:
                _ORIGINS[(kind, name)] = where
        before = after
        _LOADED[ep.name] = where
    return dict(_LOADED)


def loaded_plugins() -> dict[str, str]:
    """The plug-ins loaded so far in this process (name -> where from)."""
    return dict(_LOADED)


def _builtin(kind: str, name: str) -> bool:
    from codesign.control.base import controller_origin
    from codesign.sim.tasks import TASK_NAMES

    if kind == "controller":
        return controller_origin(name).startswith("codesign.")
    if kind == "task":
        return name in TASK_NAMES
    from codesign.study import search_space

    return search_space.FAMILIES[name].__module__ == search_space.__name__


def _module_of(kind: str, name: str) -> str:
    from codesign.control.base import controller_origin
    from codesign.sim.tasks import task_definition
    from codesign.study.search_space import FAMILIES

    if kind == "controller":
        return controller_origin(name)
    if kind == "task":
        return "registered in this process" if task_definition(name) else "?"
    return FAMILIES[name].__module__


def registered() -> list[Registered]:
    """Every registered controller, task and family with its origin (plug-ins loaded first)."""
    load_plugins()
    out: list[Registered] = []
    from codesign.control.base import controller_types
    from codesign.sim.tasks import task_names
    from codesign.study.search_space import FAMILIES

    for kind, names in (("controller", controller_types()), ("task", task_names()), ("family", tuple(FAMILIES))):
        for name in names:
            origin = _ORIGINS.get((kind, name))
            if origin is None:
                origin = "codesign" if _builtin(kind, name) else _module_of(kind, name)
            out.append(Registered(kind, name, origin))
    return out


def describe(item: Registered) -> dict[str, Any]:
    """A registered component as plain data, with the controller's description where there is one."""
    out: dict[str, Any] = {"kind": item.kind, "name": item.name, "origin": item.origin}
    if item.kind == "controller":
        from codesign.control.base import get_controller

        cls = get_controller(item.name)
        out["description"] = cls.description
        out["learned"] = cls.learned
    elif item.kind == "task":
        from codesign.sim.tasks import task_definition

        out["description"] = task_definition(item.name).description
    return out
