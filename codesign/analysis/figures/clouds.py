"""Acceleration clouds (the paper's Fig. 2 and 3A): a_max(u) over a direction lattice, one 3-D
panel per morphology or robot model, and the clouds of a trajectory above eta over time."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.analysis.figures._common import _as_morphology
from codesign.analysis.style import LABELS, new_figure, save, style
from codesign.errors import UserError
from codesign.isotropy import a_max, direction_lattice, isotropy
from codesign.isotropy.actuation import ActuationModel
from codesign.morphology import ARGUS
from codesign.sim.model_isotropy import ModelIsotropy, is_model_source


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
