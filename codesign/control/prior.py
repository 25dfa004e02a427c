"""The packaged warm-start policies (``codesign/data/prior.npz``, one per observation mode)."""

from __future__ import annotations

from importlib import resources

import numpy as np

__all__ = ["PRIOR_FILES", "load_prior", "load_prior_policy", "prior_file"]

#: Packaged prior per observation mode (see ``codesign train-prior``).
PRIOR_FILES = {"proprio": "prior.npz", "privileged": "prior-privileged.npz"}


def prior_file(observation: str = "proprio"):
    """The packaged prior's resource path for ``observation`` (it may not exist)."""
    return resources.files("codesign") / "data" / PRIOR_FILES.get(observation, "")


def load_prior_policy(observation: str = "proprio"):
    """The packaged prior for ``observation`` as a :class:`~codesign.control.io.SavedPolicy`, or None."""
    from codesign.control.io import load_policy

    if observation not in PRIOR_FILES:
        return None
    path = prior_file(observation)
    if not path.is_file():
        return None
    with resources.as_file(path) as p:
        return load_policy(p)


def load_prior(arch, observation: str = "proprio") -> np.ndarray | None:
    """Parameters of the packaged prior for ``arch`` and ``observation``, or None when none ships for it."""
    saved = load_prior_policy(observation)
    if saved is None or tuple(saved.hidden) != tuple(arch.hidden) or saved.observation != observation:
        return None
    return saved.params
