"""The redundancy metric: box plots per isotropy bin and leg count with the Mann-Whitney brackets
(Fig. S3), the effect of more legs against eta by model, and which isotropy proxy predicts it."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.analysis.figures._common import _TASK_COLORS, _score_caption, _task_rows, _tasks
from codesign.analysis.conclusions import ETA_FIXED
from codesign.analysis.models import leg_effects
from codesign.analysis.predictors import predictor_table
from codesign.analysis.stats import Binning, _binned, redundancy_tests
from codesign.analysis.style import METRIC_GOALS, label, leg_colors, new_figure, save, style
from codesign.errors import UserError

_PROXY_LABELS = {"eta": "η (sampled)", "eta_exact": "η exact", "eta_ellipsoid": "η ellipsoid",
                 "thomson_energy": "Thomson energy", "min_leg_angle_deg": "min leg angle"}


# --- redundancy box plots (Fig. S3) --------------------------------------------------------------------

def _boxes(ax, edges, idx, y, g, all_groups, colors, width):
    """One box per bin and leg count with its sample count; returns each box's x position and each
    bin's highest value (where its brackets start)."""
    pos_of = {}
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
    return pos_of, top


def _brackets(ax, tests, pos_of, top, all_groups, span) -> bool:
    """Brackets with stars joining pairs of leg counts that differ at p_adj < 0.05; whether any was drawn."""
    drawn = False
    for b, rows in tests[tests["p_adj"] < 0.05].groupby("bin"):
        level = top.get(int(b), 0.0) + 0.05 * span
        # Neighbouring pairs first, so wider brackets stack above narrower ones.
        rows = rows.assign(_w=[abs(all_groups.index(int(a)) - all_groups.index(int(c)))
                               for a, c in zip(rows["group_a"], rows["group_b"])]).sort_values("_w", kind="stable")
        for _, r in rows.iterrows():
            drawn = True
            x0, x1 = pos_of[(int(b), int(r["group_a"]))], pos_of[(int(b), int(r["group_b"]))]
            ax.plot([x0, x0, x1, x1], [level, level + 0.02 * span, level + 0.02 * span, level], color="k", lw=0.5)
            ax.text((x0 + x1) / 2, level + 0.02 * span, str(r["stars"]), ha="center", va="bottom", fontsize=6)
            level += 0.08 * span
    return drawn


#: Fewest held-out episodes per score for which Fig. S3 draws its between-leg-count tests when every
#: body plays the same episodes. The test takes the bodies as independent samples; on a shared draw
#: they are not (each episode's command, physics and failed legs move every body's score alike), and
#: on the planner's 4 episodes that common part is large: counting it widens the planner's leg-count
#: intervals up to 8-fold (REPRODUCTION, "episodes as a random draw").
MIN_TEST_EPISODES = 8


