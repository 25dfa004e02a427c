"""Task metrics: each metric against leg count for the symmetric designs (Fig. 4) and eta against
each metric with its Pareto front (Fig. 5)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.analysis.figures._common import _TASK_COLORS, _metrics_in, _score_caption, _task_rows, _tasks
from codesign.analysis.pareto import pareto_front
from codesign.analysis.style import METRIC_GOALS, label, leg_colors, new_figure, save, style
from codesign.errors import UserError
from codesign.sim.metrics import TASK_METRICS


# --- task metrics against leg count (Fig. 4) ------------------------------------------------------------

#: Fewest episodes per score for which a design's stored 95% interval is drawn as a bar. On 4 episodes
#: (the planner's) the t interval is 1.6 sd wide each side and clipped to the metric's range: bars that
#: cover most of each panel and hide the lines they belong to.
MIN_BAR_EPISODES = 8


def metrics_vs_legs(evaluations: pd.DataFrame, path: str | os.PathLike, *, metrics: Sequence[str] | None = None,
                    formats: Sequence[str] | None = None) -> list[Path]:
    """Each task metric against leg count, one line per task, for the symmetric designs.

    Where a (task, leg count) has one evaluation the error bar is its stored 95% interval
    (``<metric>_lo``/``_hi``, clipped to the metric's bounds), drawn only when the score rests on at
    least :data:`MIN_BAR_EPISODES` episodes (otherwise the panel's title gives the intervals' median
    and largest half-width instead); where it has several, the point is the median and the bar the IQR. The
    caption names only the cases drawn, the controller and the episodes per score.
    """
    for col in ("n_legs",):
        if col not in evaluations.columns:
            raise UserError(f"metrics_vs_legs: no column {col!r}")
    if evaluations.empty:
        raise UserError("metrics_vs_legs: no evaluations")
    metrics = _metrics_in(evaluations, metrics)
    tasks = _tasks(evaluations)
    kinds: set[str] = set()
    with style():
        fig = new_figure(2.5 * len(metrics) + 1.4, 2.7)
        for j, metric in enumerate(metrics):
            ax = fig.add_subplot(1, len(metrics), j + 1)
            hidden = []  # half-widths of the single-design intervals not drawn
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
                        episodes = grp["episodes"].to_numpy(dtype=float, na_value=np.nan)[i] if "episodes" in grp else np.nan
                        if np.isfinite(episodes) and episodes < MIN_BAR_EPISODES:
                            if np.isfinite(lo_v) and np.isfinite(hi_v):
                                hidden.append((hi_v - lo_v) / 2)
                            lo_v = hi_v = np.nan
                            kinds.add("single, hidden")
                        else:
                            kinds.add("single")
                    else:
                        lo_v, y, hi_v = np.percentile(v[ok], [25, 50, 75])
                        kinds.add("several")
                    xs.append(float(n_legs))
                    ys.append(y)
                    lo.append(y - lo_v if np.isfinite(lo_v) else 0.0)
                    hi.append(hi_v - y if np.isfinite(hi_v) else 0.0)
                if xs:
                    ax.errorbar(xs, ys, yerr=[np.maximum(lo, 0), np.maximum(hi, 0)], fmt="o-", capsize=2,
                                color=_TASK_COLORS[k % len(_TASK_COLORS)], label=str(task) if task is not None else None)
            if hidden:
                ax.set_title(f"95% intervals not drawn; half-widths:\nmedian {np.median(hidden):.2g}, "
                             f"largest {np.max(hidden):.2g}", fontsize=7)
            ax.set_xlabel(label("n_legs"))
            ax.set_ylabel(label(metric))
        if tasks != [None]:
            # Beside the panels, not over one: the bars of a failing task reach every corner.
            fig.legend(*fig.axes[0].get_legend_handles_labels(), title="task", loc="outside right center")
        what = []
        if "single" in kinds:
            what.append("one design per point: its mean and stored 95% interval over its episodes (clipped to the "
                        "metric's range)")
        if "single, hidden" in kinds:
            what.append(f"one design per point: its mean over its episodes (no bar: on fewer than {MIN_BAR_EPISODES} "
                        "episodes a 95% interval can span the panel; the titles give their sizes)")
        if "several" in kinds:
            what.append("several designs per point: their median and IQR")
        fig.suptitle(_score_caption(evaluations, "; ".join(what)), fontsize=8)
        return save(fig, path, formats)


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
