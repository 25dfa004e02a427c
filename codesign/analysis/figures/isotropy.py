"""Designs by isotropy: eta of the Thomson layout against leg count with its plateau (Fig. 3B) and
the leg directions of the designs ranked by eta and by Thomson energy (Fig. S2)."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.analysis.stats import PLATEAU_SLOPE_PER_LEG, plateau_onset, symmetric_isotropy
from codesign.analysis.style import label, new_figure, save, style
from codesign.errors import UserError
from codesign.results.reader import morphology_of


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
        # From 0: a y axis cut at the lowest layout's eta (0.58) makes the plateau look steeper than it is.
        ax.set_ylim(0, 1)
        ax.legend(loc="lower right")
        return save(fig, path, formats)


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
