"""Saved policies: ``.npz`` with the parameters, the architecture and where they came from.

Keys: ``params`` (P,), ``hidden`` (layer sizes), ``branch`` (units of the nonlinear branch; files
without it have none), ``features`` (feature-map version) and ``meta`` (a JSON string: morphology name/spec/leg count/fingerprint, task, seed, budget,
generations, package version, training seeds, learning curve). :func:`load_policy` refuses a
file whose architecture cannot run here; :func:`check_policy` lists what differs from the
morphology and task it is about to be used with.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from codesign.control.policy import SharedLegPolicy
from codesign.errors import UserError
from codesign.fileio import atomic_write_bytes
from codesign.morphology import Morphology
from codesign import __version__

__all__ = ["FEATURE_VERSION", "SavedPolicy", "save_policy", "load_policy", "check_policy", "morphology_fingerprint"]

#: Bumped whenever leg_features changes meaning; saved policies of another version are refused.
FEATURE_VERSION = 3


def morphology_fingerprint(morphology: Morphology) -> str:
    return hashlib.sha256(morphology.key()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class SavedPolicy:
    params: np.ndarray
    hidden: tuple[int, ...]
    meta: dict[str, Any] = field(default_factory=dict)
    branch: int = 0

    @property
    def architecture(self) -> SharedLegPolicy:
        return SharedLegPolicy(self.hidden, self.branch)

    @property
    def observation(self) -> str:
        """The observation mode the policy was trained on (``"proprio"`` unless its meta says otherwise)."""
        return str(self.meta.get("observation", "proprio"))


def save_policy(path: str | Path, params: np.ndarray, hidden: tuple[int, ...], meta: dict[str, Any],
                branch: int = 0) -> Path:
    """Write atomically (temp file, then rename)."""

    path = Path(path)
    if path.suffix != ".npz":
        raise UserError(f"{path}: policy files must end in .npz")
    arch = SharedLegPolicy(tuple(hidden), int(branch))
    params = np.asarray(params, dtype=np.float64)
    if params.shape != (arch.n_params,):
        raise UserError(f"{path}: {arch.n_params} parameters expected for {_describe(arch)}, got {params.shape}")
    full_meta = {"package_version": __version__, **meta}
    buf = io.BytesIO()
    extra = {"branch": np.int64(branch)} if branch else {}  # branchless files stay as they were
    np.savez(buf, params=params, hidden=np.asarray(hidden, dtype=np.int64), features=np.int64(FEATURE_VERSION),
             meta=np.array(json.dumps(full_meta, default=_json_default)), **extra)
    return atomic_write_bytes(path, buf.getvalue())


def _describe(arch: SharedLegPolicy) -> str:
    return f"hidden={arch.hidden}" + (f", branch={arch.branch}" if arch.branch else "")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def load_policy(path: str | Path) -> SavedPolicy:
    """Read a policy file; raise :class:`UserError` if it is not one this version can run."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such policy file")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = {"params", "hidden", "features", "meta"} - set(z.files)
            if missing:
                raise UserError(f"{path}: not a codesign policy (missing {', '.join(sorted(missing))})")
            params = np.array(z["params"], dtype=np.float64)
            hidden = tuple(int(h) for h in z["hidden"])
            branch = int(z["branch"]) if "branch" in z.files else 0
            features = int(z["features"])
            meta = json.loads(str(z["meta"]))
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read policy: {exc}") from None
    if features != FEATURE_VERSION:
        raise UserError(f"{path}: feature version {features} does not match this codesign ({FEATURE_VERSION}); retrain")
    arch = SharedLegPolicy(hidden, branch)
    if params.shape != (arch.n_params,):
        raise UserError(f"{path}: {params.size} parameters do not fit {_describe(arch)} ({arch.n_params} expected)")
    return SavedPolicy(params, hidden, meta, branch)


def check_policy(saved: SavedPolicy, morphology: Morphology | None = None, task: str | None = None) -> list[str]:
    """What differs between the policy's training setup and its intended use (may be empty)."""
    out = []
    m = saved.meta.get("morphology", {})
    if morphology is not None and m:
        if m.get("n_legs") != morphology.n_legs:
            out.append(f"trained on {m.get('n_legs')} legs, used on {morphology.n_legs}")
        elif m.get("fingerprint") != morphology_fingerprint(morphology):
            out.append(f"trained on morphology {m.get('name')!r}, used on {morphology.name!r}")
    if task is not None and saved.meta.get("task") not in (None, task):
        out.append(f"trained for task {saved.meta.get('task')!r}, used for {task!r}")
    return out
