"""What ``codesign run --check`` checks beyond each key's type: everything a run would otherwise
fail on later, refused while nothing is written.

- sizes against :mod:`codesign.limits` (episodes, population, directions, legs, trials, workers,
  quota bins) and the estimated memory of one batch of episodes per worker against the memory
  the machine has;
- the storage URL: a scheme SQLAlchemy has a dialect for, and a database that can be reached
  (an SQLite file's folder exists; a server's host and port answer), without connecting to write;
- the output folder: not an existing file, inside an existing folder (a named ``output`` is created,
  not the folders above it), writable, and a relative ``output`` may not climb out of the working
  directory with ``..``;
- sampler options by the type of the constructor's parameter (``n_startup_trials: abc`` would
  otherwise fail every trial at run time), and counts (``n_*``) that are not negative;
- names and paths no file system takes (over 255 bytes a component, 4096 a path), before anything
  is created;
- a Ray address that ``ray.init`` connects to within ``executor.connect_timeout_s`` seconds
  (default 10; ``CODESIGN_RAY_CONNECT_TIMEOUT_S`` overrides it), tried in a process of its own that
  is killed when the time is up; an empty address is refused, a storage whose driver imports, and no in-memory SQLite (a study
  kept there could never be continued);
- prune thresholds that some body can pass (``eta_min: 2`` would prune every candidate).
"""

from __future__ import annotations

import contextlib
import inspect
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from codesign.config import Context, Raw
from codesign.control.base import DEFAULT_EVAL_EPISODES
from codesign.control.registry import make_controller
from codesign.limits import MEMORY_FRACTION, available_memory_bytes, batch_bytes, exceeds
from codesign.errors import UserError
from codesign.sim.tasks import default_config

__all__ = ["check_run_values", "check_option_type", "check_storage_url", "check_output", "check_path_length",
           "check_ray_address", "ray_endpoint", "ray_timeout_s", "NAME_MAX_BYTES", "PATH_MAX_BYTES",
           "output_parent_to_make"]

#: The policy's control step (``codesign.sim.config.RobotConfig.control_dt_s``), restated so that a
#: spec validates without MuJoCo.
_CONTROL_DT_S = 0.04
_CONNECT_TIMEOUT_S = 3.0
#: What a file system takes (Linux's NAME_MAX and PATH_MAX, in bytes of the encoded name).
NAME_MAX_BYTES = 255
PATH_MAX_BYTES = 4096
#: The environment variable of the Ray connection timeout, and its default in seconds.
RAY_TIMEOUT_ENV = "CODESIGN_RAY_CONNECT_TIMEOUT_S"
RAY_TIMEOUT_DEFAULT_S = 10.0


def check_run_values(spec: Any, ctx: Context) -> None:
    """Every check of the module docs on a built spec; a SpecError naming the key otherwise."""
    _check_sizes(spec, ctx)
    _check_thresholds(spec, ctx)
    check_path_length(spec.name, ctx, "name")
    if spec.storage is not None:
        check_storage_url(spec.storage, ctx)
    check_output(spec, ctx)
    address = spec.executor.address
    if address is not None and (spec.executor.type == "ray" or not address.strip()):
        check_ray_address(address, ctx, spec.executor.connect_timeout_s)


def _limit(ctx: Context, key: str, name: str, value: float) -> None:
    want = exceeds(name, value)
    if want is not None:
        raise ctx.error(key, want, value)


#: Controller settings that count episodes, a population or physics steps, and the limit of each.
_SETTING_LIMITS = {"episodes": "episodes", "val_episodes": "episodes", "confirm_episodes": "episodes",
                   "population": "population", "sim_steps": "sim_steps"}


def _controller_settings(spec: Any) -> list[tuple[str, Any]]:
    """(key, settings) of each controller: ``training`` for a spec of one cmaes written as such."""
    return [("training" if spec.legacy_controllers else f"controllers[{i}]", c.settings)
            for i, c in enumerate(spec.controllers)]


