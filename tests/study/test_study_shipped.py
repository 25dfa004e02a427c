"""The shipped studies load and say what the issue asks; the reference page covers every key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.search_space import FAMILIES
from codesign.study.spec import default_config, load_spec

REPO = Path(__file__).resolve().parents[2]
STUDIES = sorted((REPO / "studies").glob("*.yaml"))


def test_every_shipped_study_loads():
    assert {p.stem for p in STUDIES} == {"quick", "redundancy", "redundancy-small", "redundancy-powered", "symmetric",
                                         "codesign"}
    for path in STUDIES:
        load_spec(path)


def test_shipped_study_designs():
    quick = load_spec(REPO / "studies/quick.yaml")
    assert quick.tasks == ("flat",) and quick.n_trials <= 16 and quick.evaluation.episodes == 16
    assert quick.training.sim_steps <= 200_000 and quick.surrogate.prune.eta_min is not None

    for name, per_bin, tasks in (("redundancy", 64, ("flat", "leg_failure", "payload", "terrain")),
                                 ("redundancy-small", 4, ("flat", "leg_failure"))):
        spec = load_spec(REPO / f"studies/{name}.yaml")
        q = spec.surrogate.prune.quotas
        assert spec.search_space.leg_count_values() == (12, 20, 32) and spec.tasks == tasks
        assert (q.by, q.metric, q.range, q.bins * q.per_bin) == ("n_legs", "eta", (0.25, 0.93), 8 * per_bin)
        assert q.bins * q.per_bin == {"redundancy": 512, "redundancy-small": 32}[name]
    assert load_spec(REPO / "studies/redundancy-small.yaml").name == "redundancy-small-v2"

    # The powered study: the quota cells are the pilot's mid-range bins, with the Thomson references.
    powered = load_spec(REPO / "studies/redundancy-powered.yaml")
    q = powered.surrogate.prune.quotas
    assert (q.bins, q.range, q.per_bin) == (4, (0.505, 0.845), 109) and powered.tasks == ("flat", "leg_failure")
    assert powered.reference_specs() == ("thomson:12", "thomson:20", "thomson:32")
    assert powered.seed != load_spec(REPO / "studies/redundancy-small.yaml").seed  # new bodies, not the pilot's

    sym = load_spec(REPO / "studies/symmetric.yaml")
    assert sym.sampler.type == "grid" and sym.search_space.leg_count_values() == tuple(range(6, 41, 2))
    assert len(sym.search_space.leg_count_values()) == sym.n_trials == 18 and len(sym.tasks) == 4
    assert [f.type for f in sym.search_space.families] == ["thomson"]

    co = load_spec(REPO / "studies/codesign.yaml")
    assert co.sampler.type in ("tpe", "nsga2")
    assert [(o.metric, o.direction) for o in co.objectives] == [("success_rate", "maximize"), ("n_legs", "minimize")]
    assert co.surrogate.prune.eta_min is not None


def test_quick_study_dry_run_prunes_and_completes(tmp_path):
    spec = load_spec(REPO / "studies/quick.yaml", ["executor.type=serial", f"output={tmp_path / 'q'}"])
    summary = run_study(spec, FakeEvaluator(), progress=False)
    assert summary.counts.finished == spec.n_trials and summary.counts.complete >= 2 and summary.counts.pruned >= 2


def _keys(config, prefix=""):
    for key, value in config.items():
        yield prefix + key
        if isinstance(value, dict) and value:
            yield from _keys(value, prefix + key + ".")


@pytest.mark.parametrize("key", list(_keys(default_config())) + [
    "objectives[].metric", "objectives[].task", "objectives[].direction", "surrogate.prune.quotas.metric",
    "surrogate.prune.quotas.by", "surrogate.prune.quotas.bins", "surrogate.prune.quotas.range",
    "surrogate.prune.quotas.per_bin"])
def test_reference_page_documents_every_spec_key(key):
    doc = (REPO / "docs" / "study-spec.md").read_text()
    if key in ("sampler", "surrogate", "surrogate.prune", "training", "evaluation", "executor"):
        return  # sections: their keys are rows
    assert re.search(rf"^\| `{re.escape(key)}` \|", doc, re.M), key


def test_reference_page_documents_every_family():
    doc = (REPO / "docs" / "study-spec.md").read_text()
    for name in FAMILIES:
        assert f"- `{name}`:" in doc
