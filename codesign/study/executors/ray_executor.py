"""Ray executor: jobs as Ray tasks on a local or remote cluster (the only module importing ray).

``address=None`` starts a new local Ray instance (``ray.init(address="local")``, whatever
``RAY_ADDRESS`` says) whose processes all listen on 127.0.0.1 only: Ray has no authentication
by default, so a port open on another interface would let anyone who reaches it run code as the
user. Any other address connects to that cluster (``"auto"`` or ``"host:port"``), the user's
explicit choice, with that cluster's own network settings. Each job asks for ``cpus_per_trial``
CPUs; at most ``workers`` jobs are in flight (default: the cluster's CPUs / cpus_per_trial). The
Ray node id that ran a job is its ``worker``.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

from codesign.errors import UserError
from codesign.study.evaluators import Evaluator
from codesign.study.executors.base import Executor, Job, Outcome, error_message, full_traceback, run_job

__all__ = ["RayExecutor", "RayPool", "reap_orphans", "DRIVER_ENV"]

#: Set in the environment of every process of a local Ray instance a driver starts: ``PID:START``
#: of that driver. Ray's reaper stops most of an instance when its driver is killed, but not its
#: agents (DashboardAgent, RuntimeEnvAgent stay alive for good); the next driver finds them by this.
DRIVER_ENV = "CODESIGN_RAY_DRIVER"
_PROC = Path("/proc")


def _process_tag(pid: int) -> str:
    """``PID:START`` (START: the process's start time in clock ticks since boot, so a reused PID
    does not pass for the same process); ``PID:`` where /proc is absent."""
    try:
        start = (_PROC / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        start = ""
    return f"{pid}:{start}"


def _driver_of(pid: int) -> str | None:
    """The DRIVER_ENV tag process ``pid`` started with, or None (not ours, gone, or unreadable)."""
    try:
        environ = (_PROC / str(pid) / "environ").read_bytes()
    except OSError:
        return None
    key = DRIVER_ENV.encode() + b"="
    for item in environ.split(b"\0"):
        if item.startswith(key):
            return item[len(key):].decode(errors="replace")
    return None


def reap_orphans(grace_s: float = 5.0) -> list[int]:
    """Stop the processes of local Ray instances whose driver is gone (killed, or the machine's
    earlier session): SIGTERM, then SIGKILL after ``grace_s``. Returns their PIDs. Only this user's
    processes are read, and only those started with :data:`DRIVER_ENV`; without /proc (not Linux)
    there is nothing to read and nothing is stopped."""
    if not _PROC.is_dir():
        return []
    me, uid = os.getpid(), os.getuid()
    orphans = []
    for entry in _PROC.iterdir():
        if not entry.name.isdigit() or int(entry.name) == me:
            continue
        try:
            if entry.stat().st_uid != uid:
                continue
        except OSError:
            continue
        tag = _driver_of(int(entry.name))
        if tag is None:
            continue
        driver = tag.partition(":")[0]
        if driver.isdigit() and _process_tag(int(driver)) == tag:
            continue  # its driver still runs: another study's Ray instance
        orphans.append(int(entry.name))
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in orphans:
            try:
                os.kill(pid, sig)
            except (ProcessLookupError, PermissionError):
                pass
        deadline = time.monotonic() + grace_s
        while sig == signal.SIGTERM and time.monotonic() < deadline and any(_driver_of(p) for p in orphans):
            time.sleep(0.1)
    if orphans:
        logging.getLogger(__name__).warning("stopped %d processes of a Ray instance whose driver was killed: %s",
                                            len(orphans), ", ".join(map(str, orphans)))
    return orphans


# Ray decides when it is first imported whether this machine may join a multi-node cluster; if
# so (Linux's default) its gRPC servers listen on every interface, if not on 127.0.0.1. Ray
# reads this variable only at import and nowhere else, so setting it for the import alone
# confines a local instance without touching the user's environment.
_CLUSTER_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _import_ray(local: bool) -> Any:
    if local and "ray" not in sys.modules:
        before = os.environ.get(_CLUSTER_ENV)
        os.environ[_CLUSTER_ENV] = "0"
        try:
            import ray
        finally:
            if before is None:
                os.environ.pop(_CLUSTER_ENV, None)
            else:
                os.environ[_CLUSTER_ENV] = before
    import ray

    return ray


def _is_loopback(host: str) -> bool:
    try:
        ip = ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        return host == "localhost"
    mapped = getattr(ip, "ipv4_mapped", None)
    return (mapped or ip).is_loopback


def _check_loopback(ray: Any) -> None:
    host = ray.util.get_node_ip_address()  # before ray.init: the address a new instance would take
    if not _is_loopback(host):
        raise UserError(f"executor.address: null starts a local Ray instance on 127.0.0.1 only, but Ray was imported "
                        f"before codesign could confine it and would listen on {host}; set {_CLUSTER_ENV}=0 before "
                        "importing ray, or start a cluster yourself and give its address")


def _run_on_node(evaluator: Evaluator, job: Job, worker_setup: Callable[[], object] | None) -> Outcome:
    import ray

    try:
        if worker_setup is not None:
            worker_setup()  # e.g. the same plug-ins as the driver that made the job (idempotent per process)
    except Exception as exc:  # noqa: BLE001 (a plug-in that fails on this node fails the trial, named)
        return Outcome(job.number, None, error_message(exc), ray.get_runtime_context().get_node_id(), 0.0,
                       full_traceback(exc))
    return run_job(evaluator, job, ray.get_runtime_context().get_node_id())


def _start_ray(address: str | None, label: str = "executor.address") -> tuple[Any, bool]:
    """(ray, whether this process started it): a new local instance confined to 127.0.0.1 (after
    stopping an earlier killed driver's orphans) or a connection to the cluster at ``address``;
    nothing started where Ray is already initialised in this process. ``label`` names the setting
    in the one line a user's mistake gets."""
    ray = _import_ray(local=address is None)
    if ray.is_initialized():
        return ray, False
    if address is None:
        _check_loopback(ray)  # before ray.init: nothing has listened yet
        reap_orphans()
        os.environ[DRIVER_ENV] = _process_tag(os.getpid())  # inherited by every process Ray starts
    try:
        ray.init(address="local" if address is None else address, include_dashboard=False,
                 logging_level=logging.WARNING, log_to_driver=False, configure_logging=True)
    except ConnectionError as exc:
        raise UserError(f"{label}: a reachable Ray cluster, got {address!r} ({exc})") from None
    finally:
        os.environ.pop(DRIVER_ENV, None)  # the instance's processes have it; nothing else we start
    if address is None:
        try:
            _check_loopback(ray)
        except UserError:
            ray.shutdown()
            raise
    return ray, True


def _call_on_node(fn: Callable[..., Any], args: tuple, worker_setup: Callable[[], object] | None) -> tuple:
    """``fn(*args)`` on a worker: ("ok", value) or ("error", the exception, its whole traceback)."""
    try:
        if worker_setup is not None:
            worker_setup()
        return "ok", fn(*args)
    except Exception as exc:  # noqa: BLE001 (handed to the driver, which raises it: nothing is swallowed)
        return "error", exc, full_traceback(exc)


class RayPool:
    """Picklable calls on Ray workers, local or on a cluster, started and confined as
    :class:`RayExecutor` starts Ray: for work that is not a study's trial (a robot evaluation's
    units, say).

    Args:
      address: Ray cluster address, or ``None`` for a new local instance.
      workers: calls in flight at most (``None``: the cluster's CPUs / cpus_per_call, at least 1).
      cpus_per_call: CPUs Ray reserves for each call.
      worker_setup: as :class:`RayExecutor`'s.
      label: the address's name in a user's error (a command line's ``--address``).

    :meth:`wait` hands back ``(key, value)`` per finished call and raises what a call raised
    (a :class:`~codesign.errors.UserError` as itself, anything else as a RuntimeError carrying the
    worker's traceback).
    """

    def __init__(self, address: str | None = None, workers: int | None = None, cpus_per_call: float = 1.0,
                 worker_setup: Callable[[], object] | None = None, label: str = "--address") -> None:
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1 or None, got {workers!r}")
        self._ray, self._owns = _start_ray(address, label)
        self._pending: dict[Any, Any] = {}
        total = float(self._ray.cluster_resources().get("CPU", 0.0))
        if total < cpus_per_call:  # no call could ever start
            self.close()
            raise UserError(f"{label}: a Ray cluster with at least {cpus_per_call:g} CPUs, got {total:g}")
        self.capacity = workers if workers is not None else max(1, int(total // cpus_per_call))
        self._remote = self._ray.remote(num_cpus=cpus_per_call, max_retries=0)(_call_on_node)
        self._worker_setup = worker_setup

    def submit(self, key: Any, fn: Callable[..., Any], *args: Any) -> None:
        if len(self._pending) >= self.capacity:
            raise RuntimeError(f"RayPool has {len(self._pending)} calls in flight, its capacity")
        self._pending[self._remote.remote(fn, args, self._worker_setup)] = key

    @property
    def pending(self) -> int:
        return len(self._pending)

    def wait(self, timeout_s: float | None = None) -> list[tuple[Any, Any]]:
        if not self._pending:
            return []
        ready, _ = self._ray.wait(list(self._pending), num_returns=1, timeout=timeout_s)
        out = []
        for ref in ready:
            key = self._pending.pop(ref)
            try:
                got = self._ray.get(ref)
            except Exception as exc:  # noqa: BLE001 (the worker died: raised with what Ray said)
                raise RuntimeError(f"call {key!r}: worker lost: {error_message(exc)}") from exc
            if got[0] == "error":
                if isinstance(got[1], UserError):
                    raise got[1]
                raise RuntimeError(f"call {key!r} failed on a worker: {error_message(got[1])}\n{got[2]}")
            out.append((key, got[1]))
        return out

    def close(self) -> None:
        for ref in list(self._pending):
            self._ray.cancel(ref, force=True)
        self._pending = {}
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns = False


class RayExecutor(Executor):
    """Args:
      evaluator: what each job runs (pickled to the workers).
      address: Ray cluster address, or ``None`` for a new local instance.
      workers: jobs in flight at most (``None``: cluster CPUs / cpus_per_trial, at least 1).
      cpus_per_trial: CPUs Ray reserves for each job.
      worker_setup: a picklable callable each job calls in its worker before it runs (the command
        line's: :func:`codesign.plugins.load_plugins`); it must be cheap when repeated.
    """

    def __init__(self, evaluator: Evaluator, address: str | None = None, workers: int | None = None,
                 cpus_per_trial: float = 1.0, worker_setup: Callable[[], object] | None = None) -> None:
        if not isinstance(evaluator, Evaluator):
            raise TypeError(f"evaluator must be an Evaluator, got {type(evaluator).__name__}")
        if address is not None and (not isinstance(address, str) or not address):
            raise ValueError(f"address must be a non-empty string or None, got {address!r}")
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1 or None, got {workers!r}")
        if isinstance(cpus_per_trial, bool) or not isinstance(cpus_per_trial, (int, float)) or not (
                math.isfinite(cpus_per_trial) and cpus_per_trial > 0):
            raise ValueError(f"cpus_per_trial must be a number > 0, got {cpus_per_trial!r}")
        self._ray, self._owns = _start_ray(address)
        ray = self._ray
        total = float(ray.cluster_resources().get("CPU", 0.0))
        if total < cpus_per_trial:
            self.close()
            raise UserError(f"executor.cpus_per_trial: at most the cluster's {total:g} CPUs, got {cpus_per_trial:g}")
        self._capacity = workers if workers is not None else max(1, int(total // cpus_per_trial))
        self._cpus_per_trial = float(cpus_per_trial)
        self._remote = ray.remote(num_cpus=cpus_per_trial, max_retries=0)(_run_on_node)
        self._evaluator = ray.put(evaluator)
        self._worker_setup = worker_setup
        self._pending: dict[Any, Job] = {}

    @property
    def capacity(self) -> int:
        return self._capacity

    def submit(self, job: Job) -> None:
        if len(self._pending) >= self._capacity:
            raise RuntimeError(f"RayExecutor has {len(self._pending)} jobs in flight, its capacity")
        # What the job's controllers declared (a GPU for a PPO plug-in, say) on top of the trial's CPU share.
        cpus = max(self._cpus_per_trial, float(job.resources.get("cpus", 0.0)))
        gpus = float(job.resources.get("gpus", 0.0))
        remote = self._remote if (cpus, gpus) == (self._cpus_per_trial, 0.0) else \
            self._remote.options(num_cpus=cpus, num_gpus=gpus)
        self._pending[remote.remote(self._evaluator, job, self._worker_setup)] = job

    def wait(self, timeout_s: float | None = None) -> list[Outcome]:
        if not self._pending:
            return []
        ready, _ = self._ray.wait(list(self._pending), num_returns=1, timeout=timeout_s)
        rest = [r for r in self._pending if r not in ready]
        if ready and rest:  # collect everything else that is done too
            more, _ = self._ray.wait(rest, num_returns=len(rest), timeout=0)
            ready = list(ready) + list(more)
        out = []
        for ref in ready:
            job = self._pending.pop(ref)
            try:
                out.append(self._ray.get(ref))
            except Exception as exc:  # noqa: BLE001 (the worker process died, e.g. OOM or segfault: that trial FAILs)
                out.append(Outcome(job.number, None, f"worker lost: {error_message(exc).splitlines()[0]}", None, math.nan,
                                   full_traceback(exc)))
        return out

    def close(self) -> None:
        for ref in list(getattr(self, "_pending", {})):
            self._ray.cancel(ref, force=True)
        self._pending = {}
        if getattr(self, "_owns", False) and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns = False
