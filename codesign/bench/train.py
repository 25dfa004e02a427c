"""``codesign bench train``: the per-task table of one body, and CMA-ES against PPO at equal wall time.

For each task the shared-leg policy is trained with the study protocol (``--sim-steps`` physics
steps, default the study default; warm-started from the packaged prior unless
``--no-warm-start``) and evaluated on held-out episodes (split "eval"), next to the same
episodes under the prior with no training (zero shot) and the hand-written rule; task-specific
evaluation settings follow the paper's headline numbers (payload 20 kg, terrain 0.10 m blocks)
and stabilisation is compared with the passive robot on the same episodes. With ``--ppo`` (needs the optional ``bench`` extra: stable-baselines3 and CPU torch)
PPO gets the same model, task, reward (Table S3) and wall time, with a standard MLP on the
usual proprioceptive observation, and is evaluated on the same held-out episodes.
"""

from __future__ import annotations

import argparse
import math
import time

from codesign.fileio import strict_json
from codesign.bench.ppo import ppo_policy
from codesign.bench.ppo import train_ppo
from codesign.control.policy import SharedLegPolicy
from codesign.errors import UserError
from codesign.sim.scripted import passive
from codesign.sim.tasks import sample_episodes, task_names

EVAL_OVERRIDES = {
    "payload": {"payload_kg": (20.0, 20.0)},
    "terrain": {"terrain_max_height_m": 0.10},
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", nargs="?", default="dodecahedron", metavar="SPEC", help="morphology (default dodecahedron)")
    p.add_argument("--tasks", default="flat,leg_failure,payload,terrain,stabilization")
    p.add_argument("--sim-steps", type=int, default=None, help="training budget in physics steps (default: the study's)")
    p.add_argument("--episodes", type=int, default=64, help="held-out evaluation episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-warm-start", action="store_true")
    p.add_argument("--ppo", action="store_true", help="also train PPO (stable-baselines3) on the flat task")


def run(args: argparse.Namespace) -> int:
    from codesign.control.pipeline import task_config
    from codesign.control.training import TrainConfig, evaluate, rule_params, start_params, train
    from codesign.morphology import parse
    from codesign.sim.runner import EpisodeRunner

    morph = parse(args.spec)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    bad = [t for t in tasks if t not in task_names()]
    if bad:
        raise UserError(f"--tasks: unknown task {bad[0]!r}; expected some of {', '.join(task_names())}")
    runner = EpisodeRunner(morph)
    rows = []
    for name in tasks:
        cfg = task_config(name)
        tc = TrainConfig(seed=args.seed, warm_start=not args.no_warm_start)
        if args.sim_steps is not None:
            tc = tc.replace(sim_steps=args.sim_steps)
        result = train(morph, cfg, tc, runner=runner)
        eval_cfg = task_config(name, EVAL_OVERRIDES.get(name))
        start = start_params(SharedLegPolicy(tuple(tc.hidden)), tc)[0]
        for method, params in (("zero-shot", start), ("rule", rule_params())):
            ev = evaluate(morph, eval_cfg, params, episodes=args.episodes, seed=args.seed + 1000, runner=runner)
            rows.append({"task": name, "method": method, "init": "-", "generations": 0, "sim_steps": 0,
                         "core_seconds": 0.0, "train_seconds": 0.0, **ev.summary()})
            if not args.json:
                print(_line(rows[-1]), flush=True)
        ev = evaluate(morph, eval_cfg, result.params, episodes=args.episodes, seed=args.seed + 1000, runner=runner)
        row = {"task": name, "method": "cma-es", "init": result.init, "generations": result.generations,
               "sim_steps": result.sim_steps, "core_seconds": result.core_seconds,
               "train_seconds": result.seconds, **ev.summary()}
        if name == "stabilization":
            batch = sample_episodes(eval_cfg, morph.n_legs, args.seed + 1000, range(args.episodes), "eval")
            row["passive_stabilization_distance_m"] = runner.run(batch, passive).summary()["stabilization_distance_m"]
        rows.append(row)
        if not args.json:
            print(_line(row), flush=True)
    if args.ppo:

        t0 = time.perf_counter()
        cfg = task_config("flat")
        cma_s = next((r["train_seconds"] for r in rows if r["task"] == "flat" and r["method"] == "cma-es"), 90.0)
        params = train_ppo(runner, cfg, budget_s=cma_s, seed=args.seed)
        ev = evaluate_ppo(runner, cfg, params, args.episodes, args.seed + 1000)
        row = {"task": "flat", "method": "ppo (sb3)", "init": "random", "generations": 0, "sim_steps": 0,
               "core_seconds": math.nan,
               "train_seconds": time.perf_counter() - t0 - ev.pop("eval_seconds"), **ev}
        rows.append(row)
        if not args.json:
            print(_line(row), flush=True)
        cma = next((r for r in rows if r["task"] == "flat" and r["method"] == "cma-es"), None)
        if cma and not args.json:
            ratio = row["tracking_error_mps"] / cma["tracking_error_mps"]
            print(f"flat tracking error: CMA-ES {cma['tracking_error_mps']:.3f} m/s vs PPO {row['tracking_error_mps']:.3f} m/s"
                  f" -> PPO/CMA-ES = {ratio:.2f}x")
    if args.json:
        print(strict_json({"spec": args.spec, "sim_steps": args.sim_steps, "episodes": args.episodes, "rows": rows},
                         default=float))
    return 0


def evaluate_ppo(runner, task, model, episodes: int, seed: int) -> dict:

    t0 = time.perf_counter()
    batch = sample_episodes(task, runner.n, seed, range(episodes), "eval")
    res = runner.run(batch, ppo_policy(model))
    return {**res.summary(), "eval_seconds": time.perf_counter() - t0}


def _line(row: dict) -> str:
    extra = ""
    if "passive_stabilization_distance_m" in row:
        extra = (f"  stabilization {row['stabilization_distance_m']:.2f} m "
                 f"(passive {row['passive_stabilization_distance_m']:.2f} m)")
    return (f"{row['task']:14s} {row['method']:10s} init={row['init']:6s} gens={row['generations']:4d} "
            f"steps {row['sim_steps']:8d} core {row['core_seconds']:5.1f} s | tracking {row['tracking_error_mps']:.3f} m/s  "
            f"success {row['success_rate']:.3f} [{row['success_rate_lo']:.2f}, {row['success_rate_hi']:.2f}]  "
            f"RDE {row['relative_distance_error']:.3f}  COT {row['cot']:.3f}{extra}")
