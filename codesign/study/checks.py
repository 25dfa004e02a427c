"""What ``codesign run --check`` checks beyond each key's type: everything a run would otherwise
fail on later, refused while nothing is written.

- sizes against :mod:`codesign.limits` (episodes, population, directions, legs, trials, workers,
  quota bins) and the estimated memory of one batch of episodes per worker against the memory
  the machine has;
- the storage URL: a scheme SQLAlchemy has a dialect for, and a database that can be reached
  (an SQLite file's folder exists; a server's host and port answer), without connecting to write;
- the output folder: not an existing file, creatable and writable, and a relative ``output`` may
  not climb out of the working directory with ``..``;
- sampler options by the type of the constructor's parameter (``n_startup_trials: abc`` would
  otherwise fail every trial at run time).
"""

from __future__ import annotations

import inspect
import math
import os
import socket
import tempfile
from pathlib import Path
from typing import Any

from codesign.control.base import DEFAULT_EVAL_EPISODES
from codesign.limits import MEMORY_FRACTION, available_memory_bytes, batch_bytes, exceeds
from codesign.config import Context, Raw

__all__ = ["check_run_values", "check_option_type", "check_storage_url", "check_output"]

#: The policy's control step (``codesign.sim.config.RobotConfig.control_dt_s``), restated so that a
#: spec validates without MuJoCo.
_CONTROL_DT_S = 0.04
_CONNECT_TIMEOUT_S = 3.0


def check_run_values(spec: Any, ctx: Context) -> None:
    """Every check of the module docs on a built spec; a SpecError naming the key otherwise."""
    _check_sizes(spec, ctx)
    if spec.storage is not None:
        check_storage_url(spec.storage, ctx)
    check_output(spec, ctx)


def _limit(ctx: Context, key: str, name: str, value: float) -> None:
    want = exceeds(name, value)
    if want is not None:
        raise ctx.error(key, want, value)


def _check_sizes(spec: Any, ctx: Context) -> None:
    tr, ev = spec.training, spec.evaluation
    _limit(ctx, "n_trials", "trials", spec.n_trials)
    _limit(ctx, "evaluation.episodes", "episodes", ev.episodes or DEFAULT_EVAL_EPISODES)
    _limit(ctx, "training.episodes", "episodes", tr.episodes)
    _limit(ctx, "training.val_episodes", "episodes", tr.val_episodes)
    _limit(ctx, "training.confirm_episodes", "episodes", tr.confirm_episodes)
    _limit(ctx, "training.population", "population", tr.population)
    _limit(ctx, "surrogate.n_directions", "directions", spec.surrogate.n_directions)
    if spec.audit is not None:
        _limit(ctx, "audit.mpc_episodes", "episodes", spec.audit.mpc_episodes)
    if spec.surrogate.prune.quotas is not None:
        _limit(ctx, "surrogate.prune.quotas.bins", "bins", spec.surrogate.prune.quotas.bins)
    if spec.executor.workers is not None:
        _limit(ctx, "executor.workers", "workers", spec.executor.workers)
    _limit(ctx, "executor.cpus_per_trial", "cpus", spec.executor.cpus_per_trial)
    counts = spec.search_space.leg_count_values()
    if counts:
        _limit(ctx, "search_space", "legs", max(counts))
    if spec.needs_simulation and counts:
        _check_memory(spec, ctx, max(counts))


def _steps(seconds: float) -> int:
    return int(math.ceil(seconds / _CONTROL_DT_S))


def _task_seconds(spec: Any, task: str) -> float:
    from codesign.sim.tasks import default_config

    seconds = float(default_config(task).duration_s)
    override = (spec.task_overrides.get(task) or {}).get("duration_s")
    return float(override) if isinstance(override, (int, float)) else seconds


def _check_memory(spec: Any, ctx: Context, n_legs: int) -> None:
    """One batch of episodes per worker, all at once, against the memory available now."""
    tr, ev = spec.training, spec.evaluation
    longest = max(_task_seconds(spec, t) for t in spec.tasks)
    batches = {
        "training.population": batch_bytes((tr.population + 1) * tr.episodes, n_legs, _steps(tr.episode_s)),
        "training.val_episodes": batch_bytes(tr.val_episodes + tr.confirm_episodes, n_legs, _steps(longest)),
        "evaluation.episodes": batch_bytes(ev.episodes or DEFAULT_EVAL_EPISODES, n_legs, _steps(longest)),
    }
    key, need = max(batches.items(), key=lambda kv: kv[1])
    workers = spec.executor.workers or (os.cpu_count() or 1) if spec.executor.type == "ray" else 1
    total = need * workers
    have = available_memory_bytes()
    if have is None or total <= MEMORY_FRACTION * have:
        return
    gib = 2.0**30
    raise ctx.error(key, f"batches that fit in memory: one batch needs about {need / gib:.2g} GiB ({n_legs} legs), "
                         f"x {workers} workers = {total / gib:.3g} GiB, over {MEMORY_FRACTION:.0%} of the "
                         f"{have / gib:.3g} GiB available; lower {key}, the episode length or executor.workers",
                    getattr(tr, key.split(".")[1]) if key.startswith("training.") else ev.episodes)


