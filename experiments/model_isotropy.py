"""Checks behind REPRODUCTION.md, "Dynamic isotropy of MuJoCo models".

Run (from the repository root, about 5 s here):

    python experiments/model_isotropy.py [MODEL[@KEYFRAME] ...]

1. Round trip: each Platonic and three random Argus layouts exported as MJCF (`codesign model`'s
   writer, and MuJoCo's own six-digit writer for comparison) against the analytic model: largest
   relative error of A and of eta (sampled, exact).
2. The forward-dynamics reference (`codesign.sim.model_isotropy.forward_dynamics_columns`) on
   every shipped and example model plus the MODELs given, at the start configuration and five
   random ones: largest relative column error.
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from codesign.bench.isotropy import random_configurations
from codesign.isotropy import ActuationModel, isotropy
from codesign.morphology import ARGUS, parse
from codesign.sim.model_isotropy import SHIPPED_MODELS, ModelIsotropy, forward_dynamics_columns
from codesign.sim.robot import build_spec, to_xml

SPECS = ("tetrahedron", "octahedron", "cube", "icosahedron", "dodecahedron", "random:7:1", "random:12:7", "random:20:3")
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "models"


def round_trip(folder: Path) -> None:
    print("round trip: exported Argus MJCF against the analytic model (max over A entries, |d eta|)")
    print(f"  {'spec':14s} {'writer':9s} {'A rel':>9s} {'eta':>9s} {'eta exact':>9s}")
    for spec in SPECS:
        morph = parse(spec)
        analytic = ActuationModel.from_morphology(morph, mass_kg=ARGUS.total_kg(morph.n_legs))
        raw = build_spec(morph)
        raw.compile()
        for writer, text in (("codesign", to_xml(morph)), ("mujoco", raw.to_xml())):
            path = folder / f"{spec.replace(':', '_')}_{writer}.xml"
            path.write_text(text)
            mi = ModelIsotropy(path)
            r = mi.report(mi.configuration())
            a_rel = np.abs(r.actuation.A - analytic.A).max() / np.abs(analytic.A).max()
            d_eta = abs(r.eta - isotropy(analytic, "sampled").eta)
            d_exact = abs(r.eta_exact - isotropy(analytic, "exact").eta)
            print(f"  {spec:14s} {writer:9s} {a_rel:9.1e} {d_eta:9.1e} {d_exact:9.1e}")


def forward_dynamics(sources) -> None:
    print("forward-dynamics reference: max relative column error over the start and 5 random configurations")
    for text in sources:
        source, _, key = str(text).partition("@")
        mi = ModelIsotropy(source)
        worst = 0.0
        for q in [mi.configuration(key or None), *random_configurations(mi, 5, 5, key or None)]:
            a = mi.actuation(q).A
            ref = forward_dynamics_columns(mi.model, q)
            norms = np.linalg.norm(ref, axis=0)
            live = norms > 1e-10 * norms.max()
            worst = max(worst, float((np.linalg.norm(a - ref, axis=0)[live] / norms[live]).max()))
        print(f"  {Path(source).name if Path(source).suffix else source:28s} {mi.model.nu:3d} actuators  {worst:.1e}")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        round_trip(Path(tmp))
    shipped = [name for name, (pkg, _) in SHIPPED_MODELS.items() if __import__("importlib").util.find_spec(pkg)]
    forward_dynamics(shipped + [f"{p}@hover" for p in sorted(EXAMPLES.glob("*.xml"))] + sys.argv[1:])
