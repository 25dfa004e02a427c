"""``codesign audit RESULTS_DIR``: retrain a stratified panel at 10x the budget and run the MPC reference."""

from __future__ import annotations

import argparse
import sys
from codesign.errors import UserError
from codesign.sim.metrics import METRICS
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("audit", help="check a study's scores against 10x-budget retraining and the MPC reference")
    p.add_argument("results", metavar="RESULTS_DIR")
    p.add_argument("--size", type=int, default=3, help="bodies per leg count, one per eta bin (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seeds the panel draw and the MPC (default 0)")
    p.add_argument("--budget-factor", type=float, default=10.0, help="retraining budget / the study's (default 10)")
    p.add_argument("--mpc-episodes", type=int, default=None, help="evaluation episodes for the MPC reference "
                   "(0: none; default 4)")
    p.add_argument("--mpc-samples", type=int, default=None, help="candidate plans per control step (default 64)")
    p.add_argument("--mpc-horizon-s", type=float, default=None, help="planning horizon, s (default 1.2)")
    p.add_argument("--mpc-knots", type=int, default=None, help="spline knots over the horizon (default 6)")
    p.add_argument("--task", action="append", default=None, help="task to audit (repeatable; default: the "
                   "study's locomotion tasks)")
    p.add_argument("--legs", default=None, help="only these leg counts (comma list; default: all)")
    p.add_argument("--compare", default=None, metavar="A,B",
                   help="no simulation: compare two controllers' rows of the study (e.g. cmaes,planner) per task and "
                   "leg count: Spearman, median difference B - A, how often B is better, each one's slope in eta")
    p.add_argument("--metric", default="tracking_error_mps", help="metric for --compare (default tracking_error_mps)")
    p.add_argument("--figures-only", action="store_true",
                   help="no simulation: redraw figures/audit_<task>*.png from the stored audit.parquet")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def _legs(text: str | None) -> tuple[int, ...] | None:

    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"--legs: expected a comma list of leg counts, got {text!r}") from None


def _compare(args: argparse.Namespace) -> int:
    from codesign.posthoc.calibration import compare_controllers
    from codesign.results.reader import ALL, load

    names = [n.strip() for n in args.compare.split(",")]
    if len(names) != 2 or not all(names) or names[0] == names[1]:
        raise UserError(f"--compare: two different controller names A,B, got {args.compare!r}")
    if args.metric not in METRICS:
        raise UserError(f"--metric: one of {', '.join(METRICS)}, got {args.metric!r}")
    _, evaluations = load(args.results, ALL)
    table = compare_controllers(evaluations, names[0], names[1], args.metric)
    if args.json:
        print(table.to_json(orient="records"))
    else:
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


def _figures_only(root: Path, planner: tuple[int, float]) -> int:
    from codesign.analysis.audit_figures import write_audit_figures
    from codesign.posthoc.audit import AUDIT_FILE
    from codesign.results.reader import _read

    path = root / AUDIT_FILE
    if not path.is_file():
        raise UserError(f"--figures-only: no {AUDIT_FILE} in {root}: run the audit first")
    for fig in write_audit_figures(_read(path), root, planner=planner):
        print(f"wrote {fig}")
    return 0


def run(args: argparse.Namespace) -> int:

    if args.compare is not None:
        return _compare(args)

    from codesign.analysis.audit_figures import write_audit_figures
    from codesign.posthoc.audit import AUDIT_FILE, SUMMARY_FILE, AuditConfig, write_audit

    default = AuditConfig()
    planner = (default.mpc_samples, default.mpc_horizon_s)
    if args.figures_only:
        return _figures_only(Path(args.results), planner)
    cfg = AuditConfig.given(size=args.size, seed=args.seed, budget_factor=args.budget_factor,
                            mpc_episodes=args.mpc_episodes, mpc_samples=args.mpc_samples,
                            mpc_horizon_s=args.mpc_horizon_s, mpc_knots=args.mpc_knots,
                            tasks=tuple(args.task) if args.task else None, leg_counts=_legs(args.legs))
    df, summary = write_audit(args.results, cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
    write_audit_figures(df, args.results, planner=planner)
    root = Path(args.results)
    if args.json:
        print(summary.to_json(orient="records"))
    else:
        cols = [c for c in ("task", "n_legs", "bodies", "spearman_long_tracking_error_mps",
                            "median_gap_long_tracking_error_mps", "beaten_by_long_tracking_error_mps",
                            "spearman_reseed_tracking_error_mps", "spearman_mpc_tracking_error_mps",
                            "spearman_same_episodes_mpc_tracking_error_mps", "beaten_by_mpc_tracking_error_mps",
                            "spearman_long_relative_distance_error") if c in summary]
        print(summary[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print(f"wrote {root / AUDIT_FILE}, {root / SUMMARY_FILE} and figures/audit_<task>.png")
    return 0
