"""Executors run trial evaluations: ``serial`` (in-process) or ``ray`` (local or cluster).

A registry maps a spec's ``executor.type`` to a factory ``(ExecutorSpec, Evaluator, worker_setup) ->
Executor``; :func:`register_executor` adds one (a queue system, say) from outside the package.
``worker_setup`` is a picklable callable (or None) that every worker process must call once before
its first job: the command line passes :func:`codesign.plugins.load_plugins`, so that a worker knows
the plug-ins' controllers and tasks that the driver knows. An in-process executor may ignore it.
"""

from __future__ import annotations

from typing import Callable

from codesign.errors import UserError, did_you_mean
from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import Executor, Job, Outcome, run_job
from codesign.study.executors.serial import SerialExecutor

__all__ = ["Executor", "Job", "Outcome", "SerialExecutor", "make_executor", "register_executor", "executor_types",
           "run_job"]


def _ray(spec, evaluator: Evaluator, worker_setup: Callable[[], object] | None = None) -> Executor:
    from codesign.study.executors.ray_executor import RayExecutor  # Ray is imported only for type: ray

    return RayExecutor(evaluator, address=spec.address, workers=spec.workers, cpus_per_trial=spec.cpus_per_trial,
                       worker_setup=worker_setup)


def _serial(spec, evaluator: Evaluator, worker_setup: Callable[[], object] | None = None) -> Executor:
    return SerialExecutor(evaluator)  # in-process: whatever set up the driver set up its jobs


_EXECUTORS: dict[str, Callable[..., Executor]] = {"serial": _serial, "ray": _ray}


def register_executor(name: str, factory: Callable[..., Executor], *, replace: bool = False) -> None:
    """Make ``executor: {type: NAME}`` build ``factory(executor_spec, evaluator, worker_setup)``."""
    if name in _EXECUTORS and not replace:
        raise UserError(f"executor type {name!r} is already registered (replace=True to redefine it)")
    _EXECUTORS[name] = factory


def executor_types() -> tuple[str, ...]:
    return tuple(_EXECUTORS)


def make_executor(spec, evaluator: Evaluator, worker_setup: Callable[[], object] | None = None) -> Executor:
    """The executor named by an ``ExecutorSpec``; its workers call ``worker_setup`` before their first job."""
    try:
        factory = _EXECUTORS[spec.type]
    except KeyError:
        raise UserError(f"executor {spec.type!r} not found; available: {', '.join(_EXECUTORS)}"
                        f"{did_you_mean(spec.type, _EXECUTORS)}") from None
    return factory(spec, evaluator, worker_setup)
