"""``codesign calibrate RESULTS_DIR --controller NAME``: a controller against planner-full on the audit panel."""

from __future__ import annotations

import argparse
import json
import sys
from codesign.config import parse_assignments
from codesign.errors import UserError
from codesign.fileio import owned_folder
from codesign.limits import check_count
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd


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
    p.add_argument("--figures-only", action="store_true", help="no simulation: rewrite calibration_NAME.parquet and "
                   "figures/calibration_NAME.png from the stored calibration_NAME_bodies.parquet (a run stopped "
                   "before its end wrote its rows but not these)")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=run)


def _same_settings(a: str, b: str) -> bool:
    try:
        return json.loads(a) == json.loads(b)
    except (TypeError, ValueError):
        return False


def _evaluations(root: Path) -> pd.DataFrame:
    from codesign.results.reader import ALL, load

    return load(root, ALL, notes=lambda m: None)[1]  # rescored controllers' rows too


def study_rows(root: Path, bodies: pd.DataFrame, evaluations: pd.DataFrame | None = None) -> pd.DataFrame:
    """The study's own rows of the calibrated controller on the calibration's bodies, task, episodes,
    eval seed and settings (``trial``, ``task``, ``tracking_error_mps``); empty when the study has none (another
    setting was calibrated, or the controller never re-scored the study). ``evaluations``: the
    folder's rows, if already read."""
    import pandas as pd

    ev = _evaluations(root) if evaluations is None else evaluations
    keep = []
    for _, b in bodies.iterrows():
        r = ev[(ev.trial == b.trial) & (ev.task == b.task) & (ev.controller_type.astype(str) == str(b.controller))
               & (ev.episodes == b.episodes) & (ev.eval_seed == b.eval_seed)]
        r = r[[_same_settings(v, b.settings) for v in r.controller_settings]]
        if len(r) == 1:
            keep.append({"trial": int(b.trial), "task": str(b.task),
                         "tracking_error_mps": float(r.tracking_error_mps.iloc[0])})
    return pd.DataFrame(keep, columns=["trial", "task", "tracking_error_mps"]).drop_duplicates(["trial", "task"])


def _summarise(root: Path, name: str, bodies: pd.DataFrame) -> tuple[Path, pd.DataFrame, Path]:
    """calibration_NAME.parquet (the summary of the rows in ``bodies``) and figures/calibration_NAME.png
    beside them: the table's path, the table and the figure's path."""
    from codesign.analysis.audit_figures import calibration_figure
    from codesign.posthoc.calibration import calibration_table
    from codesign.results.store import write_table

    import pyarrow as pa

    evaluations = _evaluations(root)
    table = calibration_table(bodies, evaluations[evaluations.controller == name])
    out = root / f"calibration_{name}.parquet"
    write_table(pa.Table.from_pandas(table, preserve_index=False), out)
    fig = calibration_figure(bodies, owned_folder(root / "figures") / f"calibration_{name}.png", name,
                             study_rows(root, bodies, evaluations))
    return out, table, fig


def run(args: argparse.Namespace) -> int:

    from codesign.posthoc.calibration import calibrate
    from codesign.results.reader import _read


    name = args.name or args.controller
    root = Path(args.results)
    if args.figures_only:
        path = root / f"calibration_{name}_bodies.parquet"
        if not path.is_file():
            raise UserError(f"--figures-only: no {path.name} in {root}: run codesign calibrate first")
        out, _, fig = _summarise(root, name, _read(path))
        print(f"wrote {out} and {fig}")
        return 0

    check_count("--seeds", args.seeds, "episodes")
    if args.limit is not None:
        check_count("--limit", args.limit, "episodes")
    bodies = calibrate(root, args.controller, name=name, settings=parse_assignments(args.setting, "--setting"),
                       progress=lambda m: print(m, file=sys.stderr, flush=True), tasks=args.tasks, seeds=args.seeds,
                       limit=args.limit)
    out, table, fig = _summarise(root, name, bodies)
    if args.json:
        print(table.to_json(orient="records"))
    else:
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print(f"n_legs 0: all leg counts together. wrote {out}, {out.with_name(f'calibration_{name}_bodies.parquet')} "
              f"and {fig}")
    return 0
