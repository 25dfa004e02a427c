"""``codesign run SPEC``: run a study, or continue it where it stopped."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run or continue a study (studies/*.yaml)",
                       description="Run the study described by SPEC (see docs/study-spec.md), or continue it: "
                                   "completed and pruned trials are kept, interrupted ones are redone.")
    p.add_argument("spec", metavar="SPEC", help="study spec YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a spec key, e.g. --set training.budget_s=30 (VALUE is read as YAML); repeatable")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster address (overrides executor.address)")
    p.add_argument("--fake", action="store_true",
                   help="dry run with the FAKE evaluator (no simulation, made-up results) into results/<name>-fake "
                        "unless the spec sets output")
    p.add_argument("--check", action="store_true", help="validate and print the resolved spec; run and write nothing")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import yaml

    from codesign.study.evaluators import FakeEvaluator, SimEvaluator
    from codesign.study.progress import format_duration
    from codesign.study.spec import load_spec

    spec = load_spec(args.spec, args.overrides)
    if args.address:
        spec = dataclasses.replace(spec, executor=dataclasses.replace(spec.executor, address=args.address))
    # Each Ray trial gets its CPU share for MuJoCo's threads; a serial run uses every core.
    share = max(1, int(spec.executor.cpus_per_trial)) if spec.executor.type == "ray" else None
    evaluator = FakeEvaluator() if args.fake else SimEvaluator(nthread=share)
    if args.fake and spec.output is None:
        spec = dataclasses.replace(spec, output_dir=Path("results") / f"{spec.name}-fake")
    if args.check:
        print(yaml.safe_dump(spec.to_dict(), sort_keys=False), end="")
        print(f"# output folder: {spec.output_dir}")
        return 0
    if spec.needs_simulation:
        evaluator.check_available()
    from codesign.study.driver import run_study

    summary = run_study(spec, evaluator, progress=not args.quiet)
    c = summary.counts
    fake = " [FAKE evaluator: made-up numbers, no simulation]" if evaluator.fake else ""
    print(f"{spec.name}: {c.complete} complete, {c.pruned} pruned, {c.failed} failed ({summary.stopped}); "
          f"{summary.told} trials told in {format_duration(summary.wall_seconds)}; results in {summary.output_dir}{fake}")
    return 0
