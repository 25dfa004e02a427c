"""The packaged warm-start policy (``codesign/data/prior.npz``)."""

from __future__ import annotations

from importlib import resources

import numpy as np

__all__ = ["PRIOR_FILE", "load_prior"]

PRIOR_FILE = "prior.npz"


def load_prior(arch) -> np.ndarray | None:
    """Parameters of the packaged prior for ``arch``, or None when none ships for it."""
    from codesign.control.io import load_policy

    path = resources.files("codesign") / "data" / PRIOR_FILE
    if not path.is_file():
        return None
    with resources.as_file(path) as p:
        saved = load_policy(p)
    if tuple(saved.hidden) != tuple(arch.hidden):
        return None
    return saved.params
