"""The paper's robot-study figure (Fig. S "Simulation evaluations of Argus with 20 legs across four
tasks") from a ``codesign robot-eval`` folder's summary table: (A) displacement under pushes,
(B) velocity kept against disabled legs, (C) velocity kept against payload, (D) success against
obstacle height. One colour per leg count, one line style per controller; the paper's 20-leg
figures are black crosses. The passive robot is drawn under pushes only, where the paper gives its
figure (it hardly moves otherwise, so its retentions are ratios of near-zero speeds)."""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.analysis.style import leg_colors, new_figure, save, style
from codesign.errors import UserError
from codesign.posthoc.robot_eval import shown

__all__ = ["robot_eval_figure", "PANELS"]

#: (panel letter, protocols, x label, y label) in the paper's order.
PANELS = (("A", ("push",), None, "distance to rest (m)"),
          ("B", ("legs_off",), "legs disabled", "velocity kept (fraction of none disabled)"),
          ("C", ("payload",), "payload (kg)", "velocity kept (fraction of 0 kg)"),
          ("D", ("terrain", "terrain_dense"), "maximum obstacle height (m)", "success rate"))

_MARKERS = ("o", "s", "^", "D")

#: The leg count of the paper's robot study: its figures are drawn beside ours at this count only.
PAPER_LEGS = 20

_LINESTYLES = ("-", "--", ":", "-.")


def _push_panel(ax, rows: pd.DataFrame, colors: dict[int, str], controllers: Sequence[str]) -> None:
    """Bars: one group per leg count, one bar per controller, with the 95% interval."""
    counts = sorted(rows["n_legs"].unique())
    width = 0.8 / max(len(controllers), 1)
    for j, controller in enumerate(controllers):
        mine = rows[rows["controller"] == controller].set_index("n_legs")
        x = np.arange(len(counts)) + (j - (len(controllers) - 1) / 2) * width
        y = [mine["figure"].get(n, np.nan) for n in counts]
        err = np.array([[y[i] - mine["figure_low"].get(n, np.nan), mine["figure_high"].get(n, np.nan) - y[i]]
                        for i, n in enumerate(counts)]).T
        ax.bar(x, y, width, yerr=err, color=[colors[n] for n in counts], edgecolor="black",
               hatch=["", "//", "..", "xx"][j % 4], label=controller, capsize=2)
        paper = [mine["paper"].get(n, np.nan) if n == PAPER_LEGS else np.nan for n in counts]
        ax.plot(x, paper, "kx", markersize=7)
    ax.set_xticks(np.arange(len(counts)), [f"{n} legs" for n in counts])


def _line_panel(ax, rows: pd.DataFrame, colors: dict[int, str], controllers: Sequence[str]) -> None:
    protocols = list(dict.fromkeys(rows["protocol"]))
    for (i, name), n, (j, controller) in itertools.product(enumerate(protocols), sorted(rows["n_legs"].unique()),
                                                           enumerate(controllers)):
        mine = rows[(rows["protocol"] == name) & (rows["n_legs"] == n)
                    & (rows["controller"] == controller)].sort_values("level")
        if not mine.empty:
            tag = f", {name.replace('_', ' ')}" if len(protocols) > 1 else ""
            ax.plot(mine["level"], mine["figure"], _LINESTYLES[j % len(_LINESTYLES)], color=colors[n],
                    marker=_MARKERS[i % len(_MARKERS)], markersize=3, label=f"{n} legs, {controller}{tag}")
            ax.fill_between(mine["level"], mine["figure_low"], mine["figure_high"], color=colors[n], alpha=0.15,
                            linewidth=0)
    paper = rows.drop_duplicates("level")
    paper = paper[np.isfinite(paper["paper"])]
    ax.plot(paper["level"], paper["paper"], "kx", markersize=8, label="paper (20 legs)")


def robot_eval_figure(summary: pd.DataFrame, path: str | os.PathLike, formats: Sequence[str] | None = None
                      ) -> list[Path]:
    """Draw the four panels from ``summary`` (the ``robot_eval.parquet`` table) into ``path``.

    Returns the files written (none where no protocol has a panel). Only the panels of protocols in the table are drawn (one, two side
    by side, else the paper's two by two), so a folder of one protocol shows no empty panels."""
    needed = {"protocol", "controller", "n_legs", "level", "figure", "figure_low", "figure_high", "paper"}
    missing = needed - set(summary.columns)
    if missing:
        raise UserError(f"robot-eval summary: missing columns {', '.join(sorted(missing))}")
    if summary.empty:
        raise UserError("robot-eval summary: no rows to draw")
    colors = leg_colors(summary["n_legs"].unique())
    panels = []
    for panel in PANELS:
        rows = summary[summary["protocol"].isin(panel[1])]
        rows = rows[[shown(c, p) for c, p in zip(rows["controller"], rows["protocol"])]]
        if not rows.empty:
            panels.append((panel, rows))
    if not panels:
        return []  # flat ground alone: the paper draws no panel of it (its figure is in the table)
    shape = {1: (1, 1), 2: (1, 2)}.get(len(panels), (2, 2))
    with style():
        fig = new_figure(5.0 * shape[1], 3.75 * shape[0])
        axes = np.atleast_1d(fig.subplots(*shape)).ravel()
        for ax in axes[len(panels):]:
            ax.set_visible(False)  # three panels on a two by two grid
        for ax, ((letter, names, xlabel, ylabel), rows) in zip(axes, panels):
            ax.set_title(f"({letter}) {names[0].replace('_', ' ')}", loc="left")
            ax.set_ylabel(ylabel)
            controllers = list(dict.fromkeys(rows["controller"]))
            if names == ("push",):
                _push_panel(ax, rows, colors, controllers)
            else:
                _line_panel(ax, rows, colors, controllers)
                ax.set_xlabel(xlabel)
                if names == ("legs_off",):
                    ax.set_xticks(sorted(rows["level"].unique()))
            ax.legend(fontsize=6, ncol=2)
        return save(fig, path, formats)
