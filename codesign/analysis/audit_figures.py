"""Figures of simulation after a study: the audit's (study score against each reference, and
against eta) and the calibration's (a controller against planner-full per leg count)."""

from __future__ import annotations

import json
import math
import os
import re
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
from codesign.fileio import atomic_path, owned_folder

__all__ = ["audit_figure", "eta_figure", "calibration_figure", "write_audit_figures"]


def write_audit_figures(audit: pd.DataFrame, results_dir: str | os.PathLike,
                        planner: tuple[int, float] | None = None) -> list[Path]:
    """One pair of figures per audited task: ``figures/audit_<task>.png`` and ``figures/audit_<task>_eta.png``.
    ``planner``: this version's MPC reference (plans, horizon s); rows made with another say so."""
    root = Path(results_dir)
    owned_folder(root / "figures")
    out = []
    for task in sorted(set(audit.task)):
        out.append(audit_figure(audit[audit.task == task], root / "figures" / f"audit_{task}.png", planner=planner))
        out.append(eta_figure(audit[audit.task == task], root / "figures" / f"audit_{task}_eta.png", planner=planner))
    return out


def _save(fig, path: str | os.PathLike, layout: bool = True) -> Path:
    """Write ``fig`` atomically (the format from the suffix) and close it (``layout``: tight first)."""
    import matplotlib.pyplot as plt


    if layout:
        fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=150, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def _figure_episodes(audit: pd.DataFrame) -> tuple[str, str]:
    """("32 episodes", "4 episodes"): how many eval episodes the study-wide references and the MPC
    columns were scored on (``eval_episodes``; the ``mpc=N`` of the ``config`` key), for labels."""
    def one(values) -> str:
        found = sorted({int(v) for v in values if v is not None and np.isfinite(v)})
        return f"{found[0]} episodes" if len(found) == 1 else "episodes vary"

    full = one(audit["eval_episodes"].to_numpy(dtype=float)) if "eval_episodes" in audit else "all episodes"
    mpc = []
    for key in audit["config"].astype(str) if "config" in audit else []:
        m = re.search(r"(?:^|,)mpc=(\d+)", key)
        mpc.append(float(m.group(1)) if m else math.nan)
    return full, one(mpc) if mpc else "its episodes"


def _planner_of(audit: pd.DataFrame) -> tuple[int, float] | None:
    """(plans, horizon s) of the MPC columns when every row used the same planner: from the planner
    columns or, for rows made before they existed, from the ``mpc=EPISODESxPLANS@HORIZON`` part of
    the config key."""
    cols = ["mpc_samples", "mpc_horizon_s"]
    if set(cols) <= set(audit) and len(audit[cols].drop_duplicates()) == 1:
        samples, horizon = audit[cols].iloc[0]
        return (int(samples), float(horizon)) if np.isfinite(samples) else None
    if "config" not in audit:
        return None
    keys = {re.search(r"mpc=\d+x(\d+)@([\d.]+)", str(k)) for k in audit["config"]}
    keys = {(m.group(1), m.group(2)) if m else None for m in keys}
    if len(keys) == 1 and None not in keys:
        plans, horizon = keys.pop()
        return int(plans), float(horizon)
    return None


def _figure_planner(audit: pd.DataFrame, planner: tuple[int, float] | None = None) -> str:
    """``MPC (64 plans, 1.2 s)``; ``planner`` is this version's reference: rows made with another get
    the planner they were made with and today's, so that an audit kept from an earlier version says so."""
    used = _planner_of(audit)
    if used is None:
        return "MPC"
    name = f"MPC ({used[0]} plans, {used[1]:g} s)"
    if planner is not None and (int(planner[0]), float(planner[1])) != used:
        name += (f": the planner of the audit's time, not this version's planner-full ({int(planner[0])} plans, "
                 f"{float(planner[1]):g} s)")
    return name