def _count(settings: Any, key: str) -> int | float | None:
    value = getattr(settings, key, None)
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _eval_episodes(spec: Any) -> int:
    """The most held-out episodes any of the study's controllers is scored on."""
    return max(make_controller(c.type, c.settings).eval_episodes(spec.evaluation.episodes) for c in spec.controllers)


def _check_sizes(spec: Any, ctx: Context) -> None:
    _limit(ctx, "n_trials", "trials", spec.n_trials)
    _limit(ctx, "evaluation.episodes", "episodes", spec.evaluation.episodes or DEFAULT_EVAL_EPISODES)
    for where, settings in _controller_settings(spec):
        for key, name in _SETTING_LIMITS.items():
            if _count(settings, key) is not None:
                _limit(ctx, f"{where}.{key}", name, _count(settings, key))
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


def _tammes_bound_deg(n: int) -> float:
    """An upper bound on the smallest angle between ``n`` >= 3 unit vectors (Fejes Toth, 1943)."""
    omega = n / (n - 2) * math.pi / 6
    cot2 = 1.0 / math.tan(omega) ** 2
    return math.degrees(math.acos(max(-1.0, min(1.0, (cot2 - 1) / 2))))


def _check_thresholds(spec: Any, ctx: Context) -> None:
    """A prune threshold no body can pass would prune every candidate and the study would only say so
    at the end: eta and eta_exact are at most 1 (a body that accelerates equally in every direction),
    and n legs cannot all be further apart than Fejes Toth's bound."""
    prune = spec.surrogate.prune
    for rule in ("eta_min", "eta_exact_min"):
        value = getattr(prune, rule)
        if value is not None and value > 1:
            raise ctx.error(f"surrogate.prune.{rule}", "a threshold of at most 1 (the isotropy ratio is at most 1, so "
                                                       "a higher one prunes every candidate)", value)
    angle = prune.min_leg_angle_deg
    counts = [n for n in spec.search_space.leg_count_values() if n >= 3]
    if angle is not None and counts:
        worst = max(counts)
        top = _tammes_bound_deg(worst)
        if angle > top:
            raise ctx.error("surrogate.prune.min_leg_angle_deg",
                            f"an angle {worst} legs can keep (at most {top:.1f} deg between the closest two, Fejes "
                            "Toth's bound; a higher one prunes every candidate with that many legs)", angle)


def check_path_length(path: str | os.PathLike, ctx: Context, key: str) -> None:
    """Refuse a path a file system would refuse (ENAMETOOLONG) before anything is created."""
    text = os.fsencode(os.fspath(path))
    if len(text) > PATH_MAX_BYTES:
        raise ctx.error(key, f"a path of at most {PATH_MAX_BYTES} bytes", Raw(f"{len(text)} bytes"))
    for part in text.split(b"/"):
        if len(part) > NAME_MAX_BYTES:
            raise ctx.error(key, f"names of at most {NAME_MAX_BYTES} bytes each (what a file system takes)",
                            Raw(f"a name of {len(part)} bytes"))


def ray_timeout_s(setting: float | None = None) -> float:
    """Seconds a Ray address has to answer: ``CODESIGN_RAY_CONNECT_TIMEOUT_S`` where set (for commands
    without a spec, such as ``rescore --address``), else the spec's ``executor.connect_timeout_s``,
    else 10."""

    text = os.environ.get(RAY_TIMEOUT_ENV, "").strip()
    if not text:
        return RAY_TIMEOUT_DEFAULT_S if setting is None else float(setting)
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise UserError(f"{RAY_TIMEOUT_ENV}: a positive number of seconds, got {text!r}")
    return value


def ray_endpoint(address: str) -> tuple[str, int] | None:
    """(host, port) of a Ray address to probe, or None for ``auto``/``local`` (Ray finds those itself)."""
    text = address.strip()
    if text in ("auto", "local"):
        return None
    default = 10001 if text.startswith("ray://") else 6379
    text = text.removeprefix("ray://")
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, str(default)
    host = host.strip("[]")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        return None
    return host, int(port)


