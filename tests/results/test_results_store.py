"""Result tables: the exact contract schema, rebuilding from Optuna trials, atomic writes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from datetime import datetime, timezone

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.trial import TrialState, create_trial

from codesign.results import store
from codesign.results.schema import EVALUATIONS_SCHEMA, trials_schema
from codesign.results.store import ResultStore, evaluations_table, trials_table, write_table

# contracts.md, "Result tables", in order.
TRIALS_COLUMNS = [
    "trial", "state", "prune_reason", "error", "traceback", "n_legs", "directions", "force_limits", "morphology", "generator", "seed",
    "reference",
    "eta", "eta_exact", "eta_ellipsoid", "eta_mvee", "thomson_energy", "min_leg_angle_deg", "a_min", "a_max",
    "a_min_exact", "a_max_exact", "disturbance_bound_n",
    "param_n_legs", "param_perturbed_scale_rad", "param_family",
    "objective_success_rate", "objective_n_legs",
    "surrogate_seconds", "train_seconds", "eval_seconds", "wall_seconds", "datetime_start", "datetime_complete", "worker",
]
METRICS = ["tracking_error_mps", "relative_distance_error", "success_rate", "cot", "stabilization_distance_m"]
EVALUATION_COLUMNS = (["trial", "task", "controller", "n_legs", "eta", "eta_exact"] + [f"{m}{s}" for m in METRICS for s in ("", "_lo", "_hi")]
                      + ["episodes", "diverged_episodes", "train_seconds", "eval_seconds", "train_seed", "eval_seed",
                         "observation", "train_generations", "train_sim_steps", "eval_sim_steps", "core_seconds",
                         "train_hit_wall_cap", "train_init", "train_val_metric", "train_init_val", "train_val",
                         "train_chosen_generation", "controller_type", "sim_steps", "controller_settings",
                         "controller_record", "environment", "eval_draw"])
PARAMS = {"n_legs": "int", "perturbed_scale_rad": "float", "family": "str"}
OBJECTIVES = ["success_rate", "n_legs"]


def result(task: str, value: float) -> dict:
    out = {"task": task}
    for m in METRICS:
        out.update({m: value, f"{m}_lo": value - 0.1, f"{m}_hi": value + 0.1})
    out.update(episodes=8, diverged_episodes=1, train_seconds=2.0, eval_seconds=0.5, train_generations=3,
               train_seed=11, eval_seed=22,
               curve=[{"generation": g, "best": value + g, "mean": value, "policy": value, "evaluations": 8 * (g + 1),
                       "seconds": 0.5 * (g + 1)} for g in range(3)])
    return out


def make_trials():
    dists = {"n_legs": CategoricalDistribution([12, 20]), "perturbed_scale_rad": FloatDistribution(0.0, 1.0)}
    morph = {"spec": "perturbed:thomson:12:0.1:7", "name": "m", "generator": "perturbed", "n_legs": 12, "seed": 7,
             "key": "k", "directions": [0.0, 0.0, 1.0] * 12, "force_limits": [375.0] * 12}
    sur = {"eta": 0.8, "eta_exact": 0.79, "min_leg_angle_deg": 30.0, "seconds": 0.001}
    start = datetime(2026, 1, 2, 3, 4, 5)
    done = create_trial(state=TrialState.COMPLETE, values=[0.5, 12.0], params={"n_legs": 12, "perturbed_scale_rad": 0.1},
                        distributions=dists, user_attrs={"morphology": morph, "surrogate": sur,
                                                         "run": {"worker": "node-a", "wall_seconds": 3.0, "train_seconds": 4.0, "eval_seconds": 1.0},
                                                         "evaluations": [result("flat", 0.4), result("payload", 0.6)]})
    done.datetime_start = done.datetime_complete = start
    pruned = create_trial(state=TrialState.PRUNED, params={"n_legs": 20, "perturbed_scale_rad": 0.3}, distributions=dists,
                          user_attrs={"morphology": {**morph, "n_legs": 20}, "surrogate": sur, "prune_reason": "eta 0.1 < eta_min 0.5"})
    failed = create_trial(state=TrialState.FAIL, params={"n_legs": 12}, distributions={"n_legs": dists["n_legs"]},
                          user_attrs={"error": "RuntimeError: boom", "prune_reason": "not shown for FAIL"})
    waiting = create_trial(state=TrialState.WAITING)
    for number, t in enumerate([done, pruned, failed, waiting]):
        t.number = number
    return [waiting, failed, pruned, done]


def test_schemas_are_the_contract():
    assert trials_schema(PARAMS, OBJECTIVES).names == TRIALS_COLUMNS
    assert EVALUATIONS_SCHEMA.names == EVALUATION_COLUMNS
    s = trials_schema(PARAMS, OBJECTIVES)
    assert s.field("directions").type == pa.list_(pa.float64()) and s.field("seed").type == pa.int64()
    assert s.field("datetime_start").type == pa.timestamp("us", tz="UTC")
    assert (s.field("param_n_legs").type, s.field("param_perturbed_scale_rad").type, s.field("param_family").type) == (
        pa.int64(), pa.float64(), pa.string())
    assert all(s.field(c).type == pa.float64() for c in TRIALS_COLUMNS[12:23])
    with pytest.raises(ValueError, match=r"^parameter kinds must be one of float, int, str, got \{'x': 'bool'\}$"):
        trials_schema({"x": "bool"}, [])


def test_tables_rebuilt_from_trials():
    trials = trials_table(make_trials(), PARAMS, OBJECTIVES).to_pylist()
    assert [r["trial"] for r in trials] == [0, 1, 2]  # sorted, WAITING left out
    done, pruned, failed = trials
    assert done["state"] == "COMPLETE" and done["objective_success_rate"] == 0.5 and done["objective_n_legs"] == 12.0
    assert done["prune_reason"] is None and done["error"] is None and done["eta_mvee"] is None
    assert done["datetime_start"] == datetime(2026, 1, 2, 3, 4, 5).astimezone(timezone.utc)
    assert (done["train_seconds"], done["wall_seconds"], done["worker"], done["seed"]) == (4.0, 3.0, "node-a", 7)
    assert pruned["prune_reason"] == "eta 0.1 < eta_min 0.5" and pruned["objective_success_rate"] is None
    assert pruned["n_legs"] == 20 and pruned["param_perturbed_scale_rad"] == 0.3 and pruned["param_family"] is None
    assert failed["error"] == "RuntimeError: boom" and failed["prune_reason"] is None and failed["n_legs"] is None
    evals = evaluations_table(make_trials())
    assert evals.schema == EVALUATIONS_SCHEMA
    rows = evals.to_pylist()
    assert [(r["trial"], r["task"], r["n_legs"], r["eta"]) for r in rows] == [(0, "flat", 12, 0.8), (0, "payload", 12, 0.8)]
    assert rows[1]["cot_hi"] == pytest.approx(0.7) and rows[0]["episodes"] == 8 and rows[0]["eval_seed"] == 22


def test_store_writes_both_tables_with_exact_schemas(tmp_path):
    s = ResultStore(tmp_path / "r", PARAMS, OBJECTIVES)
    s.write(make_trials())
    assert pq.read_schema(tmp_path / "r" / "trials.parquet").remove_metadata() == trials_schema(PARAMS, OBJECTIVES)
    assert pq.read_schema(tmp_path / "r" / "evaluations.parquet").remove_metadata() == EVALUATIONS_SCHEMA
    s.write_meta({"a": 1})
    s.write_spec({"name": "x"})
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [
        "evaluations.parquet", "learning_curves.parquet", "meta.json", "spec.yaml", "trials.parquet"]


def test_learning_curves_have_one_row_per_complete_trial_task_and_generation(tmp_path):
    from codesign.results.schema import LEARNING_CURVES_SCHEMA

    s = ResultStore(tmp_path, PARAMS, OBJECTIVES)
    s.write(make_trials())
    table = pq.read_table(tmp_path / "learning_curves.parquet")
    assert table.schema.remove_metadata() == LEARNING_CURVES_SCHEMA
    rows = table.to_pylist()
    assert [(r["task"], r["generation"]) for r in rows] == [("flat", 0), ("flat", 1), ("flat", 2),
                                                            ("payload", 0), ("payload", 1), ("payload", 2)]
    assert {r["trial"] for r in rows} == {0} and rows[2]["best"] == pytest.approx(2.4) and rows[5]["evaluations"] == 24


def test_maybe_write_is_throttled(tmp_path):
    s = ResultStore(tmp_path, PARAMS, OBJECTIVES, min_interval_s=60.0)
    calls = []
    get = lambda: calls.append(1) or make_trials()  # noqa: E731
    assert s.maybe_write(get) is True
    assert s.maybe_write(get) is False and len(calls) == 1  # throttled: the storage is not even read
    s.write(make_trials())
    fast = ResultStore(tmp_path, PARAMS, OBJECTIVES, min_interval_s=0.0)
    assert fast.maybe_write(get) is True
    with pytest.raises(ValueError, match=r"^min_interval_s must be a number >= 0, got -1$"):
        ResultStore(tmp_path, PARAMS, OBJECTIVES, min_interval_s=-1)


def test_a_failed_write_leaves_the_old_table_and_no_temporary_file(tmp_path, monkeypatch):
    path = tmp_path / "t.parquet"
    old = pa.table({"x": [1, 2, 3]})
    write_table(old, path)

    def torn(table, where):
        with open(where, "wb") as fh:
            fh.write(b"PAR1 half a table")
        raise OSError("disk full")

    monkeypatch.setattr(store.pq, "write_table", torn)
    with pytest.raises(OSError, match="disk full"):
        write_table(pa.table({"x": [9]}), path)
    assert pq.read_table(path).equals(old)
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


WRITER = """\
import sys
import pyarrow as pa
from codesign.results.store import write_table
path = sys.argv[1]
tables = [pa.table({"v": [k] * 200_000, "w": list(range(200_000))}) for k in (1, 2)]
i = 0
print("ready", flush=True)
while True:
    write_table(tables[i % 2], path)
    i += 1
"""


def test_a_kill_during_writes_never_leaves_a_torn_table(tmp_path):
    path = tmp_path / "t.parquet"
    write_table(pa.table({"v": [0] * 3, "w": [0, 1, 2]}), path)
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    seen = set()
    for delay in (0.05, 0.2, 0.45):
        proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        table = pq.read_table(path)  # always a whole table: the old one or a new one
        values = set(table.column("v").to_pylist())
        assert len(values) == 1 and table.num_rows in (3, 200_000)
        seen |= values
    assert seen & {1, 2}  # the writes did happen


def test_surrogate_columns_are_the_surrogate_metrics():
    from codesign.isotropy import SURROGATE_METRICS
    from codesign.results.schema import SURROGATE_COLUMNS

    assert sorted(SURROGATE_COLUMNS) == sorted(SURROGATE_METRICS) and len(set(SURROGATE_COLUMNS)) == len(SURROGATE_COLUMNS)
