"""Training curves: validation score against physics steps and best training fitness per
generation, per task and leg count, with the labels of what each training measured."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from codesign.analysis.figures._common import _task_rows, _tasks
from codesign.analysis.style import label, leg_colors, new_figure, save, style
from codesign.errors import UserError
from codesign.sim.tasks import task_definition, task_names

#: What each training fitness (codesign.control.training.FITNESS) measures, for axis labels; higher is better.
FITNESS_LABELS = {
    "return": "episode return (Table S3 reward)",
    "return+success": "episode return + success",
    "success": "success fraction",
    "tracking_error": "−tracking error (m/s)",
    "relative_distance_error": "−relative distance error",
    "stabilization_distance": "−stabilisation distance (m)",
}

#: Default training fitness per task before the step-budget protocol (codesign 0.1.0 wall-clock
#: budgets, e.g. results/redundancy-small-v1), for labelling the curves of such folders.
_LEGACY_FITNESS = {"flat": "return", "leg_failure": "success", "payload": "return", "terrain": "return",
                   "stabilization": "return"}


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


def _training_names(results_dir: Path, evaluations: pd.DataFrame, curves: pd.DataFrame) -> tuple[dict, dict]:
    """(task -> training fitness, task -> validation score) of a results folder, for labels."""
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
