"""Property-based tests of the spec loader and the morphology parser: whatever the input,
a clean :class:`UserError` or a valid result, never a traceback, and a bounded peak of Python
allocations (tracemalloc, which numpy reports to) before the input is refused."""

from __future__ import annotations

import os
import tempfile
import tracemalloc
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from codesign.errors import UserError
from codesign.morphology import Morphology, parse
from codesign.config import load_yaml_text
from codesign.study.spec import StudySpec, load_spec

#: Peak of traced allocations allowed per input: far below the issue's 2 GiB goal, far above what
#: reading a spec needs (a few MB), so a size that slips through its limit fails here.
PEAK_BYTES = 256 * 2**20

SPACE = "leg_counts: [12, 20]\nfamilies:\n  - {type: perturbed, base: fibonacci, scale_rad: [0.0, 0.4]}\n"
TOP_KEYS = ["seed", "n_trials", "sampler", "objectives", "surrogate", "tasks", "training", "evaluation", "executor",
            "storage", "output", "task_overrides", "references", "audit"]
INNER_KEYS = ["type", "options", "metric", "task", "direction", "metrics", "n_directions", "prune", "eta_min", "quotas",
              "bins", "range", "per_bin", "episodes", "population", "sim_steps", "max_wall_s", "workers",
              "cpus_per_trial", "seed", "flat", "duration_s", "n_startup_trials", "mpc_episodes", "size"]
# No ':' in generated text: a storage URL with a host would make the check try to connect.
TEXT = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789 ._-/", max_size=12)
SCALARS = (st.none() | st.booleans() | st.integers(min_value=-(10**40), max_value=10**40)
           | st.floats(allow_nan=True, allow_infinity=True) | TEXT | st.sampled_from(INNER_KEYS + ["flat", "eta", "tpe"]))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.sampled_from(INNER_KEYS) | TEXT, inner, max_size=4), max_leaves=16)
HUGE = st.sampled_from([10**9, 10**12, 10**30, 1e9, 1e300, float("inf"), float("nan"), -1, 0, 2**63, 10**400])
SETTINGS = settings(max_examples=50, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "space.yaml").write_text(SPACE)
        old = os.getcwd()
        os.chdir(root)  # relative outputs resolve (and their writability is probed) in here
        try:
            yield root
        finally:
            os.chdir(old)


def _bounded(call):
    """``call()``'s result or the UserError it raised, and the peak of traced allocations."""
    tracemalloc.start()
    try:
        try:
            result = call()
        except UserError as exc:
            result = exc
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return result, peak


def _load(folder: Path, data: dict, overrides=()) -> object:
    path = folder / "t.yaml"
    path.write_text(yaml.safe_dump({"name": "t", "search_space": "space.yaml", **data}, sort_keys=False))
    return load_spec(path, list(overrides))


def _clean(result) -> None:
    assert isinstance(result, (StudySpec, UserError)), result
    if isinstance(result, UserError):
        text = str(result)
        assert text and "\n" not in text and "Traceback" not in text


@SETTINGS
@given(st.dictionaries(st.sampled_from(TOP_KEYS), VALUES, max_size=5))
def test_any_spec_mapping_is_read_or_refused_in_one_line(folder, data):
    result, peak = _bounded(lambda: _load(folder, data))
    _clean(result)
    assert peak < PEAK_BYTES


@SETTINGS
@given(st.sampled_from(["evaluation.episodes", "training.episodes", "training.population", "training.val_episodes",
                        "surrogate.n_directions", "n_trials", "executor.workers", "executor.cpus_per_trial",
                        "surrogate.prune.eta_min", "training.max_wall_s", "training.episode_s",
                        "task_overrides.flat.duration_s", "surrogate.prune.quotas.bins", "search_space.leg_counts"]),
       HUGE)
def test_huge_and_non_finite_settings_are_refused_before_allocation(folder, key, value):
    text = yaml.safe_dump(value).strip().removesuffix("...").strip()
    if key == "search_space.leg_counts":
        text = f"[{text}]"
    result, peak = _bounded(lambda: _load(folder, {"tasks": ["flat"]}, [f"{key}={text}"]))
    _clean(result)
    if isinstance(result, StudySpec):  # a finite value some key may take (eta_min: 1e9 prunes all, but is a number)
        assert value == value and abs(value) != float("inf")
        assert key not in ("evaluation.episodes", "training.population", "surrogate.n_directions") or value <= 10**6
    assert peak < PEAK_BYTES


YAML_ALPHABET = st.sampled_from(list("abc:-[]{}&*!|>'\"#%@`,? \n\t") + ["*a", "&a", "<<: ", "1e400", ".nan", "name: t\n"])


@SETTINGS
@given(st.lists(YAML_ALPHABET, max_size=60).map("".join))
def test_any_yaml_text_is_read_or_refused_in_one_line(folder, text):
    path = folder / "raw.yaml"
    path.write_text("search_space: space.yaml\n" + text)
    result, peak = _bounded(lambda: load_spec(path))
    _clean(result)
    assert peak < PEAK_BYTES


def test_an_alias_bomb_is_refused_before_it_expands():
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 12)]
    tracemalloc.start()
    try:
        with pytest.raises(yaml.YAMLError, match="at most 1000000 YAML nodes with aliases expanded"):
            load_yaml_text("\n".join(lines))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20


def test_a_small_alias_still_reads():
    assert load_yaml_text("a: &x [1, 2]\nb: *x\n") == {"a": [1, 2], "b": [1, 2]}


TOKENS = st.sampled_from(["thomson", "fibonacci", "random", "perturbed", "band", "squashed", "cube", "dodecahedron",
                          "tetrahedron", "x", "", "-1", "0", "3", "4", "5", "12", "20", "129", "1000000", "1e3", "nan",
                          "inf", "0.1", "0.5", "2", "abc", "9" * 400, "99999999999"])


@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(TOKENS, min_size=1, max_size=8).map(":".join))
def test_any_morphology_spec_is_built_or_refused_in_one_line(spec):
    result, peak = _bounded(lambda: parse(spec))
    assert isinstance(result, (Morphology, UserError)), result
    if isinstance(result, Morphology):
        assert 4 <= result.n_legs <= 128
    else:
        assert "\n" not in str(result)
    assert peak < PEAK_BYTES
