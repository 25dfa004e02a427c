"""Studies: YAML specs, search spaces, surrogate pruning, the Optuna ask/tell driver and executors.

``codesign.study`` stays light: Optuna is imported when a study runs, Ray only by the Ray
executor, MuJoCo only by the simulation evaluator in the workers.
"""

from codesign.study.evaluators import Evaluator, FakeEvaluator, SimEvaluator
from codesign.study.search_space import FOOT_CONTACT_ANGLE_DEG, SearchSpace, load_search_space
from codesign.study.spec import StudySpec, default_config, load_spec

__all__ = [
    "Evaluator", "FakeEvaluator", "SimEvaluator", "FOOT_CONTACT_ANGLE_DEG", "SearchSpace", "StudySpec",
    "default_config", "load_search_space", "load_spec", "run_study",
]


def run_study(*args, **kwargs):
    """See :func:`codesign.study.driver.run_study` (imported on first use)."""
    from codesign.study.driver import run_study as _run

    return _run(*args, **kwargs)
