"""``codesign analyze DIR``: correlations, Pareto fronts, redundancy tests, leg-count effects by model and
the isotropy-proxy comparison of a study."""

from __future__ import annotations

import argparse
import json

from codesign.fileio import check_output_folder, owned_folder, strict_json
from codesign.errors import UserError
from pathlib import Path
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="statistics of a results folder (correlations, Pareto front, redundancy tests, "
                                       "leg-count effect by model, which proxy predicts)",
                       description="Print the analysis tables of a results folder and store them as Parquet under "
                                   "DIR/analysis/ (correlations, pareto_front, redundancy_tests, bin_summary, "
                                   "leg_effects, predictors .parquet). The redundancy tests use the study's quota "
                                   "bins (spec.yaml surrogate.prune.quotas) unless --bins or --range is given.")
    p.add_argument("results_dir", metavar="DIR", help="results folder with trials.parquet and evaluations.parquet")
    p.add_argument("--metric", action="append", dest="metrics", metavar="M",
                   help="task metric to correlate with eta (repeatable; default: every metric with data)")
    p.add_argument("--redundancy-metric", default="relative_distance_error", metavar="M",
                   help="metric of the redundancy tests (default relative_distance_error)")
    p.add_argument("--bins", type=int, default=None,
                   help="equal-width isotropy bins (default: the study's quota bins, else 10)")
    p.add_argument("--range", type=float, nargs=2, metavar=("LOW", "HIGH"), default=None,
                   help="isotropy range of the bins (default: the study's quota range, else the observed range)")
    p.add_argument("--eta-at", type=float, nargs="+", default=None, metavar="ETA",
                   help="eta values of the leg-count effect table (default 0.5 0.6 0.7 0.75 0.8 0.85 0.9)")
    p.add_argument("--boot", type=int, default=1000, metavar="N", help="bootstrap resamples (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--maximize", action="append", default=[], metavar="COL",
                   help="trials column to maximise for the Pareto front (repeatable; default: eta against each "
                        "task metric per task)")
    p.add_argument("--minimize", action="append", default=[], metavar="COL",
                   help="trials column to minimise for the Pareto front (repeatable)")
    p.add_argument("--output", metavar="OUT", default=None, help="folder for the Parquet tables (default DIR/analysis)")
    p.add_argument("--controller", default="all", metavar="NAME",
                   help="whose scores: a controller of the study, or all (default; each table gets a controller "
                        "column and one block of rows per controller)")
    p.add_argument("--no-write", action="store_true", help="print only, write nothing")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _text(name: str, df) -> str:
    import pandas as pd

    if df.empty:
        return f"== {name} ==\n(empty)"
    df = df.copy()
    # A small study makes mostly rows with nothing computed; on a terminal they bury the rows that
    # say something (all of them stay in the Parquet tables and --json).
    hidden = 0
    if "note" in df.columns:
        few = df["note"].fillna("").astype(str).str.startswith("too few samples").to_numpy(dtype=bool)
        hidden += int(few.sum())
        df = df[~few]
    if "n" in df.columns and name == "bin_summary":
        empty = (df["n"].fillna(0) == 0).to_numpy(dtype=bool)
        hidden += int(empty.sum())
        df = df[~empty]
    left_out = (f"\n({hidden} rows with too few samples not shown; every row is in the Parquet tables and --json)"
                if hidden else "")
    if df.empty:
        return f"== {name} ==\n(no rows with enough samples){left_out}"
    df = df.loc[:, [c for c in df.columns if not df[c].isna().all()]]
    for col in df.columns:
        if pd.api.types.is_string_dtype(df[col]) and not isinstance(df[col].dtype, pd.CategoricalDtype):
            df[col] = df[col].fillna("")
    if "note" in df.columns and not df["note"].astype(bool).any():
        df = df.drop(columns="note")
    with pd.option_context("display.width", 200, "display.max_columns", None, "display.max_rows", None,
                           "display.max_colwidth", 40):
        return f"== {name} ==\n" + df.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-") + left_out


def run(args: argparse.Namespace) -> int:

    import pandas as pd

    if args.output and not args.no_write:  # before any work: a folder may be made only inside an existing one
        check_output_folder(args.output)

    from codesign.analysis import analyze, load, write_analysis
    from codesign.analysis.models import ETA_AT
    from codesign.analysis.stats import study_binning
    from codesign.analysis.tables import ANALYSIS_DIR, TABLES
    from codesign.results.reader import ALL, controllers, fake_notice

    trials, evaluations = load(args.results_dir, ALL)
    from codesign.results.reader import default_controller

    names = (controllers(evaluations) or [default_controller(args.results_dir)]) if args.controller == ALL \
        else [args.controller]
    quotas = study_binning(args.results_dir)
    fake = fake_notice(args.results_dir)
    if fake:
        print(f"codesign analyze: warning: {fake}", file=sys.stderr)
    per = {}
    for name in names:
        mine = evaluations[evaluations["controller"] == name]
        if mine.empty and len(evaluations):

            raise UserError(f"{args.results_dir}: no rows of controller {name!r}; it has {', '.join(controllers(evaluations))}")
        per[name] = analyze(trials, mine.reset_index(drop=True), metrics=args.metrics,
                            redundancy_metric=args.redundancy_metric, bins=args.bins,
                            range=tuple(args.range) if args.range else None, quotas=quotas, n_boot=args.boot,
                            seed=args.seed, maximize=args.maximize, minimize=args.minimize,
                            eta_at=tuple(args.eta_at) if args.eta_at else ETA_AT)
    analysis = per[names[0]]
    # One table per kind with a controller column, each controller's block in order.
    for table in TABLES:
        analysis.tables[table] = pd.concat([per[n].tables[table].assign(controller=n) for n in names],
                                           ignore_index=True)
    analysis.notes = [f"[{n}] {note}" if len(names) > 1 else note for n in names for note in per[n].notes]
    binning = analysis.binning
    bins_line = binning.describe() + (" (the study's quota bins)" if binning.source == "quotas" else "")
    written = []
    if not args.no_write:
        if args.output:
            out = check_output_folder(args.output)
            out.mkdir(exist_ok=True)
        else:
            out = owned_folder(Path(args.results_dir) / ANALYSIS_DIR)
        written = [str(p) for p in write_analysis(analysis, out)]
    if args.json:
        tables = {name: json.loads(analysis.tables[name].to_json(orient="records")) for name in TABLES}
        print(strict_json({"results_dir": str(args.results_dir), "trials": len(trials),
                          "evaluations": len(evaluations), "tables": tables, "notes": analysis.notes,
                          "bins": bins_line,
                          "fake_evaluator": fake is not None, "written": written}))
        return 0
    from codesign.results.schema import TRIAL_STATES

    states = trials["state"].value_counts().reindex(list(TRIAL_STATES), fill_value=0)
    print(f"{args.results_dir}: {len(trials)} trials ({', '.join(f'{int(v)} {k}' for k, v in states.items())}), "
          f"{len(evaluations)} evaluations; redundancy tests in {bins_line}")
    for name in TABLES:
        print()
        print(_text(name, analysis.tables[name]))
    for note in analysis.notes:
        print(f"note: {note}")
    if written:
        print()
        print("wrote " + ", ".join(written))
    return 0
