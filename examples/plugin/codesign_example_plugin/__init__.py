"""An example codesign plug-in: the ``example-zero`` controller (every leg's target at zero).

It shows the whole seam: settings with defaults (a frozen dataclass deriving from
``ControllerSettings``), ``learn`` within a budget (nothing to learn here, so it spends none), an
agent that acts in a session and saves and loads its own artefact, and the resources it needs.
Install it (``pip install examples/plugin``) and ``codesign plugins`` lists it; a study names it as
``controllers: [{type: example-zero}]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codesign.control.base import (
    Agent, Controller, ControllerSettings, Learned, Resources, read_settings, register_controller, write_settings,
)

__all__ = ["ZeroSettings", "ZeroAgent", "ZeroController", "register"]


@dataclass(frozen=True)
class ZeroSettings(ControllerSettings):
    """``scale``: the action every leg gets is ``scale x 0`` (a setting, to show how settings reach the agent)."""

    scale: float = 1.0


class ZeroAgent(Agent):
    """Actions that hold every leg's target at its home extension."""

    def __init__(self, settings: ZeroSettings) -> None:
        self.settings = settings

    def act(self, session) -> np.ndarray:
        return self.settings.scale * np.zeros((session.size, session.n))

    def save(self, path):
        return write_settings(path, ZeroController.name, self.settings)


class ZeroController(Controller):
    name = "example-zero"
    Settings = ZeroSettings
    description = "example plug-in: every leg's target at zero"

    def resources(self) -> Resources:
        return Resources(cpus=1.0, gpus=0.0)

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None) -> Learned:
        return Learned(ZeroAgent(self.settings))

    def load(self, path) -> ZeroAgent:
        settings, _ = read_settings(path, type(self))
        return ZeroAgent(settings)


def register() -> None:
    """The entry point: codesign calls it once per process."""
    register_controller(ZeroController)
