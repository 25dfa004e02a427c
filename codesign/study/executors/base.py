"""The executor interface: run evaluation jobs somewhere and hand back their outcomes.

Workers get a :class:`Job` (plain data) and return an :class:`Outcome`; they never touch the
Optuna storage. :func:`run_job` is what a worker runs: it rebuilds the morphology, calls the
evaluator and turns any exception into an error message, so one bad trial never stops a study.
"""

from __future__ import annotations

import time
import traceback
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from codesign.environment import process_environment
from codesign.morphology import Morphology
from codesign.study.evaluators import Evaluator, check_results

__all__ = ["Job", "Outcome", "Executor", "run_job", "error_message", "full_traceback"]


@dataclass(frozen=True)
class Job:
    """One trial's evaluation, as plain picklable data."""

    number: int
    morphology: dict[str, Any]  # Morphology.to_dict()
    tasks: tuple[str, ...]
    #: The study's controllers as ``{"type", "name", "settings"}``.
    controllers: tuple[dict[str, Any], ...]
    train_seed: int
    #: Held-out episodes per controller: the spec's ``evaluation.episodes`` (None: each controller's default).
    eval_episodes: int | None
    eval_seed: int
    task_overrides: dict[str, Any] = field(default_factory=dict)
    #: The spec's ``evaluation.draw`` (codesign.sim.tasks.EVAL_DRAWS).
    eval_draw: str = "shared"
    #: What the job's controllers declared they need (``codesign.control.base.Resources``): cpus, gpus.
    resources: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    """What came back for a job: results (one dict per task) or an error message."""

    number: int
    results: list[dict[str, Any]] | None
    error: str | None
    worker: str | None
    wall_seconds: float
    traceback: str | None = None  # the whole formatted traceback of ``error``, when there was one
    #: The numerical environment of the process that ran the job (``codesign.environment``), as
    #: ``(id, record)``; None where no worker reported one (a worker that was lost).
    environment: tuple[str, dict[str, Any]] | None = None


def error_message(exc: BaseException) -> str:
    """``Type: message (at file:line)``, the line being the innermost frame of the traceback."""
    where = ""
    frames = traceback.extract_tb(exc.__traceback__)
    if frames:
        where = f" (at {frames[-1].filename}:{frames[-1].lineno})"
    return f"{type(exc).__name__}: {exc}{where}"


def full_traceback(exc: BaseException) -> str:
    """The whole formatted traceback (chained causes included), as a FAIL trial keeps it."""
    return "".join(traceback.format_exception(exc))


def morphology_from_dict(data: dict[str, Any]) -> Morphology:
    return Morphology(data["directions"], data["force_limits"], data["name"], data["generator"],
                      data.get("params", {}), data.get("seed"))


def run_job(evaluator: Evaluator, job: Job, worker: str | None) -> Outcome:
    """Evaluate one job; exceptions become the outcome's error. The outcome names the numerical
    environment it was computed in: on a cluster, that of the node that ran it."""
    start = time.perf_counter()
    environment = process_environment()
    try:
        results = evaluator.evaluate(
            morphology_from_dict(job.morphology), job.tasks, controllers=list(job.controllers),
            train_seed=job.train_seed, eval_episodes=job.eval_episodes, eval_seed=job.eval_seed,
            task_overrides=job.task_overrides, **({} if job.eval_draw == "shared" else {"eval_draw": job.eval_draw}),
        )
        names = tuple(c["name"] for c in job.controllers)
        return Outcome(job.number, check_results(results, job.tasks, names), None, worker, time.perf_counter() - start,
                       environment=environment)
    except Exception as exc:  # noqa: BLE001 (any failure of one trial is that trial's FAIL, not the study's)
        return Outcome(job.number, None, error_message(exc), worker, time.perf_counter() - start, full_traceback(exc),
                       environment)


class Executor(ABC):
    """Runs up to :attr:`capacity` jobs at once."""

    @property
    @abstractmethod
    def capacity(self) -> int:
        """How many jobs may be in flight."""

    @abstractmethod
    def submit(self, job: Job) -> None:
        """Start ``job`` (the driver never submits more than :attr:`capacity` at once)."""

    @abstractmethod
    def wait(self, timeout_s: float | None = None) -> list[Outcome]:
        """Outcomes of jobs that finished, waiting up to ``timeout_s`` for at least one ([] on timeout)."""

    def close(self) -> None:
        """Stop unfinished jobs and release resources."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
