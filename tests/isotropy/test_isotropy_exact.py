"""The exact method: closed forms, a brute-force convex-hull reference, degenerate leg sets and
dense sampling with local refinement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from isotropy_reference import attainable_points, brute_extrema, dense_refined_extrema, merge_error_bound, unit
from scipy import spatial

from codesign.isotropy import a_max, dynamic_isotropy, hull_vertices, isotropy
from codesign.isotropy.zonotope import PARALLEL_COS
from codesign.morphology import Morphology, polyhedron, random_directions, thomson

F = 375.0
PHI = (1.0 + math.sqrt(5.0)) / 2.0


def _closed_forms():
    """eta of the Platonic layouts, derived from the support function at symmetric directions.

    With antipodal legs merged, h(u) = 2 f sum_axes |u . a_k|:
    - octahedron, 3 axes e_k: min 2f at an axis, max 2f sqrt(3) at a body diagonal;
    - cube (and tetrahedron: the same 4 axes), a_k = (+-1, +-1, 1)/sqrt(3): min 8f/sqrt(6) at a
      face diagonal, max 8f/sqrt(3) at an axis;
    - icosahedron, 6 axes (0, +-1, phi)/c cyclic, c = sqrt(1 + phi^2): max 2f (1 + sqrt 5) = 4 f phi
      at a vertex (|cos| = 1/sqrt 5 to the 5 others), min 2f (2 phi + 2)/c = 4 f phi^2 / c at an edge
      midpoint, so eta = phi / c = sqrt((5 + sqrt 5) / 10);
    - dodecahedron: eta = sqrt(5/6), max 2 (3 + sqrt 5) f.
    """
    c = math.sqrt(1.0 + PHI**2)
    return {
        "tetrahedron": (1 / math.sqrt(2), 4 * F / math.sqrt(6), 4 * F / math.sqrt(3)),
        "octahedron": (1 / math.sqrt(3), 2 * F, 2 * F * math.sqrt(3)),
        "cube": (1 / math.sqrt(2), 8 * F / math.sqrt(6), 8 * F / math.sqrt(3)),
        "icosahedron": (PHI / c, 4 * F * PHI**2 / c, 4 * F * PHI),
        "dodecahedron": (math.sqrt(5 / 6), math.sqrt(5 / 6) * 2 * (3 + math.sqrt(5)) * F, 2 * (3 + math.sqrt(5)) * F),
    }


CLOSED = _closed_forms()


def test_closed_form_constants():
    assert math.isclose(CLOSED["icosahedron"][0], math.sqrt((5 + math.sqrt(5)) / 10), rel_tol=1e-15)
    assert math.isclose(CLOSED["icosahedron"][0], 0.8506508083520399, rel_tol=1e-15)
    assert math.isclose(CLOSED["dodecahedron"][0], 0.9128709291752769, rel_tol=1e-15)


@pytest.mark.parametrize("name", list(CLOSED))
def test_exact_closed_forms(name):
    eta, lo, hi = CLOSED[name]
    r = isotropy(polyhedron(name), "exact")
    assert r.method == "exact" and r.n_directions is None
    assert math.isclose(r.eta, eta, rel_tol=1e-12)
    assert math.isclose(r.a_min, lo, rel_tol=1e-12)
    assert math.isclose(r.a_max, hi, rel_tol=1e-12)
    assert math.isclose(dynamic_isotropy(polyhedron(name), "exact"), eta, rel_tol=1e-12)
    # The reported directions attain the extremes.
    assert math.isclose(float(a_max(polyhedron(name), r.u_min)), lo, rel_tol=1e-12)
    assert math.isclose(float(a_max(polyhedron(name), r.u_max)), hi, rel_tol=1e-12)
    np.testing.assert_allclose([np.linalg.norm(r.u_min), np.linalg.norm(r.u_max)], 1.0, atol=1e-14)


@pytest.mark.parametrize("name", list(CLOSED))
def test_closed_forms_against_dense_sampling(name):
    m = polyhedron(name)
    lo, hi = dense_refined_extrema(m.directions, m.force_limits, n_samples=100_000, seed=1)
    eta, a_lo, a_hi = CLOSED[name]
    assert math.isclose(lo, a_lo, rel_tol=1e-9) and math.isclose(hi, a_hi, rel_tol=1e-9)
    assert math.isclose(lo / hi, eta, rel_tol=1e-9)


def _merge_antipodes(d: np.ndarray, f: np.ndarray):
    """[-f, f] d + [-f, f] (-d) = [-2f, 2f] d: one generator per antipodal pair."""
    keep, lim, used = [], [], set()
    for i in range(len(d)):
        if i in used:
            continue
        j = int(np.argmin(np.linalg.norm(d + d[i], axis=1)))
        assert np.allclose(d[j], -d[i], atol=1e-12)
        used |= {i, j}
        keep.append(d[i])
        lim.append(f[i] + f[j])
    return np.array(keep), np.array(lim)


@pytest.mark.parametrize("name", ["octahedron", "cube", "icosahedron", "dodecahedron", "rhombic_triacontahedron"])
def test_antipodal_polyhedra_against_brute_force(name):
    m = polyhedron(name)
    d, f = _merge_antipodes(m.directions, m.force_limits)
    lo, hi = brute_extrema(d, f)
    r = isotropy(m, "exact")
    assert math.isclose(r.a_min, lo, rel_tol=1e-9) and math.isclose(r.a_max, hi, rel_tol=1e-9)


def _check_against_brute(d, f, kind="bilateral", rel=1e-9):
    lower = np.zeros(len(d)) if kind == "rotor" else None
    lo, hi = brute_extrema(d, f, lower)
    r = isotropy(Morphology(d, f), "exact", kind=kind)
    assert abs(r.a_max - hi) <= rel * hi, (r.a_max, hi)
    assert abs(r.a_min - lo) <= rel * hi, (r.a_min, lo)
    assert math.isclose(r.eta, lo / hi if hi > 0 else 0.0, rel_tol=rel, abs_tol=rel)
    return r


def _layout(draw_seed: int, n: int, mode: str):
    rng = np.random.default_rng(draw_seed)
    d = unit(rng.standard_normal((n, 3)))
    if mode == "duplicate":
        d[-1] = d[0]
    elif mode == "antipodal":
        d[-1] = -d[0]
        d[-2] = -d[1]
    elif mode == "coplanar":
        k = max(3, n - 2)  # k legs in one random plane, the rest anywhere
        normal = unit(rng.standard_normal(3))
        d[:k] = unit(d[:k] - np.outer(d[:k] @ normal, normal))
    elif mode == "integer":
        while True:
            d = rng.integers(-2, 3, (n, 3)).astype(float)  # many exact coplanar and parallel subsets
            if np.all(np.abs(d).sum(axis=1) > 0):
                break
    f = rng.uniform(1.0, 500.0, n) if rng.random() < 0.7 else np.full(n, F)
    return d, f


@given(st.integers(0, 2**32 - 1), st.integers(4, 10), st.sampled_from(["generic", "duplicate", "antipodal", "coplanar", "integer"]),
       st.sampled_from(["bilateral", "rotor"]))
@settings(max_examples=120)
def test_exact_matches_brute_force_hull(seed, n, mode, kind):
    d, f = _layout(seed, n, mode)
    _check_against_brute(d, f, kind)


def _equator(angles):
    a = np.asarray(angles, dtype=float)
    return np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])


DEGENERATE = {
    "octahedron": polyhedron("octahedron").directions,
    "cube-diagonals-twice": np.vstack([polyhedron("tetrahedron").directions] * 2),
    "duplicated-legs": np.vstack([random_directions(6, 3).directions, random_directions(6, 3).directions[:3]]),
    "duplicated-and-antipodal": np.vstack([random_directions(5, 4).directions, -random_directions(5, 4).directions[:2],
                                           random_directions(5, 4).directions[:1]]),
    "equator-6-plus-2": np.vstack([_equator(np.arange(6) * np.pi / 6), [[0.3, 0.1, 1.0], [-0.2, 0.5, -1.0]]]),
    "equator-6-random-plus-2": np.vstack([_equator([0.1, 0.9, 1.3, 2.2, 2.9, 4.0]), [[0.0, 0.0, 1.0], [1.0, 1.0, -1.0]]]),
    "great-circle-tilted": np.vstack([unit(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, -1.0, -1.0],
                                                     [2.0, 1.0, 1.0]])), [[0.0, 1.0, -1.0], [1.0, 0.0, 1.0]]]),
    "two-great-circles": np.vstack([_equator([0.0, 0.7, 1.9, 2.5]), unit(np.array([[1.0, 0.0, 1.0], [1.0, 0.0, -2.0],
                                                                                  [0.0, 0.0, 1.0], [3.0, 0.0, 1.0]]))]),
    "cube-axes-and-face-diagonals": np.vstack([np.eye(3), [[1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1]]]),
    "seven-cube-vertices": polyhedron("cube").directions[:7],
}


@pytest.mark.parametrize("name", list(DEGENERATE))
@pytest.mark.parametrize("limits", ["equal", "mixed"])
def test_degenerate_layouts_against_brute_force(name, limits):
    d = DEGENERATE[name]
    f = np.full(len(d), F) if limits == "equal" else np.linspace(50.0, 400.0, len(d))
    r = _check_against_brute(d, f)
    assert r.a_min > 0


def test_flat_morphology_has_zero_isotropy():
    # Seven legs in the equator, and five in the plane normal to (1, 1, 1).
    for d in (_equator(np.linspace(0, 2 * np.pi, 7, endpoint=False)),
              unit(np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [1.0, 0.0, -1.0], [2.0, -1.0, -1.0], [1.0, 1.0, -2.0]]))):
        f = np.linspace(100.0, 300.0, len(d))
        # The reference: every point of a flat set is in one plane, so some direction has no reach.
        pts = attainable_points(d, f)
        assert np.linalg.matrix_rank(pts - pts.mean(axis=0), tol=1e-9 * np.abs(pts).max()) == 2
        r = _check_against_brute(d, f)
        assert r.eta == 0.0 and r.a_min == 0.0
        assert dynamic_isotropy(Morphology(d, f), "exact") == 0.0
        assert dynamic_isotropy(Morphology(d, f), "sampled") < 0.05  # the lattice only comes close to the normal


def test_rank_one_morphology():
    d = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 2.0], [0.0, 0.0, -0.5]])
    f = np.array([100.0, 200.0, 300.0, 400.0])
    r = isotropy(Morphology(d, f), "exact")
    assert r.eta == 0.0 and r.a_min == 0.0
    assert math.isclose(r.a_max, f.sum(), rel_tol=1e-12)
    np.testing.assert_allclose(np.abs(r.u_max), [0.0, 0.0, 1.0], atol=1e-12)
    assert dynamic_isotropy(Morphology(d, f), "sampled") == 0.0 or dynamic_isotropy(Morphology(d, f), "sampled") < 0.05


def test_general_position_vertex_count():
    # A 3-D zonotope with m generators in general position has m (m - 1) + 2 vertices.
    for m_legs in (4, 6, 9):
        m = random_directions(m_legs, 20 + m_legs)
        verts = hull_vertices(m)
        assert len(verts) == m_legs * (m_legs - 1) + 2
        hull = spatial.ConvexHull(attainable_points(m.directions, m.force_limits))
        assert len(hull.vertices) == len(verts)


@pytest.mark.parametrize("morph", [thomson(20), thomson(32), random_directions(24, 5),
                                   random_directions(14, 6).with_force_limits(np.linspace(20.0, 375.0, 14)),
                                   Morphology(DEGENERATE["equator-6-plus-2"])],
                         ids=["thomson20", "thomson32", "random24", "random14-mixed", "equator-6-plus-2"])
def test_exact_against_dense_sampling_with_refinement(morph):
    r = isotropy(morph, "exact")
    lo, hi = dense_refined_extrema(morph.directions, morph.force_limits, n_samples=200_000, seed=3)
    # The exact method merges legs within ~4.5e-7 rad of (anti)parallel (documented in
    # zonotope.PARALLEL_COS); the optimised Thomson layouts have such pairs (1e-8 .. 4e-8 rad from
    # antipodal), which may lower both extremes by at most this bound. Zero for the others.
    merge = merge_error_bound(morph.directions, morph.force_limits, PARALLEL_COS)
    tiny = 1e-12 * r.a_max
    # A sample can never beat the exact extremes ...
    assert lo >= r.a_min - tiny and hi <= r.a_max + merge + tiny
    # ... and refinement from the best samples reaches them.
    assert lo - r.a_min <= 1e-9 * r.a_max + merge and r.a_max - hi <= 1e-9 * r.a_max


def test_merge_bound_is_what_separates_thomson_32_from_exact():
    # Documents the size of the merge tolerance on the paper's 32-leg layout: well below 1e-6
    # relative, and not zero (the legs are not exactly antipodal).
    m = thomson(32)
    bound = merge_error_bound(m.directions, m.force_limits, PARALLEL_COS)
    r = isotropy(m, "exact")
    assert 0 < bound < 1e-6 * r.a_max
    assert merge_error_bound(polyhedron("rhombic_triacontahedron").directions, np.full(32, F), PARALLEL_COS) == 0.0
    assert abs(r.eta - isotropy(polyhedron("rhombic_triacontahedron"), "exact").eta) < 1e-7


def test_exact_handles_near_parallel_legs_within_tolerance():
    # Legs 1e-3 .. 1e-5 rad apart are distinct facets; the exact method must still be exact.
    rng = np.random.default_rng(9)
    base = random_directions(7, 9).directions
    for eps in (1e-3, 1e-4, 1e-5):
        d = np.vstack([base, unit(base[0] + eps * rng.standard_normal(3))])
        _check_against_brute(d, rng.uniform(100.0, 400.0, len(d)))