#: The probe: Ray's public API only, in a process of its own that is killed when time is up (a
#: ``ray.init`` that finds no cluster retries for minutes). It says when Ray is imported, so that the
#: timeout counts the connection, not the import.
_RAY_PROBE = ("import sys\nimport ray\nprint('imported', flush=True)\n"
              "ray.init(address=sys.argv[1], logging_level='ERROR', log_to_driver=False)\n"
              "ray.shutdown()\nprint('connected', flush=True)\n")
#: Seconds the probe may take to import Ray before its timeout starts.
_RAY_IMPORT_S = 60.0


def _probe_ray(address: str, timeout: float) -> str | None:
    """None when ``ray.init(address)`` connects and ``ray.shutdown()`` returns within ``timeout`` seconds
    of Ray's import; else why not, in a few words."""
    with tempfile.TemporaryFile(mode="w+") as errors:  # a file, not a pipe: Ray's retries may log a lot
        proc = subprocess.Popen([sys.executable, "-c", _RAY_PROBE, address], stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=errors, text=True, start_new_session=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        reader.start()
        try:
            deadline = time.monotonic() + _RAY_IMPORT_S
            while "imported\n" not in lines and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if "imported\n" not in lines and proc.poll() is None:
                raise subprocess.TimeoutExpired(proc.args, _RAY_IMPORT_S)
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            # The whole session: a probe that got as far as starting Ray's own processes takes them along.
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return "none answered"
        finally:
            reader.join(timeout=1.0)
            if proc.stdout is not None:
                proc.stdout.close()
        errors.seek(0)
        err = errors.read()
    if proc.returncode == 0 and "connected\n" in lines:
        return None
    if "imported\n" not in lines:
        return "Ray is not installed here (pip install ray)" if "No module named 'ray'" in err else \
            "Ray could not be imported"
    last = [line.strip() for line in err.splitlines() if line.strip()]
    return f"ray.init failed: {last[-1][:200]}" if last else f"ray.init failed (exit {proc.returncode})"


def check_ray_address(address: str, ctx: Context, timeout_s: float | None = None) -> None:
    """A Ray cluster at ``address`` that ``ray.init`` connects to within the timeout
    (:func:`ray_timeout_s`); a TCP port that merely accepts connections proves nothing."""
    if not isinstance(address, str) or not address.strip():
        raise ctx.error("executor.address", "a Ray cluster address (host:port, ray://host:port or auto), or null for "
                                            "a local instance", address)
    text = address.strip()
    if text == "local":
        return  # a new local instance: nothing to reach
    if text != "auto" and ray_endpoint(text) is None:
        raise ctx.error("executor.address", "a Ray cluster address: host:port, ray://host:port or auto", address)
    timeout = ray_timeout_s(timeout_s)
    why = _probe_ray(text, timeout)
    if why is not None:
        raise ctx.error("executor.address", f"a Ray cluster that ray.init connects to within {timeout:g} s "
                                            f"(executor.connect_timeout_s or {RAY_TIMEOUT_ENV}): {why}", address)


def _steps(seconds: float) -> int:
    return int(math.ceil(seconds / _CONTROL_DT_S))


def _task_seconds(spec: Any, task: str) -> float:

    seconds = float(default_config(task).duration_s)
    override = (spec.task_overrides.get(task) or {}).get("duration_s")
    return float(override) if isinstance(override, (int, float)) else seconds


def _check_memory(spec: Any, ctx: Context, n_legs: int) -> None:
    """One batch of episodes per worker, all at once, against the memory available now."""
    longest = max(_task_seconds(spec, t) for t in spec.tasks)
    batches: dict[str, tuple[float, Any]] = {}  # key: (bytes of its batch, the key's value)
    for where, s in _controller_settings(spec):
        # A learning controller with a population runs (population + 1) x episodes training episodes at
        # once, and its validation (plus confirmation) episodes at once.
        if None not in (_count(s, "population"), _count(s, "episodes"), _count(s, "episode_s")):
            batches[f"{where}.population"] = (batch_bytes((s.population + 1) * s.episodes, n_legs, _steps(s.episode_s)),
                                              s.population)
        if _count(s, "val_episodes") is not None:
            batches[f"{where}.val_episodes"] = (batch_bytes(s.val_episodes + (_count(s, "confirm_episodes") or 0),
                                                            n_legs, _steps(longest)), s.val_episodes)
    episodes = _eval_episodes(spec)
    batches["evaluation.episodes"] = (batch_bytes(episodes, n_legs, _steps(longest)), episodes)
    key, (need, value) = max(batches.items(), key=lambda kv: kv[1][0])
    workers = spec.executor.workers or (os.cpu_count() or 1) if spec.executor.type == "ray" else 1
    total = need * workers
    have = available_memory_bytes()
    if have is None or total <= MEMORY_FRACTION * have:
        return
    gib = 2.0**30
    raise ctx.error(key, f"batches that fit in memory: one batch needs about {need / gib:.2g} GiB ({n_legs} legs), "
                         f"x {workers} workers = {total / gib:.3g} GiB, over {MEMORY_FRACTION:.0%} of the "
                         f"{have / gib:.3g} GiB available; lower {key}, the episode length or executor.workers",
                    value)


def check_storage_url(url: str, ctx: Context) -> None:
    """A URL Optuna's RDB storage can open, and a database that answers (nothing is created)."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    from codesign.study.storage import masked_url

    shown = Raw(masked_url(url))
    try:
        parsed = make_url(url)
        dialect = parsed.get_dialect()
        # The dialect class loads without its DBAPI module (psycopg2, pymysql); a run imports that.
        load = getattr(dialect, "import_dbapi", None) or getattr(dialect, "dbapi", None)
        if callable(load):
            load()
    except (ArgumentError, NoSuchModuleError, ValueError):
        raise ctx.error("storage", "an Optuna storage URL with a database scheme SQLAlchemy knows (sqlite:///study.db, "
                                   "postgresql://..., mysql://...)", shown) from None
    except ImportError as exc:
        raise ctx.error("storage", f"a database whose driver is installed ({exc.name or exc})", shown) from None
    if parsed.get_backend_name() == "sqlite":
        db = parsed.database
        if not db or db == ":memory:" or "mode=memory" in str(parsed):
            raise ctx.error("storage", "an SQLite file (sqlite:///study.db): an in-memory database is gone when the "
                                       "run ends, so the study could never be continued", shown)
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


def _results_root(out: Path) -> bool:
    """``out`` is ``X/results/<name>`` with ``X`` an existing folder: run may make ``results/`` there."""
    return out.parent.name == "results" and out.parent.parent.is_dir()


def output_parent_to_make(spec: Any) -> Path | None:
    """The one folder above a study's output that ``run`` may make: its results root (``results/``)."""
    out = Path(spec.output_dir)
    return out.parent if not out.parent.is_dir() and _results_root(out) else None


def check_output(spec: Any, ctx: Context) -> None:
    """The results folder can be made and written, and is not an existing file."""
    out = Path(spec.output_dir)
    check_path_length(out.absolute(), ctx, "output")
    if spec.output is not None and not Path(spec.output).is_absolute():
        parts = Path(os.path.normpath(spec.output)).parts
        if parts and parts[0] == "..":
            raise ctx.error("output", "a folder inside the working directory (a relative output may not climb out "
                                      "with '..'; give an absolute path to write elsewhere)", spec.output)
    if out.exists() and not out.is_dir():
        raise ctx.error("output", "a results folder, not an existing file", str(out))
    if spec.output is not None and not out.parent.is_dir() and not _results_root(out):
        # A named output is made, not the folders above it, but for a results root (``.../results/<name>``,
        # as the default results/<name>) whose own parent exists.
        what = "is a file" if out.parent.exists() else "does not exist"
        raise ctx.error("output", f"a folder inside an existing folder ({out.parent} {what}; create it first)",
                        spec.output)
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
    if key.startswith("n_") and isinstance(value, int) and not isinstance(value, bool) and value < 0:
        raise ctx.error(f"sampler.options.{key}", f"a count >= 0 (optuna's {cls.__name__} option {key})", value)
