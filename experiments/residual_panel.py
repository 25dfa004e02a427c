"""Per-body training protocols at the study budget on the v2 failure panel, scored on 32 val
episodes of seed 99: the shipped default (gains+rule on the linear prior) against a full search of
the linear prior plus a nonlinear branch (experiments/residual_prior.py, v = 0 at the start).

Usage: python experiments/residual_panel.py TRIALS [HIDDEN]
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

h = int(sys.argv[2]) if len(sys.argv) > 2 else 16
trials, _ = load("results/redundancy-small-v2")
by = trials.set_index("trial")
task = default_config("flat")
lin = SharedLegPolicy(())
prior = training.start_params(lin, training.TrainConfig())[0]


def residual(m, runner, **kw):
    arch = ResidualLegPolicy(h)
    original = training.SharedLegPolicy
    training.SharedLegPolicy = lambda hidden=(): arch
    try:
        cfg = training.TrainConfig(adapt="full", nthread=1, **kw)
        res = training.train(m, task, cfg, init_params=arch.initial(np.random.default_rng(0)), runner=runner)
    finally:
        training.SharedLegPolicy = original
    return arch, res


for t in [int(x) for x in sys.argv[1].split(",")]:
    m = morphology_of(by.loc[t].to_dict() | {"trial": t})
    runner = EpisodeRunner(m, nthread=1)
    batch = sample_episodes(task, m.n_legs, 99, range(32), "val")

    def score(arch, p):
        fm = FeatureMap()
        s = runner.run(batch, lambda obs: arch.act(p, fm(obs)), reward=True).summary()
        return f"{s['tracking_error_mps']:.3f}/{s['relative_distance_error']:.3f}/{s['success_rate']:.2f}"

    out = [f"prior {score(lin, prior)}"]
    res = training.train(m, task, training.TrainConfig(nthread=1), runner=runner)
    out.append(f"gains+rule {score(lin, res.params)} ({res.sim_steps})")
    for pop in (16, 8):
        arch, res = residual(m, runner, population=pop)
        out.append(f"res{h}-p{pop} {score(arch, res.params)} ({res.sim_steps}, {res.core_seconds:.0f} cs)")
    print(t, m.n_legs, f"{by.loc[t].eta:.2f}", "  ".join(out), flush=True)
