"""The Morphology value: validation (exact messages), normalisation, equality, provenance."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from codesign.errors import MorphologyError, UserError
from codesign.morphology import DEFAULT_FORCE_LIMIT_N, MIN_LEGS, Morphology, polyhedron, random_directions

OCTA = np.vstack([np.eye(3), -np.eye(3)])


def _raises(message: str):
    return pytest.raises(MorphologyError, match=f"^{re.escape(message)}$")


def test_defaults_and_normalisation():
    m = Morphology(OCTA * np.array([[2.0], [3.0], [0.5], [1.0], [7.0], [1e-3]]))
    assert m.n_legs == 6
    np.testing.assert_array_equal(m.directions, OCTA)
    np.testing.assert_array_equal(m.force_limits, np.full(6, 375.0))
    assert DEFAULT_FORCE_LIMIT_N == 375.0 and MIN_LEGS == 4
    assert m.name == "custom" and m.generator == "custom" and m.seed is None
    assert m.spec == "custom"


def test_scalar_force_limit_broadcasts():
    m = Morphology(OCTA, 100)
    np.testing.assert_array_equal(m.force_limits, np.full(6, 100.0))


def test_arrays_are_frozen_and_copied():
    d = OCTA.copy()
    f = np.arange(1.0, 7.0)
    m = Morphology(d, f, params={"a": 1})
    d[0] = [5.0, 5.0, 5.0]
    f[0] = 99.0
    assert m.directions[0].tolist() == [1.0, 0.0, 0.0] and m.force_limits[0] == 1.0
    with pytest.raises(ValueError):
        m.directions[0, 0] = 2.0
    with pytest.raises(ValueError):
        m.force_limits[0] = 2.0
    with pytest.raises(TypeError):
        m.params["a"] = 2  # type: ignore[index]
    with pytest.raises(AttributeError):
        m.name = "other"  # type: ignore[misc]


@pytest.mark.parametrize(
    ("directions", "limits", "message"),
    [
        (np.zeros((3, 3)) + [1.0, 0.0, 0.0], None, "a morphology needs at least 4 legs, got 3"),
        (np.ones((0, 3)), None, "a morphology needs at least 4 legs, got 0"),
        (np.ones((4, 2)), None, "directions must have shape (n, 3), got (4, 2)"),
        (np.ones(3), None, "directions must have shape (n, 3), got (3,)"),
        (np.ones((2, 4, 3)), None, "directions must have shape (n, 3), got (2, 4, 3)"),
        ([[1, 0, 0], [0, 1, 0], [0, 0, 1], [np.nan, 0, 1]], None, "direction 3 is not finite: [nan, 0.0, 1.0]"),
        ([[1, 0, 0], [np.inf, 1, 0], [0, 0, 1], [1, 1, 1]], None, "direction 1 is not finite: [inf, 1.0, 0.0]"),
        ([[1, 0, 0], [0, 1, 0], [0, 0, 0], [1, 1, 1]], None, "direction 2 is zero"),
        ([[1, 0, 0], [0, 1, 0], [0, 0, 1e-12], [1, 1, 1]], None, "direction 2 is zero"),
        (OCTA, [1, 2, 3], "force_limits must have one value per leg (6), got shape (3,)"),
        (OCTA, np.ones((6, 1)), "force_limits must have one value per leg (6), got shape (6, 1)"),
        (OCTA, [1, 2, 3, 4, 5, 0], "force limit 5 must be a positive finite number of newtons, got 0.0"),
        (OCTA, [1, -2, 3, 4, 5, 6], "force limit 1 must be a positive finite number of newtons, got -2.0"),
        (OCTA, [1, 2, np.nan, 4, 5, 6], "force limit 2 must be a positive finite number of newtons, got nan"),
        (OCTA, [1, 2, 3, np.inf, 5, 6], "force limit 3 must be a positive finite number of newtons, got inf"),
        (OCTA, -1.0, "force limit 0 must be a positive finite number of newtons, got -1.0"),
    ],
)
def test_validation_messages(directions, limits, message):
    with _raises(message):
        Morphology(directions, limits)


def test_non_numeric_inputs():
    with pytest.raises(MorphologyError, match=r"^directions must be numbers, got 'abc'$"):
        Morphology("abc")  # type: ignore[arg-type]
    with pytest.raises(MorphologyError, match=r"^force_limits must be numbers, got 'x'$"):
        Morphology(OCTA, "x")  # type: ignore[arg-type]


def test_name_and_seed_validation():
    with _raises("name must be a non-empty string, got ''"):
        Morphology(OCTA, name="")
    with _raises("seed must be an integer or None, got 1.5"):
        Morphology(OCTA, seed=1.5)  # type: ignore[arg-type]
    assert Morphology(OCTA, seed=np.int64(3)).seed == 3


def test_errors_are_user_errors():
    with pytest.raises(UserError):
        Morphology(np.ones((3, 3)))


@given(st.integers(4, 40), st.integers(0, 2**32 - 1))
def test_renormalising_is_idempotent(n, seed):
    # Wrapping a morphology's own directions again must not move them by an ulp.
    m = random_directions(n, seed)
    again = Morphology(m.directions, m.force_limits)
    np.testing.assert_array_equal(again.directions, m.directions)
    assert again == m and hash(again) == hash(m)
    np.testing.assert_allclose(np.linalg.norm(m.directions, axis=1), 1.0, rtol=0, atol=4e-16)


def test_equality_hash_and_key():
    m = random_directions(10, 1)
    perm = np.random.default_rng(0).permutation(10)
    shuffled = Morphology(m.directions[perm], m.force_limits[perm])
    assert shuffled != m  # equality is order-sensitive ...
    assert shuffled.key() == m.key()  # ... the fingerprint is not
    assert m.with_force_limits(200.0).key() != m.key()
    assert {m, Morphology(m.directions)} == {m}
    assert m != m.with_force_limits(200.0)
    assert (m == "not a morphology") is False
    # -0.0 and 0.0 compare equal, so they must hash (and fingerprint) equal.
    neg = Morphology(np.where(OCTA == 0, -0.0, OCTA))
    assert neg == Morphology(OCTA) and hash(neg) == hash(Morphology(OCTA)) and neg.key() == Morphology(OCTA).key()


def test_key_depends_on_rotation():
    m = polyhedron("cube")
    r = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg: a symmetry of the cube
    turned = m.rotated(np.array([[1.0, 0.0, 0.0], [0.0, math.cos(0.3), -math.sin(0.3)], [0.0, math.sin(0.3), math.cos(0.3)]]))
    assert m.rotated(r).key() == m.key()
    assert turned.key() != m.key()


def test_rotated_and_validation():
    m = random_directions(8, 2).with_force_limits(np.arange(1.0, 9.0))
    c, s = math.cos(0.7), math.sin(0.7)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    turned = m.rotated(r)
    np.testing.assert_allclose(turned.directions, m.directions @ r.T, atol=1e-15)
    np.testing.assert_array_equal(turned.force_limits, m.force_limits)
    assert turned.name == m.name and turned.seed == m.seed
    for bad in (np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3), np.eye(2)):
        with _raises("rotation must be a proper (3, 3) rotation matrix"):
            m.rotated(bad)


def test_min_leg_angle():
    assert math.isclose(Morphology(OCTA).min_leg_angle_rad(), math.pi / 2, abs_tol=1e-12)
    d = np.vstack([OCTA, [1.0, 0.01, 0.0]])
    assert math.isclose(Morphology(d).min_leg_angle_rad(), math.atan(0.01), rel_tol=1e-9)


def test_to_dict_and_repr():
    m = random_directions(5, 3)
    doc = m.to_dict()
    assert set(doc) == {"name", "generator", "params", "seed", "directions", "force_limits"}
    assert doc["generator"] == "random" and doc["seed"] == 3 and doc["params"]["spec"] == "random:5:3"
    assert np.array_equal(np.array(doc["directions"]), m.directions)
    assert repr(m) == f"Morphology(name='random-5-3', n_legs=5, force_limits=375 N, min_angle={math.degrees(m.min_leg_angle_rad()):.1f} deg)"
    assert "100-500 N" in repr(m.with_force_limits([100, 200, 300, 400, 500]))
