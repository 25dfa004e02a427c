"""In-process executor: one job at a time in the driver's process (debugging, tests)."""

from __future__ import annotations

import socket

from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import Executor, Job, Outcome, run_job

__all__ = ["SerialExecutor", "SerialPool"]


class SerialExecutor(Executor):
    """Runs each job when the driver waits for it."""

    def __init__(self, evaluator: Evaluator) -> None:
        if not isinstance(evaluator, Evaluator):
            raise TypeError(f"evaluator must be an Evaluator, got {type(evaluator).__name__}")
        self.evaluator = evaluator
        self._pending: Job | None = None
        self._worker = socket.gethostname()

    @property
    def capacity(self) -> int:
        return 1

    def submit(self, job: Job) -> None:
        if self._pending is not None:
            raise RuntimeError(f"SerialExecutor runs one job at a time; job {self._pending.number} is pending")
        self._pending = job

    def wait(self, timeout_s: float | None = None) -> list[Outcome]:
        job, self._pending = self._pending, None
        return [] if job is None else [run_job(self.evaluator, job, self._worker)]

    def close(self) -> None:
        self._pending = None


class SerialPool:
    """:class:`~codesign.study.executors.ray_executor.RayPool`'s interface in this process: a call
    runs when the driver waits for it, and raises what it raises."""

    capacity = 1

    def __init__(self) -> None:
        self._pending: tuple | None = None

    def submit(self, key, fn, *args) -> None:
        if self._pending is not None:
            raise RuntimeError(f"SerialPool runs one call at a time; {self._pending[0]!r} is pending")
        self._pending = (key, fn, args)

    @property
    def pending(self) -> int:
        return 0 if self._pending is None else 1

    def wait(self, timeout_s: float | None = None) -> list:
        if self._pending is None:
            return []
        (key, fn, args), self._pending = self._pending, None
        return [(key, fn(*args))]

    def close(self) -> None:
        self._pending = None
