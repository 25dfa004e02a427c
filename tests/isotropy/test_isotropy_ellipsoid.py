"""Ellipsoidal surrogates and the margins, bounds and torques derived from them."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from isotropy_reference import attainable_points
from scipy import linalg, spatial

from codesign.errors import UserError
from codesign.isotropy import (
    Ellipsoid,
    acceleration_margin,
    analytic_ellipsoid,
    disturbance_bound,
    dynamic_isotropy,
    hull_vertices,
    isotropy,
    loewner_john_ellipsoid,
    min_energy_torques,
    stability_margin,
)
from codesign.isotropy import ellipsoid as ellipsoid_module
from codesign.morphology import Morphology, polyhedron, random_directions

PLATONIC = ["tetrahedron", "octahedron", "cube", "icosahedron", "dodecahedron", "rhombic_triacontahedron"]
F = 375.0


@pytest.mark.parametrize("name", PLATONIC)
def test_analytic_q_is_isotropic_for_symmetric_layouts(name):
    m = polyhedron(name)
    e = analytic_ellipsoid(m)
    # Q = sum f^2 d d^T = f^2 n / 3 I for these layouts.
    np.testing.assert_allclose(e.Q, F**2 * m.n_legs / 3.0 * np.eye(3), rtol=1e-12, atol=1e-9)
    assert e.kind == "analytic" and e.eta == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(e.eigenvalues, F**2 * m.n_legs / 3.0, rtol=1e-12)


def test_the_ellipsoid_misleads_on_platonic_layouts():
    """The documented failure: Q sees second moments only, so it calls every Platonic layout
    perfectly isotropic, while the support function ranks them 0.577 < 0.707 < 0.851 < 0.913."""
    etas = {n: dynamic_isotropy(polyhedron(n), "exact") for n in ["octahedron", "cube", "icosahedron", "dodecahedron"]}
    assert list(etas.values()) == sorted(etas.values())
    assert etas["octahedron"] < 0.58
    for name in etas:
        assert analytic_ellipsoid(polyhedron(name)).eta == pytest.approx(1.0, abs=1e-12)
        assert loewner_john_ellipsoid(polyhedron(name)).eta == pytest.approx(1.0, abs=1e-4)
    doc = ellipsoid_module.__doc__
    assert "mislead" in doc and "Platonic" in doc and "0.577" in doc


def test_analytic_q_formula():
    m = random_directions(9, 3).with_force_limits(np.linspace(50, 400, 9))
    q = sum(f**2 * np.outer(d, d) for d, f in zip(m.directions, m.force_limits)) / 23.0**2
    e = analytic_ellipsoid(m, mass_kg=23.0)
    np.testing.assert_allclose(e.Q, q, rtol=1e-12)
    lam = np.linalg.eigvalsh(q)[::-1]
    np.testing.assert_allclose(e.eigenvalues, lam, rtol=1e-12)
    np.testing.assert_allclose(e.semi_axes, np.sqrt(lam), rtol=1e-12)
    assert math.isclose(e.eta, math.sqrt(lam[2] / lam[0]), rel_tol=1e-12)
    assert np.all(np.diff(e.eigenvalues) <= 0)
    # Rotors use the larger bound magnitude, so Q does not see the unilaterality.
    np.testing.assert_allclose(analytic_ellipsoid(m, kind="rotor").Q, analytic_ellipsoid(m).Q, rtol=1e-12)


def test_squashed_layouts_have_anisotropic_q():
    from codesign.morphology import parse

    assert analytic_ellipsoid(parse("squashed:thomson:20:0.3")).eta < 0.6


def test_loewner_john_of_a_box_is_the_circumscribed_sphere():
    # Octahedron: antipodal pairs merge into 2f along each axis, a cube of half-width 2f whose
    # minimum-volume enclosing ellipsoid is the sphere through its corners, radius 2f sqrt(3).
    e = loewner_john_ellipsoid(polyhedron("octahedron"))
    radius = 2 * F * math.sqrt(3)
    assert e.kind == "loewner_john"
    # Interior-point accuracy on log det: matrix entries to ~1e-5 relative.
    np.testing.assert_allclose(e.eigenvalues, radius**2, rtol=1e-4)
    np.testing.assert_allclose(e.centre, 0.0, atol=1e-6 * radius)
    np.testing.assert_allclose(e.Q, radius**2 * np.eye(3), rtol=0, atol=1e-4 * radius**2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_loewner_john_encloses_and_touches(seed):
    rng = np.random.default_rng(seed)
    m = random_directions(8, seed).with_force_limits(rng.uniform(50, 400, 8))
    e = loewner_john_ellipsoid(m)
    qinv = np.linalg.inv(e.Q)
    # Against the independent brute-force point set, not just the hull routine's vertices.
    pts = attainable_points(m.directions, m.force_limits) - e.centre
    val = np.einsum("vi,ij,vj->v", pts, qinv, pts)
    assert val.max() <= 1 + 1e-6
    assert np.sum(val >= 1 - 1e-4) >= 4  # at least one (in practice several) hull vertices on it
    # Minimum volume: a ball around the same points (a feasible ellipsoid) is no smaller.
    ball_r2 = np.max(np.sum(attainable_points(m.directions, m.force_limits) ** 2, axis=1))
    assert np.prod(e.eigenvalues) <= ball_r2**3 * (1 + 1e-6)
    # Centrally symmetric set: the centre is the origin.
    np.testing.assert_allclose(e.centre, 0.0, atol=1e-5 * math.sqrt(ball_r2))


def test_loewner_john_of_rotors_is_off_centre():
    m = Morphology([[0, 0, 1], [0.1, 0, 1], [0, 0.1, 1], [-0.1, -0.1, 1]], [10, 10, 10, 10])
    e = loewner_john_ellipsoid(m, kind="rotor")
    assert e.centre[2] > 15  # the attainable set is the thrust side of the origin
    pts = attainable_points(m.directions, m.force_limits, np.zeros(4)) - e.centre
    val = np.einsum("vi,ij,vj->v", pts, np.linalg.inv(e.Q), pts)
    assert val.max() <= 1 + 1e-6 and val.max() >= 1 - 1e-4


def test_loewner_john_of_a_flat_set_has_a_zero_axis():
    d = np.column_stack([np.cos(np.arange(6.0)), np.sin(np.arange(6.0)), np.zeros(6)])
    e = loewner_john_ellipsoid(Morphology(d))
    assert e.eigenvalues[2] == pytest.approx(0.0, abs=1e-9 * e.eigenvalues[0])
    assert e.eta == pytest.approx(0.0, abs=1e-6)
    assert abs(e.Q[2, 2]) <= 1e-9 * e.eigenvalues[0]


def test_hull_vertices_match_qhull_of_brute_force():
    m = random_directions(7, 5).with_force_limits(np.linspace(100, 300, 7))
    verts = hull_vertices(m)
    pts = attainable_points(m.directions, m.force_limits)
    ref = pts[spatial.ConvexHull(pts).vertices]
    assert len(verts) == len(ref)
    dist = spatial.cKDTree(ref).query(verts)[0]
    assert dist.max() <= 1e-9 * np.abs(pts).max()


def test_stability_margin():
    m = random_directions(10, 2)
    e = analytic_ellipsoid(m)
    assert stability_margin(e, np.zeros(3)) == pytest.approx(1.0, abs=1e-15)
    lam, vec = np.linalg.eigh(e.Q)
    boundary = np.sqrt(lam)[None, :] * vec  # columns: semi-axis end points
    np.testing.assert_allclose(stability_margin(e, boundary.T), 0.0, atol=1e-12)
    np.testing.assert_allclose(stability_margin(e, 0.5 * boundary.T), 0.75, atol=1e-12)
    assert stability_margin(e, 2 * boundary[:, 0]) < 0
    assert stability_margin(e, np.zeros((4, 5, 3))).shape == (4, 5)
    # Off-centre ellipsoid: margins are measured from its centre.
    shifted = Ellipsoid(np.eye(3), np.array([1.0, 0.0, 0.0]), "analytic")
    assert stability_margin(shifted, [1.0, 0.0, 0.0]) == 1.0 and stability_margin(shifted, [0.0, 0.0, 0.0]) == 0.0


def test_acceleration_margin_exact_counterpart():
    m = random_directions(9, 4).with_force_limits(np.linspace(60, 375, 9))
    r = isotropy(m, "exact")
    assert acceleration_margin(m, np.zeros(3)) == pytest.approx(1.0, abs=1e-12)
    # The farthest vertex and the nearest facet point both lie on the boundary.
    assert acceleration_margin(m, r.a_max * r.u_max) == pytest.approx(0.0, abs=1e-9)
    assert acceleration_margin(m, r.a_min * r.u_min) == pytest.approx(0.0, abs=1e-9)
    assert acceleration_margin(m, 0.25 * r.a_max * r.u_max) == pytest.approx(0.75, abs=1e-9)
    assert acceleration_margin(m, 1.01 * r.a_min * r.u_min) < 0
    # Per unit mass vs. a 23 kg robot.
    assert acceleration_margin(m, r.a_min * r.u_min / 23.0, mass_kg=23.0) == pytest.approx(0.0, abs=1e-9)


def test_acceleration_margin_limits():
    flat = Morphology(np.column_stack([np.cos(np.arange(6.0)), np.sin(np.arange(6.0)), np.zeros(6)]))
    assert acceleration_margin(flat, [0.0, 0.0, 1.0]) == -np.inf
    with pytest.raises(UserError, match=r"^acceleration_margin needs symmetric bounds \(bilateral actuators\)$"):
        acceleration_margin(polyhedron("cube"), np.zeros(3), kind="rotor")


def test_min_energy_torques():
    m = random_directions(12, 6).with_force_limits(np.linspace(100, 375, 12))
    a_des = np.array([3.0, -1.0, 5.0])  # m/s^2, well inside what 12 legs give 23 kg
    tau, feasible = min_energy_torques(m, a_des, mass_kg=23.0)
    a = m.directions.T / 23.0
    np.testing.assert_allclose(a @ tau, a_des, rtol=1e-12)
    assert feasible
    # Any other solution differs by a null-space component and has a larger norm.
    null = linalg.null_space(a)
    rng = np.random.default_rng(0)
    for _ in range(20):
        other = tau + null @ rng.standard_normal(null.shape[1])
        np.testing.assert_allclose(a @ other, a_des, rtol=1e-9, atol=1e-9)
        assert np.linalg.norm(other) > np.linalg.norm(tau)
    # Tau is orthogonal to the null space: the defining property of the pseudo-inverse solution.
    np.testing.assert_allclose(null.T @ tau, 0.0, atol=1e-9 * np.linalg.norm(tau))
    _, too_much = min_energy_torques(m, 100 * a_des, mass_kg=23.0)
    assert not too_much
    _, rotor_ok = min_energy_torques(m, a_des, kind="rotor", mass_kg=23.0)
    assert rotor_ok == bool(np.all(tau >= -1e-9))


def test_disturbance_bound():
    m = random_directions(11, 7).with_force_limits(np.linspace(100, 375, 11))
    r = isotropy(m, "exact")
    assert disturbance_bound(m) == r.a_min
    assert disturbance_bound(m, "exact") == r.a_min
    assert disturbance_bound(m, "analytic") == pytest.approx(analytic_ellipsoid(m).semi_axes[2], rel=1e-12)
    assert disturbance_bound(m, "loewner_john") == pytest.approx(loewner_john_ellipsoid(m).semi_axes[2], rel=1e-9)
    # The forces do not depend on a mass: a heavier model of the same legs gives the same bound.
    d = polyhedron("dodecahedron")
    assert disturbance_bound(d) == pytest.approx(math.sqrt(5 / 6) * 2 * (3 + math.sqrt(5)) * F, rel=1e-12)
    with pytest.raises(UserError, match=re.escape("unknown disturbance bound method 'worst'; expected exact, analytic or loewner_john")):
        disturbance_bound(m, "worst")