def eta_figure(audit: pd.DataFrame, path: str | os.PathLike, metric: str = "tracking_error_mps",
               planner: tuple[int, float] | None = None) -> Path:
    """The audited bodies' scores against eta, coloured by leg count: the study's controller and the
    MPC reference on the same first few eval episodes (filled and open circles), and the study's
    controller on all its eval episodes (crosses); each body is a marker, no lines join bodies. If the
    MPC shows the same trend, the trend is the bodies'."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from codesign.analysis.style import label as axis_label
    from codesign.analysis.style import leg_colors

    full, few = _figure_episodes(audit)
    fig, ax = plt.subplots(figsize=(4.6, 4.0))
    colors = leg_colors(sorted(int(n) for n in audit["n_legs"].unique()))
    same = f"studypol_{metric}" in audit and audit[f"studypol_{metric}"].notna().any()
    has_mpc = f"mpc_{metric}" in audit and audit[f"mpc_{metric}"].notna().any()
    for n, g in audit.groupby("n_legs"):
        c = colors.get(int(n))
        ax.plot(g["eta"], g[f"study_{metric}"], "x", color=c, ms=4, mew=0.9)
        if same:
            ax.plot(g["eta"], g[f"studypol_{metric}"], "o", color=c, ms=4.5)
        if has_mpc:
            ax.plot(g["eta"], g[f"mpc_{metric}"], "o", color=c, ms=4.5, mfc="white", mew=1.0)
    handles = [Line2D([], [], ls="", marker="s", ms=5, color=colors[n]) for n in colors]
    names = [f"{n} legs" for n in colors]
    handles.append(Line2D([], [], ls="", marker="x", ms=4, mew=0.9, color="0.3"))
    names.append(f"study's controller, {full}")
    if same:
        handles.append(Line2D([], [], ls="", marker="o", ms=4.5, color="0.3"))
        names.append(f"study's controller, {few} (the MPC's)")
    if has_mpc:
        handles.append(Line2D([], [], ls="", marker="o", ms=4.5, color="0.3", mfc="white"))
        names.append(f"{_figure_planner(audit, planner)}, {few}")
    ax.set_xlabel("dynamic isotropy η (–)")
    ax.set_ylabel(axis_label(metric))
    names = [textwrap.fill(t, 44, break_on_hyphens=False) for t in names]  # a long planner name would push the legend off
    fig.legend(handles, names, fontsize=6, frameon=False, ncol=2, loc="lower center")
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    return _save(fig, path, layout=False)


def audit_figure(audit: pd.DataFrame, path: str | os.PathLike, metric: str = "tracking_error_mps",
                 planner: tuple[int, float] | None = None) -> Path:
    """Study score against each reference, one panel per reference, coloured by leg count. Every
    panel's x is the same: the study's controller on all its eval episodes. The MPC plays only the
    first few, so its panel also draws the study's controller on those same episodes (crosses, joined
    to the body's MPC score by a thin line): the matched comparison is read vertically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from codesign.analysis.style import label as axis_label
    from codesign.analysis.style import leg_colors

    full, few = _figure_episodes(audit)
    mpc_name = _figure_planner(audit, planner)
    refs = [(r, label) for r, label in (("long", "retrained, 10x budget"), ("reseed", "retrained, another seed"),
                                         ("mpc", mpc_name.replace("MPC", "MPC reference", 1)), ("prior", "prior, zero shot"))
            if f"{r}_{metric}" in audit and audit[f"{r}_{metric}"].notna().any()]
    fig, axes = plt.subplots(1, len(refs), figsize=(3.4 * len(refs), 3.7), squeeze=False)
    colors = leg_colors(sorted(int(n) for n in audit["n_legs"].unique()))
    matched = f"studypol_{metric}" in audit and audit[f"studypol_{metric}"].notna().any()
    x = f"study_{metric}"
    for ax, (ref, label) in zip(axes[0], refs):
        both = ref == "mpc" and matched
        for n, g in audit.groupby("n_legs"):
            c = colors.get(int(n))
            if both:
                for _, r in g.iterrows():  # one body: its study score and its MPC score on the same episodes
                    ax.plot([r[x], r[x]], [r[f"studypol_{metric}"], r[f"mpc_{metric}"]], color=c, lw=0.6, alpha=0.5)
                ax.scatter(g[x], g[f"studypol_{metric}"], s=22, marker="x", color=c, linewidths=0.9)
            ax.scatter(g[x], g[f"{ref}_{metric}"], s=22, color=c, label=f"{n} legs")
        cols = [x, f"{ref}_{metric}"] + ([f"studypol_{metric}"] if both else [])
        vals = pd.concat([audit[col] for col in cols]).dropna()
        if len(vals):
            lo, hi = float(vals.min()), float(vals.max())
            ax.plot([lo, hi], [lo, hi], color="0.6", lw=0.8, ls="--")
        ax.set_xlabel(f"study's controller, {axis_label(metric)}\non {full}")
        ax.set_ylabel(f"{axis_label(metric)}, {few if ref == 'mpc' else full}")
        ax.set_title(textwrap.fill(label, 48, break_on_hyphens=False), fontsize=8 if len(label) > 48 else 9)
    handles, names = axes[0][0].get_legend_handles_labels()
    # One legend for the whole row (every panel has the same colours), with the diagonal's meaning.
    handles.append(plt.Line2D([], [], color="0.6", lw=0.8, ls="--"))
    names.append("y = x (reference scores the same)")
    if matched and any(r == "mpc" for r, _ in refs):
        handles.append(plt.Line2D([], [], ls="", marker="x", ms=5, mew=0.9, color="0.3"))
        names.append(f"MPC panel: study's controller on the MPC's {few} (dots: the MPC on them)")
    fig.legend(handles, names, fontsize=7, frameon=False, ncol=len(names), loc="lower center")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path, layout=False)


def _controller_of(bodies: pd.DataFrame, name: str) -> str:
    kinds = set(bodies["controller"].astype(str)) if "controller" in bodies else set()
    return kinds.pop() if len(kinds) == 1 else name


