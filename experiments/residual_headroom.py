"""Headroom of the policy class on one body: all parameters searched at 10x the study budget,
linear (60 parameters) against the linear prior plus a nonlinear branch (experiments/residual_prior.py),
both from the shipped prior, scored on 32 val episodes of seed 99.

Usage: python experiments/residual_headroom.py TRIAL [HIDDEN] [SIM_STEPS]
"""
import sys

import numpy as np

import codesign.control.training as training
from codesign.analysis.io import load, morphology_of
from codesign.control.policy import FeatureMap, SharedLegPolicy
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

sys.path.insert(0, "experiments")
from residual_prior import ResidualLegPolicy  # noqa: E402

t = int(sys.argv[1])
h = int(sys.argv[2]) if len(sys.argv) > 2 else 16
steps = int(sys.argv[3]) if len(sys.argv) > 3 else 5_736_000
trials, _ = load("results/redundancy-small-v2")
by = trials.set_index("trial")
m = morphology_of(by.loc[t].to_dict() | {"trial": t})
task = default_config("flat")
runner = EpisodeRunner(m, nthread=1)
batch = sample_episodes(task, m.n_legs, 99, range(32), "val")


def score(arch, p):
    fm = FeatureMap()
    s = runner.run(batch, lambda obs: arch.act(p, fm(obs)), reward=True).summary()
    return f"te {s['tracking_error_mps']:.3f} rde {s['relative_distance_error']:.3f} succ {s['success_rate']:.2f}"


lin = SharedLegPolicy(())
prior = training.start_params(lin, training.TrainConfig())[0]
print(t, m.n_legs, f"eta {by.loc[t].eta:.2f}", "prior", score(lin, prior), flush=True)
cfg = training.TrainConfig(sim_steps=steps, max_wall_s=None, population=16, adapt="full", nthread=1, seed=0)
res = training.train(m, task, cfg, init_params=prior, runner=runner)
print("linear full", res.generations, "gens", score(lin, res.params), f"{res.core_seconds:.0f} core-s", flush=True)
arch = ResidualLegPolicy(h)
original = training.SharedLegPolicy
training.SharedLegPolicy = lambda hidden=(): arch
try:
    res = training.train(m, task, cfg, init_params=arch.initial(np.random.default_rng(0)), runner=runner)
finally:
    training.SharedLegPolicy = original
print(f"residual h={h}", res.generations, "gens", score(arch, res.params), f"{res.core_seconds:.0f} core-s", flush=True)
