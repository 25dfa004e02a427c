"""``codesign bench planner``: what the study-scale planner costs per body and task, against
``planner-full`` (the audit's yardstick) on the same held-out episodes.

For each body (default: the Thomson layouts of 12, 20 and 32 legs) and task, both planners run
on the first ``--episodes`` ``val`` episodes of ``--seed`` (never ``eval``); the table gives each
one's core-seconds per episode, the core-seconds per body and task at the planner's own episode
count (what a study pays: ``episodes`` of its settings), its physics steps, its tracking error and
the cost ratio. ``--no-full`` leaves the (slow) yardstick out.
"""

from __future__ import annotations

import argparse
import time

from codesign.fileio import strict_json
from codesign.config import parse_assignments
from codesign.control.base import evaluate_agent
from codesign.errors import UserError
from codesign.sim.tasks import default_config


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("specs", metavar="SPEC", nargs="*", default=["thomson:12", "thomson:20", "thomson:32"],
                   help="morphology specs (default thomson:12 thomson:20 thomson:32)")
    p.add_argument("--task", action="append", default=None, help="task (repeatable; default flat)")
    p.add_argument("--episodes", type=int, default=1, help="val episodes timed per body and task (default 1)")
    p.add_argument("--seed", type=int, default=99, help="val seed (default 99)")
    p.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE", help="planner setting")
    p.add_argument("--no-full", action="store_true", help="skip the planner-full baseline")


def _run(name: str, settings: dict, morph, task, episodes: int, seed: int) -> dict:
    from codesign.control.registry import make_controller

    controller = make_controller(name, settings)
    c0 = time.process_time()
    agent = controller.learn(morph, task, seed=seed).agent
    res = evaluate_agent(agent, morph, task, episodes=episodes, seed=seed, split="val", nthread=1)
    core = time.process_time() - c0
    per_body = controller.eval_episodes(None)
    return {"core_seconds_per_episode": core / episodes, "episodes_per_body": per_body,
            "core_seconds_per_body_task": core / episodes * per_body, "sim_steps_per_episode": res.sim_steps / episodes,
            "tracking_error_mps": float(res.tracking_error_mps.mean())}


def run(args: argparse.Namespace) -> int:
    from codesign.morphology import parse

    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {args.episodes}")
    settings = parse_assignments(args.setting, "--setting")
    rows = []
    for spec in args.specs:
        morph = parse(spec)
        for task_name in args.task or ["flat"]:
            task = default_config(task_name)
            row = {"spec": spec, "n_legs": morph.n_legs, "task": task_name}
            row.update({f"planner_{k}": v for k, v in _run("planner", settings, morph, task, args.episodes,
                                                             args.seed).items()})
            if not args.no_full:
                row.update({f"full_{k}": v for k, v in _run("planner-full", {}, morph, task, args.episodes,
                                                              args.seed).items()})
                row["cost_ratio_full_over_planner"] = (row["full_core_seconds_per_episode"]
                                                       / row["planner_core_seconds_per_episode"])
            rows.append(row)
            if not args.json:
                full = (f"; planner-full {row['full_core_seconds_per_episode']:.1f} core-s per episode "
                        f"({row['cost_ratio_full_over_planner']:.1f}x), {row['full_tracking_error_mps']:.3f} m/s"
                        if not args.no_full else "")
                print(f"{spec} ({morph.n_legs} legs) {task_name}: planner {row['planner_core_seconds_per_episode']:.1f} "
                      f"core-s per episode, {row['planner_core_seconds_per_body_task']:.1f} per body and task at "
                      f"{row['planner_episodes_per_body']} episodes, {row['planner_sim_steps_per_episode']:.0f} physics "
                      f"steps per episode, {row['planner_tracking_error_mps']:.3f} m/s{full}", flush=True)
    if args.json:
        print(strict_json(rows))
    return 0
