"""Generators and the SPEC strings that name them."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from scipy.linalg import orthogonal_procrustes

from codesign.errors import MorphologyError, UserError
from codesign.isotropy import dynamic_isotropy, dynamic_isotropy_batch
from codesign.morphology import (
    ACCEPTED_SPECS,
    ARGUS,
    KNOWN_THOMSON_MINIMA,
    POLYHEDRA,
    fibonacci,
    parse,
    perturbed,
    polyhedron,
    random_directions,
    rotate_tangent,
    save,
    squashed,
    thomson,
    thomson_energy,
)
from codesign.morphology import generators

VERTEX_COUNTS = {"tetrahedron": 4, "octahedron": 6, "cube": 8, "icosahedron": 12, "dodecahedron": 20,
                 "rhombic_triacontahedron": 32}
# Angle between neighbouring vertices seen from the centre, in degrees.
MIN_ANGLES_DEG = {
    "tetrahedron": math.degrees(math.acos(-1.0 / 3.0)),
    "octahedron": 90.0,
    "cube": math.degrees(math.acos(1.0 / 3.0)),
    "icosahedron": math.degrees(math.atan(2.0)),
    "dodecahedron": math.degrees(math.acos(math.sqrt(5.0) / 3.0)),
}


def _raises(message: str):
    return pytest.raises(MorphologyError, match=f"^{re.escape(message)}$")


# --- polyhedra -------------------------------------------------------------------------------


def test_polyhedra_registry_is_complete():
    assert set(POLYHEDRA) == set(VERTEX_COUNTS)


@pytest.mark.parametrize("name", list(VERTEX_COUNTS))
def test_polyhedron_vertices(name):
    m = polyhedron(name)
    assert m.n_legs == VERTEX_COUNTS[name]
    np.testing.assert_allclose(np.linalg.norm(m.directions, axis=1), 1.0, atol=1e-15)
    assert m.min_leg_angle_rad() > math.radians(30)  # no duplicates
    np.testing.assert_allclose(m.directions.sum(axis=0), 0.0, atol=1e-13)  # centred
    # Every Platonic / Catalan layout has isotropic second moments: sum d d^T = n/3 I.
    np.testing.assert_allclose(m.directions.T @ m.directions, m.n_legs / 3.0 * np.eye(3), atol=1e-12)
    assert m.generator == "polyhedron" and m.spec == name and m.name == name
    if name in MIN_ANGLES_DEG:
        assert math.isclose(math.degrees(m.min_leg_angle_rad()), MIN_ANGLES_DEG[name], rel_tol=1e-12)
    # Every vertex has the same angle to its nearest neighbour (vertex-transitive), except the
    # rhombic triacontahedron (two kinds of vertex; checked below).
    if name != "rhombic_triacontahedron":
        g = m.directions @ m.directions.T
        np.fill_diagonal(g, -2.0)
        np.testing.assert_allclose(g.max(axis=1), g.max(), atol=1e-12)


@pytest.mark.parametrize("name", [n for n in VERTEX_COUNTS if n != "tetrahedron"])
def test_centrally_symmetric_polyhedra(name):
    d = polyhedron(name).directions
    nearest = np.min(np.linalg.norm(d[:, None, :] + d[None, :, :], axis=2), axis=1)
    np.testing.assert_allclose(nearest, 0.0, atol=1e-15)


def test_rhombic_triacontahedron_is_ico_plus_dual_dodecahedron():
    d = polyhedron("rhombic_triacontahedron").directions
    five, three = d[:12], d[12:]
    ang = np.degrees(np.arccos(np.clip(five @ three.T, -1, 1)))  # (12, 20)
    edge = ang.min()
    # Each 5-fold vertex has exactly 5 nearest 3-fold ones and each 3-fold vertex exactly 3
    # nearest 5-fold ones, all at one angle: the rhombic triacontahedron's edges.
    assert np.all(np.sum(np.isclose(ang, edge, atol=1e-9), axis=1) == 5)
    assert np.all(np.sum(np.isclose(ang, edge, atol=1e-9), axis=0) == 3)
    # Its 32 vertex directions are the N = 32 Thomson minimum (icosahedral 12 + 20).
    assert math.isclose(thomson_energy(d), KNOWN_THOMSON_MINIMA[32], abs_tol=1e-6)


def test_unknown_polyhedron():
    with _raises("unknown polyhedron 'sphere'; accepted: " + ", ".join(VERTEX_COUNTS)):
        polyhedron("sphere")


# --- Thomson ---------------------------------------------------------------------------------


def test_thomson_energy_matches_double_loop():
    d = random_directions(9, 4).directions
    ref = 0.0
    for i in range(len(d)):
        for j in range(i + 1, len(d)):
            ref += 1.0 / math.dist(d[i], d[j])
    assert math.isclose(thomson_energy(d), ref, rel_tol=1e-13)
    # Non-unit input is projected on the sphere first.
    assert math.isclose(thomson_energy(d * np.arange(1.0, 10.0)[:, None]), ref, rel_tol=1e-13)
    assert math.isclose(thomson_energy(polyhedron("octahedron").directions), 12 / math.sqrt(2) + 3 / 2, rel_tol=1e-14)


@pytest.mark.parametrize("n", sorted(KNOWN_THOMSON_MINIMA))
def test_thomson_reaches_known_minima(n):
    m = thomson(n)
    assert m.n_legs == n
    assert abs(thomson_energy(m.directions) - KNOWN_THOMSON_MINIMA[n]) < 1e-6
    assert math.isclose(m.params["energy"], thomson_energy(m.directions), rel_tol=1e-12)
    assert m.generator == "thomson" and m.seed == 0 and m.spec == f"thomson:{n}"


def test_known_minima_table():
    assert KNOWN_THOMSON_MINIMA == {12: 49.165253058, 20: 150.881568334, 32: 412.261274651, 40: 660.675278835}


def test_thomson_12_is_the_icosahedron():
    # The N = 12 minimum is the icosahedron (up to rotation), so it has the icosahedron's eta.
    assert math.isclose(dynamic_isotropy(thomson(12), "exact"), math.sqrt((5 + math.sqrt(5)) / 10), rel_tol=1e-7)


def test_thomson_is_deterministic_for_a_seed():
    for args in ((14, 3, 4), (20, 0, 12)):
        first = thomson(*args).directions.copy()
        generators._thomson_cached.cache_clear()  # recompute instead of returning the memo
        second = thomson(*args).directions
        np.testing.assert_array_equal(first, second)
    assert parse("thomson:14:3").spec == "thomson:14:3"


def _search_against_table(leg_counts):
    table = generators._thomson_table()
    assert sorted(table) == list(generators.THOMSON_TABLE_LEGS)  # packaged: every leg count it promises
    for n in leg_counts:
        energy, raw = generators._thomson_search(n, 0, 12)  # the search itself, never the table
        packaged, found = np.frombuffer(table[n][1]).reshape(n, 3), np.frombuffer(raw).reshape(n, 3)
        # The same legs in the same order, up to a proper rotation and the polish's tolerance. Where
        # the inertia tensor is (nearly) isotropic, as for the icosahedral 12 and 32, the inertia
        # frame the search rotates into is set by rounding, which differs between CPUs' kernels; and
        # L-BFGS stops where its gradient test passes, which rounding moves too (an AVX-512 machine
        # against the table: 7e-7 at 12 legs and 4e-3 at 32 before the rotation, at most 1.4e-7
        # after it, at 39 legs; energies equal to 1e-15). The table is what fixes thomson:N across
        # machines.
        rotation, _ = orthogonal_procrustes(found, packaged)
        assert np.linalg.det(rotation) > 0, f"{n} legs: a reflection, not a rotation"
        np.testing.assert_allclose(found @ rotation, packaged, rtol=0, atol=1e-6, err_msg=f"{n} legs")
        assert math.isclose(table[n][0], energy, rel_tol=1e-12)
        assert math.isclose(thomson(n).params["energy"], energy, rel_tol=1e-12)


def test_the_packaged_layouts_are_what_the_search_finds():
    """thomson:N at seed 0 and 12 starts reads the packaged table; the search gives the same layouts
    (here the study's leg counts; all of them in the slow test)."""
    _search_against_table([12, 20])


@pytest.mark.slow
def test_every_packaged_layout_is_what_the_search_finds():
    _search_against_table(generators.THOMSON_TABLE_LEGS)


def test_thomson_seed_changes_starts_not_quality():
    a, b = thomson(13, seed=1, n_starts=4), thomson(13, seed=2, n_starts=4)
    assert a.seed == 1 and b.seed == 2
    assert math.isclose(thomson_energy(a.directions), thomson_energy(b.directions), rel_tol=1e-6)


def test_thomson_validation():
    with _raises("thomson: leg count must be >= 4, got 3"):
        thomson(3)
    with _raises("thomson: leg count must be an integer, got 20.0"):
        thomson(20.0)  # type: ignore[arg-type]
    with _raises("thomson: leg count must be an integer, got True"):
        thomson(True)
    with _raises("thomson: n_starts must be >= 1, got 0"):
        thomson(20, n_starts=0)


# --- Fibonacci and random --------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 7, 20, 101])
def test_fibonacci(n):
    m = fibonacci(n)
    assert m.n_legs == n and m.spec == f"fibonacci:{n}" and m.generator == "fibonacci"
    np.testing.assert_allclose(np.linalg.norm(m.directions, axis=1), 1.0, atol=1e-15)
    # Equal-area bands: z evenly spaced in (-1, 1).
    np.testing.assert_allclose(m.directions[:, 2], 1.0 - (2.0 * np.arange(n) + 1.0) / n, atol=1e-15)
    assert parse(f"fibonacci:{n}") == m


def test_fibonacci_validation():
    with _raises("fibonacci: leg count must be >= 4, got 2"):
        fibonacci(2)


def test_random_is_deterministic_and_seeded():
    assert parse("random:12:5") == random_directions(12, 5) == parse("random:12:5")
    assert parse("random:12") == random_directions(12, 0)
    assert random_directions(12, 5) != random_directions(12, 6)
    m = random_directions(12, 5)
    assert m.seed == 5 and m.spec == "random:12:5" and m.generator == "random"


def test_random_is_uniform_on_the_sphere():
    d = random_directions(20000, 11).directions
    # Archimedes: each coordinate of a uniform point on the sphere is uniform on [-1, 1].
    for k in range(3):
        assert stats.kstest(d[:, k], stats.uniform(loc=-1, scale=2).cdf).pvalue > 1e-3
    assert np.linalg.norm(d.mean(axis=0)) < 4.0 / math.sqrt(len(d))


def test_random_validation():
    with _raises("random: leg count must be >= 4, got 1"):
        random_directions(1)


# --- perturbed and squashed ------------------------------------------------------------------


@given(st.integers(4, 30), st.integers(0, 1000), st.floats(0.0, 3.0))
@settings(max_examples=40)
def test_rotate_tangent_moves_along_great_circles(n, seed, scale):
    rng = np.random.default_rng(seed)
    d = random_directions(n, seed).directions
    t = rng.standard_normal((n, 3)) * scale
    out = rotate_tangent(d, t)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-14)
    t_tan = t - np.sum(t * d, axis=1, keepdims=True) * d
    angle = np.linalg.norm(t_tan, axis=1)
    moved = np.arccos(np.clip(np.sum(out * d, axis=1), -1, 1))
    keep = angle < math.pi - 1e-6  # beyond pi the great circle wraps around
    np.testing.assert_allclose(moved[keep], angle[keep], atol=1e-7)


