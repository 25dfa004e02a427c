"""Per-body training with another fitness and validation score (default protocol otherwise, each body's
study training seed), scored on 32 val episodes of seed 99, flat: tracking error / distance error / success.

Usage: python experiments/tracking_fitness.py BODY[,BODY...] FITNESS[,FITNESS...]
Measured 2026-12-17 (`python experiments/tracking_fitness.py 31,49,218,382,40 tracking_error`): gains
over zero shot of 0.001, 0.011, 0.000, 0.022 and 0.054 m/s (median 0.011); `... dodecahedron
tracking_error,relative_distance_error`: 0.248 -> 0.239 and 0.248.
"""
import sys

import provenance

from codesign.results.reader import load, morphology_of
from codesign.control.policy import SharedLegPolicy
from codesign.control.training import TrainConfig, evaluate, start_params, train
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner

provenance.announce()
trials, ev = load("results/redundancy-small-v2")
by = trials.set_index("trial")
seeds = {int(r.trial): int(r.train_seed) for r in ev[ev["task"] == "flat"].itertuples()}
prior = start_params(SharedLegPolicy(()), TrainConfig())[0]


def scores(m, runner, params) -> str:
    s = evaluate(m, "flat", params, episodes=32, seed=99, runner=runner, split="val").summary()
    return f"{s['tracking_error_mps']:.3f}/{s['relative_distance_error']:.3f}/{s['success_rate']:.2f}"


for name in sys.argv[1].split(","):
    if name.isdigit():
        t = int(name)
        m, seed = morphology_of(by.loc[t].to_dict() | {"trial": t}), seeds[t]
    else:
        m, seed = parse(name), 0
    runner = EpisodeRunner(m, nthread=1)
    out = [name, "zero", scores(m, runner, prior)]
    for fit in sys.argv[2].split(","):
        res = train(m, "flat", TrainConfig(seed=seed, nthread=1, fitness=fit, val_metric=fit), runner=runner)
        out += [fit, scores(m, runner, res.params), f"chosen {res.chosen_generation}"]
    print(*out, flush=True)