def _shared_draw(evaluations: pd.DataFrame) -> tuple[bool, int | None]:
    """(whether every body of a task played the same held-out episodes, fewest episodes per score)."""
    draws = evaluations["eval_draw"].fillna("shared") if "eval_draw" in evaluations else pd.Series("shared",
                                                                                                   evaluations.index)
    shared = bool((draws.astype(str) == "shared").all())
    if shared and "eval_seed" in evaluations:
        seeds = (evaluations.groupby("task")["eval_seed"].nunique() if "task" in evaluations
                 else pd.Series([evaluations["eval_seed"].nunique()]))
        shared = bool((seeds <= 1).all())
    episodes = evaluations["episodes"].dropna() if "episodes" in evaluations else pd.Series(dtype=float)
    return shared, (int(episodes.min()) if len(episodes) else None)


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
    ``binning`` (e.g. the study's quota bins) replaces ``bins`` and ``range``. Where every body played
    the same held-out episodes (``eval_draw`` shared, one ``eval_seed`` per task) the test's
    independence does not hold: on fewer than :data:`MIN_TEST_EPISODES` episodes per score no brackets
    are drawn, on more the caption says that the bodies share their episodes; either way it says why.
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
    shared, episodes = _shared_draw(evaluations)
    no_tests = shared and episodes is not None and episodes < MIN_TEST_EPISODES
    with style():
        fig = new_figure(max(6.0, 0.75 * n_bins + 0.25 * n_bins * max(len(all_groups) - 3, 0) + 1.0),
                         2.6 * len(panels) + 0.4)
        for p, (task, sub) in enumerate(panels):
            ax = fig.add_subplot(len(panels), 1, p + 1)
            edges, idx, y, g, groups = _binned(sub, metric, "n_legs", "eta", bins, range, "redundancy_boxplots",
                                               binning)
            tests = redundancy_tests(sub, metric, bins=bins, range=range, binning=binning)
            for b, rows in tests.groupby("bin"):
                if not no_tests and not rows["attainable"].any():
                    ax.axvspan(b - 0.5, b + 0.5, color="0.92", zorder=0, lw=0)
                    grey_drawn = True
            width = 0.8 / max(len(all_groups), 1)
            finite_y = y[(idx >= 0) & np.isfinite(y)]
            span = float(np.ptp(finite_y)) if finite_y.size else 1.0
            span = span if span > 0 else 1.0
            pos_of, top = _boxes(ax, edges, idx, y, g, all_groups, colors, width)
            if not no_tests:
                brackets_drawn = _brackets(ax, tests, pos_of, top, all_groups, span) or brackets_drawn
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
        if no_tests:
            caption = ("Numbers: robots per box. No tests drawn: every body played the same "
                       f"{episodes} held-out episodes, so the bodies of a bin are not independent samples and "
                       f"a {test} would overstate the evidence (the conclusion table's 'episodes as a random "
                       "draw' rows count the draw).")
        else:
            caption = "Numbers: robots per box. " + (
                f"Brackets: {test} (*\u00a0p<0.05, **\u00a0p<0.01, ***\u00a0p<0.001)." if brackets_drawn
                else f"No pair differs at p<0.05 ({test}).")
            if shared and episodes is not None:
                caption += (f" The bodies share their {episodes} held-out episodes (one draw per study), which "
                            "the test takes as independent.")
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


# --- leg-count effect by model and proxy comparison -------------------------------------------------

#: Where fewer robots than this of either leg count lie within ``THIN_HALF_WIDTH`` of an eta, the
#: leg-effect curve there rests on thin data and is drawn dashed.
THIN_ROBOTS = 5
THIN_HALF_WIDTH = 0.025


def leg_effect_curves(evaluations: pd.DataFrame, path: str | os.PathLike, *, metric: str = "tracking_error_mps",
                      smooth: str = "poly3", n_points: int = 41, mark_eta: float | None = ETA_FIXED,
                      formats: Sequence[str] | None = None) -> list[Path]:
    """Effect of more legs on ``metric`` against eta (:func:`~codesign.analysis.models.leg_effects`),
    one row per task, one column per model (OLS, rank), a line and 95% band per pair of leg counts.

    The defaults are the conclusion table's model (``codesign.analysis.conclusions``: tracking error
    ~ cubic(eta) x C(n_legs), OLS with HC3 errors), so that the figure and the table's leg-count rows
    can be read together; ``mark_eta`` (the table's eta point) is marked. Solid where both leg counts
    have at least :data:`THIN_ROBOTS` robots within :data:`THIN_HALF_WIDTH` of that eta, dashed where
    one has fewer (thin data), dotted where the eta lies outside the observed range of either leg
    count (extrapolated, no band); the legend keys only the styles drawn. Each panel says which side
    of zero means that the extra legs help. The bands count the bodies only; where every body played
    the same held-out episodes the caption says so (the draw of episodes is left out of them)."""
    if "eta" not in evaluations.columns or evaluations.empty:
        raise UserError("leg_effect_curves: no evaluations with eta")
    eta = evaluations["eta"].to_numpy(dtype=np.float64, na_value=np.nan)
    eta = eta[np.isfinite(eta)]
    if eta.size == 0:
        raise UserError("leg_effect_curves: no finite eta")
    grid = np.linspace(eta.min(), eta.max(), int(n_points))
    table = leg_effects(evaluations, metric, eta_at=grid, smooth=smooth)
    table = table[table["eta"].notna()]
    if table.empty:
        raise UserError(f"leg_effect_curves: no task with two leg counts of enough robots for {metric!r}")
    tasks = sorted(table["task"].dropna().unique(), key=str) or [None]
    models = [m for m in ("ols_hc3", "rank_hc3") if m in set(table["model"])]
    pair_colors = dict(zip(sorted({(int(a), int(b)) for a, b in zip(table["group_a"], table["group_b"])}),
                           _TASK_COLORS))
    what = label(metric)
    bare = what.rsplit(" (", 1)[0]  # without its unit: a rank fraction has none
    helps = "below 0" if METRIC_GOALS.get(metric, "min") == "min" else "above 0"
    any_thin = any_ex = marked = False
    mark_style = (0, (5, 2, 1, 2))  # dash-dot: the extrapolated stretches are dotted
    with style():
        fig = new_figure(3.0 * len(models) + 0.4, 2.4 * len(tasks) + 0.9)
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
                    any_thin, any_ex = any_thin or bool(thin.any()), any_ex or bool(ex.any())
                    ax.fill_between(x, t["lo"].to_numpy(float), t["hi"].to_numpy(float), where=~ex, color=color,
                                    alpha=0.2, lw=0)
                    # Each style's stretch keeps its neighbour's end point, so the curve has no gaps.
                    ax.plot(x, np.where(_grow(ok), e, np.nan), "-", color=color, label=f"{b} vs {a} legs")
                    ax.plot(x, np.where(_grow(thin), e, np.nan), "--", color=color, lw=1.0)
                    ax.plot(x, np.where(_grow(ex), e, np.nan), ":", color=color, lw=0.8)
                ax.axhline(0.0, color="0.3", lw=0.6)
                if mark_eta is not None and grid.min() <= mark_eta <= grid.max():
                    ax.axvline(mark_eta, color="0.5", lw=0.7, ls=mark_style)
                    marked = True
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

        # Keys only for what some panel draws: a key for a style never drawn reads as missing data.
        if any_thin:
            handles.append(Line2D([], [], color="0.3", ls="--", lw=1.0))
            labels_.append(f"thin: < {THIN_ROBOTS} robots of a leg count within ±{THIN_HALF_WIDTH:g} η")
        if any_ex:
            handles.append(Line2D([], [], color="0.3", ls=":", lw=0.8))
            labels_.append("extrapolated: outside a leg count's η range")
        if marked:
            handles.append(Line2D([], [], color="0.5", lw=0.7, ls=mark_style))
            labels_.append(f"η {mark_eta:g}: the conclusion table's point")
        fig.legend(handles, labels_, loc="outside lower center", ncol=min(len(labels_), 3))
        fit = "cubic" if smooth == "poly3" else "natural cubic spline"
        caption = f"{bare} ~ {fit}(η) × leg count, OLS per robot, difference of the fitted curves"
        shared, episodes = _shared_draw(evaluations)
        if shared and episodes is not None:
            caption += (f"; bands count the robots only: every robot played the same {episodes} held-out "
                        "episodes, whose draw they leave out (the conclusion table's 'episodes as a random draw' "
                        "rows count it)")
        fig.suptitle(textwrap.fill(_score_caption(evaluations, caption), width=max(40, int(fig.get_figwidth() * 16))),
                     fontsize=7)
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
