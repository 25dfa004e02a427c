"""surrogate_report: every metric a study stores, consistent with the functions behind it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from codesign.isotropy import SURROGATE_METRICS, analytic_ellipsoid, isotropy, surrogate_report
from codesign.morphology import ARGUS, parse, polyhedron, thomson_energy


def test_report_of_the_dodecahedron():
    m = polyhedron("dodecahedron")
    r = surrogate_report(m)
    assert set(SURROGATE_METRICS) <= set(r)
    for key in SURROGATE_METRICS:
        assert isinstance(r[key], float) and math.isfinite(r[key]), key
    assert r["n_legs"] == 20 and r["n_directions"] == 2048 and r["name"] == "dodecahedron" and r["spec"] == "dodecahedron"
    assert round(r["eta"], 2) == 0.91
    assert math.isclose(r["eta_exact"], math.sqrt(5 / 6), rel_tol=1e-12)
    s = isotropy(m)
    assert (r["a_min"], r["a_max"]) == (s.a_min, s.a_max)
    assert r["a_min_exact"] <= r["a_min"] and r["a_max"] <= r["a_max_exact"]
    assert r["disturbance_bound_n"] == r["a_min_exact"]
    assert r["eta_ellipsoid"] == pytest.approx(1.0, abs=1e-12)
    assert r["eta_mvee"] == pytest.approx(1.0, abs=1e-4)
    np.testing.assert_allclose(r["ellipsoid_eigenvalues"], 20 * 375.0**2 / 3, rtol=1e-12)
    assert r["thomson_energy"] == thomson_energy(m.directions)
    assert math.isclose(r["min_leg_angle_deg"], math.degrees(m.min_leg_angle_rad()), rel_tol=1e-12)
    assert r["robot_mass_kg"] == ARGUS.total_kg(20)
    assert math.isclose(r["a_min_exact_mps2"], r["a_min_exact"] / ARGUS.total_kg(20), rel_tol=1e-12)
    json.dumps(r)  # JSON-ready as promised


def test_report_options():
    m = parse("perturbed:thomson:20:0.3:7")
    r = surrogate_report(m, n_directions=512, mvee=False)
    assert "eta_mvee" not in r and r["n_directions"] == 512
    assert r["eta"] == isotropy(m, "sampled", 512).eta
    assert r["eta_ellipsoid"] == analytic_ellipsoid(m).eta
    rotor = surrogate_report(polyhedron("cube"), mvee=False, kind="rotor")
    assert math.isclose(rotor["eta_exact"], 1 / math.sqrt(2), rel_tol=1e-12)
    assert math.isclose(rotor["a_max_exact"], surrogate_report(polyhedron("cube"), mvee=False)["a_max_exact"] / 2, rel_tol=1e-12)
