"""Controls for the branch on the v2 failure panel, 32 val episodes of seed 99: the full search of the
linear prior alone (population 16; is the gain the branch's or the wider search's?) and the branch
with another training seed (how much does one run vary?). Uses the package's branch (training.branch);
the first comparison, residual_panel.py, ran the branch before it was in the package and was
removed (see experiments/README.md).

Usage: python experiments/residual_panel_control.py TRIALS
"""
import sys

import provenance

from codesign.results.reader import load, morphology_of
from codesign.control.training import TrainConfig, evaluate, train
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config

provenance.announce()
trials, _ = load("results/redundancy-small-v2")
by = trials.set_index("trial")
task = default_config("flat")
variants = {"linear-full-p16": dict(adapt="full", population=16),
            "res16-p16-seed1": dict(adapt="full", population=16, branch=16, seed=1),
            "res16-p16-seed0": dict(adapt="full", population=16, branch=16, seed=0)}
for t in [int(x) for x in sys.argv[1].split(",")]:
    m = morphology_of(by.loc[t].to_dict() | {"trial": t})
    runner = EpisodeRunner(m, nthread=1)
    out = []
    for name, kw in variants.items():
        cfg = TrainConfig(nthread=1, **kw)
        res = train(m, task, cfg, runner=runner)
        s = evaluate(m, task, res.params, episodes=32, seed=99, split="val", runner=runner, branch=cfg.branch).summary()
        out.append(f"{name} {s['tracking_error_mps']:.3f}/{s['relative_distance_error']:.3f}/{s['success_rate']:.2f}")
    print(t, m.n_legs, f"{by.loc[t].eta:.2f}", "  ".join(out), flush=True)
