"""Choose the study-scale planner's settings on `val` episodes (never `eval`).

For each setting, the `planner` (nominal model, prior and rule candidates) drives each body of a
tuning panel from `results/redundancy-small-v2` on the first EPISODES `val` episodes of seed 99,
flat ground. Prints the mean tracking error per body, the prior's on the same episodes, and the
core-seconds per episode. One JSON line per (setting, body) goes to
experiments/output/planner_settings/LOG with the commit and command.

    python experiments/planner_settings.py LOG EPISODES 'SETTINGS_JSON' ['SETTINGS_JSON' ...]
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from codesign.analysis.io import load, morphology_of
from codesign.control.planner import Planner, PlannerConfig
from codesign.control.policy import SharedLegPolicy
from codesign.control.prior import load_prior
from codesign.control.training import evaluate, rule_params
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

PANEL = (123, 172, 218, 20, 382, 149)  # 12, 12, 20, 20, 32, 32 legs: failing and rolling bodies
SEED = 99


def main(log: str, episodes: int, settings: list[dict]) -> None:
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    out = Path("experiments/output/planner_settings") / log
    out.parent.mkdir(parents=True, exist_ok=True)
    trials, _ = load("results/redundancy-small-v2")
    arch = SharedLegPolicy(())
    policies = {"prior": (arch, load_prior(arch, "proprio"), "proprio"), "rule": (arch, rule_params(), "proprio")}
    task = default_config("flat")
    with out.open("a") as f:
        for kw in settings:
            cfg = PlannerConfig(**{"model": "nominal", "candidates": ("prior", "rule"), "nthread": 1, **kw})
            for trial in PANEL:
                morph = morphology_of(trials[trials.trial == trial].iloc[0])
                runner = EpisodeRunner(morph, backend="loop", nthread=1)
                batch = sample_episodes(task, morph.n_legs, SEED, range(episodes), "val")
                c0 = time.process_time()
                session = runner.start(batch, reward=True)
                planner = Planner(session, runner, cfg, policies)
                while not session.done:
                    session.step(planner.act())
                res = session.results()
                core = time.process_time() - c0
                prior = evaluate(morph, task, policies["prior"][1], episodes=episodes, seed=SEED, split="val",
                                 nthread=1).summary()
                row = {"settings": kw, "trial": trial, "n_legs": morph.n_legs,
                       "planner_tracking_error_mps": float(np.nanmean(res.tracking_error_mps)),
                       "prior_tracking_error_mps": float(prior["tracking_error_mps"]),
                       "core_seconds_per_episode": core / episodes, "plan_sim_steps": planner.sim_steps,
                       "picks": planner.picks, "commit": commit, "command": " ".join(sys.argv)}
                f.write(json.dumps(row) + "\n")
                f.flush()
                print(f"{json.dumps(kw)} trial {trial} ({morph.n_legs} legs): planner "
                      f"{row['planner_tracking_error_mps']:.3f}, prior {row['prior_tracking_error_mps']:.3f} m/s, "
                      f"{row['core_seconds_per_episode']:.1f} core-s per episode", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), [json.loads(a) for a in sys.argv[3:]])
