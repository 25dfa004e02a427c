"""``codesign rescore RESULTS_DIR --controller NAME``: score a finished study's bodies with another controller."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from codesign.fileio import strict_json
from codesign.config import Context
from codesign.config import parse_assignments
from codesign.errors import UserError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rescore", help="add another controller's scores to a finished study (resumable, in parts)")
    p.add_argument("results", metavar="RESULTS_DIR")
    p.add_argument("--controller", default=None, metavar="TYPE", help="a registered controller (codesign plugins)")
    p.add_argument("--saved", default=None, metavar="NAME",
                   help="evaluate this study controller's saved policies again (on --draw, --episodes) instead of "
                        "learning: no retraining; rows named NAME-replay unless --name")
    p.add_argument("--like", default=None, metavar="NAME",
                   help="learn anew with this study controller's type and settings (e.g. on a task the study did not "
                        "run); rows named NAME-again unless --name")
    p.add_argument("--episodes", type=int, default=None,
                   help="held-out episodes per body (default: the controller's own count, else the study's)")
    p.add_argument("--name", default=None, help="the name its rows get (default: the type)")
    p.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE", help="controller setting (repeatable)")
    p.add_argument("--task", action="append", default=None,
                   help="only this task (repeatable; default: the study's); a registered task the study did not run "
                        "adds it")
    p.add_argument("--limit", type=int, default=None, help="at most this many bodies in this run")
    p.add_argument("--order", choices=("trial", "random"), default="trial",
                   help="which bodies first: trial order, or one permutation fixed by the spec's seed (a run in parts "
                        "then scores a uniform sample first)")
    p.add_argument("--workers", type=int, default=1, help="bodies at once: more than 1 runs them on local Ray workers")
    p.add_argument("--address", default=None, help="a Ray cluster to run the bodies on")
    p.add_argument("--draw", choices=("per_body", "shared"), default=None,
                   help="held-out episodes of each body's own or those every body shares (default: each study row's)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from codesign.posthoc.rescore import rescore

    if args.workers < 1:
        raise UserError(f"--workers: a positive integer, got {args.workers}")
    executor = None
    if args.workers > 1 or args.address is not None:
        from codesign.plugins import load_plugins
        from codesign.study.checks import check_ray_address
        from codesign.study.evaluators import SimEvaluator
        from codesign.study.executors import make_executor
        from codesign.study.spec import ExecutorSpec

        if args.address is not None:
            check_ray_address(args.address, Context("--address", Path(".")))
        executor = make_executor(ExecutorSpec(type="ray", address=args.address, workers=args.workers), SimEvaluator(nthread=1),
                                 worker_setup=load_plugins)
    try:
        summary = rescore(args.results, args.controller, name=args.name, settings=parse_assignments(args.setting, "--setting"),
                          tasks=tuple(args.task) if args.task else None, limit=args.limit, order=args.order, executor=executor,
                          progress=lambda m: print(m, file=sys.stderr, flush=True), draw=args.draw,
                          episodes=args.episodes, saved=args.saved, like=args.like)
    finally:
        if executor is not None:
            executor.close()
    if args.json:
        print(strict_json(summary.__dict__))
    else:
        print(f"{summary.controller}: {summary.bodies_done} bodies scored ({summary.rows_written} rows, "
              f"{summary.core_seconds:.0f} core-s), {summary.bodies_left} left; rows in {args.results}/rescored.parquet "
              "and evaluations.parquet")
    return 0
