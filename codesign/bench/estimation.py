"""``codesign bench estimation``: how well the sensing planner's estimates track the episode's truth.

For each leg count, ``--bodies`` bodies of the Fibonacci family (perturbed by ``--scale-rad``,
seeds from ``--seed``) each play ``--episodes`` leg-failure ``val`` episodes of their own
(``per_body`` draws; never ``eval``), ``--duration-s`` long, under the planner with its defaults
(``--setting`` changes any planner setting). The table gives, per leg count:
the failed legs and the share flagged within ``--within-s`` of the start (and at all, and when the
last of them was), the share
of working legs ever flagged, the median absolute error of the friction planned on at the end
against the episode's, with ``com`` in ``estimate`` the median distance of the centre-of-mass
estimate from the episode's (beside the nominal model's, the offset itself), and the core-seconds
per simulated second, estimation included. The
planner's estimation physics steps are counted beside its planning ones.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from codesign.config import parse_assignments
from codesign.control.base import evaluate_agent
from codesign.control.registry import make_controller
from codesign.errors import UserError
from codesign.fileio import strict_json
from codesign.morphology import fibonacci, perturbed
from codesign.sim.tasks import default_config


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--legs", type=int, nargs="+", default=[12, 20, 32], help="leg counts (default 12 20 32)")
    p.add_argument("--bodies", type=int, default=4, help="bodies per leg count (default 4)")
    p.add_argument("--episodes", type=int, default=4, help="val episodes per body (default 4)")
    p.add_argument("--duration-s", type=float, default=1.0, help="episode length, s (default 1)")
    p.add_argument("--within-s", type=float, default=0.1, help="detection deadline, s (default 0.1)")
    p.add_argument("--scale-rad", type=float, default=0.15, help="perturbation of the Fibonacci bodies (default 0.15)")
    p.add_argument("--seed", type=int, default=7, help="body and val-episode seed (default 7)")
    p.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE", help="planner setting")


def _one_body(morph, task, settings: dict, episodes: int, seed: int, within_s: float) -> dict:
    c0 = time.process_time()
    agent = make_controller("planner", settings).learn(morph, task, seed=seed).agent
    res = evaluate_agent(agent, morph, task, episodes=episodes, seed=seed, split="val", nthread=1, draw="per_body")
    core = time.process_time() - c0
    rec = agent.describe().get("estimates")
    if rec is None:
        raise UserError("bench estimation: the planner estimates nothing; give --setting 'estimate=[legs, friction, com]'")
    out = {"failed": 0, "flagged_in_time": 0, "flagged_ever": 0, "working": 0, "false_flags": 0, "flag_times_s": [],
           "friction_errors": [], "com_errors_m": [], "com_offsets_m": [], "core_seconds": core, "sim_s": episodes * task.duration_s}
    for e in range(episodes):
        failed = set(np.flatnonzero(res.disabled[e]).tolist())
        flags = dict(zip(rec["flagged_legs"][e], rec["flagged_at_s"][e]))
        out["failed"] += len(failed)
        out["working"] += morph.n_legs - len(failed)
        out["flagged_ever"] += sum(1 for i in failed if i in flags)
        out["flagged_in_time"] += sum(1 for i in failed if i in flags and flags[i] <= within_s + 1e-9)
        out["flag_times_s"] += [float(flags[i]) for i in failed if i in flags]
        out["false_flags"] += sum(1 for i in flags if i not in failed)
        if "estimated_friction" in rec and np.isfinite(res.friction[e]):
            out["friction_errors"].append(abs(rec["estimated_friction"][e] - float(res.friction[e])))
        if "estimated_com_m" in rec:
            truth = res.core_com_m[e]
            out["com_errors_m"].append(float(np.linalg.norm(np.asarray(rec["estimated_com_m"][e]) - truth)))
            out["com_offsets_m"].append(float(np.linalg.norm(truth)))
    return out


def run(args: argparse.Namespace) -> int:
    for flag, value in (("--bodies", args.bodies), ("--episodes", args.episodes)):
        if value < 1:
            raise UserError(f"{flag} must be >= 1, got {value}")
    if not args.duration_s > 0 or not args.within_s > 0:
        raise UserError("--duration-s and --within-s must be positive")
    settings = parse_assignments(args.setting, "--setting")
    task = default_config("leg_failure")
    task = task.replace(duration_s=args.duration_s, metric_start_s=min(task.metric_start_s, args.duration_s / 2))
    rows = []
    for n in args.legs:
        total: dict = {}
        for b in range(args.bodies):
            morph = perturbed(fibonacci(n), args.scale_rad, seed=args.seed * 1000 + b)
            one = _one_body(morph, task, settings, args.episodes, args.seed, args.within_s)
            for k, v in one.items():
                total[k] = total.get(k, [] if isinstance(v, list) else 0) + v
        row = {"n_legs": n, "bodies": args.bodies, "episodes": args.bodies * args.episodes,
               "failed_legs": total["failed"], "working_legs": total["working"],
               "flagged_within_s": args.within_s,
               "share_flagged_in_time": total["flagged_in_time"] / total["failed"] if total["failed"] else None,
               "share_flagged_ever": total["flagged_ever"] / total["failed"] if total["failed"] else None,
               "latest_flag_s": max(total["flag_times_s"]) if total["flag_times_s"] else None,
               "share_working_flagged": total["false_flags"] / total["working"],
               "median_friction_error": float(np.median(total["friction_errors"])) if total["friction_errors"] else None,
               "median_com_error_m": float(np.median(total["com_errors_m"])) if total["com_errors_m"] else None,
               "median_com_offset_m": float(np.median(total["com_offsets_m"])) if total["com_offsets_m"] else None,
               "core_seconds_per_sim_s": total["core_seconds"] / total["sim_s"]}
        rows.append(row)
        if not args.json:
            def pct(v):
                return "n/a" if v is None else f"{100 * v:.1f}%"

            fr, com = row["median_friction_error"], row["median_com_error_m"]
            last = "n/a" if row["latest_flag_s"] is None else f"{row['latest_flag_s']:.2f} s"
            com_text = ("" if com is None else f"centre of mass error median {100 * com:.1f} cm "
                        f"(offset {100 * row['median_com_offset_m']:.1f} cm), ")
            print(f"{n} legs, {row['episodes']} episodes: failed legs flagged within {args.within_s:g} s "
                  f"{pct(row['share_flagged_in_time'])} ({row['failed_legs']} failed; {pct(row['share_flagged_ever'])} "
                  f"ever, the last at {last}), working legs flagged {pct(row['share_working_flagged'])} of {row['working_legs']}, "
                  f"friction error median {'n/a' if fr is None else f'{fr:.3f}'}, {com_text}"
                  f"{row['core_seconds_per_sim_s']:.1f} core-s per simulated s", flush=True)
    if args.json:
        print(strict_json(rows))
    return 0
