"""Executors run trial evaluations: ``serial`` (in-process) or ``ray`` (local or cluster).

A registry maps a spec's ``executor.type`` to a factory ``(ExecutorSpec, Evaluator, worker_setup) ->
Executor``; :func:`register_executor` adds one (a queue system, say) from outside the package.
``worker_setup`` is a picklable callable (or None) that every worker process must call once before
its first job: the command line passes :func:`codesign.plugins.load_plugins`, so that a worker knows
the plug-ins' controllers and tasks that the driver knows. An in-process executor may ignore it.

Work that is not a study's trial (a robot evaluation's learning runs and levels) goes to a pool,
:func:`make_pool`: picklable calls in this process or on the same Ray workers.
"""

from __future__ import annotations

from typing import Callable

from codesign.errors import UserError
from codesign.registry import Registry, calling_module
from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import Executor, Job, Outcome, run_job
from codesign.study.executors.serial import SerialExecutor, SerialPool

__all__ = ["Executor", "Job", "Outcome", "SerialExecutor", "SerialPool", "EXECUTORS", "make_executor",
           "register_executor", "executor_types", "run_job", "make_pool"]


def _ray(spec, evaluator: Evaluator, worker_setup: Callable[[], object] | None = None) -> Executor:
    from codesign.study.executors.ray_executor import RayExecutor  # Ray is imported only for type: ray

    return RayExecutor(evaluator, address=spec.address, workers=spec.workers, cpus_per_trial=spec.cpus_per_trial,
                       worker_setup=worker_setup)


def _serial(spec, evaluator: Evaluator, worker_setup: Callable[[], object] | None = None) -> Executor:
    return SerialExecutor(evaluator)  # in-process: whatever set up the driver set up its jobs


#: The executor registry: ``executor.type`` -> factory ``(ExecutorSpec, Evaluator, worker_setup) -> Executor``.
EXECUTORS: Registry[Callable[..., Executor]] = Registry("executor")


def register_executor(name: str, factory: Callable[..., Executor], *, replace: bool = False,
                      origin: str | None = None) -> Callable[..., Executor]:
    """Make ``executor: {type: NAME}`` build ``factory(executor_spec, evaluator, worker_setup)``
    (``replace=True`` redefines a type registered from the same plug-in or module, :mod:`codesign.registry`)."""
    if not callable(factory):
        raise UserError(f"register_executor needs a callable factory for {name!r}, got {factory!r}")
    return EXECUTORS.register(name, factory, origin=origin, replace=replace, caller=calling_module())


register_executor("serial", _serial)
register_executor("ray", _ray)


def executor_types() -> tuple[str, ...]:
    return EXECUTORS.names()


def make_executor(spec, evaluator: Evaluator, worker_setup: Callable[[], object] | None = None) -> Executor:
    """The executor named by an ``ExecutorSpec``; its workers call ``worker_setup`` before their first job."""
    return EXECUTORS.get(spec.type)(spec, evaluator, worker_setup)


def make_pool(workers: int = 1, address: str | None = None, worker_setup: Callable[[], object] | None = None):
    """Where work other than a study's trials runs: in this process (one worker, no address:
    :class:`SerialPool`) or on Ray workers (``RayPool``, ``workers`` calls at once: on a new local
    instance, or on the cluster at ``address``)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise UserError(f"--workers: a positive integer, got {workers!r}")
    if workers == 1 and address is None:
        return SerialPool()
    from codesign.study.executors.ray_executor import RayPool  # Ray is imported only for more than one worker

    return RayPool(address=address, workers=workers, worker_setup=worker_setup)
