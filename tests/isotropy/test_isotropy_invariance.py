"""What eta must not depend on (orientation, units, leg order) and what it must."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from codesign.isotropy import dynamic_isotropy, isotropy
from codesign.morphology import Morphology, polyhedron, random_directions, thomson


def _random_morph(n: int, seed: int, spread: bool) -> Morphology:
    rng = np.random.default_rng(seed)
    f = rng.uniform(10.0, 400.0, n) if spread else np.full(n, 375.0)
    return Morphology(rng.standard_normal((n, 3)), f)


morphs = st.builds(_random_morph, st.integers(4, 24), st.integers(0, 2**32 - 1), st.booleans())


@given(morphs, st.integers(0, 2**32 - 1))
@settings(max_examples=60)
def test_rotation_invariance(m, rot_seed):
    r = Rotation.random(random_state=rot_seed).as_matrix()
    turned = m.rotated(r)
    a, b = isotropy(m, "exact"), isotropy(turned, "exact")
    assert math.isclose(a.eta, b.eta, rel_tol=1e-12, abs_tol=1e-14)
    assert math.isclose(a.a_min, b.a_min, rel_tol=1e-12) and math.isclose(a.a_max, b.a_max, rel_tol=1e-12)
    # The sampled value moves with the lattice, but only within its own sampling error.
    e = a.eta
    for s in (dynamic_isotropy(m), dynamic_isotropy(turned)):
        assert e - 1e-12 <= s <= e + 0.05


@pytest.mark.parametrize("name", ["octahedron", "cube", "icosahedron", "dodecahedron"])
def test_rotated_polyhedra_keep_their_closed_forms(name):
    base = dynamic_isotropy(polyhedron(name), "exact")
    for seed in range(5):
        turned = polyhedron(name).rotated(Rotation.random(random_state=seed).as_matrix())
        assert math.isclose(dynamic_isotropy(turned, "exact"), base, rel_tol=1e-12)
        # At K = 2048 the sampled eta of every orientation stays within its sampling error
        # (largest for the octahedron's few, wide facets).
        assert base - 1e-12 <= dynamic_isotropy(turned) <= base + 0.025


def test_rotated_dodecahedron_sampled_stays_at_091():
    for seed in range(10):
        turned = polyhedron("dodecahedron").rotated(Rotation.random(random_state=seed).as_matrix())
        assert round(dynamic_isotropy(turned), 2) == 0.91


@given(morphs, st.floats(1e-3, 1e4))
@settings(max_examples=60)
def test_uniform_force_scaling_invariance(m, c):
    scaled = m.with_force_limits(m.force_limits * c)
    for method in ("exact", "sampled"):
        a, b = isotropy(m, method), isotropy(scaled, method)
        assert math.isclose(a.eta, b.eta, rel_tol=1e-12, abs_tol=1e-14)
        assert math.isclose(b.a_max, c * a.a_max, rel_tol=1e-12)
    for kind in ("rotor", "cable"):
        assert math.isclose(dynamic_isotropy(m, "exact", kind=kind), dynamic_isotropy(scaled, "exact", kind=kind),
                            rel_tol=1e-12, abs_tol=1e-14)


@given(morphs, st.integers(0, 2**32 - 1))
@settings(max_examples=60)
def test_leg_permutation_invariance(m, perm_seed):
    p = np.random.default_rng(perm_seed).permutation(m.n_legs)
    shuffled = Morphology(m.directions[p], m.force_limits[p])
    for method in ("exact", "sampled"):
        assert math.isclose(dynamic_isotropy(m, method), dynamic_isotropy(shuffled, method), rel_tol=1e-12, abs_tol=1e-14)
    assert math.isclose(dynamic_isotropy(m, "exact", kind="rotor"), dynamic_isotropy(shuffled, "exact", kind="rotor"),
                        rel_tol=1e-12, abs_tol=1e-14)


def test_antipodal_swap_invariance_for_bilateral_only():
    # Flipping a leg's axis leaves a bilateral leg's segment unchanged, but not a rotor's.
    m = random_directions(10, 3)
    flipped = Morphology(m.directions * np.where(np.arange(10) % 3 == 0, -1.0, 1.0)[:, None])
    assert math.isclose(dynamic_isotropy(m, "exact"), dynamic_isotropy(flipped, "exact"), rel_tol=1e-12)
    assert not math.isclose(dynamic_isotropy(m, "exact", kind="rotor"), dynamic_isotropy(flipped, "exact", kind="rotor"),
                            rel_tol=1e-6)


def test_scaling_one_leg_changes_eta():
    # Octahedron with the +x leg doubled: axis half-widths 3f, 2f, 2f, so eta = 2 / sqrt(17).
    m = polyhedron("octahedron")
    f = m.force_limits.copy()
    f[0] *= 2.0
    changed = m.with_force_limits(f)
    assert math.isclose(dynamic_isotropy(changed, "exact"), 2 / math.sqrt(17), rel_tol=1e-12)
    assert dynamic_isotropy(changed, "sampled") != dynamic_isotropy(m, "sampled")
    for seed in range(5):
        r = random_directions(12, seed)
        g = r.force_limits.copy()
        g[seed] *= 3.0
        assert abs(dynamic_isotropy(r.with_force_limits(g), "exact") - dynamic_isotropy(r, "exact")) > 1e-6


def test_thomson_20_is_not_changed_by_its_seed_rotation():
    # Different seeds may land in differently oriented copies; eta is orientation-free.
    a, b = thomson(20, seed=0), thomson(20, seed=5)
    assert math.isclose(dynamic_isotropy(a, "exact"), dynamic_isotropy(b, "exact"), rel_tol=1e-7)
