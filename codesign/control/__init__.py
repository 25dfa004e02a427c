"""Policies, short CMA-ES training runs and held-out evaluation (imports MuJoCo on use)."""

from codesign.control.policy import SharedLegPolicy, leg_features

__all__ = ["SharedLegPolicy", "leg_features", "evaluate_morphology"]


def evaluate_morphology(*args, **kwargs):
    """Train and evaluate a morphology on tasks (see :mod:`codesign.control.pipeline`)."""
    from codesign.control.pipeline import evaluate_morphology as _impl

    return _impl(*args, **kwargs)
