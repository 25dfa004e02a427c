"""Analysis of study results: tables in, statistics, Pareto fronts and the paper's figures out.

Everything works on pandas DataFrames read from ``results/<name>/`` with :func:`load`, so a
notebook can do the same::

    from codesign.analysis import load, pareto_front, redundancy_tests, correlations
    trials, evaluations = load("results/redundancy-small-v1")
    flat = evaluations[evaluations.task == "flat"]
    redundancy_tests(flat, "relative_distance_error", bins=10)
    pareto_front(flat, maximize=["eta"], minimize=["tracking_error_mps"])

Figures live in :mod:`codesign.analysis.figures` (matplotlib is imported when a figure is drawn).
"""

from codesign.results.reader import (
    EVALUATIONS_DTYPES,
    LEARNING_CURVES_DTYPES,
    SYMMETRIC_GENERATORS,
    TRIALS_DTYPES,
    load,
    load_learning_curves,
    morphology_of,
    sampled,
    with_designs,
)
from codesign.analysis.pareto import pareto_front, pareto_mask
from codesign.analysis.stats import (
    assign_bins,
    bin_edges,
    bin_summary,
    correlations,
    plateau_onset,
    redundancy_tests,
    stars,
    symmetric_isotropy,
)
from codesign.analysis.tables import Analysis, analyze, write_analysis

__all__ = [
    "EVALUATIONS_DTYPES", "LEARNING_CURVES_DTYPES", "SYMMETRIC_GENERATORS", "TRIALS_DTYPES", "Analysis", "analyze",
    "assign_bins", "bin_edges", "bin_summary", "correlations", "load", "load_learning_curves", "morphology_of",
    "pareto_front", "pareto_mask", "plateau_onset", "redundancy_tests", "sampled", "stars",
    "symmetric_isotropy", "with_designs", "write_analysis",
]
