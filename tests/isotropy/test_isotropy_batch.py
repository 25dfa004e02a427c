"""The batch API ``dynamic_isotropy_batch``: shapes, agreement with single calls, padding, errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from codesign.errors import UserError
from codesign.isotropy import METHODS, direction_lattice, dynamic_isotropy, dynamic_isotropy_batch, isotropy
from codesign.morphology import Morphology, polyhedron, random_directions, thomson


def _batch(b: int, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((b, n, 3))


def _raises(message: str):
    return pytest.raises(UserError, match=f"^{re.escape(message)}$")


@pytest.mark.parametrize("method", METHODS)
def test_shape_and_range(method):
    out = dynamic_isotropy_batch(_batch(7, 12, 0), method)
    assert out.shape == (7,) and out.dtype == np.float64
    assert np.all((out > 0) & (out <= 1))
    assert dynamic_isotropy_batch(_batch(1, 4, 1), method).shape == (1,)


@given(st.integers(1, 12), st.integers(4, 20), st.integers(0, 2**32 - 1), st.sampled_from(METHODS),
       st.sampled_from(["bilateral", "cable", "rotor"]))
@settings(max_examples=40)
def test_batch_matches_single_calls(b, n, seed, method, kind):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((b, n, 3))
    f = rng.uniform(1.0, 500.0, (b, n))
    got = dynamic_isotropy_batch(d, method, 512, force_limits=f, kind=kind)
    want = [dynamic_isotropy(Morphology(d[i], f[i]), method, 512, kind=kind) for i in range(b)]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_known_layouts_in_one_batch():
    names = ["octahedron", "cube", "icosahedron", "dodecahedron"]
    n = 20
    d = np.zeros((len(names), n, 3))
    f = np.zeros((len(names), n))
    for i, name in enumerate(names):
        m = polyhedron(name)
        d[i, : m.n_legs] = m.directions
        f[i, : m.n_legs] = 375.0
    np.testing.assert_allclose(dynamic_isotropy_batch(d, "exact", force_limits=f),
                               [1 / np.sqrt(3), 1 / np.sqrt(2), np.sqrt((5 + np.sqrt(5)) / 10), np.sqrt(5 / 6)], rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_force_limit_forms(method):
    d = _batch(5, 9, 2)
    f_row = np.linspace(50.0, 400.0, 9)
    want = [dynamic_isotropy(Morphology(x, f_row), method) for x in d]
    np.testing.assert_allclose(dynamic_isotropy_batch(d, method, force_limits=f_row), want, rtol=1e-12)
    np.testing.assert_allclose(dynamic_isotropy_batch(d, method, force_limits=np.tile(f_row, (5, 1))), want, rtol=1e-12)
    # A scalar limit and the default 375 N give the same eta (scale invariance).
    base = [dynamic_isotropy(Morphology(x), method) for x in d]
    np.testing.assert_allclose(dynamic_isotropy_batch(d, method), base, rtol=1e-12)
    np.testing.assert_allclose(dynamic_isotropy_batch(d, method, force_limits=120.0), base, rtol=1e-12)
    np.testing.assert_allclose(dynamic_isotropy_batch(d, method, force_limits=np.float64(375.0)), base, rtol=1e-12)


def test_directions_need_not_be_unit():
    d = _batch(4, 8, 3)
    scaled = d * np.random.default_rng(0).uniform(0.1, 10.0, (4, 8, 1))
    for method in METHODS:
        np.testing.assert_allclose(dynamic_isotropy_batch(scaled, method), dynamic_isotropy_batch(d, method), rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("kind", ["bilateral", "rotor"])
def test_zero_limit_pads_mixed_leg_counts(method, kind):
    morphs = [polyhedron("dodecahedron"), thomson(12), random_directions(7, 4).with_force_limits(np.linspace(10, 300, 7)),
              random_directions(4, 9), polyhedron("octahedron")]
    n = max(m.n_legs for m in morphs)
    rng = np.random.default_rng(1)
    d = rng.standard_normal((len(morphs), n, 3))  # padding directions: any finite value ...
    d[1, 12:] = 0.0  # ... zeros included
    f = np.zeros((len(morphs), n))
    for i, m in enumerate(morphs):
        d[i, : m.n_legs] = m.directions
        f[i, : m.n_legs] = m.force_limits
    got = dynamic_isotropy_batch(d, method, force_limits=f, kind=kind)
    want = [dynamic_isotropy(m, method, kind=kind) for m in morphs]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_all_legs_removed_gives_zero_not_nan():
    d = _batch(2, 5, 0)
    f = np.array([np.zeros(5), np.full(5, 100.0)])
    for method in METHODS:
        out = dynamic_isotropy_batch(d, method, force_limits=f)
        assert out[0] == 0.0 and out[1] > 0


def test_flat_and_rank_one_members():
    flat = np.column_stack([np.cos(np.arange(6.0)), np.sin(np.arange(6.0)), np.zeros(6)])
    line = np.array([[0, 0, 1.0], [0, 0, -1.0], [0, 0, 2.0], [0, 0, 1.0], [0, 0, -3.0], [0, 0, 1.0]])
    good = polyhedron("octahedron").directions
    out = dynamic_isotropy_batch(np.stack([flat, line, good]), "exact")
    np.testing.assert_allclose(out, [0.0, 0.0, 1 / np.sqrt(3)], rtol=1e-12, atol=0)


def test_antipodal_and_duplicate_legs_match_the_papers_formula():
    # The kernel merges parallel legs; the plain formula on the same lattice must agree.
    rng = np.random.default_rng(5)
    d = rng.standard_normal((6, 10, 3))
    d[:, 5] = -d[:, 0]
    d[:, 6] = d[:, 1] * 2.0
    d[:, 7] = -d[:, 1]
    f = rng.uniform(1.0, 375.0, (6, 10))
    u = np.asarray(direction_lattice(2048))
    unit = d / np.linalg.norm(d, axis=2, keepdims=True)
    h = np.einsum("bkn,bn->bk", np.abs(np.einsum("kc,bnc->bkn", u, unit)), f)
    np.testing.assert_allclose(dynamic_isotropy_batch(d, "sampled", force_limits=f), h.min(1) / h.max(1), rtol=1e-12)


def test_n_directions_only_matters_for_sampled():
    d = _batch(3, 10, 6)
    np.testing.assert_array_equal(dynamic_isotropy_batch(d, "exact", 16), dynamic_isotropy_batch(d, "exact", 8192))
    assert not np.array_equal(dynamic_isotropy_batch(d, "sampled", 16), dynamic_isotropy_batch(d, "sampled", 8192))


def test_large_batch_is_chunked_consistently():
    # Larger than one internal chunk: results must not depend on where chunks split.
    d = _batch(300, 20, 7)
    for method in METHODS:
        whole = dynamic_isotropy_batch(d, method)
        parts = np.concatenate([dynamic_isotropy_batch(d[:123], method), dynamic_isotropy_batch(d[123:], method)])
        np.testing.assert_allclose(whole, parts, rtol=1e-13)
        assert np.all(dynamic_isotropy_batch(d, "exact") <= dynamic_isotropy_batch(d, "sampled") + 1e-12)


def test_batch_errors():
    d = _batch(2, 5, 0)
    with _raises("directions must have shape (B, n, 3), got (5, 3)"):
        dynamic_isotropy_batch(d[0])
    with _raises("directions must have shape (B, n, 3), got (2, 5, 2)"):
        dynamic_isotropy_batch(d[..., :2])
    with _raises("force_limits must have shape (2, 5), (5,) or be a scalar, got shape (6,)"):
        dynamic_isotropy_batch(d, force_limits=np.ones(6))
    with _raises("force_limits must have shape (2, 5), (5,) or be a scalar, got shape (2,)"):
        dynamic_isotropy_batch(d, force_limits=np.ones(2))
    with _raises("force_limits must have shape (2, 5), (5,) or be a scalar, got shape (3, 5)"):
        dynamic_isotropy_batch(d, force_limits=np.ones((3, 5)))
    with _raises("force_limits must have shape (2, 5), (5,) or be a scalar, got shape (2, 1)"):
        dynamic_isotropy_batch(d, force_limits=np.ones((2, 1)))
    with _raises("force_limits must have shape (2, 5), (5,) or be a scalar, got shape (1, 2, 5)"):
        dynamic_isotropy_batch(d, force_limits=np.ones((1, 2, 5)))
    with _raises("force_limits must be numbers, got 'many'"):
        dynamic_isotropy_batch(d, force_limits="many")  # type: ignore[arg-type]
    bad = d.copy()
    bad[1, 2, 0] = np.nan
    with _raises("directions and force_limits must be finite"):
        dynamic_isotropy_batch(bad)
    with _raises("directions and force_limits must be finite"):
        dynamic_isotropy_batch(d, force_limits=[1.0, 2.0, np.nan, 4.0, 5.0])
    with _raises("directions and force_limits must be finite"):
        dynamic_isotropy_batch(d, force_limits=np.inf)
    with _raises("force_limits must be >= 0 (0 removes a leg)"):
        dynamic_isotropy_batch(d, force_limits=[1.0, 2.0, -3.0, 4.0, 5.0])
    zero = d.copy()
    zero[1, 3] = 0.0
    with _raises("directions[1, 3] is zero but its force limit is not"):
        dynamic_isotropy_batch(zero)
    for method in ("fast", "Exact", ""):
        with _raises(f"unknown isotropy method {method!r}; expected one of sampled, exact"):
            dynamic_isotropy_batch(d, method)
    with _raises("unknown actuator kind 'jet'; expected bilateral, cable or rotor"):
        dynamic_isotropy_batch(d, kind="jet")
    with _raises("n_directions must be an integer >= 2, got 1"):
        dynamic_isotropy_batch(d, "sampled", 1)


def test_results_compare_without_raising():
    a = isotropy(polyhedron("cube"), "exact")
    assert (a == a) is True
    assert (a == isotropy(polyhedron("cube"), "exact")) is False  # identity: results hold arrays
