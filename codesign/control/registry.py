"""The controller registry, read: every registered controller, the built-ins first.

:mod:`codesign.control.base` holds the interfaces and :func:`~codesign.control.base.register_controller`
(what a controller's module calls); this module imports the built-in controllers, whose module
registers them, so a lookup here always sees them, and base never imports the controllers that
import it. Plug-ins register through the same function (:mod:`codesign.plugins`).
"""

from __future__ import annotations

from typing import Any

import codesign.control.controllers  # noqa: F401 (registers the built-in controllers)
import codesign.control.student  # noqa: F401 (registers the student, after the built-ins above)
from codesign.control.base import CONTROLLERS, Controller, register_controller

__all__ = ["CONTROLLERS", "register_controller", "controller_types", "get_controller", "make_controller",
           "controller_origin"]


def controller_types() -> tuple[str, ...]:
    """Every registered controller type, built-in ones first."""
    return CONTROLLERS.names()


def controller_origin(name: str) -> str:
    """Where controller ``name`` was registered from (a module, or a plug-in's entry point)."""
    return CONTROLLERS.origin(name)


def get_controller(name: str) -> type[Controller]:
    """The registered controller class ``name``; a misspelt name gets a close match and the list."""
    return CONTROLLERS.get(name)


def make_controller(name: str, settings: Any = None, **overrides: Any) -> Controller:
    """Controller ``name`` made with ``settings`` (a Settings instance or plain data) and ``overrides``."""
    return get_controller(name)(settings, **overrides)
