"""Size limits checked before anything is allocated, each settable with an environment variable.

A study spec, a morphology spec or file and a YAML file can ask for sizes that no machine holds
(``evaluation.episodes=1000000000``, ``thomson:100000``, a YAML alias bomb). Every such size is
compared with its limit here before the work starts, and the refusal names the limit and how to
change it. The defaults are generous for real use (a paper-scale study has up to 32 legs, thousands
of trials and 32-256 episodes); raise one with ``CODESIGN_MAX_<NAME>=<value>`` in the environment.

The estimated memory of a training or evaluation batch is checked against what the machine has
(``MemAvailable`` of ``/proc/meminfo``, or ``os.sysconf`` elsewhere); see :func:`batch_bytes`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from codesign.errors import UserError

__all__ = ["LIMITS", "Limit", "limit", "check_limit", "exceeds", "available_memory_bytes", "batch_bytes",
           "MEMORY_FRACTION", "check_count"]


@dataclass(frozen=True)
class Limit:
    name: str
    default: int
    what: str

    @property
    def env(self) -> str:
        return f"CODESIGN_MAX_{self.name.upper()}"

    @property
    def value(self) -> int:
        text = os.environ.get(self.env)
        if text is None or not text.strip():
            return self.default
        try:
            value = int(float(text))
        except ValueError:
            raise UserError(f"{self.env}: an integer limit ({self.what}), got {text!r}") from None
        if value < 1:
            raise UserError(f"{self.env}: an integer limit >= 1 ({self.what}), got {text!r}")
        return value

    def how(self) -> str:
        return f"the limit {self.env}={self.value}; raise it with {self.env}=N in the environment"


#: Every limit and its default. Each default is a few times what the largest shipped study uses.
LIMITS = {lim.name: lim for lim in (
    Limit("legs", 128, "legs of one morphology"),
    Limit("directions", 1_000_000, "sampled directions of the isotropy metric"),
    Limit("episodes", 16_384, "episodes of one training, validation or evaluation batch"),
    Limit("population", 4_096, "CMA-ES population"),
    Limit("sim_steps", 1_000_000_000, "physics steps of one body's training budget"),
    Limit("frames", 100_000, "frames of a rendered episode or figure instants"),
    Limit("trials", 10_000_000, "n_trials of a study"),
    Limit("workers", 4_096, "executor workers"),
    Limit("cpus", 4_096, "CPUs per trial"),
    Limit("bins", 100_000, "quota bins"),
    Limit("file_bytes", 64 * 2**20, "bytes of a spec, search-space or morphology file"),
    Limit("yaml_depth", 64, "nesting depth of a YAML file"),
    Limit("yaml_nodes", 1_000_000, "YAML nodes after aliases are expanded"),
)}

#: A batch may take at most this share of the machine's available memory.
MEMORY_FRACTION = 0.8


def limit(name: str) -> int:
    return LIMITS[name].value


def exceeds(name: str, value: float) -> str | None:
    """What was expected when ``value`` is above the limit ``name``, else None (for config checks)."""
    lim = LIMITS[name]
    top = lim.value
    return None if value <= top else f"at most {top} {lim.what} ({lim.how()})"


def check_limit(name: str, value: float, where: str) -> None:
    """Raise a one-line UserError when ``value`` is above the limit ``name`` (``where``: what asked)."""
    want = exceeds(name, value)
    if want is not None:
        raise UserError(f"{where}: {want}, got {value:g}" if isinstance(value, float) else f"{where}: {want}, got {value}")


def check_count(flag: str, value: object, name: str, minimum: int = 1) -> int:
    """A command-line count: an integer >= ``minimum`` and within the limit ``name`` (one line otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise UserError(f"{flag}: an integer >= {minimum}, got {value}")
    check_limit(name, value, flag)
    return value


def available_memory_bytes() -> int | None:
    """Memory the machine can give a new allocation without swapping, or None when unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


# Measured (ru_maxrss growth of one EpisodeRunner.run on fibonacci bodies, the flat and leg_failure
# tasks): 68 MiB for 64 episodes of 20 legs and 5 s, 71 MiB at 10 s, 305 MiB for 256 episodes of 32
# legs. The constants below are rounded up from those, so the estimate is 1.2-1.3x the measurement.
#: Bytes one parallel episode holds regardless of its length: MuJoCo's data and the runner's state.
_EPISODE_FIXED_BYTES = 2**20
_EPISODE_LEG_BYTES = 12 * 1024
#: Bytes per control step, and per leg and control step (actions, filters, histories).
_EPISODE_STEP_BYTES = 64
_EPISODE_STEP_LEG_BYTES = 24


def batch_bytes(episodes: int, n_legs: int, steps: int) -> int:
    """An upper estimate of the memory of ``episodes`` episodes of ``steps`` control steps run at once
    (the episode runner steps a whole batch together)."""
    per = (_EPISODE_FIXED_BYTES + n_legs * _EPISODE_LEG_BYTES
           + steps * (_EPISODE_STEP_BYTES + n_legs * _EPISODE_STEP_LEG_BYTES))
    return int(episodes) * per