def check_storage_url(url: str, ctx: Context) -> None:
    """A URL Optuna's RDB storage can open, and a database that answers (nothing is created)."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    from codesign.study.storage import masked_url

    shown = Raw(masked_url(url))
    try:
        parsed = make_url(url)
        parsed.get_dialect()
    except (ArgumentError, NoSuchModuleError, ValueError):
        raise ctx.error("storage", "an Optuna storage URL with a database scheme SQLAlchemy knows (sqlite:///study.db, "
                                   "postgresql://..., mysql://...)", shown) from None
    except ImportError as exc:
        raise ctx.error("storage", f"a database whose driver is installed ({exc.name or exc})", shown) from None
    if parsed.get_backend_name() == "sqlite":
        db = parsed.database
        if db and db != ":memory:" and not db.startswith("file:"):
            folder = Path(db).parent
            if not folder.is_dir():
                raise ctx.error("storage", f"an SQLite file in an existing folder ({folder} does not exist)", shown)
            if Path(db).exists() and not Path(db).is_file():
                raise ctx.error("storage", "an SQLite file, not a folder", shown)
        return
    host, port = parsed.host, parsed.port
    if not host:
        return  # a local socket: the driver finds it, and reports itself when it cannot
    if port is None:
        port = {"postgresql": 5432, "mysql": 3306, "mariadb": 3306, "mssql": 1433, "oracle": 1521}.get(
            parsed.get_backend_name())
        if port is None:
            return
    try:
        with socket.create_connection((host, port), timeout=_CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise ctx.error("storage", f"a database server that answers at {host}:{port} "
                                   f"({exc.strerror or type(exc).__name__})", shown) from None


def check_output(spec: Any, ctx: Context) -> None:
    """The results folder can be made and written, and is not an existing file."""
    out = Path(spec.output_dir)
    if spec.output is not None and not Path(spec.output).is_absolute():
        parts = Path(os.path.normpath(spec.output)).parts
        if parts and parts[0] == "..":
            raise ctx.error("output", "a folder inside the working directory (a relative output may not climb out "
                                      "with '..'; give an absolute path to write elsewhere)", spec.output)
    if out.exists() and not out.is_dir():
        raise ctx.error("output", "a results folder, not an existing file", str(out))
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ctx.error("output", f"a folder that can be created ({probe} is a file)", str(out))
    # A real write, removed at once: os.access answers yes for root, and for /proc, whose folders
    # refuse every mkdir.
    try:
        tempfile.TemporaryDirectory(dir=probe, prefix=".codesign-check-").cleanup()
    except OSError as exc:
        raise ctx.error("output", f"a folder that can be written ({probe}: {exc.strerror or exc})", str(out)) from None


_SIMPLE = {"int": int, "float": float, "bool": bool, "str": str, "None": type(None)}


def check_option_type(cls: type, key: str, value: Any, ctx: Context) -> None:
    """``value`` has the type ``cls.__init__`` declares for ``key``, where that is a plain type."""
    param = inspect.signature(cls.__init__).parameters.get(key)
    if param is None:
        return
    ann = param.annotation
    names: list[str] | None = None
    if isinstance(ann, str):
        names = [p.strip() for p in ann.replace("Optional[", "").rstrip("]").split("|")]
    elif isinstance(ann, type):
        names = [ann.__name__]
    if names is None or not names or any(n not in _SIMPLE for n in names):
        default = param.default
        if default is inspect.Parameter.empty or default is None or type(default) not in _SIMPLE.values():
            return  # a callable, a distribution, ...: optuna checks it itself
        names = [type(default).__name__]
    types = [_SIMPLE[n] for n in names]
    ok = any(isinstance(value, t) and not (t in (int, float) and isinstance(value, bool)) for t in types)
    if float in types and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        want = " or ".join({"int": "an integer", "float": "a number", "bool": "true or false", "str": "a string",
                            "None": "null"}[n] for n in names)
        raise ctx.error(f"sampler.options.{key}", f"{want} (optuna's {cls.__name__} option {key})", value)