def test_perturbed_zero_scale_is_the_base():
    for base in (polyhedron("dodecahedron"), thomson(20), random_directions(9, 2).with_force_limits(np.arange(1.0, 10.0))):
        p = perturbed(base, 0.0, seed=5)
        assert p == base  # bit for bit, force limits included
        assert p.generator == "perturbed" and p.seed == 5


def test_perturbed_is_seeded():
    base = thomson(20)
    assert perturbed(base, 0.2, 3) == perturbed(base, 0.2, 3)
    assert perturbed(base, 0.2, 3) != perturbed(base, 0.2, 4)


def test_perturbed_noise_has_the_requested_scale():
    base = fibonacci(2000)
    p = perturbed(base, 0.01, seed=1)
    angle = np.arccos(np.clip(np.sum(p.directions * base.directions, axis=1), -1, 1))
    # Two tangent components N(0, s^2): the angle is Rayleigh with mean s sqrt(pi / 2).
    assert math.isclose(angle.mean(), 0.01 * math.sqrt(math.pi / 2), rel_tol=0.05)


def test_larger_perturbation_lowers_mean_isotropy():
    base = thomson(20)
    scales = [0.0, 0.05, 0.15, 0.4]
    seeds = range(40)
    means, sems = [], []
    for s in scales:
        batch = np.stack([perturbed(base, s, seed).directions for seed in seeds])
        eta = dynamic_isotropy_batch(batch, "exact")
        means.append(eta.mean())
        sems.append(eta.std(ddof=1) / math.sqrt(len(eta)) if s > 0 else 0.0)
    for k in range(len(scales) - 1):
        # Strictly lower, by more than four combined standard errors.
        assert means[k] - means[k + 1] > 4.0 * math.hypot(sems[k], sems[k + 1]), (scales, means, sems)
    assert means[0] == pytest.approx(dynamic_isotropy(base, "exact"), abs=1e-15)


