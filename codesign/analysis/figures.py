"""The paper's figures from result tables (PNG and PDF, one style, every axis labelled with units).

Each figure function takes DataFrames (or morphologies), writes ``path`` and returns the written
paths: ``path`` with a ``.png``/``.pdf`` suffix writes that one file; without a suffix, or with
``formats`` given, one file per format. :func:`write_all` draws every figure a results folder
supports and says why it skipped the others. Figures never go through pyplot (see
:mod:`codesign.analysis.style`), so they render headless whatever the caller's backend.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.sim.metrics import METRICS
from codesign.results.schema import LEGACY_CONTROLLER
from codesign.results.reader import SYMMETRIC_GENERATORS, load, load_learning_curves, morphology_of, sampled, with_designs
from codesign.analysis.pareto import pareto_front
from codesign.analysis.stats import (
    MIN_GROUP_SAMPLES, PLATEAU_SLOPE_PER_LEG, Binning, _binned, plateau_onset, redundancy_tests, study_binning,
    symmetric_isotropy,
)
from codesign.analysis.style import FORMATS, LABELS, METRIC_GOALS, label, leg_colors, new_figure, save, style
from codesign.errors import UserError
from codesign.isotropy.actuation import ActuationModel

__all__ = [
    "FIGURES", "FiguresReport", "GalleryEntry", "acceleration_clouds", "isotropy_gallery", "isotropy_over_time", "isotropy_vs_legs", "metrics_vs_legs", "isotropy_vs_metrics",
    "redundancy_boxplots", "ranked_configurations", "learning_curves", "leg_effect_curves", "predictor_comparison",
    "fitness_label", "edge_labels", "write_all",
]

#: File stem of each figure :func:`write_all` can draw, with the paper figure it follows.
FIGURES: dict[str, str] = {
    "fig3a_acceleration_clouds": "Fig. 2 / 3A: a_max(u) over 2,048 directions",
    "fig3b_isotropy_vs_legs": "Fig. 3B: eta of Thomson layouts against leg count, plateau marked",
    "fig4_metrics_vs_legs": "Fig. 4: task metrics of the symmetric designs against leg count",
    "fig5_isotropy_vs_metrics": "Fig. 5: eta against each task metric, Pareto front, symmetric designs labelled",
    "figS2_ranked_configurations": "Fig. S2: configurations ranked by eta and by Thomson energy",
    "figS3_redundancy": "Fig. S3: relative distance error per isotropy bin and leg count",
    "learning_curves": "training curves (validation score against physics steps, or best training fitness)",
    "fig_leg_effects": "effect of more legs on the redundancy metric against eta, by model (OLS and rank, HC3 95%)",
    "fig_predictors": "which isotropy proxy predicts the redundancy metric, per leg count",
}

#: What each training fitness (codesign.control.training.FITNESS) measures, for axis labels; higher is better.
FITNESS_LABELS = {
    "return": "episode return (Table S3 reward)",
    "return+success": "episode return + success",
    "success": "success fraction",
    "tracking_error": "−tracking error (m/s)",
    "relative_distance_error": "−relative distance error",
    "stabilization_distance": "−stabilisation distance (m)",
}

_PROXY_LABELS = {"eta": "η (sampled)", "eta_exact": "η exact", "eta_ellipsoid": "η ellipsoid",
                 "thomson_energy": "Thomson energy", "min_leg_angle_deg": "min leg angle"}
#: Default training fitness per task before the step-budget protocol (codesign 0.1.0 wall-clock
#: budgets, e.g. results/redundancy-small-v1), for labelling the curves of such folders.
_LEGACY_FITNESS = {"flat": "return", "leg_failure": "success", "payload": "return", "terrain": "return",
                   "stabilization": "return"}

_TASK_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def _as_morphology(m):
    from codesign.morphology import Morphology, parse

    if isinstance(m, Morphology):
        return m
    if isinstance(m, (str, os.PathLike)):
        return parse(m if isinstance(m, str) else Path(m))
    raise UserError(f"expected a Morphology or a morphology spec, got {type(m).__name__}")


def _metrics_in(df: pd.DataFrame, metrics: Sequence[str] | None) -> list[str]:
    if metrics is not None:
        metrics = [metrics] if isinstance(metrics, str) else list(metrics)
        for m in metrics:
            if m not in df.columns:
                raise UserError(f"no column {m!r} in the table; columns are {', '.join(map(str, df.columns))}")
        return metrics
    found = [m for m in METRICS
             if m in df.columns and np.isfinite(df[m].to_numpy(dtype=np.float64, na_value=np.nan)).any()]
    if not found:
        raise UserError("no task metric with finite values in the table")
    return found


def _tasks(df: pd.DataFrame) -> list:
    return sorted(df["task"].dropna().unique(), key=str) if "task" in df.columns else [None]


def _task_rows(df: pd.DataFrame, task) -> pd.DataFrame:
    return df if task is None else df[(df["task"] == task).fillna(False).to_numpy(dtype=bool)]


# --- acceleration clouds (Fig. 2, 3A) ----------------------------------------------------------------

def acceleration_clouds(morphologies: Iterable, path: str | os.PathLike, *, n_directions: int = 2048,
                        titles: Sequence[str] | None = None, columns: int | None = None,
                        formats: Sequence[str] | None = None) -> list[Path]:
    """3-D scatter of the attainable CoM acceleration along each of ``n_directions`` lattice
    directions, one panel per morphology (specs such as ``"thomson:20"`` are parsed).

    Each point sits at ``u * a_max(u) / max_u a_max(u)``: its distance from the centre and its
    colour are the normalised magnitude, so a perfectly isotropic robot is a uniformly coloured unit
    sphere; the panel title gives eta (the smallest normalised magnitude) and the peak
    acceleration in m/s^2 at the Argus mass for that leg count.
    """
    from codesign.isotropy import a_max, direction_lattice
    from codesign.morphology import ARGUS

    morphs = [_as_morphology(m) for m in morphologies]
    if not morphs:
        raise UserError("acceleration_clouds: no morphologies given")
    if titles is not None and len(titles) != len(morphs):
        raise UserError(f"acceleration_clouds: {len(titles)} titles for {len(morphs)} morphologies")
    u = direction_lattice(n_directions)
    panels = []
    for i, m in enumerate(morphs):
        a = a_max(m, u, mass_kg=ARGUS.total_kg(m.n_legs))
        head = titles[i] if titles is not None else m.name
        r = a / a.max()
        panels.append((f"{head}\n{m.n_legs} legs, η = {float(r.min()):.3f}, max {float(a.max()):.1f} m/s²", a))
    with style():
        return _cloud_figure(u, panels, path, columns, formats)


def _cloud_figure(u: np.ndarray, panels: Sequence[tuple[str, np.ndarray]], path, columns, formats,
                  extra_rows: int = 0):
    """One 3-D cloud panel per (title, a_max(u) in m/s^2) on the lattice ``u``; returns the figure
    when ``extra_rows`` asks for room below (the caller draws there and saves), else saves it."""
    ncol = int(columns) if columns else min(len(panels), 4)
    if ncol < 1:
        raise UserError(f"acceleration_clouds: columns must be >= 1, got {columns}")
    nrow = math.ceil(len(panels) / ncol)
    clouds = [a / a.max() if a.max() > 0 else np.zeros_like(a) for _, a in panels]
    vmin = min(float(r.min()) for r in clouds)
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    # A multi-line title sits above each 3-D panel; below 2.6 in per row it runs into the x and y
    # labels of the row above.
    fig = new_figure(2.1 * ncol + 0.8, (2.2 if nrow == 1 else 2.6) * nrow + 2.2 * extra_rows)
    grid = fig.add_gridspec(nrow + extra_rows, ncol)
    axes, scatter = [], None
    for i, ((title, _), r) in enumerate(zip(panels, clouds)):
        ax = fig.add_subplot(grid[i // ncol, i % ncol], projection="3d")
        p = u * r[:, None]
        scatter = ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=r, cmap="viridis", vmin=vmin, vmax=1.0, s=2.0,
                             depthshade=False, linewidths=0)
        lim = 1.0
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), zlim=(-lim, lim), xticks=[-1, 0, 1], yticks=[-1, 0, 1],
               zticks=[-1, 0, 1])
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("a_x / max a (–)", labelpad=-10)
        ax.set_ylabel("a_y / max a (–)", labelpad=-10)
        ax.set_zlabel("a_z / max a (–)", labelpad=-10)
        ax.tick_params(pad=-4, labelsize=5)
        ax.set_title(title)
        axes.append(ax)
    fig.colorbar(scatter, ax=axes, shrink=0.7, label="normalised a_max(u) / max a (–)")
    if extra_rows:
        return fig, grid
    return save(fig, path, formats)


@dataclass(frozen=True)
class GalleryEntry:
    """One robot of the isotropy gallery: a model file or shipped name (with an optional keyframe)
    or a morphology spec (the analytic radial-leg model at the Argus mass)."""

    source: str
    keyframe: str | None = None


def isotropy_gallery(entries: Sequence[GalleryEntry | str], path: str | os.PathLike, *,
                     n_directions: int = 2048, columns: int | None = None,
                     formats: Sequence[str] | None = None) -> list[Path]:
    """The paper's Fig. 2: one acceleration cloud per robot, titled with its sampled eta, the exact
    eta and the peak acceleration (m/s^2), in the style of :func:`acceleration_clouds`."""
    from codesign.isotropy import a_max, direction_lattice, isotropy
    from codesign.morphology import ARGUS
    from codesign.sim.model_isotropy import ModelIsotropy, is_model_source

    items = [GalleryEntry(e) if isinstance(e, str) else e for e in entries]
    if not items:
        raise UserError("isotropy gallery: no models given")
    u = direction_lattice(n_directions)
    panels = []
    for e in items:
        if is_model_source(e.source):
            mi = ModelIsotropy(e.source, label=e.source)
            act = mi.actuation(mi.configuration(e.keyframe))
            name = Path(e.source).stem if Path(e.source).suffix else e.source
            head, count = f"{name}{f' @ {e.keyframe}' if e.keyframe else ''}", f"{act.n} actuators"
        else:
            if e.keyframe is not None:
                raise UserError(f"{e.source}: a morphology spec has no keyframes")
            m = _as_morphology(e.source)
            act = ActuationModel.from_morphology(m, mass_kg=ARGUS.total_kg(m.n_legs))
            head, count = m.name, f"{m.n_legs} legs"
        a = a_max(act, u)
        exact = isotropy(act, "exact").eta
        eta = float(a.min() / a.max()) if a.max() > 0 else 0.0
        panels.append((f"{head}\nη = {eta:.3f}, exact {exact:.3f}\n{count}, max {float(a.max()):.3g} m/s²", a))
    with style():
        return _cloud_figure(u, panels, path, columns, formats)


def isotropy_over_time(path: str | os.PathLike, table: pd.DataFrame, clouds: Sequence[tuple[float, np.ndarray]],
                       u: np.ndarray, *, title: str = "", formats: Sequence[str] | None = None) -> list[Path]:
    """The paper's supplementary locomotion figure: clouds at a few instants above eta over time.

    ``table`` has ``time_s`` and ``eta`` (and ``eta_exact`` when computed); ``clouds`` holds
    ``(time_s, a_max(u) in m/s^2)`` on the lattice ``u``.
    """
    if table.empty:
        raise UserError("isotropy over time: empty trajectory")
    panels = [(f"t = {t:.2f} s, η = {float(a.min() / a.max()) if a.max() > 0 else 0.0:.3f}", a) for t, a in clouds]
    with style():
        fig, grid = _cloud_figure(u, panels, path, len(panels), formats, extra_rows=1)
        ax = fig.add_subplot(grid[-1, :])
        ax.plot(table["time_s"], table["eta"], color="#1f77b4", lw=1.0, label="η (sampled)")
        if "eta_exact" in table.columns:
            ax.plot(table["time_s"], table["eta_exact"], color="#ff7f0e", lw=0.8, ls="--", label="η exact")
        for t, _ in clouds:
            ax.axvline(t, color="0.6", lw=0.6, ls=":")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(LABELS["eta"])
        ax.set_ylim(0.0, 1.0)
        ax.legend(loc="lower right")
        if title:
            ax.set_title(title)
        return save(fig, path, formats)


# --- eta against leg count (Fig. 3B) -------------------------------------------------------------------

def isotropy_vs_legs(path: str | os.PathLike, table: pd.DataFrame | None = None, *,
                     leg_counts: Iterable[int] = range(6, 41, 2), n_directions: int = 2048,
                     slope_per_leg: float = PLATEAU_SLOPE_PER_LEG, observed: pd.DataFrame | None = None,
                     formats: Sequence[str] | None = None) -> list[Path]:
    """eta of the Thomson layout against leg count with the plateau shaded.

    ``table`` (columns ``n_legs``, ``eta``, optional ``eta_exact``) defaults to
    :func:`~codesign.analysis.stats.symmetric_isotropy` of ``leg_counts``; the plateau starts at
    :func:`~codesign.analysis.stats.plateau_onset` with ``slope_per_leg``. ``observed`` (columns
    ``n_legs``, ``eta``) overlays the values a study stored for its symmetric trials.
    """
    if table is None:
        table = symmetric_isotropy(leg_counts, n_directions)
    for col in ("n_legs", "eta"):
        if col not in table.columns:
            raise UserError(f"isotropy_vs_legs: table has no column {col!r}")
    t = table.sort_values("n_legs")
    n, eta = t["n_legs"].to_numpy(dtype=float), t["eta"].to_numpy(dtype=float)
    onset = plateau_onset(n, eta, slope_per_leg)
    with style():
        fig = new_figure(3.6, 2.6)
        ax = fig.add_subplot()
        if onset is not None:
            ax.axvspan(onset, n.max(), color="0.85", zorder=0,
                       label=f"plateau from {onset} legs\n(later gain < {slope_per_leg:g} η per leg)")
            ax.axvline(onset, color="0.4", lw=0.8, ls="--")
        ax.plot(n, eta, "o-", color="#1f77b4", label=f"Thomson layout, η over {n_directions} directions")
        if "eta_exact" in t.columns:
            ax.plot(n, t["eta_exact"].to_numpy(dtype=float), "s--", ms=3, color="#7f7f7f", lw=0.8,
                    label="Thomson layout, exact η")
        if observed is not None and len(observed):
            ax.plot(observed["n_legs"].to_numpy(dtype=float), observed["eta"].to_numpy(dtype=float), "x",
                    color="#d62728", ms=6, label="study trials")
        ax.set_xlabel(label("n_legs"))
        ax.set_ylabel(label("eta"))
        ax.set_xticks(n[:: max(1, len(n) // 10)])
        ax.legend(loc="lower right")
        return save(fig, path, formats)


# --- task metrics against leg count (Fig. 4) ------------------------------------------------------------

def metrics_vs_legs(evaluations: pd.DataFrame, path: str | os.PathLike, *, metrics: Sequence[str] | None = None,
                    formats: Sequence[str] | None = None) -> list[Path]:
    """Each task metric against leg count, one line per task, for the symmetric designs.

    Where a (task, leg count) has one evaluation the error bar is its stored 95% interval
    (``<metric>_lo``/``_hi``, clipped to the metric's bounds); where it has several, the point is
    the median and the bar the IQR. The caption names the controller and the episodes per score.
    """
    from codesign.sim.metrics import TASK_METRICS

    for col in ("n_legs",):
        if col not in evaluations.columns:
            raise UserError(f"metrics_vs_legs: no column {col!r}")
    if evaluations.empty:
        raise UserError("metrics_vs_legs: no evaluations")
    metrics = _metrics_in(evaluations, metrics)
    tasks = _tasks(evaluations)
    with style():
        fig = new_figure(2.5 * len(metrics) + 1.4, 2.7)
        for j, metric in enumerate(metrics):
            ax = fig.add_subplot(1, len(metrics), j + 1)
            for k, task in enumerate(tasks):
                sub = _task_rows(evaluations, task)
                xs, ys, lo, hi = [], [], [], []
                for n_legs, grp in sub.groupby("n_legs", sort=True):
                    v = grp[metric].to_numpy(dtype=float, na_value=np.nan)
                    ok = np.isfinite(v)
                    if not ok.any():
                        continue
                    if ok.sum() == 1:
                        i = int(np.flatnonzero(ok)[0])
                        y = v[i]
                        lo_v = grp[f"{metric}_lo"].to_numpy(dtype=float, na_value=np.nan)[i] if f"{metric}_lo" in grp else np.nan
                        hi_v = grp[f"{metric}_hi"].to_numpy(dtype=float, na_value=np.nan)[i] if f"{metric}_hi" in grp else np.nan
                        if metric in TASK_METRICS:
                            low, high = TASK_METRICS[metric].bounds
                            lo_v, hi_v = max(lo_v, low), min(hi_v, high)  # NaN stays NaN
                    else:
                        lo_v, y, hi_v = np.percentile(v[ok], [25, 50, 75])
                    xs.append(float(n_legs))
                    ys.append(y)
                    lo.append(y - lo_v if np.isfinite(lo_v) else 0.0)
                    hi.append(hi_v - y if np.isfinite(hi_v) else 0.0)
                if xs:
                    ax.errorbar(xs, ys, yerr=[np.maximum(lo, 0), np.maximum(hi, 0)], fmt="o-", capsize=2,
                                color=_TASK_COLORS[k % len(_TASK_COLORS)], label=str(task) if task is not None else None)
            ax.set_xlabel(label("n_legs"))
            ax.set_ylabel(label(metric))
        if tasks != [None]:
            # Beside the panels, not over one: the bars of a failing task reach every corner.
            fig.legend(*fig.axes[0].get_legend_handles_labels(), title="task", loc="outside right center")
        fig.suptitle(_score_caption(evaluations, "one design per point: its mean and stored 95% interval over its "
                                                  "episodes (clipped to the metric's range); several: median and IQR"),
                     fontsize=8)
        return save(fig, path, formats)


def _score_caption(evaluations: pd.DataFrame, what: str) -> str:
    """``what``, then whose scores these are and over how many evaluation episodes each."""
    parts = [what]
    if "controller" in evaluations and evaluations["controller"].notna().any():
        parts.append("controller " + ", ".join(sorted(map(str, evaluations["controller"].dropna().unique()))))
    if "episodes" in evaluations and evaluations["episodes"].notna().any():
        n = sorted({int(e) for e in evaluations["episodes"].dropna()})
        parts.append(f"{'/'.join(map(str, n))} episodes per score")
    return "; ".join(parts)


# --- eta against task metrics (Fig. 5) -------------------------------------------------------------------

def isotropy_vs_metrics(evaluations: pd.DataFrame, path: str | os.PathLike, *, metrics: Sequence[str] | None = None,
                        formats: Sequence[str] | None = None) -> list[Path]:
    """eta against each task metric (columns) for each task (rows), points coloured by leg count.

    The black line joins the Pareto front of (maximise eta, best direction of the metric) over
    all leg counts of the panel. Rows with ``symmetric`` true (see
    :func:`~codesign.results.reader.with_designs`) are the Argus designs: with up to
    ``len(_SYMMETRIC_MARKERS)`` of them each gets its own black-edged marker, named ("Argus N") in
    the legend; with more (a study of symmetric designs only) they are ringed, and the colour says
    the leg count. No text is placed inside the panels, so nothing overlaps or is left out.
    """
    for col in ("eta", "n_legs"):
        if col not in evaluations.columns:
            raise UserError(f"isotropy_vs_metrics: no column {col!r}")
    if evaluations.empty:
        raise UserError("isotropy_vs_metrics: no evaluations")
    from matplotlib.lines import Line2D

    metrics = _metrics_in(evaluations, metrics)
    tasks = _tasks(evaluations)
    colors = leg_colors(evaluations["n_legs"].dropna())
    sym = evaluations["symmetric"].to_numpy(dtype=bool) if "symmetric" in evaluations.columns else (
        np.zeros(len(evaluations), dtype=bool))
    designs = _symmetric_designs(evaluations[sym])
    own_markers = 0 < len(designs) <= len(_SYMMETRIC_MARKERS)
    with style():
        fig = new_figure(2.5 * len(metrics) + 0.4, 2.3 * len(tasks) + 0.3)
        for i, task in enumerate(tasks):
            sub_mask = np.ones(len(evaluations), dtype=bool) if task is None else (
                (evaluations["task"] == task).fillna(False).to_numpy(dtype=bool))
            sub = evaluations[sub_mask]
            sub_sym = sym[sub_mask]
            for j, metric in enumerate(metrics):
                ax = fig.add_subplot(len(tasks), len(metrics), i * len(metrics) + j + 1)
                for n_legs, color in colors.items():
                    g = sub[(sub["n_legs"] == n_legs).to_numpy(dtype=bool) & ~sub_sym]
                    ax.scatter(g["eta"], g[metric], s=8, color=color, alpha=0.7, linewidths=0)
                goal = METRIC_GOALS.get(metric, "min")
                front = pareto_front(sub, maximize=["eta"] + ([metric] if goal == "max" else []),
                                     minimize=[metric] if goal == "min" else [])
                if len(front):
                    f = front.sort_values("eta")
                    ax.plot(f["eta"], f[metric], "-", color="k", lw=0.8, marker="D", ms=2.5, zorder=4)
                else:
                    ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center", color="0.5")
                s = sub[sub_sym]
                if own_markers:
                    for key, (_, marker) in designs.items():
                        d = s[_design_key(s) == key]
                        ax.scatter(d["eta"], d[metric], s=34, marker=marker, color=colors[key[0]], edgecolors="k",
                                   linewidths=0.8, zorder=3)
                elif len(s):
                    # Filled with the leg count's colour: a small dot under a ring would hide it.
                    ax.scatter(s["eta"], s[metric], s=30, c=[colors[int(n)] for n in s["n_legs"]], edgecolors="k",
                               linewidths=0.8, zorder=3)
                ax.set_xlabel(label("eta"))
                ax.set_ylabel(label(metric))
                if task is not None:
                    ax.set_title(str(task))
        handles = [Line2D([], [], ls="", marker="o", ms=4, color=c, alpha=0.7) for c in colors.values()]
        names = [f"{n} legs" for n in colors]
        handles.append(Line2D([], [], color="k", lw=0.8, marker="D", ms=2.5))
        names.append("Pareto front")
        if own_markers:
            for key, (name, marker) in designs.items():
                handles.append(Line2D([], [], ls="", marker=marker, ms=6, color=colors[key[0]], markeredgecolor="k"))
                names.append(name)
        elif designs:
            handles.append(Line2D([], [], ls="", marker="o", ms=6, markerfacecolor="none", markeredgecolor="k"))
            names.append(f"symmetric (Argus) design, ringed, filled by leg count ({len(designs)})")
        fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 8))
        fig.suptitle(_score_caption(evaluations, "each point one design's score"), fontsize=8)
        return save(fig, path, formats)


_SYMMETRIC_MARKERS = ("s", "^", "v", "P", "X", "*")


def _design_key(rows: pd.DataFrame) -> pd.Series:
    """(leg count, morphology) of each row: what tells one symmetric design from another."""
    names = rows["morphology"].astype(str) if "morphology" in rows.columns else pd.Series("", index=rows.index)
    return pd.Series(list(zip(rows["n_legs"].astype(int), names)), index=rows.index)


def _symmetric_designs(rows: pd.DataFrame) -> dict[tuple[int, str], tuple[str, str]]:
    """Each symmetric design's legend name ("Argus 20", with the morphology where two share a leg
    count) and marker, in leg-count order."""
    keys = sorted(set(_design_key(rows))) if len(rows) else []
    per_count = pd.Series([k[0] for k in keys]).value_counts() if keys else pd.Series(dtype=int)
    out = {}
    for i, (n, morph) in enumerate(keys):
        name = f"Argus {n}" if per_count[n] == 1 or not morph else f"Argus {n} ({morph})"
        out[(n, morph)] = (name, _SYMMETRIC_MARKERS[i % len(_SYMMETRIC_MARKERS)])
    return out


# --- redundancy box plots (Fig. S3) --------------------------------------------------------------------

def redundancy_boxplots(evaluations: pd.DataFrame, path: str | os.PathLike, *, metric: str = "relative_distance_error",
                        bins: int = 10, range: tuple[float, float] | None = None, binning: Binning | None = None,
                        formats: Sequence[str] | None = None) -> list[Path]:
    """Box plots of ``metric`` per isotropy bin and leg count, one panel per task.

    Boxes: median, IQR and 1.5 IQR whiskers; the number under each box is its sample count
    (boxes with no robots get neither). Brackets join pairs of leg counts whose Bonferroni-adjusted
    Mann-Whitney U test (:func:`~codesign.analysis.stats.redundancy_tests`) gives p_adj < 0.05, with
    its stars; unmarked pairs were not significant or had too few samples. Grey bins are cells in
    which no pair can reach p_adj < 0.05 at its counts (the caption mentions them only when one is
    drawn). Bin labels give the edges with as many decimals as they need (0.505, not 0.51).
    ``binning`` (e.g. the study's quota bins) replaces ``bins`` and ``range``.
    """
    panels = []
    for task in _tasks(evaluations):
        sub = _task_rows(evaluations, task)
        if metric in sub.columns and np.isfinite(sub[metric].to_numpy(dtype=float, na_value=np.nan)).any():
            panels.append((task, sub))
    if not panels:
        raise UserError(f"redundancy_boxplots: no finite {metric!r} values")
    all_groups = sorted({int(n) for _, s in panels for n in s["n_legs"].dropna()})
    colors = leg_colors(all_groups)
    from matplotlib.patches import Patch

    n_bins = binning.bins if binning is not None else bins
    grey_drawn = brackets_drawn = False
    with style():
        fig = new_figure(max(6.0, 0.75 * n_bins + 0.25 * n_bins * max(len(all_groups) - 3, 0) + 1.0),
                         2.6 * len(panels) + 0.4)
        for p, (task, sub) in enumerate(panels):
            ax = fig.add_subplot(len(panels), 1, p + 1)
            edges, idx, y, g, groups = _binned(sub, metric, "n_legs", "eta", bins, range, "redundancy_boxplots",
                                               binning)
            tests = redundancy_tests(sub, metric, bins=bins, range=range, binning=binning)
            for b, rows in tests.groupby("bin"):
                if not rows["attainable"].any():
                    ax.axvspan(b - 0.5, b + 0.5, color="0.92", zorder=0, lw=0)
                    grey_drawn = True
            width = 0.8 / max(len(all_groups), 1)
            pos_of = {}
            finite_y = y[(idx >= 0) & np.isfinite(y)]
            span = float(np.ptp(finite_y)) if finite_y.size else 1.0
            span = span if span > 0 else 1.0
            top = {}
            for b in np.arange(edges.size - 1):
                for k, grp in enumerate(all_groups):
                    pos = b + (k - (len(all_groups) - 1) / 2) * width
                    pos_of[(int(b), grp)] = pos
                    v = y[(idx == b) & (g == grp)]
                    if v.size == 0:
                        continue
                    # Counts of neighbouring boxes would run together into one long number when
                    # boxes are narrow, so they stand upright there.
                    ax.text(pos, 0.01, f"{int(v.size):d}", transform=ax.get_xaxis_transform(), ha="center",
                            va="bottom", fontsize=5, color="0.3", rotation=90 if len(all_groups) > 3 else 0)
                    bp = ax.boxplot([v], positions=[pos], widths=width * 0.85, patch_artist=True, manage_ticks=False,
                                    flierprops={"markersize": 1.5, "markeredgewidth": 0.3},
                                    medianprops={"color": "k", "linewidth": 0.8},
                                    boxprops={"linewidth": 0.5}, whiskerprops={"linewidth": 0.5},
                                    capprops={"linewidth": 0.5})
                    for patch in bp["boxes"]:
                        patch.set_facecolor(colors[grp])
                    top[int(b)] = max(top.get(int(b), -np.inf), float(v.max()))
            for b, rows in tests[tests["p_adj"] < 0.05].groupby("bin"):
                level = top.get(int(b), 0.0) + 0.05 * span
                # Neighbouring pairs first, so wider brackets stack above narrower ones.
                rows = rows.assign(_w=[abs(all_groups.index(int(a)) - all_groups.index(int(c)))
                                       for a, c in zip(rows["group_a"], rows["group_b"])]).sort_values("_w", kind="stable")
                for _, r in rows.iterrows():
                    brackets_drawn = True
                    x0, x1 = pos_of[(int(b), int(r["group_a"]))], pos_of[(int(b), int(r["group_b"]))]
                    ax.plot([x0, x0, x1, x1], [level, level + 0.02 * span, level + 0.02 * span, level], color="k", lw=0.5)
                    ax.text((x0 + x1) / 2, level + 0.02 * span, str(r["stars"]), ha="center", va="bottom", fontsize=6)
                    level += 0.08 * span
            centres = np.arange(edges.size - 1)
            text = edge_labels(edges)
            ax.set_xticks(centres, [f"{text[b]}–{text[b + 1]}" for b in centres], rotation=30, ha="right")
            ax.set_xlim(-0.6, edges.size - 1.4)
            lo_y = float(finite_y.min()) if finite_y.size else 0.0
            ax.set_ylim(lo_y - 0.12 * span, None)
            ax.set_xlabel("dynamic isotropy η bin (–)")
            ax.set_ylabel(label(metric))
            if task is not None:
                ax.set_title(str(task))
        # No-break spaces keep each star with its p when the caption wraps.
        test = "Bonferroni-adjusted Mann–Whitney U between leg counts"
        caption = "Numbers: robots per box. " + (
            f"Brackets: {test} (*\u00a0p<0.05, **\u00a0p<0.01, ***\u00a0p<0.001)." if brackets_drawn
            else f"No pair differs at p<0.05 ({test}).")
        if grey_drawn:
            caption += " Grey: no pair can reach p<0.05 at its counts."
        caption = _score_caption(evaluations, caption.rstrip(".")) + "."
        # A figure-wide caption, wrapped to the figure: one panel title this long runs off the page.
        fig.suptitle(textwrap.fill(caption, width=max(40, int(fig.get_figwidth() * 15))), fontsize=8)
        fig.legend([Patch(facecolor=colors[n]) for n in all_groups], [f"{n} legs" for n in all_groups],
                   loc="outside lower center", ncol=len(all_groups))
        return save(fig, path, formats)


def edge_labels(edges: Sequence[float], decimals: int = 2, most: int = 4) -> list[str]:
    """Bin edges as text, all with the fewest decimals (at least ``decimals``, at most ``most``)
    that show every edge exactly: ``[0.505, 0.59]`` gives ``["0.505", "0.590"]``."""
    values = np.asarray(edges, dtype=float)
    for d in range(decimals, most + 1):
        if np.allclose(np.round(values, d), values, rtol=0.0, atol=1e-9):
            break
    return [f"{v:.{d}f}" for v in values]


# --- configurations ranked by eta and Thomson energy (Fig. S2) -------------------------------------------

def _sphere_wire(ax) -> None:
    t = np.linspace(0, 2 * np.pi, 61)
    for z in (-0.5, 0.0, 0.5):
        r = math.sqrt(1 - z * z)
        ax.plot(r * np.cos(t), r * np.sin(t), np.full_like(t, z), color="0.8", lw=0.3)
    for phi in np.linspace(0, np.pi, 4, endpoint=False):
        ax.plot(np.cos(phi) * np.sin(t), np.sin(phi) * np.sin(t), np.cos(t), color="0.8", lw=0.3)


def ranked_configurations(trials: pd.DataFrame, path: str | os.PathLike, *, per_row: int = 4,
                          formats: Sequence[str] | None = None) -> list[Path]:
    """Leg directions of the designs ranked by eta (highest first, "I1", "I2", ...) and by Thomson
    energy (lowest first, "E1", ...), one row per leg count with at least two distinct designs.

    ``trials`` needs ``n_legs``, ``directions``, ``eta`` and ``thomson_energy``; designs repeated
    in the table (duplicates a study pruned) are drawn once.
    """
    for col in ("n_legs", "directions", "eta", "thomson_energy"):
        if col not in trials.columns:
            raise UserError(f"ranked_configurations: no column {col!r}")
    if isinstance(per_row, bool) or not isinstance(per_row, (int, np.integer)) or per_row < 1:
        raise UserError(f"ranked_configurations: per_row must be a positive integer, got {per_row!r}")
    rows = []
    for n_legs, grp in trials.groupby("n_legs", sort=True):
        seen, designs = set(), []
        for _, r in grp.iterrows():
            if r["directions"] is None or not np.isfinite(r["eta"]) or not np.isfinite(r["thomson_energy"]):
                continue
            m = morphology_of(r)
            if m.key() in seen:
                continue
            seen.add(m.key())
            designs.append((m, float(r["eta"]), float(r["thomson_energy"]), r.get("trial")))
        if len(designs) >= 2:
            by_eta = sorted(designs, key=lambda d: -d[1])[:per_row]
            by_energy = sorted(designs, key=lambda d: d[2])[:per_row]
            rows.append((int(n_legs), by_eta, by_energy))
    if not rows:
        raise UserError("ranked_configurations: needs at least two distinct designs with eta and Thomson energy "
                        "for one leg count")
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    ncol = 2 * per_row
    with style():
        fig = new_figure(2.0 * ncol, 2.3 * len(rows) + 0.3)
        for i, (n_legs, by_eta, by_energy) in enumerate(rows):
            for j, (tag, ranked) in enumerate((("I", by_eta), ("E", by_energy))):
                for k, (m, eta, energy, trial) in enumerate(ranked):
                    ax = fig.add_subplot(len(rows), ncol, i * ncol + j * per_row + k + 1, projection="3d")
                    _sphere_wire(ax)
                    d = m.directions
                    for x, y, z in d:
                        ax.plot([0, x], [0, y], [0, z], color="#444444", lw=0.6)
                    ax.scatter(d[:, 0], d[:, 1], d[:, 2], s=4, color="#d95f02", depthshade=False, linewidths=0)
                    ax.set(xlim=(-1, 1), ylim=(-1, 1), zlim=(-1, 1), xticks=[], yticks=[], zticks=[])
                    ax.set_box_aspect((1, 1, 1))
                    for setter, name in ((ax.set_xlabel, "x"), (ax.set_ylabel, "y"), (ax.set_zlabel, "z")):
                        setter(f"{name} (–)", labelpad=-14, fontsize=5)
                    ax.set_title(f"{n_legs} legs {tag}{k + 1}{'' if trial is None else f', trial {trial}'}\n"
                                 f"η={eta:.3f} E={energy:.1f}", fontsize=7, pad=0)
        fig.suptitle("leg directions (unit vectors) ranked by dynamic isotropy η (I) and by Thomson energy E (E)")
        return save(fig, path, formats)


# --- learning curves --------------------------------------------------------------------------------

def fitness_label(name: str | None, kind: str = "best training fitness") -> str:
    """Axis label for a training fitness or validation score (``FITNESS_LABELS``), e.g.
    ``"validation score:\n−relative distance error (–)"`` (two lines, so it fits beside a panel)."""
    what = FITNESS_LABELS.get(str(name), str(name)) if name is not None else "return"
    unit = "" if what.endswith(")") else " (–)"
    return f"{kind}:\n{what}{unit}"


def learning_curves(curves: pd.DataFrame, path: str | os.PathLike, *, trials: pd.DataFrame | None = None,
                    fitness: dict | None = None, val_metric: dict | None = None, start: pd.DataFrame | None = None,
                    formats: Sequence[str] | None = None) -> list[Path]:
    """Training curves, one column per task; thin lines are trials (coloured by leg count when
    ``trials`` is given), thick lines the median over the trials of a leg count.

    Where the table has a ``val`` column with values (the step-budget protocol), the top row is the
    validation score of the CMA-ES mean (what the returned policy is chosen by) against physics
    steps (``sim_steps``) and the bottom row the best training fitness per generation; otherwise
    (older tables) the best training fitness per generation and against training time. ``fitness``
    and ``val_metric`` map task to the name of what was measured (``FITNESS_LABELS``), for the
    y labels. With ``trials``, only COMPLETE trials are drawn. ``start`` (columns ``trial``, ``task``,
    ``train_init_val``: the evaluations table) puts each run's validation score before training at
    0 physics steps, so a curve shows where it began and whether the returned checkpoint beat it.
    """
    for col in ("trial", "task", "generation", "best", "seconds"):
        if col not in curves.columns:
            raise UserError(f"learning_curves: no column {col!r}")
    legs = {}
    if trials is not None:
        done = trials[(trials["state"] == "COMPLETE").to_numpy(dtype=bool)] if "state" in trials.columns else trials
        legs = dict(zip(done["trial"].tolist(), done["n_legs"].tolist()))
        curves = curves[curves["trial"].isin(list(legs)).to_numpy(dtype=bool)]
    if curves.empty:
        raise UserError("learning_curves: no rows" + (" of COMPLETE trials" if trials is not None else ""))
    fitness, val_metric = fitness or {}, val_metric or {}
    starts: dict = {}
    if start is not None and {"trial", "task", "train_init_val"} <= set(start.columns):
        for t, grp in start.groupby("task"):
            starts[str(t)] = dict(zip(grp["trial"].tolist(), grp["train_init_val"].to_numpy(dtype=float)))
        if "task" not in curves.columns and len(starts) == 1:
            starts[None] = next(iter(starts.values()))
    has_val = ("val" in curves.columns and "sim_steps" in curves.columns
               and np.isfinite(curves["val"].to_numpy(dtype=np.float64, na_value=np.nan)).any())
    panels = ([("sim_steps", "val"), ("generation", "best")] if has_val
              else [("generation", "best"), ("seconds", "best")])
    tasks = _tasks(curves)
    counts = sorted({legs.get(t) for t in curves["trial"].unique()} - {None})
    colors = leg_colors(counts) if counts else {}
    with style():
        fig = new_figure(2.8 * len(tasks) + 0.4, 4.6 + 0.15 * (len(colors) // 6))
        any_start = False
        for j, task in enumerate(tasks):
            sub = _task_rows(curves, task)
            first = starts.get(None if task is None else str(task), {})
            for row, (xcol, ycol) in enumerate(panels):
                ax = fig.add_subplot(2, len(tasks), row * len(tasks) + j + 1)
                drew_start = False
                for trial, grp in sub.groupby("trial", sort=True):
                    ok = np.isfinite(grp[ycol].to_numpy(dtype=np.float64, na_value=np.nan))
                    xs, ys = grp[xcol][ok].to_numpy(dtype=float), grp[ycol][ok].to_numpy(dtype=float)
                    color = colors.get(legs.get(trial), "#1f77b4")
                    if ycol == "val" and np.isfinite(first.get(trial, np.nan)):
                        xs, ys = np.r_[0.0, xs], np.r_[first[trial], ys]
                        ax.plot([0.0], [first[trial]], "o", ms=1.8, color=color, alpha=0.6, mew=0)
                        drew_start = True
                    ax.plot(xs, ys, lw=0.5, alpha=0.4, color=color)
                any_start = any_start or drew_start
                if xcol == "generation":
                    for n, color in colors.items():
                        mine = sub[sub["trial"].map(legs) == n]
                        if len(mine):
                            med = mine.groupby("generation")[ycol].median()
                            ax.plot(med.index, med.to_numpy(), lw=1.6, color=color, label=f"{n} legs (median)")
                elif ycol == "val":
                    for n, color in colors.items():
                        mine = sub[(sub["trial"].map(legs) == n).to_numpy(dtype=bool)]
                        mine = mine[np.isfinite(mine["val"].to_numpy(dtype=np.float64, na_value=np.nan))]
                        if not len(mine):
                            continue
                        med = mine.groupby("generation")[["sim_steps", "val"]].median()
                        xs, ys = med["sim_steps"].to_numpy(dtype=float), med["val"].to_numpy(dtype=float)
                        begun = [v for t, v in first.items() if legs.get(t) == n and np.isfinite(v)]
                        if begun:
                            xs, ys = np.r_[0.0, xs], np.r_[np.median(begun), ys]
                        ax.plot(xs, ys, lw=1.6, color=color)
                if xcol == "sim_steps":
                    from matplotlib.ticker import EngFormatter

                    ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # "200k": six-digit ticks run together
                ax.set_xlabel("physics steps, training and validation (–)" if xcol == "sim_steps" else label(xcol))
                key = None if task is None else str(task)
                if ycol == "val":
                    ax.set_ylabel(fitness_label(val_metric.get(key), "validation score"))
                else:
                    ax.set_ylabel(fitness_label(fitness.get(key), "best training fitness"))
                if row == 0 and task is not None:
                    ax.set_title(str(task))
        if colors:
            # One legend for every panel: thin lines are trials, thick ones the medians.
            handles, names = next((h for h in (a.get_legend_handles_labels() for a in fig.axes) if h[0]), ([], []))
            if any_start:
                from matplotlib.lines import Line2D

                handles = [*handles, Line2D([], [], ls="", marker="o", ms=3, color="0.4")]
                names = [*names, "validation score of the start (0 steps)"]
            if handles:
                fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 6))
        return save(fig, path, formats)


# --- leg-count effect by model and proxy comparison -------------------------------------------------

#: Where fewer robots than this of either leg count lie within ``THIN_HALF_WIDTH`` of an eta, the
#: leg-effect curve there rests on thin data and is drawn dashed.
THIN_ROBOTS = 5
THIN_HALF_WIDTH = 0.025


def leg_effect_curves(evaluations: pd.DataFrame, path: str | os.PathLike, *, metric: str = "relative_distance_error",
                      n_points: int = 41, formats: Sequence[str] | None = None) -> list[Path]:
    """Effect of more legs on ``metric`` against eta (:func:`~codesign.analysis.models.leg_effects`),
    one row per task, one column per model (OLS, rank), a line and 95% band per pair of leg counts.

    Solid where both leg counts have at least :data:`THIN_ROBOTS` robots within
    :data:`THIN_HALF_WIDTH` of that eta, dashed where one has fewer (thin data), dotted where the
    eta lies outside the observed range of either leg count (extrapolated, no band). Each panel
    says which side of zero means that the extra legs help."""
    from codesign.analysis.models import leg_effects

    if "eta" not in evaluations.columns or evaluations.empty:
        raise UserError("leg_effect_curves: no evaluations with eta")
    eta = evaluations["eta"].to_numpy(dtype=np.float64, na_value=np.nan)
    eta = eta[np.isfinite(eta)]
    if eta.size == 0:
        raise UserError("leg_effect_curves: no finite eta")
    grid = np.linspace(eta.min(), eta.max(), int(n_points))
    table = leg_effects(evaluations, metric, eta_at=grid)
    table = table[table["eta"].notna()]
    if table.empty:
        raise UserError(f"leg_effect_curves: no task with two leg counts of enough robots for {metric!r}")
    tasks = sorted(table["task"].dropna().unique(), key=str) or [None]
    models = [m for m in ("ols_hc3", "rank_hc3") if m in set(table["model"])]
    pair_colors = dict(zip(sorted({(int(a), int(b)) for a, b in zip(table["group_a"], table["group_b"])}),
                           _TASK_COLORS))
    what = label(metric)
    bare = what[:-4] if what.endswith(" (–)") else what
    helps = "below 0" if METRIC_GOALS.get(metric, "min") == "min" else "above 0"
    with style():
        fig = new_figure(3.0 * len(models) + 0.4, 2.4 * len(tasks) + 0.7)
        for i, task in enumerate(tasks):
            rows = _task_rows(evaluations, task)
            rows = rows[np.isfinite(rows[metric].to_numpy(dtype=float, na_value=np.nan))]
            for j, model in enumerate(models):
                ax = fig.add_subplot(len(tasks), len(models), i * len(models) + j + 1)
                part = table[(table["model"] == model) & ((table["task"] == task) if task is not None else True)]
                for (a, b), color in pair_colors.items():
                    t = part[(part["group_a"] == a) & (part["group_b"] == b)].sort_values("eta")
                    if t.empty:
                        continue
                    x, e = t["eta"].to_numpy(float), t["effect"].to_numpy(float)
                    ex = t["extrapolated"].to_numpy(bool)
                    thin = ~ex & _thin(rows, x, (a, b))
                    ok = ~ex & ~thin
                    ax.fill_between(x, t["lo"].to_numpy(float), t["hi"].to_numpy(float), where=~ex, color=color,
                                    alpha=0.2, lw=0)
                    # Each style's stretch keeps its neighbour's end point, so the curve has no gaps.
                    ax.plot(x, np.where(_grow(ok), e, np.nan), "-", color=color, label=f"{b} vs {a} legs")
                    ax.plot(x, np.where(_grow(thin), e, np.nan), "--", color=color, lw=1.0)
                    ax.plot(x, np.where(_grow(ex), e, np.nan), ":", color=color, lw=0.8)
                ax.axhline(0.0, color="0.3", lw=0.6)
                ax.text(0.02, 0.03 if helps == "below 0" else 0.97, f"{helps}: more legs better",
                        transform=ax.transAxes, ha="left", va="bottom" if helps == "below 0" else "top",
                        fontsize=6, color="0.3")
                ax.set_xlabel(label("eta"))
                # Lines no longer than the metric's own label, so a label never outgrows its panel.
                ax.set_ylabel(f"effect of more legs on\n{what}" if model == "ols_hc3"
                              else f"effect of more legs on\nthe rank fraction of\n{bare} (–)")
                ax.set_title(f"{'' if task is None else f'{task}: '}"
                             f"{'OLS' if model == 'ols_hc3' else 'rank'} model, HC3 95% band")
        handles, labels_ = fig.axes[0].get_legend_handles_labels()
        from matplotlib.lines import Line2D

        handles += [Line2D([], [], color="0.3", ls="--", lw=1.0), Line2D([], [], color="0.3", ls=":", lw=0.8)]
        labels_ += [f"thin: < {THIN_ROBOTS} robots of a leg count within ±{THIN_HALF_WIDTH:g} η",
                    "extrapolated: outside a leg count's η range"]
        fig.legend(handles, labels_, loc="outside lower center", ncol=min(len(labels_), 3))
        fig.suptitle(_score_caption(evaluations, "fitted per leg count, difference of the curves"), fontsize=8)
        return save(fig, path, formats)


def _thin(rows: pd.DataFrame, at: np.ndarray, pair: tuple[int, int]) -> np.ndarray:
    """Whether either leg count of ``pair`` has fewer than THIN_ROBOTS robots near each eta of ``at``."""
    legs = rows["n_legs"].to_numpy(dtype=float, na_value=np.nan)
    eta = rows["eta"].to_numpy(dtype=float, na_value=np.nan)
    out = np.zeros(len(at), dtype=bool)
    for n in pair:
        e = eta[(legs == n) & np.isfinite(eta)]
        near = (np.abs(e[None, :] - np.asarray(at)[:, None]) <= THIN_HALF_WIDTH).sum(axis=1)
        out |= near < THIN_ROBOTS
    return out


def _grow(mask: np.ndarray) -> np.ndarray:
    """``mask`` widened by one point on each side (so that neighbouring stretches meet)."""
    m = np.asarray(mask, dtype=bool)
    out = m.copy()
    out[1:] |= m[:-1]
    out[:-1] |= m[1:]
    return out


def predictor_comparison(evaluations: pd.DataFrame, path: str | os.PathLike, *,
                         metric: str = "relative_distance_error", formats: Sequence[str] | None = None) -> list[Path]:
    """|Spearman| of each isotropy proxy with ``metric`` (top row) and the cross-validated R² of a
    monotone fit (bottom row) per leg count, one column per task
    (:func:`~codesign.analysis.predictors.predictor_table`); the best proxy of each leg count is hatched."""
    from codesign.analysis.predictors import predictor_table

    table = predictor_table(evaluations, metric)
    table = table[np.isfinite(table["cv_rmse"].to_numpy(dtype=float))]
    if table.empty:
        raise UserError(f"predictor_comparison: no leg count with enough robots and proxies for {metric!r}")
    tasks = sorted(table["task"].dropna().unique(), key=str) or [None]
    proxies = [p for p in dict.fromkeys(table["proxy"])]
    colors = dict(zip(proxies, _TASK_COLORS))
    with style():
        fig = new_figure(3.0 * len(tasks) + 0.4, 4.6)
        for j, task in enumerate(tasks):
            part = table if task is None else table[table["task"] == task]
            groups = sorted(part["group"].unique(), key=lambda g: float(g) if str(g).replace(".", "").isdigit() else 0)
            width = 0.8 / len(proxies)
            for row, (col, ylab) in enumerate((("spearman", "|Spearman ρ|\nwith the metric (–)"),
                                               ("cv_r2", "cross-validated R²\nof a monotone fit (–)"))):
                ax = fig.add_subplot(2, len(tasks), row * len(tasks) + j + 1)
                for k, proxy in enumerate(proxies):
                    t = part[part["proxy"] == proxy].set_index("group").reindex(groups)
                    v = t[col].to_numpy(dtype=float)
                    v = np.abs(v) if col == "spearman" else v
                    xs = np.arange(len(groups)) + (k - (len(proxies) - 1) / 2) * width
                    bars = ax.bar(xs, v, width=width * 0.9, color=colors[proxy], label=_PROXY_LABELS.get(proxy, proxy))
                    for bar, best in zip(bars, t["best"].fillna(False).to_numpy(dtype=bool)):
                        if best:
                            bar.set_hatch("///")
                            bar.set_edgecolor("k")
                ax.set_xticks(np.arange(len(groups)), [f"{g} legs" for g in groups])
                ax.set_ylabel(ylab)
                ax.set_ylim(min(0.0, float(np.nanmin(part[col].abs() if col == "spearman" else part[col]))), 1.0)
                if row == 0:
                    ax.set_title(f"{'' if task is None else f'{task}: '}{label(metric)}")
        from matplotlib.patches import Patch

        # Own handles: a legend entry copies its first bar, which may be a hatched "best" one.
        fig.legend([Patch(facecolor=colors[p]) for p in proxies], [_PROXY_LABELS.get(p, p) for p in proxies],
                   loc="outside lower center", ncol=len(proxies), title="hatched: smallest cross-validated error")
        fig.suptitle(_score_caption(evaluations, "how well each proxy predicts the score"), fontsize=8)
        return save(fig, path, formats)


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


def _training_names(results_dir: Path, evaluations: pd.DataFrame, curves: pd.DataFrame) -> tuple[dict, dict]:
    """(task -> training fitness, task -> validation score) of a results folder, for labels."""
    import yaml

    spec = {}
    path = results_dir / "spec.yaml"
    if path.is_file():
        try:
            spec = yaml.safe_load(path.read_text()) or {}
        except (OSError, yaml.YAMLError):
            spec = {}
    training = spec.get("training") if isinstance(spec, dict) else None
    training = training if isinstance(training, dict) else {}
    tasks = sorted({str(t) for t in curves["task"].dropna()})
    legacy = "val" not in curves.columns and "sim_steps" not in training
    if legacy:
        defaults, scores = _LEGACY_FITNESS, {}
    else:
        from codesign.sim.tasks import task_definition, task_names

        known = [t for t in tasks if t in task_names()]
        defaults = {t: task_definition(t).fitness for t in known}
        scores = {t: task_definition(t).score for t in known}
    fitness = {t: training.get("fitness") or defaults.get(t, "return") for t in tasks}
    val = {t: training.get("val_metric") or scores.get(t) for t in tasks}
    if "train_val_metric" in evaluations.columns:
        # What training actually validated on, as recorded per evaluation row.
        for t, grp in evaluations.groupby("task"):
            names = grp["train_val_metric"].dropna().unique()
            if len(names) == 1:
                val[str(t)] = str(names[0])
    return fitness, val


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
    out = Path(output) if output is not None else Path(results_dir) / "figures"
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
        attempt("fig_leg_effects", lambda p: leg_effect_curves(rde, p, formats=formats))
        attempt("fig_predictors", lambda p: predictor_comparison(rde, p, formats=formats))
    else:
        for name in ("fig_leg_effects", "fig_predictors"):
            skip(name, "needs finite relative_distance_error at two or more leg counts")
    return report
