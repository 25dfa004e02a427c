"""Which cheaper planner settings keep its tracking: a paired selection on ``val`` episodes.

    python experiments/planner_cost_selection.py run --seed 99 --episodes 4 --spec thomson:32 \
        --candidate samples=12 --candidate replan_every=3 -o OUT.jsonl | tee LOG
    python experiments/planner_cost_selection.py report OUT.jsonl... | tee LOG

``run`` plays the ``planner`` with its defaults and with each candidate (a set of ``KEY=VALUE``
settings, comma-separated, over the defaults) on the same first ``--episodes`` ``val`` episodes of
``--seed`` for every spec and task, one session per body, task and setting, one thread, as
``codesign bench planner`` does; it appends one JSON line per (spec, task, setting) with every
episode's tracking error, the physics steps and the core-seconds, so runs split by spec can be
reported together.

``report`` pairs each candidate with the defaults episode by episode (the same scenario: body, task,
episode) and applies the rule below, fixed before any of these runs was read:

- a candidate is *kept* when the mean paired difference in tracking error (candidate minus
  defaults) has a 95% upper bound (bootstrap over episodes, resampled within each body and task)
  of at most ``MARGIN_MPS`` and no leg count's mean difference exceeds ``PER_LEGS_MARGIN_MPS``;
- the candidates kept are then combined and, with the kept candidate that saves the most physics
  steps, confirmed by the same rule on a fresh ``val`` seed; the combination is chosen if it passes
  there, else that single candidate if it passes, else none.

Physics steps and core-seconds are given as ratios to the defaults in the same run (core-seconds
on a shared machine are inflated alike for both; physics steps are exact).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict

import numpy as np

from provenance import announce

MARGIN_MPS = 0.04
PER_LEGS_MARGIN_MPS = 0.05
BOOTSTRAP = 10_000
DEFAULTS = "defaults"


def _parse_candidate(text: str) -> dict:
    from codesign.config import parse_assignments

    return parse_assignments([a for a in text.split(",") if a], "--candidate")


def _play(spec: str, task_name: str, settings: dict, episodes: int, seed: int) -> dict:
    from codesign.control.base import evaluate_agent
    from codesign.control.registry import make_controller
    from codesign.morphology import parse
    from codesign.sim.tasks import default_config

    morph, task = parse(spec), default_config(task_name)
    c0 = time.process_time()
    agent = make_controller("planner", settings).learn(morph, task, seed=seed).agent
    res = evaluate_agent(agent, morph, task, episodes=episodes, seed=seed, split="val", nthread=1)
    return {"n_legs": morph.n_legs, "core_s": time.process_time() - c0, "sim_steps": int(res.sim_steps),
            "tracking_error_mps": [float(e) for e in res.tracking_error_mps]}


def run(args: argparse.Namespace) -> int:
    announce()
    settings = [(DEFAULTS, {})] + [(c, _parse_candidate(c)) for c in args.candidate]
    for spec in args.spec:
        for task_name in args.task or ["flat", "leg_failure"]:
            for label, s in settings:
                r = _play(spec, task_name, s, args.episodes, args.seed)
                r.update(spec=spec, task=task_name, setting=label, seed=args.seed)
                with open(args.output, "a") as fh:
                    fh.write(json.dumps(r) + "\n")
                print(f"{spec} {task_name} {label}: {np.mean(r['tracking_error_mps']):.3f} m/s, "
                      f"{r['sim_steps']:,} physics steps, {r['core_s']:.0f} core-s", flush=True)
    return 0


def _upper_bound(diffs_by_cell: list[np.ndarray], rng: np.random.Generator) -> float:
    """95% upper bound of the mean paired difference, episodes resampled within each cell."""
    n = sum(len(d) for d in diffs_by_cell)
    means = np.zeros(BOOTSTRAP)
    for d in diffs_by_cell:
        idx = rng.integers(0, len(d), size=(BOOTSTRAP, len(d)))
        means += d[idx].sum(axis=1)
    return float(np.quantile(means / n, 0.95))


def report(args: argparse.Namespace) -> int:
    announce()
    rows = [json.loads(line) for path in args.files for line in open(path) if line.strip()]
    by = {(r["seed"], r["spec"], r["task"], r["setting"]): r for r in rows}
    rng = np.random.default_rng(0)
    for seed in sorted({r["seed"] for r in rows}):
        print(f"val seed {seed}: tracking error of the defaults, and each candidate's paired difference")
        cands = sorted({r["setting"] for r in rows if r["seed"] == seed} - {DEFAULTS})
        for cand in cands:
            cells, per_legs, steps, base_steps, core, base_core = [], defaultdict(list), 0, 0, 0.0, 0.0
            for (s, spec, task, label), r in sorted(by.items()):
                if s != seed or label != cand or (s, spec, task, DEFAULTS) not in by:
                    continue
                b = by[(s, spec, task, DEFAULTS)]
                d = np.asarray(r["tracking_error_mps"]) - np.asarray(b["tracking_error_mps"])
                cells.append(d)
                per_legs[r["n_legs"]].append(d)
                steps, base_steps = steps + r["sim_steps"], base_steps + b["sim_steps"]
                core, base_core = core + r["core_s"], base_core + b["core_s"]
                print(f"  {cand:<28} {spec:<11} {task:<12} defaults {np.mean(b['tracking_error_mps']):.3f}, "
                      f"candidate {np.mean(r['tracking_error_mps']):.3f}, paired {d.mean():+.3f} m/s; physics steps "
                      f"x{r['sim_steps'] / b['sim_steps']:.2f}, core-s x{r['core_s'] / b['core_s']:.2f}")
            if not cells:
                continue
            mean = float(np.concatenate(cells).mean())
            ub = _upper_bound(cells, rng)
            legs = {n: float(np.concatenate(v).mean()) for n, v in sorted(per_legs.items())}
            kept = ub <= MARGIN_MPS and all(v <= PER_LEGS_MARGIN_MPS for v in legs.values())
            legs_txt = ", ".join(f"{n} legs {v:+.3f}" for n, v in legs.items())
            print(f"  {cand}: mean paired {mean:+.3f} m/s, 95% upper bound {ub:+.3f} (margin {MARGIN_MPS}); "
                  f"{legs_txt} (margin {PER_LEGS_MARGIN_MPS}); physics steps x{steps / base_steps:.3f}, "
                  f"core-s x{core / base_core:.3f}, over {sum(len(c) for c in cells)} episodes: "
                  f"{'KEPT' if kept else 'not kept'}", flush=True)
    return 0


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--spec", action="append", required=True)
    r.add_argument("--task", action="append")
    r.add_argument("--episodes", type=int, default=4)
    r.add_argument("--seed", type=int, default=99)
    r.add_argument("--candidate", action="append", default=[])
    r.add_argument("-o", "--output", required=True)
    q = sub.add_parser("report")
    q.add_argument("files", nargs="+")
    args = p.parse_args(argv)
    return run(args) if args.cmd == "run" else report(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
