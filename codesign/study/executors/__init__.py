"""Executors run trial evaluations: ``serial`` (in-process) or ``ray`` (local or cluster)."""

from __future__ import annotations

from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import Executor, Job, Outcome, run_job
from codesign.study.executors.serial import SerialExecutor

__all__ = ["Executor", "Job", "Outcome", "SerialExecutor", "make_executor", "run_job"]


def make_executor(spec, evaluator: Evaluator) -> Executor:
    """The executor named by an ``ExecutorSpec`` (Ray is imported only for ``type: ray``)."""
    if spec.type == "serial":
        return SerialExecutor(evaluator)
    if spec.type == "ray":
        from codesign.study.executors.ray_executor import RayExecutor

        return RayExecutor(evaluator, address=spec.address, workers=spec.workers, cpus_per_trial=spec.cpus_per_trial)
    raise ValueError(f"executor type must be serial or ray, got {spec.type!r}")
