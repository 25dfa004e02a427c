"""Actuation models: bilateral legs and rods, cables with optimal grounding, unilateral rotors."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from isotropy_reference import brute_extrema, unit

from codesign.errors import UserError
from codesign.isotropy import KINDS, ActuationModel, a_max, dynamic_isotropy, dynamic_isotropy_batch, isotropy
from codesign.morphology import Morphology, polyhedron, random_directions, thomson

UP = np.array([0.0, 0.0, 1.0])


def _quadrotor(tilt: float = 0.0) -> Morphology:
    # Four rotors thrusting upwards, optionally canted outwards by ``tilt`` radians.
    ang = np.arange(4) * np.pi / 2
    return Morphology(np.column_stack([math.sin(tilt) * np.cos(ang), math.sin(tilt) * np.sin(ang), np.full(4, math.cos(tilt))]),
                      np.full(4, 10.0))


def test_kinds():
    assert KINDS == ("bilateral", "cable", "rotor")


@pytest.mark.parametrize("tilt", [0.0, 0.2])
@pytest.mark.parametrize("method", ["exact", "sampled"])
def test_quadrotor_cannot_push_down(tilt, method):
    m = _quadrotor(tilt)
    r = isotropy(m, method, kind="rotor")
    assert r.eta == 0.0 and r.a_min == 0.0
    assert float(a_max(m, -UP, kind="rotor")) == 0.0
    assert math.isclose(float(a_max(m, UP, kind="rotor")), 40.0 * math.cos(tilt), rel_tol=1e-12)
    # The supplement's |c_i| (bilateral) would call a canted quadrotor able to push down.
    assert float(a_max(m, -UP, kind="bilateral")) > 0
    assert dynamic_isotropy_batch(m.directions[None], method, force_limits=m.force_limits, kind="rotor")[0] == 0.0


def test_quadrotor_max_is_straight_up():
    r = isotropy(_quadrotor(0.0), "exact", kind="rotor")
    assert math.isclose(r.a_max, 40.0, rel_tol=1e-12)
    np.testing.assert_allclose(r.u_max, UP, atol=1e-12)


@given(st.integers(4, 10), st.integers(0, 2**32 - 1))
@settings(max_examples=40)
def test_rotor_support_is_max_zero_c_times_f(n, seed):
    rng = np.random.default_rng(seed)
    m = Morphology(rng.standard_normal((n, 3)), rng.uniform(1.0, 400.0, n))
    u = unit(rng.standard_normal((5, 3)))
    c = u @ m.directions.T
    np.testing.assert_allclose(a_max(m, u, kind="rotor"), np.maximum(c, 0.0) @ m.force_limits, rtol=1e-13)
    np.testing.assert_allclose(a_max(m, u, kind="bilateral"), np.abs(c) @ m.force_limits, rtol=1e-13)
    # Brute force: the best on/off pattern of the thrusters for each direction.
    pattern = np.array(list(itertools.product((0.0, 1.0), repeat=n))) * m.force_limits
    brute = (pattern @ m.directions @ u.T).max(axis=0)
    np.testing.assert_allclose(a_max(m, u, kind="rotor"), brute, rtol=1e-12)


def test_cable_equals_bilateral():
    for m in (polyhedron("dodecahedron"), random_directions(9, 2).with_force_limits(np.linspace(50, 300, 9)), thomson(20)):
        u = unit(np.random.default_rng(1).standard_normal((50, 3)))
        np.testing.assert_array_equal(a_max(m, u, kind="cable"), a_max(m, u, kind="bilateral"))
        for method in ("exact", "sampled"):
            cab, bil = isotropy(m, method, kind="cable"), isotropy(m, method, kind="bilateral")
            assert (cab.eta, cab.a_min, cab.a_max) == (bil.eta, bil.a_min, bil.a_max)
            np.testing.assert_array_equal(cab.u_min, bil.u_min)
            assert dynamic_isotropy(m, method, kind="cable") == dynamic_isotropy(m, method, kind="bilateral")
        np.testing.assert_array_equal(dynamic_isotropy_batch(m.directions[None], "exact", kind="cable"),
                                      dynamic_isotropy_batch(m.directions[None], "exact", kind="bilateral"))


@pytest.mark.parametrize("name", ["tetrahedron", "octahedron", "cube", "icosahedron", "dodecahedron"])
def test_rotors_on_balanced_layouts_have_the_bilateral_eta(name):
    # sum_i d_i = 0 centres the rotor zonotope at the origin with generators f/2 d_i: the bilateral
    # set at half the force, so the same eta and half the extremes.
    m = polyhedron(name)
    rot, bil = isotropy(m, "exact", kind="rotor"), isotropy(m, "exact")
    assert math.isclose(rot.eta, bil.eta, rel_tol=1e-12)
    assert math.isclose(rot.a_min, bil.a_min / 2, rel_tol=1e-12)
    assert math.isclose(rot.a_max, bil.a_max / 2, rel_tol=1e-12)


@given(st.integers(4, 10), st.integers(0, 2**32 - 1))
@settings(max_examples=40)
def test_rotor_exact_against_brute_force(n, seed):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    if rng.random() < 0.5:
        d[:, 2] = np.abs(d[:, 2])  # all thrusting into the upper half-space: eta 0
    f = rng.uniform(1.0, 400.0, n)
    lo, hi = brute_extrema(d, f, np.zeros(n))
    r = isotropy(Morphology(d, f), "exact", kind="rotor")
    assert abs(r.a_min - lo) <= 1e-9 * hi and abs(r.a_max - hi) <= 1e-9 * hi
    s = isotropy(Morphology(d, f), "sampled", kind="rotor")
    assert s.eta >= r.eta - 1e-12


def test_mass_scales_accelerations_not_eta():
    m = random_directions(10, 4)
    base = isotropy(m, "exact")
    heavy = isotropy(m, "exact", mass_kg=23.0)
    assert math.isclose(heavy.eta, base.eta, rel_tol=1e-14)
    assert math.isclose(heavy.a_min, base.a_min / 23.0, rel_tol=1e-14)
    assert math.isclose(heavy.a_max, base.a_max / 23.0, rel_tol=1e-14)
    assert math.isclose(float(a_max(m, UP, mass_kg=23.0)), float(a_max(m, UP)) / 23.0, rel_tol=1e-14)


def test_general_actuation_model():
    # Two legs with asymmetric bounds along x, two bilateral along y, z: a box [-1, 3] x [-2, 2] x [-1, 1].
    a = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    model = ActuationModel(a, [-1.0, 0.0, -2.0, -1.0], [1.0, 2.0, 2.0, 1.0])
    assert model.n == 4
    centre, gens = model.zonotope()
    np.testing.assert_allclose(centre, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(np.abs(gens).sum(axis=0), [2.0, 2.0, 1.0])
    np.testing.assert_allclose(model.support(np.eye(3)), [3.0, 2.0, 1.0])
    np.testing.assert_allclose(model.support(-np.eye(3)), [1.0, 2.0, 1.0])
    r = isotropy(model, "exact")
    assert math.isclose(r.a_min, 1.0, rel_tol=1e-12)  # nearest faces: x = -1 and z = +-1
    assert math.isclose(r.a_max, math.sqrt(9 + 4 + 1), rel_tol=1e-12)  # corner (3, +-2, +-1)
    assert math.isclose(dynamic_isotropy(model, "exact"), 1 / math.sqrt(14), rel_tol=1e-12)
    assert dynamic_isotropy(model, "sampled") >= 1 / math.sqrt(14)
    with pytest.raises(ValueError):
        model.A[0, 0] = 2.0


def test_origin_outside_the_set_gives_zero():
    # All efforts push +x by at least 1: some direction (-x) cannot be accelerated at all.
    model = ActuationModel(np.eye(3), [1.0, -1.0, -1.0], [2.0, 1.0, 1.0])
    assert isotropy(model, "exact").eta == 0.0 and isotropy(model, "exact").a_min == 0.0
    assert isotropy(model, "sampled").eta == 0.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.ones((2, 4)), np.zeros(4), np.ones(4)), "A must have shape (3, n), got (2, 4)"),
        ((np.ones(3), np.zeros(1), np.ones(1)), "A must have shape (3, n), got (3,)"),
        ((np.ones((3, 4)), np.zeros(3), np.ones(4)), "lower and upper must have shape (4,), got (3,) and (4,)"),
        ((np.ones((3, 4)), np.zeros(4), np.ones(5)), "lower and upper must have shape (4,), got (4,) and (5,)"),
        ((np.full((3, 4), np.nan), np.zeros(4), np.ones(4)), "A, lower and upper must be finite"),
        ((np.ones((3, 4)), np.zeros(4), np.full(4, np.inf)), "A, lower and upper must be finite"),
        ((np.ones((3, 4)), [0.0, 2.0, 0.0, 0.0], np.ones(4)), "actuator 1: lower bound 2.0 exceeds upper bound 1.0"),
    ],
)
def test_actuation_model_validation(args, message):
    with pytest.raises(UserError, match=f"^{re.escape(message)}$"):
        ActuationModel(*args)


def test_from_morphology_validation():
    m = polyhedron("cube")
    with pytest.raises(UserError, match=r"^unknown actuator kind 'jet'; expected one of bilateral, cable, rotor$"):
        ActuationModel.from_morphology(m, kind="jet")
    for mass in (0.0, -1.0, float("nan")):
        with pytest.raises(UserError, match=rf"^mass_kg must be a positive number, got {mass}$"):
            ActuationModel.from_morphology(m, mass_kg=mass)
    with pytest.raises(UserError, match=r"^expected a Morphology or an ActuationModel, got ndarray$"):
        isotropy(m.directions, "exact")  # type: ignore[arg-type]
    with pytest.raises(UserError, match=r"^unknown isotropy method 'fast'; expected one of sampled, exact$"):
        isotropy(m, "fast")
