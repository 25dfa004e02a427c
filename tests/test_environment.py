"""The numerical environment a run records, and how two records are compared."""

from __future__ import annotations

import json

from codesign.environment import NUMERIC_PACKAGES, environment_changes, numerical_environment

CPUINFO = """\
processor\t: 0
model name\t: Some CPU 9000
flags\t\t: fpu sse sse2 sse4_2 avx avx2 fma avx512f
processor\t: 1
model name\t: Some CPU 9000
flags\t\t: fpu sse sse2 sse4_2 avx avx2 fma avx512f
"""


def test_environment_names_cpu_simd_and_numeric_packages(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text(CPUINFO)
    env = numerical_environment(info)
    assert env["cpu"] == "Some CPU 9000" and env["simd"] == ["sse4_2", "avx", "avx2", "fma", "avx512f"]
    assert set(env["packages"]) == set(NUMERIC_PACKAGES)
    assert env["packages"]["numpy"] and env["packages"]["cmaes"]  # installed here: a version string
    assert json.loads(json.dumps(env)) == env


def test_environment_without_cpuinfo_still_names_a_cpu(tmp_path):
    env = numerical_environment(tmp_path / "missing")
    assert env["simd"] == [] and isinstance(env["cpu"], str)


def test_changes_name_each_differing_entry():
    old = {"cpu": "A", "simd": ["avx2"], "packages": {"numpy": "2.0", "mujoco": "3.2"}}
    new = {"cpu": "A", "simd": ["avx2", "avx512f"], "packages": {"numpy": "2.0", "mujoco": "4.1"}}
    assert environment_changes(old, new) == ["packages.mujoco: 3.2 -> 4.1", "simd: ['avx2'] -> ['avx2', 'avx512f']"]
    assert environment_changes(new, new) == []
