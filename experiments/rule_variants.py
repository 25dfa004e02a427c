"""Zero-shot val scores of the prior and of hand-written rule variants on the v2 failure panel.

Measured 2026-12-15 (tracking error m/s / relative distance error / success, 32 val episodes of
seed 99): the rule succeeds on more episodes than the prior on 6 of 9 bodies (0.09-0.69) but at
tracking errors of 0.82-1.17 m/s (it overshoots and wanders); scaling it (0.6x, 1.5x) changes little;
speed feedback on it (modulator "forward speed error") removes the overshoot and most of the
rolling with it (success 0.03-0.53). Prior + rule has a lower tracking error than the prior on 4
bodies (by 0.01-0.06 m/s), a higher one on 3 (by up to 0.10), ties on 2: the direction that
gains+rule searches, which per-body training can take or leave.
"""
import numpy as np
import provenance

from codesign.results.reader import load, morphology_of
from codesign.control.policy import N_HARMONICS, SharedLegPolicy
from codesign.control.training import TrainConfig, evaluate, start_params
from codesign.sim.runner import EpisodeRunner

provenance.announce()
R = "results/redundancy-small-v2"
trials, ev = load(R)
picks = [33, 31, 40, 15, 49, 47, 128, 139, 382]
arch = SharedLegPolicy(())
prior = start_params(arch, TrainConfig())[0]


def rule(g=1.0, fb=0.0):
    p = np.zeros(arch.n_params)
    p[1], p[5] = -2.0 * g, 3.0 * g
    # modulator 2 = forward speed error (v - v*)/0.8: negative when slow -> push more
    p[2 * N_HARMONICS + 1], p[2 * N_HARMONICS + 5] = 2.0 * fb, -3.0 * fb
    return p


cands = {"prior": prior, "rule": rule(), "rule_g0.6": rule(0.6), "rule_g1.5": rule(1.5),
         "rule_fb1": rule(1, 1), "rule_fb2": rule(1, 2), "rule_g0.6_fb2": rule(0.6, 2), "prior+rule": prior + rule()}
by = trials.set_index("trial")
for t in picks:
    row = by.loc[t]
    m = morphology_of(row.to_dict() | {"trial": t})
    r = EpisodeRunner(m)
    out = []
    for name, p in cands.items():
        s = evaluate(m, "flat", p, episodes=32, seed=99, runner=r, split="val").summary()
        out.append(f"{name}:{s['tracking_error_mps']:.2f}/{s['relative_distance_error']:.2f}/{s['success_rate']:.2f}")
    print(t, int(row.n_legs), f"{row.eta:.2f}", "  ".join(out), flush=True)
