"""Executors run trial evaluations: ``serial`` (in-process) or ``ray`` (local or cluster).

A registry maps a spec's ``executor.type`` to a factory ``(ExecutorSpec, Evaluator) -> Executor``;
:func:`register_executor` adds one (a queue system, say) from outside the package.
"""

from __future__ import annotations

from typing import Callable

from codesign.errors import UserError, did_you_mean
from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import Executor, Job, Outcome, run_job
from codesign.study.executors.serial import SerialExecutor

__all__ = ["Executor", "Job", "Outcome", "SerialExecutor", "make_executor", "register_executor", "executor_types",
           "run_job"]


def _ray(spec, evaluator: Evaluator) -> Executor:
    from codesign.study.executors.ray_executor import RayExecutor  # Ray is imported only for type: ray

    return RayExecutor(evaluator, address=spec.address, workers=spec.workers, cpus_per_trial=spec.cpus_per_trial)


_EXECUTORS: dict[str, Callable[..., Executor]] = {"serial": lambda spec, evaluator: SerialExecutor(evaluator), "ray": _ray}


def register_executor(name: str, factory: Callable[..., Executor], *, replace: bool = False) -> None:
    """Make ``executor: {type: NAME}`` build ``factory(executor_spec, evaluator)``."""
    if name in _EXECUTORS and not replace:
        raise UserError(f"executor type {name!r} is already registered (replace=True to redefine it)")
    _EXECUTORS[name] = factory


def executor_types() -> tuple[str, ...]:
    return tuple(_EXECUTORS)


def make_executor(spec, evaluator: Evaluator) -> Executor:
    """The executor named by an ``ExecutorSpec``."""
    try:
        factory = _EXECUTORS[spec.type]
    except KeyError:
        raise UserError(f"executor {spec.type!r} not found; available: {', '.join(_EXECUTORS)}"
                        f"{did_you_mean(spec.type, _EXECUTORS)}") from None
    return factory(spec, evaluator)
