"""One look for every figure: rc settings, labels with units, leg-count colours, safe saving.

Figures are built on ``matplotlib.figure.Figure`` with an Agg canvas, never through pyplot, so
they render headless and leave the caller's backend (a notebook's, say) alone.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from codesign.errors import UserError
from codesign.sim.metrics import TASK_METRICS

__all__ = ["STYLE", "FORMATS", "LABELS", "METRIC_GOALS", "style", "new_figure", "leg_colors", "label", "save",
           "output_paths"]

#: rcParams applied while a figure is built and saved.
STYLE: dict[str, object] = {
    "font.family": "DejaVu Sans",
    "font.size": 8.0,
    "axes.titlesize": 8.0,
    "axes.labelsize": 8.0,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "legend.fontsize": 7.0,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.2,
    "lines.markersize": 4.0,
    "image.cmap": "viridis",
    "savefig.dpi": 200,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.05,
    "pdf.fonttype": 42,  # embed TrueType so the text stays editable and searchable
}

FORMATS = ("png", "pdf")

#: Axis labels with units ("(–)" marks a dimensionless quantity).
LABELS: dict[str, str] = {
    "eta": "dynamic isotropy η (–)",
    "eta_exact": "dynamic isotropy η, exact (–)",
    "n_legs": "number of legs (–)",
    **{m.name: m.label for m in TASK_METRICS.values()},
    "thomson_energy": "Thomson energy (–)",
    "generation": "generation (–)",
    "seconds": "training time (s)",
    "best": "best return (–)",
    "mean": "mean return (–)",
}

#: Which way is better for each task metric.
METRIC_GOALS: dict[str, str] = {m.name: m.goal for m in TASK_METRICS.values()}

_LEG_PALETTE = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666",
                "#1f78b4", "#b2df8a")


def label(column: str) -> str:
    """Axis label with unit for a result column (the column name itself when unknown)."""
    return LABELS.get(column, column)


def leg_colors(leg_counts: Iterable[int]) -> dict[int, str]:
    """A fixed colour per leg count, assigned in increasing order (same data, same colours): the
    qualitative palette while it has a colour for each, else an ordered sequential map (viridis), so
    no two leg counts ever share a colour."""
    counts = sorted({int(n) for n in leg_counts})
    if len(counts) <= len(_LEG_PALETTE):
        return {n: _LEG_PALETTE[i] for i, n in enumerate(counts)}
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    cmap = colormaps["viridis"]
    return {n: to_hex(cmap(0.92 * i / (len(counts) - 1))) for i, n in enumerate(counts)}  # no pale yellow end


@contextlib.contextmanager
def style() -> Iterator[None]:
    """The project's rcParams for the duration of the block."""
    import matplotlib

    with matplotlib.rc_context(STYLE):
        yield


def new_figure(width_in: float, height_in: float):
    """A ``Figure`` on an Agg canvas (headless, independent of pyplot's backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def output_paths(path: str | os.PathLike, formats: Sequence[str] | None) -> list[Path]:
    """Files to write for ``path``: its own suffix when ``formats`` is None and it has one,
    otherwise one file per format (default PNG and PDF) with that suffix."""
    p = Path(path)
    if formats is None:
        if p.suffix:
            fmt = p.suffix.lower().lstrip(".")
            if fmt not in FORMATS:
                raise UserError(f"{p}: unsupported figure format {p.suffix!r}; expected .png or .pdf")
            return [p]
        formats = FORMATS
    out = []
    for fmt in formats:
        fmt = str(fmt).lower().lstrip(".")
        if fmt not in FORMATS:
            raise UserError(f"unsupported figure format {fmt!r}; expected one of {', '.join(FORMATS)}")
        out.append(p.with_suffix(f".{fmt}") if p.suffix.lower().lstrip(".") in FORMATS or not p.suffix
                   else p.with_name(f"{p.name}.{fmt}"))
    return out


def save(fig, path: str | os.PathLike, formats: Sequence[str] | None = None) -> list[Path]:
    """Write ``fig`` to every output path atomically (temporary file, then ``os.replace``)."""
    written = []
    for target in output_paths(path, formats):
        if not target.parent.is_dir():  # a command creates no folder its user did not name
            raise UserError(f"{target}: a file in an existing folder ({target.parent} does not exist; create the "
                            "folder first)")
        fmt = target.suffix.lstrip(".").lower()
        tmp = target.with_name(f".{target.stem}.{os.getpid()}.tmp.{fmt}")
        # No timestamps in the files, so regenerating a figure from the same tables gives the same PDF.
        metadata = {"CreationDate": None} if fmt == "pdf" else {"Software": None}
        try:
            fig.savefig(tmp, format=fmt, metadata=metadata)
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                tmp.unlink()
        written.append(target)
    return written
