"""The numerical environment a run computed in: the libraries whose arithmetic reaches a score, and
the CPU they dispatched on.

A seed fixes every random choice, but not the rounding of the library builds and CPU kernels
that compute with it. A study records these per run (``runs`` in ``meta.json``), so that a score
that differs between two parts of a study can be told from a change of protocol.
"""
from __future__ import annotations

import hashlib
import json
import platform
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Mapping, Sequence

#: Distributions whose arithmetic reaches a score (simulation, linear algebra, the optimiser).
NUMERIC_PACKAGES: tuple[str, ...] = ("mujoco", "numpy", "scipy", "cmaes")

#: CPU flags that change which SIMD kernels those libraries run (Linux ``/proc/cpuinfo`` names).
SIMD_FLAGS: tuple[str, ...] = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512vl", "neon", "asimd")

CPUINFO = Path("/proc/cpuinfo")


def _version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _cpu(cpuinfo: Path) -> tuple[str, list[str]]:
    """The CPU's model name and which of :data:`SIMD_FLAGS` it has (from ``cpuinfo`` where it exists)."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        text = cpuinfo.read_text(errors="replace")
    except OSError:
        return model, []
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if key == "model name" and value.strip():
            model = value.strip()
        elif key in ("flags", "features"):
            flags.update(value.split())
    return model, [f for f in SIMD_FLAGS if f in flags]


def numerical_environment(cpuinfo: Path = CPUINFO) -> dict[str, Any]:
    """What fixes a run's arithmetic beyond its code and seeds: Python, the platform, the CPU model and
    its SIMD flags, and the versions of :data:`NUMERIC_PACKAGES` (None: not installed). JSON-ready."""
    model, flags = _cpu(cpuinfo)
    return {
        "python": platform.python_version(),
        "platform": f"{platform.system()}-{platform.machine()}",
        "cpu": model,
        "simd": flags,
        "packages": {name: _version(name) for name in NUMERIC_PACKAGES},
    }


def environment_id(environment: Mapping[str, Any]) -> str:
    """A short name for one :func:`numerical_environment` record (12 hex digits of the SHA-256 of its
    sorted JSON): what a result row keeps, ``meta.json`` ``environments`` mapping it to the record."""
    return hashlib.sha256(json.dumps(environment, sort_keys=True).encode()).hexdigest()[:12]


@lru_cache(maxsize=1)
def _this_process() -> tuple[str, str]:
    environment = numerical_environment()
    return environment_id(environment), json.dumps(environment, sort_keys=True)


def process_environment() -> tuple[str, dict[str, Any]]:
    """(id, record) of this process's numerical environment, read once per process: what a worker
    attaches to every job it runs (a fresh dict each call, so a caller may keep or change it)."""
    key, text = _this_process()
    return key, json.loads(text)


def environment_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """``key: old -> new`` for each entry of two :func:`numerical_environment` records that differs."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += [f"{key}.{k}: {a.get(k)} -> {b.get(k)}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        elif a != b:
            out.append(f"{key}: {a} -> {b}")
    return out


def worker_note(trial: int, worker: str | None, driver: Mapping[str, Any], key: str,
                worker_environment: Mapping[str, Any]) -> str:
    """What to say, once, when trial ``trial`` came back from ``worker`` computed in the environment
    ``key`` (record ``worker_environment``) other than the ``driver``'s own."""
    changes = environment_changes(dict(driver), dict(worker_environment))
    return (f"trial {trial} ran on worker {worker} in another numerical environment than the driver's "
            f"({'; '.join(changes)}); its rows name it (evaluations.parquet column environment, meta.json "
            f"environments {key})")


def resume_note(earlier: Sequence[Any], current: dict[str, Any]) -> str | None:
    """What to say when work resumes in ``current`` after the runs recorded in ``earlier`` (entries
    with an ``environment`` key, oldest first): None when there were none or nothing changed."""
    if not earlier:
        return None
    last = earlier[-1].get("environment") if isinstance(earlier[-1], Mapping) else None
    if not isinstance(last, Mapping):
        return ("the earlier runs recorded no numerical environment (this one records it in meta.json); their "
                "scores need not be reproducible bit for bit here")
    changes = environment_changes(dict(last), current)
    if not changes:
        return None
    return (f"this run computes in another numerical environment than the last ({'; '.join(changes)}): the same "
            "seeds need not give the same scores")
