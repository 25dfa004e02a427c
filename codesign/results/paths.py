"""Where a study's per-trial files live inside its results folder.

One place for the path convention, so that the driver that writes a trial's policy and the
commands that read it (``codesign render DIR --trial N``, ``codesign report``) cannot drift apart.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["POLICIES_DIR", "policy_path"]

#: Folder under the results folder with each trial's trained policies (``codesign.control.io`` format).
POLICIES_DIR = "policies"


def policy_path(results_dir: str | os.PathLike, trial: int, task: str, controller: str | None = None) -> Path:
    """``results_dir/policies/trial-00042-flat.npz``: trial ``trial``'s policy trained for ``task`` by the
    study's first controller; ``trial-00042-flat-NAME.npz`` by its controller ``NAME``."""
    tail = "" if controller is None else f"-{controller}"
    return Path(results_dir) / POLICIES_DIR / f"trial-{int(trial):05d}-{task}{tail}.npz"
