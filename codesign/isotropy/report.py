"""Everything the surrogate knows about one morphology, as a flat JSON-ready dict."""

from __future__ import annotations

import math
from typing import Any

from codesign.isotropy.ellipsoid import analytic_ellipsoid, loewner_john_ellipsoid
from codesign.isotropy.metrics import DEFAULT_DIRECTIONS, isotropy
from codesign.morphology import ARGUS, Morphology, thomson_energy

__all__ = ["surrogate_report", "SURROGATE_METRICS"]

#: Scalar metrics of :func:`surrogate_report` that a study stores per trial.
SURROGATE_METRICS = (
    "eta", "eta_exact", "a_min", "a_max", "a_min_exact", "a_max_exact", "eta_ellipsoid", "eta_mvee",
    "thomson_energy", "min_leg_angle_deg", "disturbance_bound_n",
)


def surrogate_report(morphology: Morphology, n_directions: int = DEFAULT_DIRECTIONS, mvee: bool = True,
                     kind: str = "bilateral") -> dict[str, Any]:
    """Isotropy metrics of ``morphology``.

    Accelerations are per unit mass (N/kg, i.e. the forces in newtons); ``*_mps2`` keys give
    them for the Argus mass model at this leg count. ``a_min``/``a_max`` are the sampled
    extremes behind ``eta``; ``*_exact`` are over the whole sphere.
    """
    sampled = isotropy(morphology, "sampled", n_directions, kind)
    exact = isotropy(morphology, "exact", kind=kind)
    ell = analytic_ellipsoid(morphology, kind)
    out: dict[str, Any] = {
        "name": morphology.name,
        "spec": morphology.spec,
        "n_legs": morphology.n_legs,
        "n_directions": n_directions,
        "eta": sampled.eta,
        "eta_exact": exact.eta,
        "a_min": sampled.a_min,
        "a_max": sampled.a_max,
        "a_min_exact": exact.a_min,
        "a_max_exact": exact.a_max,
        "u_min_exact": exact.u_min.tolist(),
        "u_max_exact": exact.u_max.tolist(),
        "eta_ellipsoid": ell.eta,
        "ellipsoid_eigenvalues": ell.eigenvalues.tolist(),
        "thomson_energy": thomson_energy(morphology.directions),
        "min_leg_angle_deg": math.degrees(morphology.min_leg_angle_rad()),
        "disturbance_bound_n": exact.a_min,
        "robot_mass_kg": ARGUS.total_kg(morphology.n_legs),
    }
    mass = out["robot_mass_kg"]
    out["a_min_exact_mps2"] = exact.a_min / mass
    out["a_max_exact_mps2"] = exact.a_max / mass
    if mvee:
        lj = loewner_john_ellipsoid(morphology, kind)
        out["eta_mvee"] = lj.eta
        out["mvee_eigenvalues"] = lj.eigenvalues.tolist()
    return out
