"""A linear prior on degree-3 leg-axis harmonics (16 per leg instead of 9, 112 parameters instead of 60).

Run (from the repository root, 607 core-s here):

    python experiments/degree3_prior.py train-prior --bodies 48 --val-bodies 6 --thomson 6-40:2 \
        --generations 100 --layouts-per-generation 4 --seed 0 --sigma0 0.3 --train population=12 \
        --train val_every=5 -o /tmp/prior_deg3.npz

It patches the policy's harmonics before the command runs, so the saved prior only loads in a
process patched the same way. Measured 2026-12-15: held-out val distance error 1.113 -> 0.533
(generation 94 of 100), against 0.519 for the shipped linear prior (generation 69 of 150, the README
command). Zero shot on the nine-body val panel of results/redundancy-small-v2 (32 val episodes,
seed 99), tracking error against the shipped prior: worse on 7 bodies, equal on 1, better on 1
(trial 128: 0.73 -> 0.66). More harmonics do not help this class.
"""

import sys
import numpy as np
import codesign.control.policy as P

def harmonics3(a1, a2, a3):
    base = [np.ones_like(a1), a1, a2, a3, a1 * a2, a1 * a3, a2 * a3, a1 * a1 - a2 * a2, 3.0 * a3 * a3 - 1.0]
    x, y, z = a1, a2, a3
    return base + [y * (3 * x * x - y * y), x * y * z, y * (5 * z * z - 1), z * (5 * z * z - 3), x * (5 * z * z - 1),
                   z * (x * x - y * y), x * (x * x - 3 * y * y)]

P._harmonics = harmonics3
P.N_HARMONICS = 16
if __name__ == "__main__":
    from codesign.cli.main import main
    sys.exit(main(sys.argv[1:]))
