"""How much of the gap between `planner` and `planner-full` is knowing the episode's physics?

One body of `results/redundancy-small-v2` (default trial 123), flat ground, the first 4 `val`
episodes of seed 99, the planner's default budget. Variants of what it plans on: the nominal
model; nominal with friction 0.45 (the middle of the randomisation range) or with the episode's
own friction; an ensemble of 3 models; online model selection among 17; the episode's own model
(one annealing round, as the planner's default was then).
Prints one line per variant (mean tracking error, per episode, core-seconds).

    python experiments/planner_model_knowledge.py [TRIAL] [VARIANT ...] | tee experiments/output/planner_model_knowledge.log
"""

from __future__ import annotations

import copy
import sys
import time

import numpy as np

from provenance import announce

from codesign.results.reader import load, morphology_of
from codesign.control.controllers import PlannerSettings
from codesign.control.planner import Planner
from codesign.control.policy import SharedLegPolicy
from codesign.control.prior import load_prior
from codesign.control.training import rule_params
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

VARIANTS = {
    "nominal": {},
    "friction-0.45": {},
    "episode-friction": {},
    "ensemble-3": {"ensemble": 3, "samples": 8},
    "identify-16": {"identify": 16},
    "episode-model": {"model": "episode"},
}


def run(trial: int, variant: str) -> None:
    trials, _ = load("results/redundancy-small-v2")
    morph = morphology_of(trials[trials.trial == trial].iloc[0])
    task = default_config("flat")
    arch = SharedLegPolicy(())
    policies = {"prior": (arch, load_prior(arch, "proprio"), "proprio"), "rule": (arch, rule_params(), "proprio")}
    # One annealing round and no estimation, the defaults when this was run
    # (experiments/output/planner_model_knowledge.log).
    settings = PlannerSettings(**{"rounds": 1, "estimate": (), **VARIANTS[variant]})
    runner = EpisodeRunner(morph, backend="loop", nthread=1)
    batch = sample_episodes(task, morph.n_legs, 99, range(4), "val")
    c0 = time.process_time()
    session = runner.start(batch, reward=True)
    planner = Planner(session, runner, settings, policies, seed=0, nthread=1)
    if variant in ("friction-0.45", "episode-friction"):
        # The planning models are the planner's own copies to change: only friction differs.
        for e in range(session.size):
            m = copy.copy(planner.models[e])
            m.geom_friction[:, 0] = 0.45 if variant == "friction-0.45" else batch.friction[e]
            planner.models[e], planner.ensembles[e] = m, [m]
    while not session.done:
        session.step(planner.act())
    res = session.results()
    print(f"trial {trial} {variant}: mean {np.nanmean(res.tracking_error_mps):.3f} m/s, per episode "
          f"{np.round(res.tracking_error_mps, 3).tolist()}, {time.process_time() - c0:.0f} core-s, "
          f"plans from {planner.picks}", flush=True)


def main(argv: list[str]) -> None:
    announce()
    trial = int(argv[0]) if argv else 123
    for variant in argv[1:] or list(VARIANTS):
        run(trial, variant)


if __name__ == "__main__":
    main(sys.argv[1:])
