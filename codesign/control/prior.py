"""The packaged warm-start policies (``codesign/data/prior.npz``, one per observation mode)."""

from __future__ import annotations

import hashlib
from importlib import resources

import numpy as np

__all__ = ["PRIOR_FILES", "load_prior", "load_prior_policy", "prior_file", "prior_fingerprint"]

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


def load_prior(arch, observation: str = "proprio", rng: np.random.Generator | None = None) -> np.ndarray | None:
    """Parameters of the packaged prior for ``arch`` and ``observation``, or None when none ships for it.

    A branchless prior serves an architecture with a nonlinear branch too: the branch is added
    silent (:meth:`~codesign.control.policy.SharedLegPolicy.with_branch`, its input weights drawn
    from ``rng``), so the policy starts acting exactly as the prior.
    """
    saved = load_prior_policy(observation)
    if saved is None or tuple(saved.hidden) != tuple(arch.hidden) or saved.observation != observation:
        return None
    if saved.branch == arch.branch:
        return saved.params
    if saved.branch == 0:
        return arch.with_branch(saved.params, rng if rng is not None else np.random.default_rng(0))
    return None


def prior_fingerprint(observation: str = "proprio") -> str | None:
    """First 16 hex digits of the SHA-256 of the packaged prior's file for ``observation``, or None.

    A study records it (with the feature-map version) so that a run never continues results that
    another prior scored.
    """
    if observation not in PRIOR_FILES:
        return None
    path = prior_file(observation)
    if not path.is_file():
        return None
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
