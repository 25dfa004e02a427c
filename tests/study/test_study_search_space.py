"""Search spaces: each family's sampling, parameter names, constraints, the grid and file errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import optuna
import pytest

from codesign.errors import SpecError
from codesign.isotropy import dynamic_isotropy, dynamic_isotropy_batch
from codesign.morphology import fibonacci, perturbed, polyhedron, squashed, thomson
from codesign.study.search_space import FOOT_CONTACT_ANGLE_DEG, band, load_search_space

from study_fixtures import assert_names_key_and_value

REPO = Path(__file__).resolve().parents[2]

optuna.logging.set_verbosity(optuna.logging.WARNING)


def space(tmp_path: Path, text: str):
    path = tmp_path / "space.yaml"
    path.write_text(text)
    return load_search_space(path)


def sample(sp, n: int = 1, seed: int = 0):
    """``n`` (trial, morphology) pairs drawn with a seeded random sampler."""
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed))
    out = []
    for i in range(n):
        trial = study.ask()
        out.append((trial, sp.sample(trial, 100 + i)))
        study.tell(trial, 0.0)
    return out


def test_foot_contact_angle_is_where_retracted_feet_touch():
    # Two balls of radius 0.06 m whose centres sit 0.415 m from the body centre touch when the
    # chord between the centres, 2 R sin(theta / 2), equals 2 r.
    theta = math.radians(FOOT_CONTACT_ANGLE_DEG)
    assert 2 * 0.415 * math.sin(theta / 2) == pytest.approx(2 * 0.06, rel=1e-12)
    assert FOOT_CONTACT_ANGLE_DEG == pytest.approx(16.63, abs=0.01)


def test_perturbed_family_params_and_seed(tmp_path):
    sp = space(tmp_path, "leg_counts: [12, 20]\nfamilies:\n  - type: perturbed\n    base: fibonacci\n    scale_rad: [0.0, 0.4]\n")
    assert sp.param_types() == {"n_legs": "int", "perturbed_scale_rad": "float"}
    for trial, m in sample(sp, 6):
        assert set(trial.params) == {"n_legs", "perturbed_scale_rad"} and m.n_legs == trial.params["n_legs"]
        expect = perturbed(fibonacci(m.n_legs), trial.params["perturbed_scale_rad"], trial.number + 100)
        np.testing.assert_array_equal(m.directions, expect.directions)
        assert m.seed == trial.number + 100 and m.generator == "perturbed"
    (_, a), = sample(sp, 1, seed=3)
    (_, b), = sample(sp, 1, seed=3)
    assert a == b


def test_fixed_values_are_not_parameters(tmp_path):
    sp = space(tmp_path, "leg_counts: [20]\nfamilies:\n  - type: squashed\n    factor: 0.5\n")
    assert sp.param_types() == {"n_legs": "int"}
    (trial, m), = sample(sp)
    assert trial.params == {"n_legs": 20}
    np.testing.assert_array_equal(m.directions, squashed(fibonacci(20), 0.5).directions)


def test_free_family_is_two_angles_per_leg(tmp_path):
    sp = space(tmp_path, "leg_counts: [6, 8]\nfamilies:\n  - type: free\n")
    assert set(sp.param_types()) == {"n_legs"} | {f"free_{k}_{i}" for k in ("z", "azimuth") for i in range(8)}
    for trial, m in sample(sp, 4):
        n = m.n_legs
        assert len(trial.params) == 1 + 2 * n
        z = np.array([trial.params[f"free_z_{i}"] for i in range(n)])
        phi = np.array([trial.params[f"free_azimuth_{i}"] for i in range(n)])
        np.testing.assert_allclose(m.directions[:, 2], z, atol=1e-12)
        np.testing.assert_allclose(np.arctan2(m.directions[:, 1], m.directions[:, 0]), phi, atol=1e-9)


def test_thomson_and_polyhedra_families(tmp_path):
    sp = space(tmp_path, "leg_counts: [6, 8]\nfamilies:\n  - type: thomson\n  - type: polyhedra\n    names: [dodecahedron, cube]\n")
    assert sp.param_types() == {"family": "str", "n_legs": "int", "polyhedra_polyhedron": "str"}
    assert sp.leg_count_values() == (6, 8, 20)
    for trial, m in sample(sp, 12):
        if trial.params["family"] == "thomson":
            assert m == thomson(trial.params["n_legs"])
        else:
            assert "n_legs" not in trial.params  # the polyhedron fixes the leg count
            assert m == polyhedron(trial.params["polyhedra_polyhedron"])
    assert sp.grid() == {"family": ["thomson", "polyhedra"], "n_legs": [6, 8], "polyhedra_polyhedron": ["dodecahedron", "cube"]}


def test_leg_count_range(tmp_path):
    sp = space(tmp_path, "leg_counts: {low: 6, high: 12, step: 3}\nfamilies: [{type: thomson}]\n")
    assert sp.leg_counts.values == (6, 9, 12)
    assert {m.n_legs for _, m in sample(sp, 15)} == {6, 9, 12}


def test_band_compresses_z_and_keeps_azimuths():
    base = fibonacci(32)
    m = band(base, 0.3)
    assert np.abs(m.directions[:, 2]).max() <= 0.3 + 1e-12
    np.testing.assert_allclose(m.directions[:, 2], 0.3 * base.directions[:, 2])
    np.testing.assert_allclose(np.arctan2(m.directions[:, 1], m.directions[:, 0]),
                               np.arctan2(base.directions[:, 1], base.directions[:, 0]), atol=1e-12)
    np.testing.assert_allclose(band(base, 1.0).directions, base.directions, atol=1e-15)
    etas = [dynamic_isotropy(band(base, h)) for h in (0.3, 0.5, 0.7, 0.9)]
    assert etas == sorted(etas) and etas[0] < 0.3 < 0.8 < etas[-1]
    pole = band(polyhedron("octahedron"), 0.5)  # legs on the z axis: north to azimuth 0, south to pi
    np.testing.assert_allclose(pole.directions[[2, 5]], [[math.sqrt(0.75), 0.0, 0.5], [-math.sqrt(0.75), 0.0, -0.5]])
    assert m.generator == "band" and m.spec == f"band:{base.spec}:0.3"


def test_squashed_and_band_take_optional_noise(tmp_path):
    sp = space(tmp_path, "leg_counts: [12]\nfamilies:\n  - type: band\n    height: [0.3, 0.9]\n    scale_rad: [0.0, 0.05]\n")
    for trial, m in sample(sp, 3):
        base = perturbed(fibonacci(12), trial.params["band_scale_rad"], 100 + trial.number)
        np.testing.assert_allclose(m.directions, band(base, trial.params["band_height"]).directions)


def test_grid_needs_discrete_parameters(tmp_path):
    sp = space(tmp_path, "leg_counts: [12]\nfamilies:\n  - type: perturbed\n    scale_rad: [0.0, 0.1]\n")
    with pytest.raises(ValueError, match=r"^family 'perturbed' has continuous parameters \(scale_rad\)$"):
        sp.grid()


def test_constraint_default_and_override(tmp_path):
    assert space(tmp_path, "leg_counts: [12]\nfamilies: [{type: thomson}]\n").constraints.min_leg_angle_deg == FOOT_CONTACT_ANGLE_DEG
    sp = space(tmp_path, "leg_counts: [12]\nfamilies: [{type: thomson}]\nconstraints: {min_leg_angle_deg: 30}\n")
    assert sp.constraints.min_leg_angle_deg == 30.0


SPACE_ERRORS = [
    ("leg_counts: [12]\nfamilies:\n  - scale_rad: 0.1\n",
     "s.yaml: families[0].type: one of free, thomson, polyhedra, perturbed, squashed, band, got nothing"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n    base: thompson\n    scale_rad: 0.1\n",
     "s.yaml: families[0].base: one of thomson, fibonacci, random, tetrahedron, octahedron, cube, icosahedron, "
     "dodecahedron, rhombic_triacontahedron (did you mean 'thomson'?), got 'thompson'"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n    scale_rad: [0.5, 0.1]\n",
     "s.yaml: families[0].scale_rad: finite bounds with low <= high, got [0.5, 0.1]"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n    scale_rad: wide\n",
     "s.yaml: families[0].scale_rad: a number, [low, high] or {low: .., high: .., log: ..}, got 'wide'"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n    scale_rad: {low: 0.0, high: 0.5, log: true}\n",
     "s.yaml: families[0].scale_rad: low > 0 for a log range, got {low: 0.0, high: 0.5, log: true}"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n    scale_rad: [0.0, 4.0]\n",
     "s.yaml: families[0].scale_rad: radians in [0, pi], got [0.0, 4.0]"),
    ("leg_counts: [12]\nfamilies:\n  - type: squashed\n    factor: [0.0, 1.0]\n",
     "s.yaml: families[0].factor: factors in (0, 1], got [0.0, 1.0]"),
    ("leg_counts: [12]\nfamilies:\n  - type: band\n    height: [0.5, 1.5]\n",
     "s.yaml: families[0].height: heights in (0, 1], got [0.5, 1.5]"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n",
     "s.yaml: families[0].scale_rad: a number, [low, high] or {low: .., high: .., log: ..}, got nothing"),
    ("leg_counts: [12]\nfamilies:\n  - type: perturbed\n    scale_rad: 0.1\n    factor: 0.5\n",
     "s.yaml: families[0].factor: one of the keys type, name, base, scale_rad, got unknown key 'factor'"),
    ("leg_counts: [3, 12]\nfamilies: [{type: thomson}]\n",
     "s.yaml: leg_counts: a non-empty list of distinct leg counts >= 4, got [3, 12]"),
    ("leg_counts: [12, 12]\nfamilies: [{type: thomson}]\n",
     "s.yaml: leg_counts: a non-empty list of distinct leg counts >= 4, got [12, 12]"),
    ("leg_counts: twelve\nfamilies: [{type: thomson}]\n",
     "s.yaml: leg_counts: a list of leg counts >= 4 or {low: .., high: .., step: ..}, got 'twelve'"),
    ("leg_counts: {low: 40, high: 6}\nfamilies: [{type: thomson}]\n",
     "s.yaml: leg_counts: 4 <= low <= high and step >= 1, got {low: 40, high: 6}"),
    ("families: [{type: thomson}]\n", "s.yaml: leg_counts: leg counts for the thomson family, got nothing"),
    ("leg_counts: [12]\nfamilies:\n  - type: thomson\n  - type: thomson\n",
     "s.yaml: families[1].name: a name no other family uses (nor n_legs, family), got 'thomson'"),
    ("families:\n  - type: polyhedra\n    names: [dodecahedron, icosahedrn]\n",
     "s.yaml: families[0].names[1]: one of tetrahedron, octahedron, cube, icosahedron, dodecahedron, "
     "rhombic_triacontahedron (did you mean 'icosahedron'?), got 'icosahedrn'"),
    ("families:\n  - type: polyhedra\n    names: []\n", "s.yaml: families[0].names: a non-empty list of polyhedra, got []"),
    ("leg_counts: [12]\nfamilies: []\n", "s.yaml: families: a non-empty list of families, got []"),
    ("leg_counts: [12]\nfamilies:\n  - thomson\n",
     "s.yaml: families[0]: a mapping with a type (free, thomson, polyhedra, perturbed, squashed, band), got 'thomson'"),
    ("leg_counts: [12]\nfamilies: [{type: thomson}]\nconstraints: {min_leg_angle_deg: 200}\n",
     "s.yaml: constraints.min_leg_angle_deg: a number in [0, 180), got 200"),
    ("leg_counts: [12]\nfamilies:\n  - type: thomson\n   bad: 1\n",
     "s.yaml: line 4: valid YAML, got expected <block end>, but found '<block mapping start>'"),
    ("leg_count: [12]\nfamilies: [{type: thomson}]\n",
     "s.yaml: leg_count: one of the keys description, leg_counts, families, constraints (did you mean 'leg_counts'?), "
     "got unknown key 'leg_count'"),
]


@pytest.mark.parametrize("text, message", SPACE_ERRORS, ids=[str(i) for i in range(len(SPACE_ERRORS))])
def test_search_space_errors(tmp_path, monkeypatch, text, message):
    monkeypatch.chdir(tmp_path)
    Path("s.yaml").write_text(text)
    with pytest.raises(SpecError) as info:
        load_search_space("s.yaml")
    assert_names_key_and_value(str(info.value), message)


def test_missing_search_space_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SpecError) as info:
        load_search_space("nope.yaml")
    assert str(info.value) == "nope.yaml: an existing search-space file, got no such file"


def test_redundancy_space_reaches_every_quota_bin_at_every_leg_count():
    """The shipped space can fill even quotas of eta over [0.25, 0.93] with feet apart (measured, not assumed)."""
    sp = load_search_space(REPO / "search_spaces" / "redundancy.yaml")
    assert sp.constraints.min_leg_angle_deg == 16.6
    drawn = sample(sp, 1200, seed=5)
    by_n: dict[int, list] = {12: [], 20: [], 32: []}
    for _, m in drawn:
        by_n[m.n_legs].append(m)
    edges = np.linspace(0.25, 0.93, 9)
    for n, morphs in by_n.items():
        feasible = [m for m in morphs if math.degrees(m.min_leg_angle_rad()) >= 16.6]
        eta = dynamic_isotropy_batch(np.stack([m.directions for m in feasible]))
        counts, _ = np.histogram(eta, edges)
        # at least ~1.5% of this leg count's candidates land in every bin (the 32-leg bottom bin is the rarest)
        assert counts.min() >= 0.015 * len(morphs), (n, counts.tolist(), len(morphs))
        assert eta.min() < 0.25
        assert eta.max() >= {12: 0.845, 20: 0.9, 32: 0.93}[n]
