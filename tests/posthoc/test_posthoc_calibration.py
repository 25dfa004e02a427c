"""Calibration against the audit's yardstick: rows per body on the audit's own episodes, resumable,
one set of settings per name, one writer per folder; and the per-leg-count table it feeds."""

from __future__ import annotations

import math

import numpy as np
import optuna
import pandas as pd
import pytest

from study_fixtures import write_spec  # noqa: E402

from codesign.posthoc.calibration import (  # noqa: E402
    CALIBRATION_COLUMNS, calibrate, calibration_table, compare_controllers,
)
from codesign.errors import UserError  # noqa: E402
from codesign.study.driver import run_study  # noqa: E402
from codesign.study.evaluators import FakeEvaluator  # noqa: E402
from codesign.study.spec import load_spec  # noqa: E402
from codesign.study.storage import DriverLock  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)

BODY = """\
seed: 3
n_trials: 6
surrogate: {prune: {eta_min: 0.0, min_leg_angle_deg: 0}}
tasks: [flat, leg_failure]
objectives: [{metric: tracking_error_mps, direction: minimize}]
training: {sim_steps: 3000}
evaluation: {episodes: 2}
task_overrides:
  flat: {duration_s: 1.5, metric_start_s: 0.5}
  leg_failure: {duration_s: 1.0, metric_start_s: 0.5}
"""


@pytest.fixture
def folder(tmp_path):
    """A fake study with an audit panel of three bodies whose planner-full scores are made up."""
    spec = load_spec(write_spec(tmp_path, BODY))
    run_study(spec, FakeEvaluator(), progress=False)
    evals = pd.read_parquet(spec.output_dir / "evaluations.parquet")
    panel = evals.drop_duplicates("trial").head(3)
    audit = pd.DataFrame({"trial": panel.trial.to_numpy(), "task": "flat", "n_legs": panel.n_legs.to_numpy(),
                          "eta": panel.eta.to_numpy(), "eval_seed": panel.eval_seed.to_numpy(),
                          "config": "long=10x,mpc=1", "mpc_tracking_error_mps": [0.1, 0.2, math.nan],
                          "mpc_samples": 4, "mpc_horizon_s": 0.2, "mpc_knots": 2})
    audit.to_parquet(spec.output_dir / "audit.parquet")
    return spec.output_dir


def test_rows_per_audited_body_on_its_episodes_and_a_rerun_adds_nothing(folder):
    said = []
    rows = calibrate(folder, "prior", progress=said.append)
    assert len(rows) == 2 and len(said) == 2  # the body without a planner-full score is skipped
    assert set(rows.episodes) == {1} and rows.controller.eq("prior").all()
    assert np.isfinite(rows.tracking_error_mps).all() and (rows.sim_steps > 0).all()
    # the prior against itself: the same episodes give the same score
    np.testing.assert_allclose(rows.tracking_error_mps, rows.prior_tracking_error_mps)
    again = calibrate(folder, "prior", progress=said.append)
    assert len(said) == 2 and again.equals(pd.read_parquet(folder / "calibration_prior_bodies.parquet"))


def test_one_name_never_mixes_settings(folder):
    calibrate(folder, "prior")
    path = folder / "calibration_prior_bodies.parquet"
    rows = pd.read_parquet(path).assign(settings='{"observation": "privileged"}')  # as another run's
    rows.to_parquet(path)
    with pytest.raises(UserError, match="made with other prior settings"):
        calibrate(folder, "prior")
    assert pd.read_parquet(path).equals(rows)


def test_a_second_run_of_one_name_or_no_audit_is_refused_and_other_writers_of_the_folder_are_not(folder):
    with DriverLock(folder, file="calibrate-prior.lock"):  # a calibration of that name is running
        with pytest.raises(UserError, match="is writing this results folder"):
            calibrate(folder, "prior")
    assert not (folder / "calibration_prior_bodies.parquet").exists()
    with pytest.raises(UserError, match="calibrate: a name of letters, digits"):
        calibrate(folder, "prior", name="../x")
    # It writes only its own files: a study driver or a rescoring's table write may hold the folder
    # meanwhile (a calibration once held it for an hour and made a rescoring give up its write).
    with DriverLock(folder):
        assert len(calibrate(folder, "prior")) == 2
    with DriverLock(folder, file="calibrate-prior.lock"):
        with DriverLock(folder, brief=True):
            pass
    (folder / "audit.parquet").unlink()
    with pytest.raises(UserError, match="no audit.parquet"):
        calibrate(folder, "prior")


def test_the_table_per_leg_count_and_overall():
    bodies = pd.DataFrame({
        "task": "flat", "trial": range(6), "n_legs": [12, 12, 12, 20, 20, 20], "eta": [0.5, 0.6, 0.7, 0.5, 0.6, 0.7],
        "tracking_error_mps": [0.9, 0.8, 0.7, 0.5, 0.4, 0.3],
        "full_tracking_error_mps": [0.8, 0.7, 0.6, 0.5, 0.4, 0.3],
        "prior_tracking_error_mps": [1.0, 0.9, 0.6, 0.5, 0.5, 0.5], "core_seconds": 1.0})
    table = calibration_table(bodies).set_index("n_legs")
    assert list(calibration_table(bodies).columns) == list(CALIBRATION_COLUMNS)
    assert table.loc[12, "median_gap_mps"] == pytest.approx(0.1) and table.loc[20, "median_gap_mps"] == pytest.approx(0)
    assert table.loc[12, "spearman"] == pytest.approx(1.0) and table.loc[12, "slope"] == pytest.approx(-1.0)
    assert table.loc[12, "not_worse_than_prior"] == pytest.approx(2 / 3) and table.loc[0, "bodies"] == 6


