"""How a planner session's memory grows with the episodes it plays at once.

    python experiments/planner_memory.py SPEC TASK EPISODES... | tee LOG

For each count in ``EPISODES`` a fresh process learns the ``planner`` (its defaults) on ``TASK`` and
plays that many ``val`` episodes of seed 99 in one session, as :func:`codesign.control.base.evaluate_agent`
does for a study's body or a robot evaluation's level (stepped here as evaluate_agent steps it, to read
what the planner holds before the session's end releases it). Each line gives the process's peak
resident memory, its growth over the session (peak minus the peak before it), the ``MjData`` the
planner holds for its policy candidates at the session's end (``Planner.shadow``) and the
core-seconds. A fresh process per count, because a peak never comes down.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

from provenance import announce


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def _one(spec: str, task_name: str, episodes: int) -> dict:
    from codesign.control.registry import make_controller
    from codesign.morphology import parse
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import default_config, sample_episodes

    morph, task = parse(spec), default_config(task_name)
    agent = make_controller("planner", {}).learn(morph, task, seed=99).agent
    before = _peak_mib()
    c0 = time.process_time()
    # The session evaluate_agent runs, stepped here to read what the planner holds before its end.
    runner = EpisodeRunner(morph, nthread=1, backend=agent.backend)
    session = runner.start(sample_episodes(task, morph.n_legs, 99, range(episodes), "val"), reward=True)
    view = session.view(agent.true_state)
    agent.begin(view, runner)
    while not session.done:
        session.step(agent.act(view))
    res = session.results()
    # (model, [MjData]) per entry since 7cdeb0f, [MjData] before it
    held = sum(len(v[1]) if isinstance(v, tuple) else len(v) for v in agent.planner.shadow.values())
    agent.end()
    return {"episodes": episodes, "peak_mib": _peak_mib(), "growth_mib": _peak_mib() - before, "mjdata_held": held,
            "core_s": time.process_time() - c0, "sim_steps": int(res.sim_steps + agent.sim_steps),
            "tracking_error_mps": float(res.tracking_error_mps.mean())}


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec")
    p.add_argument("task")
    p.add_argument("episodes", type=int, nargs="+")
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)  # the child process
    args = p.parse_args(argv)
    if args.one:
        print(json.dumps(_one(args.spec, args.task, args.episodes[0])))
        return 0
    announce()
    for n in args.episodes:
        out = subprocess.run([sys.executable, __file__, args.spec, args.task, str(n), "--one"], capture_output=True,
                             text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{args.spec} {args.task}, {n} episodes in one session: peak {r['peak_mib']:.0f} MiB, grown "
              f"{r['growth_mib']:.0f} MiB over the session ({r['growth_mib'] / n:.1f} per episode), "
              f"{r['mjdata_held']} MjData held at the end, {r['core_s']:.0f} core-s, {r['sim_steps']:,} physics "
              f"steps, {r['tracking_error_mps']:.3f} m/s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