def test_perturbed_validation():
    base = polyhedron("cube")
    with _raises("perturbed: scale must be a non-negative number of radians, got -0.1"):
        perturbed(base, -0.1)
    with _raises("perturbed: scale must be a non-negative number of radians, got nan"):
        perturbed(base, float("nan"))


def test_squashed_lowers_isotropy_monotonically():
    base = thomson(20)
    assert squashed(base, 1.0) == base
    etas = [dynamic_isotropy(squashed(base, f), "exact") for f in (1.0, 0.8, 0.5, 0.2)]
    assert all(a > b + 0.05 for a, b in zip(etas, etas[1:])), etas
    m = squashed(base, 0.5)
    np.testing.assert_allclose(np.linalg.norm(m.directions, axis=1), 1.0, atol=1e-15)
    # Legs crowd towards the equator: |z| shrinks, never grows.
    assert np.all(np.abs(m.directions[:, 2]) <= np.abs(base.directions[:, 2]) + 1e-15)
    assert m.generator == "squashed" and m.params["factor"] == 0.5 and m.params["base"] == "thomson:20"


@pytest.mark.parametrize("factor", [0.0, -0.5, 1.5, float("inf")])
def test_squashed_validation(factor):
    with _raises(f"squashed: factor must be in (0, 1], got {factor}"):
        squashed(polyhedron("cube"), factor)


