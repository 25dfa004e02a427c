"""Write the actuation directions of the symmetric 6-bar, 24-cable tensegrity as a morphology file.

Three pairs of parallel rods, one pair per axis, offset by +-b along the next axis; each node
is tied by cables to its four nearest nodes on rods of the other two axes. Rods (bilateral)
and cables (unilateral, optimally grounded) both contribute |c_i| f (Supplementary Methods),
so the isotropy of the 30 actuation directions with equal limits follows from
``codesign isotropy examples/tensegrity6.json``.

Usage: python examples/tensegrity6.py [B_OVER_A] (default 0.5; 1/phi = 0.618 gives icosahedral nodes)
"""

import sys
from pathlib import Path

import numpy as np

from codesign.morphology import Morphology, save


def tensegrity6(b_over_a: float = 0.5) -> Morphology:
    a, b = 1.0, float(b_over_a)
    nodes, axis_of, rods = [], [], []
    for axis in range(3):
        offset = (axis + 2) % 3
        for sign in (1.0, -1.0):
            p, q = np.zeros(3), np.zeros(3)
            p[axis], q[axis] = a, -a
            p[offset] = q[offset] = sign * b
            rods.append((len(nodes), len(nodes) + 1))
            nodes += [p, q]
            axis_of += [axis, axis]
    nodes = np.array(nodes)
    dist = np.linalg.norm(nodes[:, None] - nodes[None], axis=-1)
    cables = set()
    for i in range(len(nodes)):
        others = [j for j in range(len(nodes)) if axis_of[j] != axis_of[i]]
        cables |= {(min(i, j), max(i, j)) for j in sorted(others, key=lambda j: dist[i, j])[:4]}
    pairs = rods + sorted(cables)
    directions = np.array([nodes[j] - nodes[i] for i, j in pairs])
    return Morphology(directions, name=f"tensegrity6-b{b:g}", generator="tensegrity6",
                      params={"b_over_a": b, "rods": len(rods), "cables": len(cables)})


if __name__ == "__main__":
    ratio = float(sys.argv[1]) if len(sys.argv) > 1 else 0.5
    out = Path(__file__).with_name("tensegrity6.json" if ratio == 0.5 else f"tensegrity6-b{ratio:g}.json")
    save(tensegrity6(ratio), out)
    print(f"wrote {out}")
