"""Every figure a results folder supports (:func:`write_all`), each skipped figure with its reason."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.analysis.figures._common import _task_rows, _tasks
from codesign.analysis.figures.clouds import acceleration_clouds
from codesign.analysis.figures.isotropy import isotropy_vs_legs, ranked_configurations
from codesign.analysis.figures.metrics import isotropy_vs_metrics, metrics_vs_legs
from codesign.analysis.figures.redundancy import leg_effect_curves, predictor_comparison, redundancy_boxplots
from codesign.analysis.figures.training import _training_names, learning_curves
from codesign.analysis.stats import MIN_GROUP_SAMPLES, Binning, _binned, study_binning
from codesign.analysis.style import FORMATS
from codesign.errors import UserError
from codesign.fileio import check_output_folder, owned_folder
from codesign.results.reader import SYMMETRIC_GENERATORS, load, load_learning_curves, morphology_of, sampled, with_designs
from codesign.results.schema import LEGACY_CONTROLLER

#: File stem of each figure :func:`write_all` can draw, with the paper figure it follows.
FIGURES: dict[str, str] = {
    "fig3a_acceleration_clouds": "Fig. 2 / 3A: a_max(u) over 2,048 directions",
    "fig3b_isotropy_vs_legs": "Fig. 3B: eta of Thomson layouts against leg count, plateau marked",
    "fig4_metrics_vs_legs": "Fig. 4: task metrics of the symmetric designs against leg count",
    "fig5_isotropy_vs_metrics": "Fig. 5: eta against each task metric, Pareto front, symmetric designs labelled",
    "figS2_ranked_configurations": "Fig. S2: configurations ranked by eta and by Thomson energy",
    "figS3_redundancy": "Fig. S3: relative distance error per isotropy bin and leg count",
    "learning_curves": "training curves (validation score against physics steps, or best training fitness)",
    "fig_leg_effects": "effect of more legs on tracking error against eta, the conclusion table's cubic model (OLS and "
                       "rank, HC3 95%)",
    "fig_predictors": "which isotropy proxy predicts the redundancy metric, per leg count",
}


# --- everything a results folder supports -------------------------------------------------------------

@dataclass
class FiguresReport:
    """What :func:`write_all` wrote (paths) and skipped (figure name, reason)."""

    written: list[Path] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)


def _complete(trials: pd.DataFrame) -> pd.DataFrame:
    return trials[(trials["state"] == "COMPLETE").to_numpy(dtype=bool)]


def _cloud_choice(trials: pd.DataFrame) -> tuple[list, list[str]]:
    # Only simulated designs: a pruned candidate (outside the range, over quota) is not a study result.
    trials = _complete(trials)
    ok = trials[trials["directions"].notna() & np.isfinite(trials["eta"].to_numpy(dtype=float))]
    sym = ok[ok["generator"].isin(SYMMETRIC_GENERATORS).fillna(False).to_numpy(dtype=bool)]
    picked = []
    if len(sym):
        seen = set()
        for _, r in sym.sort_values(["n_legs", "trial"]).iterrows():
            m = morphology_of(r)
            if m.key() not in seen:
                seen.add(m.key())
                picked.append((m, f"trial {r['trial']}: {r['morphology']}"))
        if len(picked) > 8:
            picked = [picked[i] for i in np.unique(np.linspace(0, len(picked) - 1, 8).round().astype(int))]
    else:
        counts = sorted(ok["n_legs"].unique())
        if len(counts) > 4:
            counts = [counts[i] for i in np.unique(np.linspace(0, len(counts) - 1, 4).round().astype(int))]
        for n in counts:
            grp = ok[ok["n_legs"] == n].sort_values("eta", kind="stable")
            for tag, pos in _cloud_positions(len(grp)):
                r = grp.iloc[pos]
                picked.append((morphology_of(r), f"trial {r['trial']} ({tag})"))
    return [m for m, _ in picked], [t for _, t in picked]


def _cloud_positions(n: int) -> list[tuple[str, int]]:
    """Distinct (tag, position) picks among ``n`` bodies sorted by eta: lowest, median, highest
    where there are three or more; a leg count with fewer says so instead of repeating a body."""
    if n >= 3:
        return [("lowest η", 0), ("median η", (n - 1) // 2), ("highest η", n - 1)]
    if n == 2:
        return [("lower η of 2", 0), ("higher η of 2", 1)]
    return [("only body", 0)] if n == 1 else []


def _comparable_cell(ev: pd.DataFrame, binning: Binning | None) -> bool:
    """Whether some task has a bin with two leg counts of at least MIN_GROUP_SAMPLES robots each."""
    for task in _tasks(ev):
        sub = _task_rows(ev, task)
        edges, idx, y, g, groups = _binned(sub, "relative_distance_error", "n_legs", "eta", 10, None,
                                           "redundancy_boxplots", binning)
        for b in np.arange(edges.size - 1):
            sizes = [int(((idx == b) & (g == grp)).sum()) for grp in groups]
            if sum(n >= MIN_GROUP_SAMPLES for n in sizes) >= 2:
                return True
    return False


#: Figures no controller's score enters: drawn once per folder.
_INDEPENDENT = ("fig3a_acceleration_clouds", "fig3b_isotropy_vs_legs", "figS2_ranked_configurations")


# Long (99 lines) on purpose: one attempt or skip per figure, in FIGURES order, reads as the list of
# figures with the condition each needs; split, every piece would take the same five tables.
def write_all(results_dir: str | os.PathLike, output: str | os.PathLike | None = None, *,
              formats: Sequence[str] = FORMATS, n_directions: int = 2048, controller: str | None = None,
              independent: bool = True) -> FiguresReport:
    """Draw every figure in :data:`FIGURES` that the folder's tables support into ``output``
    (default ``results_dir/figures``). A figure the data cannot support is skipped with its reason;
    bad tables raise :class:`~codesign.errors.UserError` from :func:`~codesign.results.reader.load`.

    Every figure shows COMPLETE (simulated) trials only; the redundancy box plots use the study's
    quota bins when its spec has them, and they, the leg-effect and the predictor figures leave the
    spec's reference designs out (fig5 labels them). ``controller``: whose scores (None: the
    study's first controller; ``codesign.results.reader.load``). ``independent``: also the figures that
    no controller's score enters (acceleration clouds, eta against leg count, ranked configurations);
    off, they are skipped as drawn elsewhere (another controller's figures of the same folder)."""
    trials, evaluations = load(results_dir, controller)
    curves = load_learning_curves(results_dir)
    if curves is not None and "controller" in curves and len(evaluations):
        curves = curves[curves["controller"].fillna(LEGACY_CONTROLLER) == str(evaluations["controller"].iloc[0])]
    # -o names a folder that may be made inside an existing one; the default is the folder's own figures/.
    out = check_output_folder(output, "-o") if output is not None else owned_folder(Path(results_dir) / "figures")
    out.mkdir(exist_ok=True)
    report = FiguresReport()
    done = _complete(trials)
    evaluations = evaluations[evaluations["trial"].isin(done["trial"]).to_numpy(dtype=bool)]
    ev = with_designs(trials, evaluations)
    extra = [c for c in ("eta_ellipsoid", "min_leg_angle_deg") if c in trials.columns and c not in ev.columns]
    if extra:
        ev = ev.merge(trials[["trial", *extra]], on="trial", how="left", validate="many_to_one")
    binning = study_binning(results_dir)
    if binning is not None and binning.metric not in ev.columns:
        ev = ev.merge(trials[["trial", binning.metric]], on="trial", how="left", validate="many_to_one")

    def attempt(name: str, draw) -> None:
        try:
            report.written += draw(out / name)
        except UserError as exc:
            report.skipped.append((name, str(exc)))

    def skip(name: str, reason: str) -> None:
        report.skipped.append((name, reason))

    if not independent:
        for name in _INDEPENDENT:
            skip(name, "the same for every controller: drawn with the first controller's figures")
    elif len(done) and done["directions"].notna().any():
        morphs, titles = _cloud_choice(trials)
        attempt("fig3a_acceleration_clouds", lambda p: acceleration_clouds(
            morphs, p, n_directions=n_directions, titles=titles, columns=3 if len(morphs) % 3 == 0 else None,
            formats=formats))
    else:
        skip("fig3a_acceleration_clouds", "no COMPLETE trials with leg directions")

    sym_trials = done[(done["generator"] == "thomson").fillna(False).to_numpy(dtype=bool)
                      & np.isfinite(done["eta"].to_numpy(dtype=float))]
    if independent:
        attempt("fig3b_isotropy_vs_legs", lambda p: isotropy_vs_legs(
            p, n_directions=n_directions, observed=sym_trials[["n_legs", "eta"]] if len(sym_trials) else None,
            formats=formats))

    sym_ev = ev[ev["symmetric"].to_numpy(dtype=bool)]
    if sym_ev["n_legs"].nunique() >= 2:
        attempt("fig4_metrics_vs_legs", lambda p: metrics_vs_legs(sym_ev, p, formats=formats))
    else:
        skip("fig4_metrics_vs_legs", "needs evaluated symmetric designs (generator "
             f"{' or '.join(SYMMETRIC_GENERATORS)}) at two or more leg counts, found "
             f"{sym_ev['n_legs'].nunique()}")

    if len(ev):
        attempt("fig5_isotropy_vs_metrics", lambda p: isotropy_vs_metrics(ev, p, formats=formats))
    else:
        skip("fig5_isotropy_vs_metrics", "no evaluations (no COMPLETE trials)")

    if independent and len(done):
        attempt("figS2_ranked_configurations", lambda p: ranked_configurations(done, p, formats=formats))
    elif independent:
        skip("figS2_ranked_configurations", "no COMPLETE trials")

    # The binned tests, models and predictors describe the sampled trials (reference designs left out).
    rde = sampled(ev)
    rde = rde[np.isfinite(rde["relative_distance_error"].to_numpy(dtype=float))] if len(rde) else rde
    if not (len(rde) and rde["n_legs"].nunique() >= 2):
        skip("figS3_redundancy", "needs finite relative_distance_error at two or more leg counts")
    elif not _comparable_cell(rde, binning):
        skip("figS3_redundancy", f"no isotropy bin holds two leg counts with at least {MIN_GROUP_SAMPLES} robots "
                                 "each: nothing to compare")
    else:
        attempt("figS3_redundancy", lambda p: redundancy_boxplots(rde, p, binning=binning, formats=formats))

    if curves is None:
        skip("learning_curves", f"no learning_curves.parquet in {results_dir}")
    else:
        fitness, val = _training_names(Path(results_dir), evaluations, curves)
        attempt("learning_curves", lambda p: learning_curves(curves, p, trials=trials, fitness=fitness,
                                                             val_metric=val, start=evaluations, formats=formats))

    if len(rde) and rde["n_legs"].nunique() >= 2:
        # Tracking error, as the conclusion table reads the leg-count effect (the function's default).
        attempt("fig_leg_effects", lambda p: leg_effect_curves(sampled(ev), p, formats=formats))
        attempt("fig_predictors", lambda p: predictor_comparison(rde, p, formats=formats))
    else:
        for name in ("fig_leg_effects", "fig_predictors"):
            skip(name, "needs finite relative_distance_error at two or more leg counts")
    return report