# --- parse -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(VERTEX_COUNTS))
def test_parse_polyhedra(name):
    assert parse(name) == polyhedron(name)
    assert parse(f"  {name.upper()} ") == polyhedron(name)


def test_parse_every_form(tmp_path):
    assert parse("thomson:20") == thomson(20)
    assert parse("thomson:20:3") == thomson(20, seed=3)
    assert parse("fibonacci:9") == fibonacci(9)
    assert parse("random:12") == random_directions(12)
    assert parse("random:12:7") == random_directions(12, 7)

    p = parse("perturbed:thomson:20:0.3:7")
    assert p == perturbed(thomson(20), 0.3, seed=7)
    assert p.seed == 7 and p.params["base"] == "thomson:20" and p.params["scale_rad"] == 0.3
    assert parse("perturbed:dodecahedron:0.1") == perturbed(polyhedron("dodecahedron"), 0.1, seed=0)
    assert parse("perturbed:dodecahedron:0.1:4") == perturbed(polyhedron("dodecahedron"), 0.1, seed=4)
    assert parse("perturbed:thomson:20:0.3") == perturbed(thomson(20), 0.3, seed=0)
    # An integer scale with no seed: thomson:20 is the base, 1 the scale.
    assert parse("perturbed:thomson:20:1") == perturbed(thomson(20), 1.0, seed=0)
    assert parse("perturbed:random:12:5:0.2:3") == perturbed(random_directions(12, 5), 0.2, seed=3)
    assert parse("perturbed:thomson:20:3:0.3:7") == perturbed(thomson(20, seed=3), 0.3, seed=7)
    assert parse("squashed:cube:0.5") == squashed(polyhedron("cube"), 0.5)
    assert parse("squashed:thomson:20:0.5") == squashed(thomson(20), 0.5)
    assert parse("squashed:perturbed:thomson:20:0.3:7:0.5") == squashed(perturbed(thomson(20), 0.3, 7), 0.5)

    m = random_directions(6, 1)
    for suffix in (".json", ".npy", ".csv"):
        path = save(m, tmp_path / f"legs{suffix}")
        assert parse(str(path)) == m
        assert parse(path) == m


