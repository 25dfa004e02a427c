"""The paper's figures from result tables (PNG and PDF, one style, every axis labelled with units).

Each figure function takes DataFrames (or morphologies), writes ``path`` and returns the written
paths: ``path`` with a ``.png``/``.pdf`` suffix writes that one file; without a suffix, or with
``formats`` given, one file per format. :func:`write_all` draws every figure a results folder
supports and says why it skipped the others. Figures never go through pyplot (see
:mod:`codesign.analysis.style`), so they render headless whatever the caller's backend.

One module per figure family: :mod:`.clouds` (acceleration clouds, the isotropy gallery, eta over
time), :mod:`.isotropy` (eta against leg count, ranked configurations), :mod:`.metrics` (task
metrics against leg count and against eta), :mod:`.redundancy` (box plots, leg-count effects,
proxy comparison), :mod:`.training` (learning curves) and :mod:`.folder` (:func:`write_all`).
"""

from __future__ import annotations

from codesign.analysis.figures.clouds import GalleryEntry, acceleration_clouds, isotropy_gallery, isotropy_over_time
from codesign.analysis.figures.folder import FIGURES, FiguresReport, write_all
from codesign.analysis.figures.isotropy import isotropy_vs_legs, ranked_configurations
from codesign.analysis.figures.metrics import isotropy_vs_metrics, metrics_vs_legs
from codesign.analysis.figures.redundancy import (
    THIN_HALF_WIDTH, THIN_ROBOTS, edge_labels, leg_effect_curves, predictor_comparison, redundancy_boxplots,
)
from codesign.analysis.figures.training import FITNESS_LABELS, fitness_label, learning_curves

__all__ = [
    "FIGURES", "FiguresReport", "GalleryEntry", "acceleration_clouds", "isotropy_gallery", "isotropy_over_time", "isotropy_vs_legs", "metrics_vs_legs", "isotropy_vs_metrics",
    "redundancy_boxplots", "ranked_configurations", "learning_curves", "leg_effect_curves", "predictor_comparison",
    "fitness_label", "edge_labels", "write_all", "FITNESS_LABELS", "THIN_ROBOTS", "THIN_HALF_WIDTH",
]
