"""``codesign power DIR``: power of a pilot study's redundancy tests and the robots per cell for 80%."""

from __future__ import annotations

import argparse

from codesign.fileio import atomic_write_text, check_output_file, strict_json
from codesign.errors import UserError
from pathlib import Path
import json
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("power", help="power of a pilot study's redundancy tests; robots per cell for a target power",
                       description="From a pilot study's effect sizes (rank-biserial per isotropy cell and pair of "
                                   "leg counts, in the study's quota bins), the power each comparison had and the "
                                   "robots per leg count and cell needed for the target power at the study's alpha "
                                   "and Bonferroni correction, checked by Monte Carlo on the exact Mann-Whitney "
                                   "test. --write-quotas gives the quota section of a study with that power.")
    p.add_argument("results_dir", metavar="DIR", help="pilot results folder (trials.parquet, evaluations.parquet)")
    p.add_argument("--metric", default="relative_distance_error", metavar="M",
                   help="metric of the redundancy tests (default relative_distance_error)")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="whose scores give the effect sizes (default: the study's first controller)")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level of p_adj (default 0.05)")
    p.add_argument("--power", type=float, default=0.8, help="target power (default 0.8)")
    p.add_argument("--bins", type=int, default=None, help="isotropy bins (default: the study's quota bins, else 10)")
    p.add_argument("--range", type=float, nargs=2, metavar=("LOW", "HIGH"), default=None,
                   help="isotropy range of the bins (default: the study's quota range, else the observed range)")
    p.add_argument("--eta-range", type=float, nargs=2, metavar=("LOW", "HIGH"), default=(0.5, 0.9),
                   help="cells sized by --write-quotas (default 0.5 0.9, the paper's mid range)")
    p.add_argument("--sims", type=int, default=2000, metavar="N", help="Monte Carlo cells per check (default 2000)")
    p.add_argument("--max-n", type=int, default=400, metavar="N", help="largest robots per group searched (default 400)")
    p.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    p.add_argument("--write-quotas", action="store_true",
                   help="print the surrogate.prune.quotas section of a study with that power (or write it to -o)")
    p.add_argument("--output", "-o", metavar="FILE", default=None, help="file for --write-quotas (default: print)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    import pandas as pd

    from codesign.analysis import load, sampled, with_designs
    from codesign.analysis.power import power_table, quota_section
    from codesign.analysis.stats import Binning, binning_note, study_binning
    from codesign.results.reader import fake_notice

    for name, v in (("--sims", args.sims), ("--max-n", args.max_n)):
        if v < 1:
            raise UserError(f"{name} must be a positive integer, got {v}")
    if args.output and not args.write_quotas:
        raise UserError("-o/--output is the file for --write-quotas; add --write-quotas")
    if args.output:
        check_output_file(args.output, "-o")
    trials, evaluations = load(args.results_dir, args.controller)
    controller = str(evaluations["controller"].iloc[0]) if len(evaluations) and "controller" in evaluations else "-"
    fake = fake_notice(args.results_dir)
    if fake:
        print(f"codesign power: warning: {fake}", file=sys.stderr)
    quotas = study_binning(args.results_dir)
    if args.bins is None and args.range is None and quotas is not None:
        binning = quotas
    else:
        binning = Binning(quotas.metric if quotas else "eta", args.bins or (quotas.bins if quotas else 10),
                          tuple(args.range) if args.range else (quotas.range if quotas else None))
    ev = sampled(with_designs(trials, evaluations))  # reference designs are not part of the quotas
    if binning.metric not in ev.columns:
        if binning.metric not in trials.columns:
            raise UserError(f"{args.results_dir}: quota metric {binning.metric!r} is in neither table")
        ev = ev.merge(trials[["trial", binning.metric]], on="trial", how="left")
    table = power_table(ev, args.metric, binning=binning, alpha=args.alpha, power=args.power, n_sim=args.sims,
                        seed=args.seed, max_n=args.max_n)
    note = binning_note(binning, quotas)
    quota_text = per_bin = None
    if args.write_quotas:
        quota_text, per_bin, _ = quota_section(table, binning, eta_range=args.eta_range, power=args.power)
        if args.output:

            atomic_write_text(Path(args.output), quota_text)
    if args.json:
        print(strict_json({"results_dir": str(args.results_dir), "controller": controller,
                          "binning": binning.describe(), "note": note,
                          "table": json.loads(table.to_json(orient="records")), "per_bin": per_bin,
                          "quotas": quota_text, "written": args.output if args.write_quotas else None}))
        return 0
    print(f"{args.results_dir}: {args.metric} of controller {controller}, {binning.describe()}"
          f"{' (the study quota bins)' if binning.source == 'quotas' else ''}; alpha {args.alpha:g} on p_adj, "
          f"target power {args.power:g}, {args.sims} Monte Carlo cells per check")
    if note:
        print(f"note: {note}")
    show = table.drop(columns=["metric", "alpha"]).copy()
    show["note"] = show["note"].fillna("")
    with pd.option_context("display.width", 220, "display.max_columns", None, "display.max_rows", None,
                           "display.max_colwidth", 48):
        print(show.to_string(index=False, float_format=lambda v: f"{v:.3g}", na_rep="-"))
    if args.write_quotas:
        if args.output:
            print(f"\nwrote {args.output} (per_bin {per_bin})")
        else:
            print()
            print(quota_text, end="")
    return 0
