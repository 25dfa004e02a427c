"""Dynamic isotropy: how evenly a robot can accelerate its centre of mass in every direction.

Pure numpy/scipy (cvxpy only for the Loewner-John ellipsoid, imported on use).
"""

from codesign.isotropy.actuation import KINDS, ActuationModel
from codesign.isotropy.ellipsoid import (
    Ellipsoid,
    acceleration_margin,
    analytic_ellipsoid,
    disturbance_bound,
    hull_vertices,
    loewner_john_ellipsoid,
    min_energy_torques,
    stability_margin,
)
from codesign.isotropy.metrics import (
    DEFAULT_DIRECTIONS,
    METHODS,
    IsotropyResult,
    a_max,
    direction_lattice,
    dynamic_isotropy,
    dynamic_isotropy_batch,
    isotropy,
)
from codesign.isotropy.report import SURROGATE_METRICS, surrogate_report
from codesign.isotropy.zonotope import sphere_directions

__all__ = [
    "DEFAULT_DIRECTIONS", "KINDS", "METHODS", "SURROGATE_METRICS", "ActuationModel", "Ellipsoid", "IsotropyResult",
    "a_max", "acceleration_margin", "analytic_ellipsoid", "direction_lattice", "disturbance_bound",
    "dynamic_isotropy", "dynamic_isotropy_batch", "hull_vertices", "isotropy", "loewner_john_ellipsoid",
    "min_energy_torques", "sphere_directions", "stability_margin", "surrogate_report",
]
