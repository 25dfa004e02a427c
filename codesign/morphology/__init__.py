"""Morphologies: unit leg directions with force limits, their generators and file formats."""

from codesign.morphology.core import DEFAULT_FORCE_LIMIT_N, MIN_LEGS, Morphology
from codesign.morphology.generators import (
    ACCEPTED_SPECS,
    band,
    KNOWN_THOMSON_MINIMA,
    POLYHEDRA,
    fibonacci,
    parse,
    perturbed,
    polyhedron,
    random_directions,
    rotate_tangent,
    squashed,
    thomson,
    thomson_energy,
)
from codesign.morphology.io import load, save
from codesign.morphology.mass import ARGUS, ArgusMassModel

__all__ = [
    "ACCEPTED_SPECS", "ARGUS", "band", "ArgusMassModel", "DEFAULT_FORCE_LIMIT_N", "KNOWN_THOMSON_MINIMA",
    "MIN_LEGS", "Morphology", "POLYHEDRA", "fibonacci", "load", "parse", "perturbed", "polyhedron",
    "random_directions", "rotate_tangent", "save", "squashed", "thomson", "thomson_energy",
]
