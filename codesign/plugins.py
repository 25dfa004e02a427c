"""Plug-ins: installed packages that register controllers, tasks, families or any other named component.

A package declares an entry point in the group ``codesign.plugins``::

    [project.entry-points."codesign.plugins"]
    mine = "my_package:register"     # a function called with no arguments, or a module to import

and registers through the registries the built-ins use (:mod:`codesign.registry`:
:func:`codesign.control.base.register_controller`, :func:`codesign.sim.tasks.register_task`,
:func:`codesign.study.search_space.register_family`,
:func:`codesign.morphology.generators.register_generator`, ...). The command line loads every
plug-in before it runs a command, and so does every Ray worker before it runs a trial, so a study
can name a plug-in's controller, task or family on any machine where the package is installed.

Each entry point runs inside :func:`codesign.registry.loading`, so every name it registers is
credited to the plug-in, and a plug-in cannot take over a built-in's or another plug-in's name.
:func:`registered` says what is registered and where it came from (``codesign plugins``).

A plug-in that fails to load stops the command with one line naming it (a study must not run
without a component its spec may name); uninstall it or fix it.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any

# Every module that owns a registry, so that the built-ins are registered before any plug-in runs: a
# plug-in then cannot take a built-in's name first, and registered() lists every registry.
import codesign.control.registry  # noqa: F401
import codesign.morphology.generators  # noqa: F401
import codesign.sim.metrics  # noqa: F401
import codesign.sim.tasks  # noqa: F401
import codesign.study.evaluators  # noqa: F401
import codesign.study.executors  # noqa: F401
import codesign.study.search_space  # noqa: F401
from codesign.errors import UserError
from codesign.registry import REGISTRIES, loading

__all__ = ["ENTRY_POINT_GROUP", "KINDS", "load_plugins", "registered", "Registered", "loaded_plugins", "describe"]

ENTRY_POINT_GROUP = "codesign.plugins"

_LOADED: dict[str, str] = {}  # entry point name -> "plugin NAME (DIST VERSION)"


@dataclass(frozen=True)
class Registered:
    """One registered component."""

    kind: str  # the registry's kind: "controller", "task", "family", "generator", ...
    name: str
    origin: str  # "codesign" (built in), "plugin NAME (DIST VERSION)", or the module that registered it


def load_plugins() -> dict[str, str]:
    """Load every ``codesign.plugins`` entry point not loaded yet; returns name -> where it came from."""
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _LOADED:
            continue
        dist = getattr(ep, "dist", None)
        where = f"plugin {ep.name} ({dist.name} {dist.version})" if dist is not None else f"plugin {ep.name}"
        try:
            with loading(where):
                obj = ep.load()
                if callable(obj):
                    obj()
        except UserError as exc:
            raise UserError(f"{where} ({ep.value}) failed to register: {exc}") from None
        except Exception as exc:  # noqa: BLE001 (a broken plug-in is named in one line, its traceback chained)
            raise UserError(f"{where} ({ep.value}) failed to load: {type(exc).__name__}: {exc}") from exc
        _LOADED[ep.name] = where
    return dict(_LOADED)


def loaded_plugins() -> dict[str, str]:
    """The plug-ins loaded so far in this process (name -> where from)."""
    return dict(_LOADED)


#: The order ``codesign plugins`` lists the registries in (any other registry comes after them).
KINDS = ("controller", "task", "family", "generator", "executor", "evaluator", "task metric")


def registered() -> list[Registered]:
    """Every entry of every registry with its origin, by :data:`KINDS`, built-ins first (plug-ins loaded first)."""
    load_plugins()
    kinds = sorted(REGISTRIES, key=lambda k: KINDS.index(k) if k in KINDS else len(KINDS))
    return [Registered(kind, name, REGISTRIES[kind].shown_origin(name)) for kind in kinds
            for name in REGISTRIES[kind].names()]


def describe(item: Registered) -> dict[str, Any]:
    """A registered component as plain data: kind, name, origin, and what its registry adds (a description)."""
    return {"kind": item.kind, "name": item.name, "origin": item.origin, **REGISTRIES[item.kind].describe(item.name)}