@given(st.sampled_from(["dodecahedron", "thomson:12", "random:9:4", "fibonacci:10"]),
       st.floats(0.0, 2.0, allow_subnormal=False), st.integers(0, 10**6), st.floats(0.01, 1.0))
@settings(max_examples=40)
def test_spec_rebuilds_the_morphology(base_spec, scale, seed, factor):
    for m in (parse(base_spec), perturbed(parse(base_spec), scale, seed), squashed(perturbed(parse(base_spec), scale, seed), factor)):
        assert parse(m.spec) == m, m.spec


SPEC_ERRORS = [
    ("", f"empty morphology spec; accepted: {ACCEPTED_SPECS}"),
    ("sphere", f"unknown morphology 'sphere'; accepted: {ACCEPTED_SPECS}"),
    ("thomson", "'thomson': expected thomson:N[:SEED]"),
    ("thomson:20:1:2", "'thomson:20:1:2': expected thomson:N[:SEED]"),
    ("thomson:x", "thomson: leg count must be an integer, got 'x'"),
    ("thomson:3", "thomson: leg count must be >= 4, got 3"),
    ("thomson:2.5", "thomson: leg count must be an integer, got '2.5'"),
    ("thomson:20:x", "thomson seed must be an integer, got 'x'"),
    ("fibonacci", "'fibonacci': expected fibonacci:N"),
    ("fibonacci:8:1", "'fibonacci:8:1': expected fibonacci:N"),
    ("fibonacci:y", "fibonacci: leg count must be an integer, got 'y'"),
    ("random", "'random': expected random:N[:SEED]"),
    ("random:0", "random: leg count must be >= 4, got 0"),
    ("random:8:z", "random seed must be an integer, got 'z'"),
    ("dodecahedron:3", "'dodecahedron:3': polyhedron 'dodecahedron' takes no arguments"),
    ("cube:1:2", "'cube:1:2': polyhedron 'cube' takes no arguments"),
    ("perturbed:cube", "'perturbed:cube': expected perturbed:BASE:SCALE[:SEED]"),
    ("perturbed:cube:x", "perturbed scale must be a number, got 'x'"),
    ("perturbed:cube:x:3", "perturbed scale must be a number, got 'x'"),
    ("perturbed:cube:-0.1", "perturbed: scale must be a non-negative number of radians, got -0.1"),
    ("perturbed:thomson:20:-0.3:7", "perturbed: scale must be a non-negative number of radians, got -0.3"),
    ("perturbed:sphere:0.1:2", f"unknown morphology 'sphere'; accepted: {ACCEPTED_SPECS}"),
    ("perturbed:thomson:x:0.1:2", "thomson: leg count must be an integer, got 'x'"),
    ("squashed:cube", "'squashed:cube': expected squashed:BASE:FACTOR"),
    ("squashed:cube:q", "squashed factor must be a number, got 'q'"),
    ("squashed:cube:2", "squashed: factor must be in (0, 1], got 2.0"),
    ("squashed:sphere:0.5", f"unknown morphology 'sphere'; accepted: {ACCEPTED_SPECS}"),
]


@pytest.mark.parametrize(("spec", "message"), SPEC_ERRORS, ids=[s or "empty" for s, _ in SPEC_ERRORS])
def test_parse_errors(spec, message):
    with _raises(message):
        parse(spec)


def test_parse_file_errors(tmp_path):
    missing = tmp_path / "missing.json"
    with _raises(f"{missing}: no such file; accepted: {ACCEPTED_SPECS}"):
        parse(str(missing))
    other = tmp_path / "legs.txt"
    other.write_text("1 0 0\n")
    with _raises(f"{other}: unsupported file type .txt; expected .json, .npy or .csv"):
        parse(str(other))


def test_accepted_specs_lists_every_generator():
    for name in VERTEX_COUNTS:
        assert name in ACCEPTED_SPECS
    for form in ("thomson:N[:SEED]", "fibonacci:N", "random:N[:SEED]", "perturbed:BASE:SCALE[:SEED]",
                 "squashed:BASE:FACTOR", ".json/.npy/.csv"):
        assert form in ACCEPTED_SPECS


# --- mass model ------------------------------------------------------------------------------


