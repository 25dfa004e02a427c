"""``codesign conclusions``: the paper's claims under every controller that scored the bodies, with verdicts."""

from __future__ import annotations

import argparse
from codesign.errors import UserError
from codesign.fileio import atomic_write_text, check_output_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("conclusions", help="each claim of the paper under each controller: estimate, interval, verdict")
    p.add_argument("--redundancy", metavar="DIR", action="append", default=None,
                   help="a redundancy study (leg counts x eta; repeatable)")
    p.add_argument("--symmetric", metavar="DIR", default=None, help="a study of symmetric layouts")
    p.add_argument("--controllers", default="cmaes,planner", metavar="A,B",
                   help="the two controllers side by side (default cmaes,planner)")
    p.add_argument("--all-rows", action="store_true",
                   help="each controller on all its own rows (default: both on the bodies both scored)")
    p.add_argument("--boot", type=int, default=2000, help="bootstrap resamples of the correlations (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--output", "-o", metavar="F.md", default=None, help="also write the Markdown table here")
    p.add_argument("--json", action="store_true", help="print every row (claim x study x controller) as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from codesign.analysis.conclusions import conclusions, markdown

    if args.output:
        check_output_file(args.output, "-o")
    pair = tuple(c.strip() for c in args.controllers.split(","))
    if len(pair) != 2 or not all(pair):
        raise UserError(f"--controllers: two names A,B, got {args.controllers!r}")
    table = conclusions(args.redundancy, args.symmetric, n_boot=args.boot, seed=args.seed, controllers=pair,
                        common=not args.all_rows)
    if args.json:
        print(table.to_json(orient="records"))
        return 0
    text = markdown(table, pair)
    print(text, end="")
    if args.output:
        atomic_write_text(args.output, text)
    return 0
