"""Zero-shot val (32 episodes, seed 99) of the shipped prior (rolling estimate) against a prior
trained with leg odometry. Usage (after git apply): python experiments/velocity_odometry/compare_priors.py BODIES PRIOR.npz
"""
import sys, numpy as np
from codesign.analysis.io import load, morphology_of
from codesign.morphology.generators import parse
from codesign.control.policy import FeatureMap, SharedLegPolicy
from codesign.control.io import load_policy
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes
trials, ev = load("results/redundancy-small-v2"); by = trials.set_index("trial")
arch = SharedLegPolicy(())
old = load_policy("codesign/data/prior.npz").params; new = load_policy(sys.argv[2]).params
task = default_config(sys.argv[3] if len(sys.argv) > 3 else "flat")
for b in sys.argv[1].split(","):
    m = parse(b) if not b.isdigit() else morphology_of(by.loc[int(b)].to_dict() | {"trial": int(b)})
    r = EpisodeRunner(m, nthread=1)
    batch = sample_episodes(task, m.n_legs, 99, range(32), "val")
    out = []
    for name, p, vel in (("rolling", old, "rolling"), ("odometry", new, "odometry")):
        fm = FeatureMap(velocity=vel)
        s = r.run(batch, lambda obs: arch.act(p, fm(obs)), reward=True).summary()
        out.append(f"{name} {s['tracking_error_mps']:.3f} {s['relative_distance_error']:.3f} {s['success_rate']:.2f}")
    print(b, m.n_legs, "  ".join(out), flush=True)