def test_argus_mass_model():
    assert math.isclose(ARGUS.total_kg(20), 23.0, rel_tol=1e-12)
    assert math.isclose(ARGUS.core_kg(20), 17.0, rel_tol=1e-12)
    assert math.isclose(ARGUS.core_kg(12), 11.64, rel_tol=1e-12)
    assert math.isclose(ARGUS.total_kg(12), 11.64 + 12 * 0.30, rel_tol=1e-12)
    assert ARGUS.leg_moving_kg == 0.30
    assert ARGUS.core_inertia_kgm2(20) == pytest.approx((0.9, 0.9, 0.95), rel=1e-12)
    assert ARGUS.core_inertia_kgm2(12) == pytest.approx(tuple(11.64 / 17.0 * i for i in (0.9, 0.9, 0.95)), rel=1e-12)



def test_band_compresses_z_keeps_azimuths_and_lowers_isotropy():
    from codesign.isotropy import dynamic_isotropy
    from codesign.morphology import band, fibonacci, parse

    base = fibonacci(32)
    m = band(base, 0.3)
    assert np.abs(m.directions[:, 2]).max() <= 0.3 + 1e-12
    np.testing.assert_allclose(np.arctan2(m.directions[:, 1], m.directions[:, 0]),
                               np.arctan2(base.directions[:, 1], base.directions[:, 0]), atol=1e-12)
    assert parse(m.spec) == m and m.spec == "band:fibonacci:32:0.3"
    np.testing.assert_allclose(band(base, 1.0).directions, base.directions, atol=1e-15)
    assert dynamic_isotropy(m) < 0.5 * dynamic_isotropy(base)
    with pytest.raises(MorphologyError, match=r"^band: height must be in \(0, 1\], got 0.0$"):
        band(base, 0.0)
    with pytest.raises(MorphologyError, match=r"^'band:dodecahedron': expected band:BASE:HEIGHT$"):
        parse("band:dodecahedron")


def _two_legs_more(call: generators.GeneratorCall) -> "object":
    """``plus2:BASE``: BASE with the two poles added (a generator defined outside the package)."""
    base = call.base(":".join(call.args))
    return generators.Morphology(np.vstack([base.directions, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]]),
                                 name=f"plus2-{base.n_legs}", generator="plus2",
                                 params={"spec": f"plus2:{base.spec}"})


def test_a_registered_generator_is_a_spec_and_a_base_and_is_listed():
    with generators.GENERATORS.scope():
        generators.register_generator("plus2", _two_legs_more, usage="plus2:BASE", origin="tests")
        m = parse("plus2:thomson:20")
        assert m.n_legs == 22 and parse(m.spec) == m
        assert parse("squashed:plus2:cube:0.5").n_legs == 10
        assert "plus2:BASE" in generators.accepted_specs() and generators.GENERATORS.origin("plus2") == "tests"
        assert ACCEPTED_SPECS == generators.ACCEPTED_SPECS  # the built-in forms, fixed at import
        with pytest.raises(MorphologyError, match=r"unknown morphology 'plus:cube'; .* \(did you mean 'plus2'\?\)"):
            parse("plus:cube")
    with pytest.raises(MorphologyError, match="unknown morphology 'plus2:cube'"):
        parse("plus2:cube")


@pytest.mark.parametrize("name", ["Thomson2", "a:b", "legs.json", "", " x"])
def test_a_generator_name_that_parse_could_not_reach_is_refused(name):
    with generators.GENERATORS.scope(), pytest.raises(UserError, match="generator name"):
        generators.register_generator(name, _two_legs_more)


def test_a_generator_name_is_registered_once():
    with generators.GENERATORS.scope():
        with pytest.raises(UserError, match=r"generator 'thomson' is already registered, built in "
                                                             r"\(codesign.morphology.generators\); .* cannot replace it"):
            generators.register_generator("thomson", _two_legs_more, replace=True)
        generators.register_generator("plus2", _two_legs_more)
        with pytest.raises(UserError, match=r"generator 'plus2' is already registered, by "
                                                             r"\S*test_morphology_generators \(replace=True"):
            generators.register_generator("plus2", lambda call: parse("cube"))
        generators.register_generator("plus2", lambda call: parse("cube"), replace=True)  # its own name: allowed
        assert parse("plus2").name == "cube"
    assert parse("thomson:20") == thomson(20)
