"""``codesign calibrate RESULTS_DIR --controller NAME``: a controller against planner-full on the audit panel."""

from __future__ import annotations

import argparse
import sys
from codesign.config import parse_assignments
from codesign.limits import check_count
from codesign.fileio import owned_folder
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="run a controller on a study's audit panel against planner-full (resumable)")
    p.add_argument("results", metavar="RESULTS_DIR")
    p.add_argument("--controller", default="planner", metavar="TYPE", help="a registered controller (default planner)")
    p.add_argument("--name", default=None, help="what its files are called (default: the type)")
    p.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE", help="controller setting (repeatable)")
    p.add_argument("--task", action="append", default=None, dest="tasks",
                   help="task to calibrate on (repeatable; default the audit panel's); on a task the audit did not "
                        "run, planner-full is run on the same episodes as the yardstick")
    p.add_argument("--seeds", type=int, default=1, help="controller seeds per body: their spread is the noise floor "
                                                         "(default 1)")
    p.add_argument("--limit", type=int, default=None, help="at most this many new rows this run (resumable)")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from codesign.analysis.audit_figures import calibration_figure
    from codesign.posthoc.calibration import calibrate, calibration_table
    from codesign.results.store import write_table

    import pyarrow as pa

    name = args.name or args.controller
    root = Path(args.results)
    from codesign.results.reader import load

    check_count("--seeds", args.seeds, "episodes")
    if args.limit is not None:
        check_count("--limit", args.limit, "episodes")
    bodies = calibrate(root, args.controller, name=name, settings=parse_assignments(args.setting, "--setting"),
                       progress=lambda m: print(m, file=sys.stderr, flush=True), tasks=args.tasks, seeds=args.seeds,
                       limit=args.limit)
    _, evaluations = load(root)
    table = calibration_table(bodies, evaluations[evaluations.controller == name])
    out = root / f"calibration_{name}.parquet"
    write_table(pa.Table.from_pandas(table, preserve_index=False), out)
    fig = calibration_figure(bodies, owned_folder(root / "figures") / f"calibration_{name}.png", name)
    if args.json:
        print(table.to_json(orient="records"))
    else:
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print(f"n_legs 0: all leg counts together. wrote {out}, {out.with_name(f'calibration_{name}_bodies.parquet')} "
              f"and {fig}")
    return 0
