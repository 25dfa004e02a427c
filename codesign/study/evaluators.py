"""Evaluators: train and evaluate one morphology on a study's tasks.

:class:`SimEvaluator` calls ``codesign.control.evaluate_morphology`` (MuJoCo; imported on first
use, in the worker). :class:`FakeEvaluator` is a deterministic stand-in with no simulation, for
tests and dry runs of a study's pruning and bookkeeping: its numbers are made up from eta and
the leg count, and every output made with it says ``evaluator: fake``.
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from codesign.control.registry import make_controller
from codesign.sim.metrics import METRICS as _METRICS
from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.registry import Registry, calling_module
from codesign.control import evaluate_morphology
from codesign.control.prior import PRIOR_FILES, prior_fingerprint

__all__ = ["Evaluator", "SimEvaluator", "FakeEvaluator", "RESULT_KEYS", "check_results", "EVALUATORS",
           "register_evaluator", "make_evaluator", "evaluator_names"]


#: Keys every result dict (one per task and controller) must have; a controller's own record
#: (CMA-ES's ``train_*`` keys, say) comes on top.
RESULT_KEYS = (
    "task", *[f"{m}{s}" for m in _METRICS for s in ("", "_lo", "_hi")], "episodes", "diverged_episodes",
    "train_seconds", "eval_seconds", "train_seed", "eval_seed", "core_seconds",
)


class Evaluator(ABC):
    """Turns a morphology into one result dict per task (the contract of ``evaluate_morphology``)."""

    name: ClassVar[str]
    fake: ClassVar[bool] = False

    def check_available(self) -> None:
        """Raise :class:`UserError` when this evaluator cannot run here (checked before anything is written)."""

    @abstractmethod
    def evaluate(self, morphology: Morphology, tasks: Sequence[str], *, controllers: Sequence[Mapping[str, Any]],
                 train_seed: int, eval_episodes: int | None, eval_seed: int,
                 task_overrides: Mapping[str, Any] | None = None, eval_draw: str = "shared") -> list[dict[str, Any]]:
        """Score ``morphology`` on each task under each controller; raise on failure (the trial FAILs).

        ``controllers``: the study's ``{"type", "name", "settings"}`` entries. ``eval_episodes``:
        the spec's ``evaluation.episodes`` (None: each controller's default). ``eval_draw``: the
        spec's ``evaluation.draw``; it is passed only when it is not ``"shared"``, so an evaluator
        written before draws existed still runs shared studies (:meth:`takes_draw`). Returns one
        dict per task and controller, task-major, each naming its ``controller``.
        """

    def takes_draw(self) -> bool:
        """Whether :meth:`evaluate` takes ``eval_draw`` (a ``per_body`` study needs it)."""
        params = inspect.signature(self.evaluate).parameters
        return "eval_draw" in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())

    def describe(self) -> dict[str, Any]:
        """What to record about this evaluator with the results."""
        return {"name": self.name, "fake": self.fake}


class SimEvaluator(Evaluator):
    """MuJoCo training and evaluation through ``codesign.control.evaluate_morphology``."""

    name = "sim"

    def __init__(self, nthread: int | None = None) -> None:
        if nthread is not None and (isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 1):
            raise ValueError(f"nthread must be a positive integer or None, got {nthread!r}")
        self.nthread = nthread

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "nthread": self.nthread, "controller": controller_fingerprint()}

    def check_available(self) -> None:
        if importlib.util.find_spec("mujoco") is None:
            raise UserError("the simulation evaluator needs MuJoCo (pip install mujoco); use --fake for a dry run "
                            "without simulation")

    def evaluate(self, morphology, tasks, *, controllers, train_seed, eval_episodes, eval_seed, task_overrides=None,
                 eval_draw="shared"):
        return evaluate_morphology(
            morphology, list(tasks), controllers=[dict(c) for c in controllers], train_seed=train_seed,
            eval_episodes=eval_episodes, eval_seed=eval_seed, eval_draw=eval_draw,
            task_overrides=dict(task_overrides or {}), nthread=self.nthread,
        )


def controller_fingerprint() -> dict[str, Any]:
    """What fixes the controller a study's scores come from beyond its spec: the feature map's
    version and the packaged priors (see :func:`codesign.control.prior.prior_fingerprint`)."""
    from codesign.control.io import FEATURE_VERSION

    return {"feature_version": FEATURE_VERSION, "priors": {mode: prior_fingerprint(mode) for mode in sorted(PRIOR_FILES)}}


_DIFFICULTY = {"flat": 0.0, "leg_failure": 0.15, "payload": 0.2, "terrain": 0.3, "stabilization": 0.1}


class FakeEvaluator(Evaluator):
    """Deterministic made-up results from eta, the leg count and the seeds (no MuJoCo).

    Args:
      delay_s: seconds to sleep per task (to exercise concurrency and kills).
      fail_n_legs: leg counts whose evaluation raises (to exercise FAIL handling).
      n_directions: directions for the eta it computes itself.
    """

    name = "fake"
    fake = True

    def __init__(self, delay_s: float = 0.0, fail_n_legs: Sequence[int] = (), n_directions: int = 512) -> None:
        if not (isinstance(delay_s, (int, float)) and math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"delay_s must be a finite number >= 0, got {delay_s!r}")
        if isinstance(n_directions, bool) or not isinstance(n_directions, int) or n_directions < 2:
            raise ValueError(f"n_directions must be an integer >= 2, got {n_directions!r}")
        self.delay_s = float(delay_s)
        self.fail_n_legs = tuple(int(n) for n in fail_n_legs)
        self.n_directions = n_directions

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "delay_s": self.delay_s, "fail_n_legs": list(self.fail_n_legs)}

    def evaluate(self, morphology, tasks, *, controllers, train_seed, eval_episodes, eval_seed, task_overrides=None,
                 eval_draw="shared"):
        # Made-up scores have no episodes to draw: the draw is only recorded.
        from codesign.isotropy import dynamic_isotropy

        if morphology.n_legs in self.fail_n_legs:
            raise RuntimeError(f"fake failure for {morphology.n_legs} legs")
        eta = dynamic_isotropy(morphology, n_directions=self.n_directions)
        out = []
        for k, task in enumerate(tasks):
            for c, entry in enumerate(controllers):
                episodes = make_controller(entry["type"], dict(entry.get("settings") or {})).eval_episodes(eval_episodes)
                out.append({**self._fake(morphology, task, k, c, entry, eta, train_seed, episodes, eval_seed),
                            "eval_draw": eval_draw})
        return out

    def _fake(self, morphology, task, k, c, entry, eta, train_seed, eval_episodes, eval_seed) -> dict:
        """Made-up scores of one task (index ``k``) and controller (index ``c``); the first controller's
        are what they were before controllers existed, later ones track eta more steeply."""
        start = time.perf_counter()
        if self.delay_s:
            time.sleep(self.delay_s)
        key = [train_seed, eval_seed, morphology.n_legs, k] + ([c] if c else [])
        rng = np.random.default_rng(key)
        slope = 1.0 + 0.3 * c
        quality = float(np.clip(min(1.0, slope * eta) * (1.0 - _DIFFICULTY.get(task, 0.0))
                                + 0.02 * rng.standard_normal(), 0.0, 1.0))
        successes = int(round(quality**2 * eval_episodes))
        values = {
            "tracking_error_mps": 0.8 * (1.0 - quality),
            "relative_distance_error": 1.0 - quality,
            "success_rate": successes / eval_episodes,
            "cot": 0.5 + 0.02 * morphology.n_legs / max(quality, 0.05),
            "stabilization_distance_m": 1.5 + 2.0 * (1.0 - quality) if task == "stabilization" else math.nan,
        }
        result: dict[str, Any] = {"task": task, "controller": str(entry.get("name", entry["type"])),
                                  "controller_type": str(entry["type"])}
        for name, value in values.items():
            result[name] = value
            result[f"{name}_lo"] = value - 0.05 if math.isfinite(value) else math.nan
            result[f"{name}_hi"] = value + 0.05 if math.isfinite(value) else math.nan
        seconds = time.perf_counter() - start
        result.update(episodes=int(eval_episodes), diverged_episodes=0, train_seconds=seconds / 2,
                      eval_seconds=seconds / 2, train_generations=0, train_seed=int(train_seed),
                      eval_seed=int(eval_seed), train_sim_steps=0, sim_steps=0, core_seconds=seconds,
                      train_hit_wall_cap=False,
                      observation=str((entry.get("settings") or {}).get("observation", "proprio")))
        return result


def check_results(results: Any, tasks: Sequence[str], controllers: Sequence[str]) -> list[dict[str, Any]]:
    """The evaluator's results as plain JSON-ready dicts, or ValueError saying what is wrong.

    One dict per task and controller (``controllers``: their names), task-major; a result that
    names no controller is the only controller's (evaluators written before controllers existed).
    """
    expected = [(t, c) for t in tasks for c in controllers]
    if not isinstance(results, (list, tuple)) or len(results) != len(expected):
        raise ValueError(f"evaluator returned {type(results).__name__} of length "
                         f"{len(results) if hasattr(results, '__len__') else '?'}, expected one dict per task and "
                         f"controller ({len(tasks)} x {len(controllers)})")
    out = []
    for (task, controller), r in zip(expected, results):
        if not isinstance(r, Mapping):
            raise ValueError(f"evaluator result for {task} is a {type(r).__name__}, expected a dict")
        missing = [k for k in RESULT_KEYS if k not in r]
        if missing:
            raise ValueError(f"evaluator result for {task} lacks {', '.join(missing)}")
        if r["task"] != task:
            raise ValueError(f"evaluator results out of order: expected {task}, got {r['task']!r}")
        if "controller" not in r and len(controllers) > 1:
            raise ValueError(f"evaluator result for {task} names no controller (the study has {', '.join(controllers)})")
        if r.get("controller", controller) != controller:
            raise ValueError(f"evaluator results out of order: expected {task} under {controller}, got "
                             f"{r.get('controller')!r}")
        row = {str(k): _jsonable(v, f"{task}.{k}") for k, v in r.items()}
        row.setdefault("controller", controller)
        out.append(row)
    return out


def _jsonable(value: Any, where: str) -> Any:
    """Plain JSON data (numpy scalars and arrays converted); extra keys such as learning curves are kept."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, where) for v in value]
    raise ValueError(f"evaluator result {where} is a {type(value).__name__}, which cannot be stored")


#: The evaluator registry: name -> :class:`Evaluator` subclass (:func:`register_evaluator` adds one).
EVALUATORS: Registry[type[Evaluator]] = Registry("evaluator")


def register_evaluator(cls: type[Evaluator], *, replace: bool = False, origin: str | None = None) -> type[Evaluator]:
    """Add an :class:`Evaluator` subclass under its ``name`` (usable as a class decorator; ``replace=True``
    redefines a name registered from the same plug-in or module, :mod:`codesign.registry`)."""
    if not (isinstance(cls, type) and issubclass(cls, Evaluator)) or not isinstance(getattr(cls, "name", None), str):
        raise UserError(f"register_evaluator needs an Evaluator subclass with a name, got {cls!r}")
    return EVALUATORS.register(cls.name, cls, origin=origin, replace=replace, caller=calling_module())


register_evaluator(SimEvaluator)
register_evaluator(FakeEvaluator)


def evaluator_names() -> tuple[str, ...]:
    return EVALUATORS.names()


def make_evaluator(name: str, **options: Any) -> Evaluator:
    """The registered evaluator ``name`` built with ``options``."""
    return EVALUATORS.get(name)(**options)
