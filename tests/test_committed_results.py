"""The results folders committed under ``results/`` load with the documented schema."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from codesign.analysis import load
from codesign.results.schema import (
    DRAW_COLUMNS,
    ENVIRONMENT_COLUMNS,
    EVALUATIONS_SCHEMA,
    LEARNING_CURVES_SCHEMA,
    LEGACY_EVALUATIONS_SCHEMA,
    LEGACY_LEARNING_CURVES_SCHEMA,
)

RESULTS = Path(__file__).resolve().parents[1] / "results"
FOLDERS = sorted(p for p in RESULTS.iterdir() if (p / "trials.parquet").is_file()) if RESULTS.is_dir() else []


def _assert_replayed(again, stored) -> None:
    """Scores replayed from a committed row equal the stored ones: to the last bit on a CPU without
    AVX-512, where the rows these tests replay were computed, and to rounding on one with it, whose
    kernels round differently (3e-16 to 4e-15 m/s seen; another episode or seed moves a score by
    1e-3 or more)."""
    from codesign.environment import numerical_environment

    if "avx512f" in numerical_environment()["simd"]:
        np.testing.assert_allclose(again, stored, rtol=1e-9, atol=0)
    else:
        np.testing.assert_array_equal(again, stored)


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
    # One last written before evaluation draws were recorded lacks eval_draw (its rows: shared).
    legacy = schema == LEGACY_EVALUATIONS_SCHEMA
    before_draw = pa.schema([f for f in EVALUATIONS_SCHEMA if f.name not in DRAW_COLUMNS])
    before_environment = pa.schema([f for f in before_draw if f.name not in ENVIRONMENT_COLUMNS])
    assert legacy or schema in (EVALUATIONS_SCHEMA, before_draw, before_environment)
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


@pytest.mark.skipif(not FOLDERS, reason="no results folders in this checkout")
@pytest.mark.parametrize("folder", [p for p in FOLDERS if (p / "meta.json").is_file()
                                    and "spec_hash" in (p / "meta.json").read_text()], ids=lambda p: p.name)
def test_committed_studies_load_with_the_shared_draw_they_were_made_with(folder):
    """Every committed study was drawn before per-body episodes existed: its stored spec, meta.json and
    rows say shared."""
    import json

    from codesign.results.reader import row_draw
    from codesign.results.store import conform
    from codesign.study.spec import load_spec

    import yaml

    meta = json.loads((folder / "meta.json").read_text())
    stored = yaml.safe_load((folder / "spec.yaml").read_text())
    assert stored["evaluation"]["draw"] == "shared" and meta["evaluation_draw"] == "shared"
    if pq.read_schema(folder / "evaluations.parquet").remove_metadata() != LEGACY_EVALUATIONS_SCHEMA:
        # (A wall-clock-budget folder's spec has keys this version no longer reads.)
        spec = load_spec(folder / "spec.yaml")
        assert spec.evaluation.draw == "shared"
    rows = conform(pq.read_table(folder / "evaluations.parquet")).to_pandas()
    draws = {c: {row_draw(r) for r in g.itertuples()} for c, g in rows.groupby("controller")}
    # The study's own rows and the planner's first rescoring: shared; a later rescoring on each
    # body's own scenarios is per_body throughout (a name never mixes draws).
    assert all(d == ({"per_body"} if c.endswith("per-body") else {"shared"}) for c, d in draws.items())


@pytest.mark.skipif(not (RESULTS / "redundancy-small-v2" / "episodes.parquet").is_file(), reason="no v2 episodes")
def test_a_shared_draw_replays_the_committed_episodes():
    """The episodes a shared study plays are those it played before draws existed: a v2 body's saved
    policy, replayed on its row's stream, repeats the stored per-episode scores (``_assert_replayed``)."""
    import pandas as pd

    from codesign.control.io import load_policy
    from codesign.control.pipeline import task_config
    from codesign.control.training import evaluate
    from codesign.results.reader import morphology_of
    from codesign.study.spec import load_spec

    root = RESULTS / "redundancy-small-v2"
    trials = pd.read_parquet(root / "trials.parquet")
    stored = pd.read_parquet(root / "episodes.parquet")
    row = pd.read_parquet(root / "evaluations.parquet").query("controller == 'cmaes' and task == 'leg_failure'")
    row = row[row.n_legs == 12].iloc[0]
    saved = load_policy(root / "policies" / f"trial-{int(row.trial):05d}-leg_failure.npz")
    overrides = load_spec(root / "spec.yaml").task_overrides.get("leg_failure")
    again = evaluate(morphology_of(trials[trials.trial == row.trial].iloc[0]), task_config("leg_failure", overrides),
                     saved.params,
                     episodes=4, seed=int(row.eval_seed), hidden=saved.hidden, branch=saved.branch,
                     observation=saved.observation, draw="shared", nthread=1)
    want = stored[(stored.trial == row.trial) & (stored.task == "leg_failure")].sort_values("episode").head(4)
    _assert_replayed(again.tracking_error_mps, want.tracking_error_mps.to_numpy())


@pytest.mark.slow
def test_a_committed_planner_row_is_reproduced_from_its_seed():
    """The study-scale planner is deterministic given the row's training seed: a v2 body's planner
    row (12 legs, flat, 4 shared episodes) comes back episode for episode (``_assert_replayed``). So a calibration that
    differs from the study's rows differs by its planner seed (calibrate seeds with eval_seed + j)."""
    import json

    from codesign.control.pipeline import evaluate_morphology
    from codesign.results.reader import ALL, morphology_of
    from codesign.results.reader import load as load_all
    from codesign.study.spec import load_spec

    root = RESULTS / "redundancy-small-v2"
    trials, evals = load_all(root, ALL)
    row = evals[(evals.controller == "planner") & (evals.task == "flat") & (evals.trial == 2)].iloc[0]
    settings = {**json.loads(row.controller_settings), "estimate": []}  # recorded before estimation existed
    spec = load_spec(root / "spec.yaml")
    (out,) = evaluate_morphology(morphology_of(trials[trials.trial == 2].iloc[0]), ["flat"],
                                 controllers=[{"type": "planner", "name": "planner", "settings": settings}],
                                 train_seed=int(row.train_seed), eval_episodes=int(row.episodes),
                                 eval_seed=int(row.eval_seed), eval_draw="shared",
                                 task_overrides={k: dict(v) for k, v in spec.task_overrides.items()}, nthread=1)
    stored = json.loads(row.controller_record)["per_episode"]["tracking_error_mps"]
    _assert_replayed(out["record"]["per_episode"]["tracking_error_mps"], stored)
