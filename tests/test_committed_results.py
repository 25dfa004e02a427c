"""The results folders committed under ``results/`` load with the documented schema."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from codesign.analysis import load
from codesign.results.schema import (
    ENVIRONMENT_COLUMNS,
    EVALUATIONS_SCHEMA,
    LEARNING_CURVES_SCHEMA,
    LEGACY_EVALUATIONS_SCHEMA,
    LEGACY_LEARNING_CURVES_SCHEMA,
)

RESULTS = Path(__file__).resolve().parents[1] / "results"
FOLDERS = sorted(p for p in RESULTS.iterdir() if (p / "trials.parquet").is_file()) if RESULTS.is_dir() else []


@pytest.mark.skipif(not FOLDERS, reason="no results folders in this checkout")
@pytest.mark.parametrize("folder", FOLDERS, ids=[p.name for p in FOLDERS])
def test_committed_tables_have_the_schema(folder):
    trials, evaluations = load(folder)
    assert len(trials) > 0
    assert set(trials["state"].astype(str)) <= {"COMPLETE", "PRUNED", "FAIL", "RUNNING"}
    complete = set(trials.loc[trials["state"] == "COMPLETE", "trial"])
    assert set(evaluations["trial"]) <= complete
    schema = pq.read_schema(folder / "evaluations.parquet").remove_metadata()
    # Folders from before the step-budget protocol (wall-clock budgets) keep their schema; new ones
    # carry the protocol columns. Either is whole: no folder mixes the two.
    # A folder last written before workers reported their numerical environment lacks that column only.
    legacy = schema == LEGACY_EVALUATIONS_SCHEMA
    before_environment = pa.schema([f for f in EVALUATIONS_SCHEMA if f.name not in ENVIRONMENT_COLUMNS])
    assert legacy or schema in (EVALUATIONS_SCHEMA, before_environment)
    curves = folder / "learning_curves.parquet"
    if curves.is_file():
        assert pq.read_schema(curves).remove_metadata() == (LEGACY_LEARNING_CURVES_SCHEMA if legacy
                                                            else LEARNING_CURVES_SCHEMA)
    for name in ("spec.yaml", "meta.json"):
        assert (folder / name).is_file(), name


POWERED = RESULTS / "redundancy-powered"


@pytest.mark.skipif(not (POWERED / "meta.json").is_file(), reason="the powered study is not in this checkout")
def test_the_powered_study_in_parts_still_resumes_with_this_code():
    """It runs over several sessions: a change to the spec schema or its defaults would make the
    next part refuse the folder ("started with a different spec")."""
    import json

    from codesign.study.spec import load_spec

    meta = json.loads((POWERED / "meta.json").read_text())
    spec = load_spec(RESULTS.parent / "studies" / "redundancy-powered.yaml")
    assert spec.design_hash() == meta["spec_hash"]
    assert spec.name == meta["study_name"]
    # Nor may the packaged prior or the feature map change under it (the driver would refuse).
    from codesign.study.evaluators import controller_fingerprint

    assert meta["evaluator"]["controller"] == controller_fingerprint()


@pytest.mark.parametrize("study, folder", [("redundancy-small", "redundancy-small-v2"), ("symmetric", "symmetric")])
def test_shipped_specs_still_describe_their_committed_results(study, folder):
    """Running the shipped spec into a new folder repeats the committed study's training protocol
    (a later default must not silently change what ``codesign run studies/X.yaml`` reproduces)."""
    import yaml

    from codesign.study.spec import load_spec

    if not (RESULTS / folder / "spec.yaml").is_file():
        pytest.skip(f"{folder} is not in this checkout")
    stored = yaml.safe_load((RESULTS / folder / "spec.yaml").read_text())
    spec = load_spec(RESULTS.parent / "studies" / f"{study}.yaml").to_dict()
    for key in ("seed", "tasks", "task_overrides", "evaluation", "objectives"):
        assert spec[key] == stored[key], key
    for key, value in stored["training"].items():
        assert spec["training"][key] == value, f"training.{key}"
    assert spec["surrogate"]["prune"] == stored["surrogate"]["prune"]


@pytest.mark.skipif(not (RESULTS / "redundancy-small-v2" / "audit_summary.parquet").is_file(), reason="no v2 audit")
def test_status_of_v2_counts_full_quotas_and_shows_the_audits_eta_check():
    """v2 filled every quota bin (4 per bin): status counts them with the driver's rules; its audit
    reports how the study's and the reference's scores follow eta (the reference's trend is what makes
    the study's trend the bodies')."""
    from codesign.cli.status_cmd import summarise

    s = summarise(RESULTS / "redundancy-small-v2")
    fill = s["quota_fill"]
    assert fill["per_bin"] == 4 and all(b == [4] * 8 for b in fill["bins"].values())
    audit = {r["n_legs"]: r for r in s["audit"] if r["task"] == "flat"}
    for n in ("12", "20", "32"):
        assert audit[n]["eta_spearman_study_tracking_error_mps"] < -0.5
        assert audit[n]["eta_spearman_mpc_tracking_error_mps"] < -0.5