def _model_words(bodies: pd.DataFrame) -> str:
    """What the calibrated planner planned on, from its recorded settings (a record before estimation
    existed planned on the nominal model)."""
    try:
        settings = json.loads(str(bodies["settings"].iloc[0])) if "settings" in bodies else {}
    except ValueError:
        settings = {}
    if settings.get("model", "nominal") != "nominal":
        return f"{settings['model']}'s model"
    sensed = settings.get("estimate") or []
    return "nominal model" + (f", estimating {', '.join(sensed)}" if sensed else "")


def calibration_figure(bodies: pd.DataFrame, path: str | os.PathLike, name: str = "planner",
                       study: pd.DataFrame | None = None) -> Path:
    """Tracking error against eta, one row of panels per task and one column per leg count: the
    controller, planner-full and the prior, per body (markers, not lines: each point is another body),
    on the same episodes, all from the calibration's own run. With several controller seeds a body's
    dot is their mean and its bar their range (the seed spread). ``study``: the study's own rows of the
    same controller, settings and episodes (``trial``, ``task``, ``tracking_error_mps``), another run
    of it, drawn beside (crosses) so that the two can be told apart; None or empty: the title says the
    study's rows are not drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bodies = bodies if "task" in bodies else bodies.assign(task="flat")
    tasks = sorted(set(bodies.task.astype(str)))
    legs = sorted(set(bodies.n_legs.astype(int)))
    fig, axes = plt.subplots(len(tasks), len(legs), figsize=(3.6 * len(legs), 0.6 + 3.2 * len(tasks)),
                             sharey="row", squeeze=False)
    episodes = sorted(set(bodies.episodes.astype(int)))
    drawn = study is not None and len(study) > 0
    if drawn and "task" not in study:
        study = study.assign(task=tasks[0]) if len(tasks) == 1 else None
        drawn = study is not None
    several = bool(bodies.groupby(["task", "trial"]).size().max() > 1)  # one marker style for all panels
    label = f"{name} ({_model_words(bodies)}), calibration run" + (", mean and range over seeds" if several else "")
    for row, task in zip(axes, tasks):
        for ax, n in zip(row, legs):
            g = bodies[(bodies.task.astype(str) == task) & (bodies.n_legs == n)]
            if g.empty:
                ax.set_visible(False)
                continue
            per = (g.groupby("trial").agg(eta=("eta", "first"), err=("tracking_error_mps", "mean"),
                                          lo=("tracking_error_mps", "min"), hi=("tracking_error_mps", "max"),
                                          full=("full_tracking_error_mps", "first"),
                                          prior=("prior_tracking_error_mps", "first"),
                                          seeds=("tracking_error_mps", "size"))
                   .reset_index().sort_values("eta"))
            ax.plot(per.eta, per.full, "s", color="0.35", label="planner-full (episode's model)")
            seeds = int(per.seeds.max())
            if several:
                ax.errorbar(per.eta, per.err, yerr=[per.err - per.lo, per.hi - per.err], fmt="o", color="tab:blue",
                            ms=4, elinewidth=1, capsize=2, label=label)
            else:
                ax.plot(per.eta, per.err, "o", color="tab:blue", label=label)
            if drawn:
                s = per[["trial", "eta"]].merge(study[study.task.astype(str) == task][["trial", "tracking_error_mps"]],
                                                on="trial")
                ax.plot(s.eta, s.tracking_error_mps, "x", color="tab:blue", ms=6, mew=1.1,
                        label=f"{name}, the study's rows (another run)")
            ax.plot(per.eta, per.prior, "^", color="tab:orange", mfc="none", label="prior, zero shot")
            ax.set_title(f"{task.replace('_', ' ')}, {n} legs ({len(per)} bodies"
                         + (f", up to {seeds} seeds each)" if seeds > 1 else ")"), fontsize=9)
            ax.set_xlabel("dynamic isotropy eta")
            ax.grid(alpha=0.3)
        row[0].set_ylabel("tracking error, m/s\n(lower is better)")
    handles, labels = {}, []
    for ax in axes.flat:  # every marker kind once, whichever panel first has it
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in handles:
                handles[lab] = h
                labels.append(lab)
    fig.legend([handles[lab] for lab in labels], labels, loc="lower center", ncol=min(len(labels), 2), frameon=False,
               fontsize=8)
    which = ("dots: the calibration's own run; crosses: the study's rows of the same settings and episodes"
             if drawn else f"the calibration's own run; the study has no {_controller_of(bodies, name)} rows of these "
             "settings and episodes to draw beside it")
    fig.suptitle(f"{name} against planner-full on the audit panel ({'/'.join(map(str, episodes))} held-out episodes "
                 f"per body)\n{which}", fontsize=9)
    height = 0.6 + 3.2 * len(tasks)  # inches: the legend below and the two-line title above keep their size
    fig.tight_layout(rect=(0, 0.45 / height, 1, 1 - 0.35 / height))
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path
