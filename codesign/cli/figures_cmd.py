"""``codesign figures DIR``: the paper's figures from a results folder."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="draw the figures a results folder supports",
                       description="Draw every figure the results folder's tables support (acceleration clouds, "
                                   "eta against leg count, task metrics, Pareto fronts, redundancy box plots, ranked "
                                   "configurations, learning curves) and list them; the others are skipped with "
                                   "the reason.")
    p.add_argument("results_dir", metavar="DIR", help="results folder with trials.parquet and evaluations.parquet")
    p.add_argument("--output", "-o", metavar="OUT", default=None, help="output folder (default DIR/figures)")
    p.add_argument("--format", dest="formats", action="append", choices=("png", "pdf"), default=None,
                   help="file format (repeatable; default png and pdf)")
    p.add_argument("--directions", type=int, default=2048, metavar="K",
                   help="directions of the acceleration clouds and eta (default 2048)")
    p.add_argument("--controller", default="all", metavar="NAME",
                   help="whose scores: a controller of the study, or all (default): the study's first controller's "
                        "figures in OUT, each other controller's in OUT/NAME/")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from codesign.analysis.figures import FIGURES, write_all
    from codesign.analysis.io import fake_notice
    from codesign.analysis.style import FORMATS
    from codesign.errors import UserError

    if args.directions < 2:
        raise UserError(f"--directions must be >= 2, got {args.directions}")
    fake = fake_notice(args.results_dir)
    if fake:
        print(f"codesign figures: warning: {fake}", file=sys.stderr)
    from pathlib import Path

    from codesign.analysis.io import ALL, controllers, default_controller, load

    first = default_controller(args.results_dir)
    names = controllers(load(args.results_dir, ALL)[1]) if args.controller == ALL else [args.controller]
    out = Path(args.output) if args.output else Path(args.results_dir) / "figures"
    for name in names:
        report = write_all(args.results_dir, out if name == first else out / name, formats=tuple(args.formats or FORMATS),
                           n_directions=args.directions, controller=name)
        for path in report.written:
            print(f"wrote {path}  ({FIGURES.get(path.stem, path.stem)}; controller {name})")
        for fig, reason in report.skipped:
            print(f"skipped {fig} ({name}): {reason}")
    return 0
