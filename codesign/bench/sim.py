"""``codesign bench sim SPEC``: batched evaluator against a raw single-thread ``mj_step`` loop.

Both run the same episodes, best of ``--repeat`` timings each: the evaluator runs the scripted rolling controller
(:func:`codesign.sim.scripted.roll_toward_command`) closed loop on all cores, with
observations, filtering and metrics; the baseline replays the evaluator's recorded controls
open loop through one ``MjData`` per episode with ``mj_step`` in a Python loop (one thread,
nothing else), so both integrate the same trajectories with the same contacts.
"""

from __future__ import annotations

import argparse
import time

from codesign.fileio import strict_json
from codesign.errors import UserError
from codesign.sim.scripted import roll_toward_command
from codesign.sim.tasks import default_config, sample_episodes
import os


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC", help="morphology spec or file")
    p.add_argument("--episodes", type=int, default=64)
    p.add_argument("--task", default="flat")
    p.add_argument("--threads", type=int, default=None, help="evaluator threads (default: all CPUs)")
    p.add_argument("--raw-episodes", type=int, default=None, help="episodes replayed for the raw baseline (default: all)")
    p.add_argument("--repeat", type=int, default=3, help="timed repetitions of each, best kept (default 3)")
    p.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:

    import mujoco

    from codesign.morphology import parse
    from codesign.sim.runner import EpisodeRunner

    raw_episodes = args.episodes if args.raw_episodes is None else args.raw_episodes
    if args.episodes < 1 or raw_episodes < 1 or args.repeat < 1:
        raise UserError("--episodes, --raw-episodes and --repeat must be >= 1")
    morph = parse(args.spec)
    task = default_config(args.task)
    runner = EpisodeRunner(morph, nthread=args.threads)
    episodes = sample_episodes(task, morph.n_legs, args.seed, range(args.episodes), "eval")
    wall = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = runner.run(episodes, roll_toward_command, record=True)
        dt = time.perf_counter() - t0
        wall = dt if wall is None else min(wall, dt)
    rate = res.sim_steps / wall

    n_raw = min(raw_episodes, args.episodes)
    sub = runner.config.substeps
    models = runner.episode_models(episodes.subset(range(n_raw)))
    ctrl = res.trajectories["ctrl"]
    raw_wall = None
    for _ in range(args.repeat):
        datas = []
        for e, m in enumerate(models):
            d = mujoco.MjData(m)
            d.qpos[:] = res.trajectories["qpos"][e, 0]
            d.qvel[:] = res.trajectories["qvel0"][e]
            mujoco.mj_forward(m, d)
            datas.append(d)
        steps = 0
        t0 = time.perf_counter()
        for e, (m, d) in enumerate(zip(models, datas)):
            for k in range(res.steps):
                d.ctrl[:] = ctrl[e, k]
                for _ in range(sub):
                    mujoco.mj_step(m, d)
                steps += sub
        dt = time.perf_counter() - t0
        raw_wall = dt if raw_wall is None else min(raw_wall, dt)
    raw_rate = steps / raw_wall
    s = res.summary()
    result = {
        "spec": args.spec, "task": args.task, "episodes": args.episodes, "threads": runner.nthread,
        "cpus": os.cpu_count(), "steps_per_s": rate, "wall_s": wall, "sim_steps": res.sim_steps,
        "raw_steps_per_s": raw_rate, "raw_episodes": n_raw, "speedup": rate / raw_rate,
        "repeat": args.repeat, "controller": "scripted roll_toward_command", "success_rate": s["success_rate"],
        "diverged_episodes": s["diverged_episodes"],
    }
    if args.json:
        print(strict_json(result))
        return 0
    print(f"sim bench: {morph.name}, task {args.task}, {args.episodes} episodes x {res.steps} control steps")
    print(f"  evaluator ({runner.nthread} threads, closed loop)  {rate:10.0f} steps/s   wall {wall:.2f} s (best of {args.repeat})")
    print(f"  raw mj_step loop (1 thread, replay)   {raw_rate:10.0f} steps/s   ({n_raw} episodes)")
    print(f"  ratio {rate / raw_rate:.2f}x")
    return 0
