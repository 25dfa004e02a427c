"""Which leg-failure scenarios a study's bodies play under each evaluation draw (no simulation).

For every body of a results folder that has rows of ``--controller`` (default planner, whose 4
episodes per body are the issue), the first ``--episodes`` leg-failure episodes of the study's eval
seed are drawn twice: from the stream every body shares (``evaluation.draw: shared``, how the
committed studies were scored) and from each body's own (``per_body``). The table gives, per leg
count, the legs disabled over those episodes and how many distinct failure scenarios the bodies
play between them.

Usage: python experiments/per_body_scenarios.py [RESULTS_DIR] [--episodes N] [--controller NAME]
  (default results/redundancy-small-v2, 4 episodes, planner)
"""
from __future__ import annotations

import argparse

import numpy as np
import provenance

from codesign.control.pipeline import task_config
from codesign.results.reader import ALL, load, morphology_of
from codesign.sim.tasks import body_stream, sample_episodes
from codesign.study.spec import load_spec


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("results", nargs="?", default="results/redundancy-small-v2")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--controller", default="planner")
    args = p.parse_args()
    provenance.announce()
    spec = load_spec(f"{args.results}/spec.yaml")
    trials, evals = load(args.results, ALL)
    task = task_config("leg_failure", spec.task_overrides.get("leg_failure"))
    rows = evals[(evals.controller == args.controller) & (evals.task == "leg_failure")]
    seed = int(rows.eval_seed.iloc[0])
    print(f"{args.results}, {args.controller} rows, leg failure (p = {task.leg_failure_prob:g} per leg), "
          f"episodes 0-{args.episodes - 1} of eval seed {seed}")
    print("legs | bodies | shared: legs off (every body) | shared: scenarios | per_body: legs off per body, "
          "median [min, max] | per_body: distinct scenarios | expected legs off")
    for n, group in rows.groupby("n_legs"):
        shared = sample_episodes(task, int(n), seed, range(args.episodes))
        counts, scenarios = [], set()
        for trial in group.trial.unique():
            morph = morphology_of(trials[trials.trial == trial].iloc[0])
            own = sample_episodes(task, int(n), seed, range(args.episodes), body=body_stream(morph))
            counts.append(int(own.disabled.sum()))
            scenarios.update(tuple(np.flatnonzero(d)) for d in own.disabled)
        distinct = len(scenarios)
        print(f"{n} | {group.trial.nunique()} | {int(shared.disabled.sum())} | {len({tuple(np.flatnonzero(d)) for d in shared.disabled})} "
              f"| {np.median(counts):g} [{min(counts)}, {max(counts)}] | {distinct} of {args.episodes * group.trial.nunique()} "
              f"| {task.leg_failure_prob * n * args.episodes:g}")


if __name__ == "__main__":
    main()
