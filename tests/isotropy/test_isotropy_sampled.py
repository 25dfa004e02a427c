"""The sampled method (the paper's K-direction definition) against the exact one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from isotropy_reference import support, unit
from scipy import spatial

from codesign.errors import UserError
from codesign.isotropy import (
    DEFAULT_DIRECTIONS,
    direction_lattice,
    dynamic_isotropy,
    dynamic_isotropy_batch,
    isotropy,
    sphere_directions,
)
from codesign.morphology import Morphology, parse, polyhedron, random_directions, thomson


def test_default_is_the_papers_2048():
    assert DEFAULT_DIRECTIONS == 2048
    assert isotropy(polyhedron("cube")).n_directions == 2048


def test_dodecahedron_sampled_is_the_papers_091():
    r = isotropy(polyhedron("dodecahedron"))
    assert r.method == "sampled"
    assert round(r.eta, 2) == 0.91
    assert r.eta >= math.sqrt(5 / 6)


@pytest.mark.parametrize("k", [2, 3, 10, 2047, 2048, 4096])
def test_lattice_is_a_near_uniform_fibonacci_sphere(k):
    u = sphere_directions(k)
    assert u.shape == (k, 3)
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(u[:, 2], 1.0 - (2.0 * np.arange(k) + 1.0) / k, atol=1e-15)  # equal-area bands
    if k >= 1000:
        tree = spatial.cKDTree(u)
        spacing = math.sqrt(4 * math.pi / k)
        # No point repeated and, for an even function, no antipode wasted: a lattice closed under
        # u -> -u would resolve only K/2 axes of h(u) = h(-u).
        assert tree.query(u, k=2)[0][:, 1].min() > 0.3 * spacing
        antipode = tree.query(-u)[0]
        assert antipode.min() > 1e-6 and np.mean(antipode < 0.1 * spacing) < 0.1  # chance level: 3 %
        # Near-uniform: the mean is close to zero and no cap of the sphere is missed.
        assert np.linalg.norm(u.mean(axis=0)) < 1e-2
        probe = unit(np.random.default_rng(0).standard_normal((20000, 3)))
        covering = 2 * np.arcsin(tree.query(probe)[0].max() / 2)
        assert covering < 2.0 * spacing


def test_direction_lattice_is_cached_and_read_only():
    u = direction_lattice(512)
    assert u is direction_lattice(512)
    np.testing.assert_array_equal(u, sphere_directions(512))
    with pytest.raises(ValueError):
        u[0, 0] = 1.0


@pytest.mark.parametrize("bad", [1, 0, -5, 2.5, True, "64"])
def test_bad_direction_counts(bad):
    with pytest.raises(UserError, match=f"^n_directions must be an integer >= 2, got {bad!r}$"):
        isotropy(polyhedron("cube"), "sampled", n_directions=bad)
    with pytest.raises(UserError, match=f"^n_directions must be an integer >= 2, got {bad!r}$"):
        direction_lattice(bad)


def test_sampled_equals_the_papers_formula_on_the_lattice():
    """eta = min_k sum_i |u_k . d_i| f_i / max_k (...), written out, including antipodal legs."""
    for m in (polyhedron("dodecahedron"), thomson(20), random_directions(9, 3).with_force_limits(np.linspace(10, 375, 9)),
              Morphology(np.vstack([random_directions(6, 1).directions, -random_directions(6, 1).directions[:3]]))):
        for k in (64, 2048):
            u = direction_lattice(k)
            h = support(m.directions, m.force_limits, u)
            r = isotropy(m, "sampled", k)
            assert math.isclose(r.a_min, h.min(), rel_tol=1e-12) and math.isclose(r.a_max, h.max(), rel_tol=1e-12)
            assert math.isclose(r.eta, h.min() / h.max(), rel_tol=1e-12)
            # The reported directions are lattice rows attaining the extremes.
            assert math.isclose(float(support(m.directions, m.force_limits, r.u_min)), h.min(), rel_tol=1e-12)
            assert math.isclose(float(support(m.directions, m.force_limits, r.u_max)), h.max(), rel_tol=1e-12)


@st.composite
def layouts(draw):
    n = draw(st.integers(4, 24))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    if draw(st.booleans()):
        d[-1] = -d[0]  # an antipodal pair
    if draw(st.booleans()):
        d[: n // 2, 2] = 0.0  # half the legs in one plane
    limits = draw(st.sampled_from(["default", "uniform", "spread"]))
    f = {"default": np.full(n, 375.0), "uniform": np.full(n, rng.uniform(1, 1000)),
         "spread": rng.uniform(1.0, 1000.0, n)}[limits]
    return d, f


@given(layouts(), st.sampled_from([16, 256, 2048]), st.sampled_from(["bilateral", "rotor"]))
@settings(max_examples=150)
def test_sampled_never_below_exact(layout, k, kind):
    d, f = layout
    m = Morphology(d, f)
    s, e = isotropy(m, "sampled", k, kind=kind), isotropy(m, "exact", kind=kind)
    tiny = 1e-12 * e.a_max
    assert s.a_min >= e.a_min - tiny
    assert s.a_max <= e.a_max + tiny
    assert s.eta >= e.eta - 1e-12
    assert 0.0 <= e.eta <= s.eta <= 1.0


def test_sampled_converges_to_exact():
    cases = [polyhedron("dodecahedron"), polyhedron("icosahedron"), thomson(32)] + [random_directions(n, s) for n, s in
                                                                                  [(8, 1), (12, 2), (20, 3), (32, 4)]]
    ks = (512, 2048, 8192, 32768)
    errors = np.array([[dynamic_isotropy(m, "sampled", k) - dynamic_isotropy(m, "exact") for k in ks] for m in cases])
    assert np.all(errors >= -1e-12)
    # Fibonacci lattices are not nested, so a single layout's error need not drop at every
    # step; its envelope does, like the lattice spacing ~ 1 / sqrt(K).
    mean = errors.mean(axis=0)
    assert np.all(np.diff(mean) < 0), mean
    assert mean[-1] < mean[0] / 4
    assert np.all(errors[:, -1] < errors[:, 0])
    d = polyhedron("dodecahedron")
    big = [dynamic_isotropy(d, "sampled", k) - math.sqrt(5 / 6) for k in (2048, 32768, 262144)]
    assert big[0] > big[1] > big[2] >= 0 and big[2] < 2e-4


def test_sampled_error_bound_from_lattice_covering():
    # h is Lipschitz with constant a_max on the sphere (|h(u) - h(v)| <= a_max |u - v|), so a
    # lattice whose covering radius is r (chord c = 2 sin(r / 2)) overestimates a_min by at most
    # a_max c and finds a_max to within a factor cos(r): eta_sampled <= (eta + c) / cos(r).
    probe = unit(np.random.default_rng(5).standard_normal((50000, 3)))
    for k in (128, 2048):
        u = direction_lattice(k)
        chord = 1.2 * spatial.cKDTree(u).query(probe)[0].max()  # margin: the probe underestimates
        r = 2 * math.asin(chord / 2)
        for m in (polyhedron("octahedron"), random_directions(7, 11), thomson(20)):
            e = dynamic_isotropy(m, "exact")
            s = dynamic_isotropy(m, "sampled", k)
            assert e <= s <= (e + chord) / math.cos(r)


def test_sampled_batch_agrees_with_single_calls():
    batch = np.stack([random_directions(10, s).directions for s in range(20)])
    got = dynamic_isotropy_batch(batch, "sampled", 1000)
    want = [dynamic_isotropy(Morphology(b), "sampled", 1000) for b in batch]
    np.testing.assert_allclose(got, want, rtol=1e-13)


def test_flat_and_rank_one_sampled():
    flat = Morphology(np.column_stack([np.cos(np.arange(8.0)), np.sin(np.arange(8.0)), np.zeros(8)]))
    assert 0 < isotropy(flat).eta < 0.05  # no lattice point lies exactly in the plane's normal
    line = Morphology([[0, 0, 1], [0, 0, -1], [0, 0, 2], [0, 0, 1]])
    assert isotropy(line).eta < 0.05
    assert isotropy(parse("squashed:thomson:20:0.01")).eta < isotropy(parse("squashed:thomson:20:0.5")).eta
