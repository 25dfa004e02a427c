"""The numerical environment a run records, and how two records are compared."""

from __future__ import annotations

import json

from codesign.environment import (
    NUMERIC_PACKAGES,
    environment_changes,
    environment_id,
    numerical_environment,
    process_environment,
    worker_note,
)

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


def test_an_environment_id_names_the_record_not_its_key_order():
    env = {"cpu": "A", "simd": ["avx2"], "packages": {"numpy": "2.0", "mujoco": "3.2"}}
    same = {"packages": {"mujoco": "3.2", "numpy": "2.0"}, "simd": ["avx2"], "cpu": "A"}
    assert environment_id(env) == environment_id(same) and len(environment_id(env)) == 12
    assert environment_id({**env, "cpu": "B"}) != environment_id(env)


def test_a_process_reports_its_own_environment_and_a_caller_cannot_change_the_cached_one():
    key, record = process_environment()
    assert record == numerical_environment() and key == environment_id(record)
    record["cpu"] = "changed by a caller"
    assert process_environment()[1]["cpu"] != "changed by a caller"


def test_a_worker_note_names_trial_worker_changes_and_where_the_rows_say_it():
    driver = {"cpu": "A", "packages": {"mujoco": "3.2"}}
    worker = {"cpu": "B", "packages": {"mujoco": "3.2"}}
    text = worker_note(7, "node-2", driver, environment_id(worker), worker)
    assert "trial 7" in text and "node-2" in text and "cpu: A -> B" in text and environment_id(worker) in text
    assert "\n" not in text
