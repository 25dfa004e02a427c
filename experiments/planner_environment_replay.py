"""Does a planner row come back in another numerical environment? Replays rows from their seeds.

A re-scoring run in parts may resume on another CPU (``meta.json`` ``environments``). The planner is
deterministic given its seed, so a row replayed in the environment that computed it comes back bit
for bit (``tests/test_committed_results.py``); elsewhere rounding differs, and a closed loop of 10 s
may carry that difference anywhere from the last digit to another trajectory. For ``PER_LEGS``
bodies per leg count (drawn with ``SEED``) whose ``CONTROLLER`` rows on ``TASK`` were computed in
environment ``ENV_ID``, the row is replayed here from its training seed, settings, episodes and draw,
and its per-episode tracking errors are compared with the stored ones; the same is done, as the
baseline in the same run, for one body per leg count computed in this process's own environment.

Usage: python experiments/planner_environment_replay.py RESULTS_DIR CONTROLLER TASK ENV_ID [PER_LEGS] [SEED]
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import provenance

from codesign.control.pipeline import evaluate_morphology
from codesign.environment import process_environment
from codesign.results.reader import ALL, load, morphology_of, row_draw
from codesign.study.spec import load_spec


def replay(root: Path, spec, trials, row) -> tuple[np.ndarray, float]:
    """(per-episode tracking errors replayed, core-seconds)."""
    c0 = time.process_time()
    (out,) = evaluate_morphology(
        morphology_of(trials[trials.trial == row.trial].iloc[0]), [str(row.task)],
        controllers=[{"type": "planner", "name": str(row.controller),
                      "settings": json.loads(row.controller_settings)}],
        train_seed=int(row.train_seed), eval_episodes=int(row.episodes), eval_seed=int(row.eval_seed),
        eval_draw=row_draw(row), task_overrides={k: dict(v) for k, v in spec.task_overrides.items()},
        nthread=1)
    return np.asarray(out["record"]["per_episode"]["tracking_error_mps"]), time.process_time() - c0


def main(argv: list[str]) -> int:
    if len(argv) < 4:
        print(__doc__.strip().splitlines()[-1])
        return 2
    root, controller, task, env_id = Path(argv[0]), argv[1], argv[2], argv[3]
    per_legs = int(argv[4]) if len(argv) > 4 else 1
    seed = int(argv[5]) if len(argv) > 5 else 0
    provenance.announce()
    here, _ = process_environment()
    spec = load_spec(root / "spec.yaml")
    trials, evals = load(root, ALL)
    rows = evals[(evals.controller == controller) & (evals.task == task)]
    rng = np.random.default_rng(seed)
    picks = []
    for _, g in rows.groupby("n_legs"):
        other, own = g[g.environment == env_id], g[g.environment == here]
        picks += [("other", r) for r in other.iloc[np.sort(rng.choice(len(other), min(per_legs, len(other)),
                                                                       replace=False))].itertuples()]
        picks += [("own", r) for r in own.iloc[:1].itertuples()]
    print(f"{controller} on {task} in {root}: rows of environment {env_id} replayed in {here}, and rows of {here} "
          "as the baseline", flush=True)
    worst = {"other": 0.0, "own": 0.0}
    for kind, row in picks:
        again, core = replay(root, spec, trials, row)
        stored = np.asarray(json.loads(row.controller_record)["per_episode"]["tracking_error_mps"])
        diff = np.abs(again - stored)
        worst[kind] = max(worst[kind], float(diff.max()))
        print(f"{kind:<5} trial {row.trial:>4} ({row.n_legs} legs, environment {row.environment}): stored "
              f"{' '.join(f'{v:.6f}' for v in stored)}; replayed {' '.join(f'{v:.6f}' for v in again)}; largest "
              f"|difference| {diff.max():.2e} m/s, mean score {stored.mean():.4f} -> {again.mean():.4f}; "
              f"{'bit for bit' if np.array_equal(again, stored) else 'not bit for bit'}; {core:.0f} core-s",
              flush=True)
    print(f"largest |difference| per episode: rows of {env_id} {worst['other']:.2e} m/s, rows of this environment "
          f"{worst['own']:.2e} m/s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