def test_seeds_give_the_noise_floor_and_study_rows_are_compared_on_the_same_episodes():
    base = {"task": "flat", "n_legs": 12, "eta": [0.5, 0.5, 0.6, 0.6], "trial": [0, 0, 1, 1], "episodes": 4,
            "controller_seed": [0, 1, 0, 1], "tracking_error_mps": [0.50, 0.60, 0.40, 0.40],
            "full_tracking_error_mps": [0.3, 0.3, 0.2, 0.2], "prior_tracking_error_mps": 0.9, "core_seconds": 1.0}
    study = pd.DataFrame({"trial": [0, 1], "task": "flat", "episodes": [4, 32], "tracking_error_mps": [0.45, 0.1]})
    row = calibration_table(pd.DataFrame(base), study).set_index("n_legs").loc[12]
    assert row.seeds == 2 and row.seed_spread_mps == pytest.approx(np.median([np.std([0.5, 0.6], ddof=1), 0.0]))
    assert row.median_gap_mps == pytest.approx(np.median([0.55 - 0.3, 0.4 - 0.2]))  # seed means
    # Each seed alone: seed 0's gaps 0.2 and 0.2, seed 1's 0.3 and 0.2.
    assert (row.median_gap_seed_min_mps, row.median_gap_seed_max_mps) == pytest.approx((0.2, 0.25))
    one = calibration_table(pd.DataFrame(base)[lambda d: d.controller_seed == 0]).set_index("n_legs").loc[12]
    assert np.isnan(one.median_gap_seed_min_mps) and np.isnan(one.spearman_seed_max)  # one seed: no range
    assert row.study_median_abs_diff_mps == pytest.approx(0.05)  # trial 1's study row has other episodes


def test_each_seed_alone_gives_the_range_a_one_seed_calibration_could_have_landed_in():
    """Three bodies, two seeds: seed 0 orders them as planner-full does, seed 1 reverses two of them."""
    full = [0.2, 0.4, 0.6]
    seed0, seed1 = [0.25, 0.45, 0.65], [0.30, 0.75, 0.70]
    bodies = pd.DataFrame({"task": "flat", "n_legs": 12, "trial": [0, 1, 2] * 2, "eta": [0.7, 0.6, 0.5] * 2,
                           "controller_seed": [0] * 3 + [1] * 3, "tracking_error_mps": seed0 + seed1,
                           "full_tracking_error_mps": full * 2, "prior_tracking_error_mps": 0.9, "core_seconds": 1.0})
    row = calibration_table(bodies).set_index("n_legs").loc[12]
    assert (row.median_gap_seed_min_mps, row.median_gap_seed_max_mps) == pytest.approx((0.05, 0.10))
    assert (row.spearman_seed_min, row.spearman_seed_max) == pytest.approx((0.5, 1.0))
    # A seed that has not reached every body of the group is left out: seeds are compared on one set.
    part = calibration_table(bodies.drop(index=5)).set_index("n_legs").loc[12]
    assert np.isnan(part.median_gap_seed_min_mps)  # only seed 0 has all three bodies: no range


def test_a_task_the_audit_did_not_run_gets_planner_full_on_the_same_episodes(folder):
    rows = calibrate(folder, "prior", tasks=("leg_failure",), seeds=2)
    assert set(rows.task) == {"leg_failure"} and len(rows) == 6 and set(rows.controller_seed) == {0, 1}
    assert rows.full_source.eq("calibration").all() and np.isfinite(rows.full_tracking_error_mps).all()
    assert (rows.groupby("trial").full_tracking_error_mps.nunique() == 1).all()  # one yardstick run per body
    evals = pd.read_parquet(folder / "evaluations.parquet").query("task == 'leg_failure'").set_index("trial")
    assert all(int(evals.loc[t, "eval_seed"]) == s for t, s in zip(rows.trial, rows.eval_seed))
    said = []
    again = calibrate(folder, "prior", tasks=("leg_failure",), seeds=2, progress=said.append)
    assert said == [] and len(again) == len(rows)  # nothing left to do
    with pytest.raises(UserError, match="no study rows of task 'terrain'"):
        calibrate(folder, "prior", tasks=("terrain",))


def test_compare_controllers_reads_two_controllers_rows_of_the_same_bodies():
    rows = pd.DataFrame({"trial": [0, 0, 1, 1, 2, 2], "task": "flat", "n_legs": 12, "eta": [0.5, 0.5, 0.6, 0.6, 0.7, 0.7],
                         "controller": ["a", "b"] * 3, "tracking_error_mps": [0.9, 0.7, 0.8, 0.6, 0.7, 0.8]})
    out = compare_controllers(rows, "a", "b")
    assert len(out) >= 1 and out.iloc[0]["bodies"] == 3
    with pytest.raises(UserError):
        compare_controllers(rows, "a", "missing")
