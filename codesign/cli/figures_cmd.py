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
    report = write_all(args.results_dir, args.output, formats=tuple(args.formats or FORMATS),
                       n_directions=args.directions)
    for path in report.written:
        print(f"wrote {path}  ({FIGURES.get(path.stem, path.stem)})")
    for name, reason in report.skipped:
        print(f"skipped {name}: {reason}")
    return 0
