"""``codesign episodes RESULTS_DIR``: each held-out episode of a study's stored controller, replayed."""

from __future__ import annotations

import argparse
import sys

from codesign.fileio import strict_json
from codesign.posthoc.episodes import replay_episodes


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("episodes", help="replay a study's saved policies on their own held-out episodes and keep "
                                        "each episode (episodes.parquet; resumable)")
    p.add_argument("results", metavar="RESULTS_DIR")
    p.add_argument("--controller", default=None, metavar="NAME", help="whose artefacts (default: the study's first "
                                                                      "controller)")
    p.add_argument("--task", action="append", default=None, help="only this task (repeatable)")
    p.add_argument("--limit", type=int, default=None, help="at most this many bodies in this run")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    summary = replay_episodes(args.results, args.controller, tasks=tuple(args.task) if args.task else None,
                              limit=args.limit, progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        print(strict_json(summary.__dict__))
    else:
        print(f"{summary.controller}: {summary.bodies_done} bodies replayed ({summary.episodes_written} episodes, "
              f"{summary.core_seconds:.0f} core-s; every mean matches the study's row), {summary.bodies_left} left; "
              f"rows in {args.results}/episodes.parquet")
    return 0
