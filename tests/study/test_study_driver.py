"""The driver with the fake evaluator: pruning, failures, determinism, resume after a kill."""

from __future__ import annotations

import dataclasses
import datetime as dt

import io
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
import yaml

from codesign.errors import UserError
from codesign.isotropy import dynamic_isotropy_batch
from codesign.results.schema import ATTR_INTERRUPTED, ATTR_MORPHOLOGY, ATTR_REDO_OF, ATTR_SEEDS, INTERRUPTED_MESSAGE
from codesign.study.driver import run_study
from codesign.study.storage import LOCK_FILE, DriverLock, open_storage
from codesign.study.evaluators import Evaluator, FakeEvaluator
from codesign.study.spec import derive_seed, load_spec

from study_fixtures import write_spec

TIMING = ["surrogate_seconds", "train_seconds", "eval_seconds", "wall_seconds", "datetime_start", "datetime_complete"]
BODY = """\
seed: 5
n_trials: 12
tasks: [flat, leg_failure]
objectives: [{metric: success_rate, direction: maximize}]
surrogate: {prune: {eta_min: 0.75}}
training: {sim_steps: 3000}
evaluation: {episodes: 8}
"""

optuna.logging.set_verbosity(optuna.logging.WARNING)


def run(tmp_path: Path, body: str = BODY, overrides=(), evaluator: Evaluator | None = None, **kw):
    spec = load_spec(write_spec(tmp_path, body), overrides)
    summary = run_study(spec, evaluator or FakeEvaluator(), progress=False, **kw)
    return spec, summary


def sub(tmp_path: Path, name: str) -> Path:
    (tmp_path / name).mkdir()
    return tmp_path / name


def tables(spec):
    return pd.read_parquet(spec.output_dir / "trials.parquet"), pd.read_parquet(spec.output_dir / "evaluations.parquet")


def journal_trials(spec):
    return optuna.load_study(study_name=spec.name, storage=open_storage(spec)).get_trials(deepcopy=False)


def test_fake_study_prunes_and_completes_with_consistent_tables(tmp_path):
    spec, summary = run(tmp_path)
    trials, evals = tables(spec)
    assert summary.stopped == "n_trials reached" and summary.told == 12 and summary.evaluator == "fake"
    assert len(trials) == 12 and trials["trial"].tolist() == list(range(12))
    counts = trials["state"].value_counts().to_dict()
    assert counts.get("COMPLETE", 0) >= 3 and counts.get("PRUNED", 0) >= 2 and "FAIL" not in counts
    assert (summary.counts.complete, summary.counts.pruned) == (counts["COMPLETE"], counts["PRUNED"])
    # the table's surrogate is the isotropy of the table's directions
    d = np.stack([np.asarray(v).reshape(-1, 3) for v in trials["directions"] if len(v) == 36])
    np.testing.assert_allclose(dynamic_isotropy_batch(d), trials.loc[trials["n_legs"] == 12, "eta"], rtol=1e-12)
    pruned = trials[trials["state"] == "PRUNED"]
    for _, row in pruned.iterrows():
        if row["prune_reason"].startswith("eta "):
            assert row["eta"] < 0.75 and row["prune_reason"] == f"eta {row['eta']:.4f} < eta_min 0.75"
        else:
            assert row["prune_reason"].startswith("infeasible geometry") and row["min_leg_angle_deg"] < 16.63
    done = trials[trials["state"] == "COMPLETE"]
    assert (done["eta"] >= 0.75).all() and (done["min_leg_angle_deg"] >= spec.min_leg_angle_deg).all()
    assert done["prune_reason"].isna().all() and pruned["objective_success_rate"].isna().all()
    # one evaluation row per completed trial and task; the objective is the mean over tasks
    assert len(evals) == 2 * len(done) and set(evals["task"]) == {"flat", "leg_failure"}
    mean = evals.groupby("trial")["success_rate"].mean()
    np.testing.assert_allclose(done.set_index("trial")["objective_success_rate"], mean.loc[done["trial"]])
    # seeds derive from spec.seed: morphology and training per trial, evaluation shared
    for _, row in done.iterrows():
        assert row["seed"] == derive_seed(5, "morphology", row["trial"])
    assert (evals["train_seed"] == [derive_seed(5, "train", t) for t in evals["trial"]]).all()
    assert (evals["eval_seed"] == derive_seed(5, "eval")).all() and spec.eval_seed == derive_seed(5, "eval")
    assert done["worker"].notna().all() and pruned["worker"].isna().all()


def test_resolved_spec_meta_and_journal_are_written(tmp_path):
    spec, _ = run(tmp_path)
    text = (spec.output_dir / "spec.yaml").read_text()
    assert yaml.safe_load(text) == spec.to_dict()
    meta = json.loads((spec.output_dir / "meta.json").read_text())
    assert meta["evaluator"]["name"] == "fake" and meta["evaluator"]["fake"] is True
    assert meta["spec_hash"] == spec.design_hash() and meta["study_name"] == "t" and meta["storage"] == "optuna.journal"
    assert meta["codesign_version"] and meta["runs"][0]["told"] == 12
    study = optuna.load_study(study_name="t", storage=open_storage(spec))  # what optuna-dashboard opens
    assert study.metric_names == ["success_rate"] and len(study.trials) == 12
    assert not (spec.output_dir / LOCK_FILE).exists()


def test_serial_runs_are_deterministic(tmp_path):
    a, _ = run(sub(tmp_path, "a"))
    b, _ = run(sub(tmp_path, "b"))
    (ta, ea), (tb, eb) = tables(a), tables(b)
    pd.testing.assert_frame_equal(ta.drop(columns=TIMING), tb.drop(columns=TIMING))
    pd.testing.assert_frame_equal(ea.drop(columns=["train_seconds", "eval_seconds", "core_seconds"]), eb.drop(columns=["train_seconds", "eval_seconds", "core_seconds"]))
    c, _ = run(sub(tmp_path, "c"), overrides=["seed=6"])
    assert not tables(c)[0]["directions"].equals(ta["directions"])


def test_worker_failure_fails_that_trial_and_the_study_goes_on(tmp_path):
    spec, summary = run(tmp_path, BODY.replace("eta_min: 0.75", "eta_min: 0.5"), evaluator=FakeEvaluator(fail_n_legs=(20,)))
    trials, evals = tables(spec)
    failed = trials[trials["state"] == "FAIL"]
    assert len(failed) >= 1 and (failed["n_legs"] == 20).all() and summary.counts.failed == len(failed)
    assert failed["error"].str.match(r"^RuntimeError: fake failure for 20 legs \(at .*evaluators\.py:\d+\)$").all()
    assert (trials.loc[trials["state"] == "COMPLETE", "n_legs"] == 12).all() and len(trials) == 12
    assert set(evals["trial"]) == set(trials.loc[trials["state"] == "COMPLETE", "trial"])


class _NaNEvaluator(FakeEvaluator):
    def evaluate(self, *args, **kwargs):
        out = super().evaluate(*args, **kwargs)
        out[0]["success_rate"] = math.nan
        return out


class _BrokenEvaluator(FakeEvaluator):
    def evaluate(self, *args, **kwargs):
        out = super().evaluate(*args, **kwargs)
        del out[1]["cot"]
        return out


def test_non_finite_objectives_and_contract_violations_fail_the_trial(tmp_path):
    spec, _ = run(sub(tmp_path, "nan"), evaluator=_NaNEvaluator())
    failed = tables(spec)[0].query("state == 'FAIL'")
    assert len(failed) and (failed["error"] == "objective success_rate is nan").all()
    spec, _ = run(sub(tmp_path, "bad"), evaluator=_BrokenEvaluator())
    failed = tables(spec)[0].query("state == 'FAIL'")
    assert len(failed) and failed["error"].str.match(r"^ValueError: evaluator result for leg_failure lacks cot \(at .*evaluators\.py:\d+\)$").all()
    assert (tables(spec)[0]["state"] != "COMPLETE").all()


def test_surrogate_only_study_needs_no_evaluator_run(tmp_path):
    spec, summary = run(tmp_path, "n_trials: 6\ntasks: []\nobjectives: [{metric: eta}, {metric: n_legs, direction: minimize}]\n")
    trials, evals = tables(spec)
    assert (trials["state"] == "COMPLETE").sum() + (trials["state"] == "PRUNED").sum() == 6 and len(evals) == 0
    done = trials[trials["state"] == "COMPLETE"]
    np.testing.assert_array_equal(done["objective_eta"], done["eta"])
    np.testing.assert_array_equal(done["objective_n_legs"], done["n_legs"])


def test_quotas_fill_evenly_and_stop_the_study(tmp_path):
    body = BODY.replace("n_trials: 12", "n_trials: 400").replace(
        "surrogate: {prune: {eta_min: 0.75}}", "surrogate: {prune: {quotas: {bins: 2, range: [0.6, 0.9], per_bin: 2}}}")
    spec, summary = run(tmp_path, body)
    trials, _ = tables(spec)
    assert summary.stopped == "all quotas full"
    done = trials[trials["state"] == "COMPLETE"]
    bins = np.where(done["eta"] < 0.75, 0, 1)
    assert pd.crosstab(done["n_legs"], bins).to_numpy().tolist() == [[2, 2], [2, 2]]
    reasons = trials.loc[trials["state"] == "PRUNED", "prune_reason"]
    assert reasons.str.match(r"^(quota full: n_legs (12|20), eta bin \[0\.(6|75), 0\.(75|9)[)\]] has 2|outside quota range: .*|infeasible geometry: .*)$").all()
    assert len(trials) < 400


def test_duplicates_are_pruned_and_the_grid_stops_when_exhausted(tmp_path):
    space = "leg_counts: [6, 8, 10]\nfamilies: [{type: thomson}]\n"
    spec = load_spec(write_spec(tmp_path, "n_trials: 8\ntasks: []\n", space=space))
    run_study(spec, FakeEvaluator(), progress=False)
    trials, _ = tables(spec)
    assert sorted(trials.loc[trials["state"] == "COMPLETE", "n_legs"]) == [6, 8, 10]
    dup = trials[trials["state"] == "PRUNED"]
    assert len(dup) == 5 and dup["prune_reason"].str.match(r"^duplicate of trial \d+$").all()
    grid = load_spec(write_spec(tmp_path, "n_trials: 10\ntasks: []\nsampler: {type: grid}\n", space=space, name="g",
                                output="g"))  # its own folder: a folder holding study t's results is refused to g
    summary = run_study(grid, FakeEvaluator(), progress=False)
    assert summary.stopped == "grid exhausted" and sorted(tables(grid)[0]["n_legs"]) == [6, 8, 10]


def test_resume_continues_without_repeating_work(tmp_path):
    spec, _ = run(tmp_path, overrides=["n_trials=6"])
    first, _ = tables(spec)
    _, summary = run(tmp_path, overrides=["n_trials=10"])
    trials, _ = tables(spec)
    assert summary.told == 4 and len(trials) == 10 and trials["trial"].is_unique
    pd.testing.assert_frame_equal(trials.iloc[:6].reset_index(drop=True), first)
    keys = [t.user_attrs[ATTR_MORPHOLOGY]["key"] for t in journal_trials(spec) if t.state.name == "COMPLETE"]
    assert len(keys) == len(set(keys))
    _, summary = run(tmp_path, overrides=["n_trials=10"])  # nothing left to do
    assert summary.told == 0 and len(tables(spec)[0]) == 10


def test_resume_refuses_a_changed_design_or_evaluator(tmp_path):
    spec, _ = run(tmp_path, overrides=["n_trials=2"])
    with pytest.raises(UserError) as info:
        run(tmp_path, overrides=["n_trials=4", "training.sim_steps=9", "tasks=[flat]"])
    assert str(info.value) == (f"{spec.output_dir}: the study was started with a different spec (changed: tasks, "
                               "training.sim_steps); only n_trials, executor, storage, output and audit may change on resume; "
                               "use another name or output")

    class Other(FakeEvaluator):
        name = "other"

    with pytest.raises(UserError) as info:
        run(tmp_path, overrides=["n_trials=4"], evaluator=Other())
    assert str(info.value) == f"{spec.output_dir}: the study was run with the fake evaluator, not other; use another output folder"


def test_a_second_driver_is_refused(tmp_path):
    spec = load_spec(write_spec(tmp_path, BODY))
    spec.output_dir.mkdir(parents=True)
    with DriverLock(spec.output_dir):
        with pytest.raises(UserError, match=r"another codesign process \(pid \d+\) is writing this results folder"):
            run_study(spec, FakeEvaluator(), progress=False)


KILLER = """\
import os, signal, sys
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec

class Killer(FakeEvaluator):
    calls = 0

    def evaluate(self, *args, **kwargs):
        Killer.calls += 1
        if Killer.calls == 3:  # die like a killed driver: mid-evaluation, nothing flushed
            os.kill(os.getpid(), signal.SIGKILL)
        return super().evaluate(*args, **kwargs)

run_study(load_spec(sys.argv[1]), Killer(), progress=False, write_interval_s=0.0)
"""


def test_resume_after_sigkill_redoes_the_interrupted_trial_once(tmp_path):
    path = write_spec(tmp_path, BODY)
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    proc = subprocess.run([sys.executable, str(script), str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr
    spec = load_spec(path)
    before = journal_trials(spec)
    running = [t for t in before if t.state.name == "RUNNING"]
    assert len(running) == 1
    killed = running[0]
    stale, _ = tables(spec)  # the (throttled) tables the killed driver left are whole: a consistent snapshot
    states = {t.number: t.state.name for t in before}
    assert len(stale) >= 1 and all(states[n] == s or s == "RUNNING" for n, s in zip(stale["trial"], stale["state"]))
    meta_file = spec.output_dir / "meta.json"
    (part,) = json.loads(meta_file.read_text())["runs"]  # recorded before it computed anything
    assert part["stopped"] == "running" and part["finished"] is None and part["environment"]["packages"]

    summary = run_study(spec, FakeEvaluator(), progress=False)
    killed_part, resumed = json.loads(meta_file.read_text())["runs"]
    told_before = [t for t in before if t.datetime_complete is not None and not t.user_attrs.get(ATTR_INTERRUPTED)]
    assert killed_part["stopped"] == "killed" and killed_part["told"] == len(told_before) > 0
    assert killed_part["environment"] == part["environment"] and killed_part["started"] == part["started"]
    last = max(t.datetime_complete for t in told_before).astimezone(dt.timezone.utc)
    assert killed_part["finished"] == last.isoformat(timespec="seconds") and killed_part["wall_seconds"] >= 0
    assert resumed["stopped"] != "running" and resumed["told"] == summary.told and resumed["finished"]
    after = journal_trials(spec)
    by_number = {t.number: t for t in after}
    assert by_number[killed.number].state.name == "FAIL"
    assert by_number[killed.number].user_attrs[ATTR_INTERRUPTED] is True
    redo = [t for t in after if t.user_attrs.get(ATTR_REDO_OF) == killed.number]
    assert len(redo) == 1 and redo[0].state.name == "COMPLETE"
    assert redo[0].params == killed.params and redo[0].user_attrs[ATTR_SEEDS] == killed.user_attrs[ATTR_SEEDS]
    assert redo[0].user_attrs[ATTR_MORPHOLOGY] == killed.user_attrs[ATTR_MORPHOLOGY]  # the same robot, rebuilt
    trials, evals = tables(spec)
    real = trials[trials["error"] != INTERRUPTED_MESSAGE]
    assert len(real) == 12 and summary.counts.finished == 12 and summary.counts.interrupted == 1
    assert trials.loc[trials["trial"] == killed.number, "state"].item() == "FAIL"
    assert trials.loc[trials["trial"] == killed.number, "error"].item() == INTERRUPTED_MESSAGE
    assert trials["trial"].is_unique and set(evals["trial"]) == set(real.loc[real["state"] == "COMPLETE", "trial"])
    keys = [t.user_attrs[ATTR_MORPHOLOGY]["key"] for t in after if t.state.name == "COMPLETE"]
    assert len(keys) == len(set(keys))


def test_a_killed_part_counts_its_own_trials_not_those_its_recovery_failed(tmp_path):
    # Room for two killed parts of three evaluations each (and the trials pruned between them), and
    # little more: the last, whole part runs what is left.
    path = write_spec(tmp_path, BODY.replace("n_trials: 12", "n_trials: 24"))
    spec = load_spec(path)
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    told = []  # after each killed part: the trials the journal holds as told
    for _ in range(2):  # the second part recovers the first's interrupted trial, then dies too
        proc = subprocess.run([sys.executable, str(script), str(path)], capture_output=True, text=True, timeout=120)
        assert proc.returncode == -9, proc.stderr
        told.append({t.number: t for t in journal_trials(spec) if t.datetime_complete is not None})
    run_study(spec, FakeEvaluator(), progress=False)
    first, second, _ = json.loads((spec.output_dir / "meta.json").read_text())["runs"]
    assert first["stopped"] == second["stopped"] == "killed" and first["told"] == len(told[0]) > 0
    in_second = [t for n, t in told[1].items() if n not in told[0]]
    recovered = [t for t in in_second if t.user_attrs.get(ATTR_INTERRUPTED)]
    assert len(recovered) == 1  # the first part's trial in flight, failed by the second part's recovery
    assert second["told"] == len(in_second) - 1 > 0


def test_recovery_after_a_kill_between_enqueue_and_fail_enqueues_once(tmp_path):
    spec, _ = run(tmp_path, overrides=["n_trials=1"])
    study = optuna.load_study(study_name=spec.name, storage=open_storage(spec))
    trial = study.ask()  # a trial the "killed" driver had started ...
    trial.suggest_categorical("n_legs", [12, 20])
    trial.suggest_float("perturbed_scale_rad", 0.0, 0.4)
    trial.set_user_attr(ATTR_SEEDS, {"morphology": 1, "train": 2, "eval": 3})
    study.enqueue_trial(trial.params, user_attrs={ATTR_REDO_OF: trial.number, ATTR_SEEDS: trial.user_attrs[ATTR_SEEDS]})
    # ... and had already re-enqueued when it died.
    run(tmp_path, overrides=["n_trials=3"])
    after = journal_trials(spec)
    assert [t.user_attrs.get(ATTR_REDO_OF) for t in after].count(trial.number) == 1
    assert {t.number: t.state.name for t in after}[trial.number] == "FAIL"
    assert sum(1 for t in after if t.state.name in ("COMPLETE", "PRUNED")) == 3


def test_progress_line_on_a_non_terminal(tmp_path):
    stream = io.StringIO()
    spec = load_spec(write_spec(tmp_path, BODY))
    run_study(spec, FakeEvaluator(), stream=stream)
    last = stream.getvalue().splitlines()[-1]
    assert last.startswith("t: 12/12 finished (complete ") and ", failed 0), 0 running | " in last
    assert "\r" not in stream.getvalue()


def test_fake_study_never_imports_mujoco_or_ray(tmp_path):
    path = write_spec(tmp_path, BODY.replace("n_trials: 12", "n_trials: 4"))
    code = textwrap.dedent(f"""
        import sys
        from codesign.study.driver import run_study
        from codesign.study.evaluators import FakeEvaluator
        from codesign.study.spec import load_spec
        summary = run_study(load_spec({str(path)!r}), FakeEvaluator(), progress=False)
        assert summary.counts.finished == 4
        print(sorted(m for m in ("mujoco", "ray", "cmaes", "codesign.sim.runner") if m in sys.modules))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_reference_designs_run_first_once_and_stay_out_of_the_quotas(tmp_path):
    body = BODY.replace("n_trials: 12", "n_trials: 400").replace(
        "surrogate: {prune: {eta_min: 0.75}}",
        "surrogate: {prune: {quotas: {bins: 2, range: [0.6, 0.9], per_bin: 2}}}\nreferences: [thomson]")
    spec, summary = run(tmp_path, body)
    trials, evaluations = tables(spec)
    assert summary.stopped == "all quotas full"
    refs = trials[trials["reference"].notna()]
    assert refs["reference"].tolist() == ["thomson:12", "thomson:20"] and refs["trial"].tolist() == [0, 1]
    assert (refs["state"] == "COMPLETE").all() and (refs["generator"] == "thomson").all()
    assert set(evaluations["trial"]) >= {0, 1}
    # Both Thomson layouts have eta above 0.75, in the top bin; the quotas still hold 2 sampled bodies there.
    done = trials[(trials["state"] == "COMPLETE") & trials["reference"].isna()]
    bins = np.where(done["eta"] < 0.75, 0, 1)
    assert pd.crosstab(done["n_legs"], bins).to_numpy().tolist() == [[2, 2], [2, 2]]
    # A resumed study neither repeats them nor loses them from the tables.
    _, again = run(tmp_path, body)
    assert again.told == 0
    assert tables(spec)[0]["reference"].notna().sum() == 2


def test_analysis_leaves_reference_designs_out_of_the_statistics(tmp_path):
    from codesign.analysis import analyze, load, sampled, with_designs

    body = BODY.replace("n_trials: 12", "n_trials: 400").replace(
        "surrogate: {prune: {eta_min: 0.75}}",
        "surrogate: {prune: {quotas: {bins: 2, range: [0.6, 0.9], per_bin: 3}}}\nreferences: [thomson]")
    spec, _ = run(tmp_path, body)
    trials, evaluations = load(spec.output_dir)
    ev = with_designs(trials, evaluations)
    assert ev.loc[ev["reference"], "trial"].unique().tolist() == [0, 1]
    assert not sampled(ev)["reference"].any() and len(sampled(ev)) == len(ev) - 4
    a = analyze(trials, evaluations, redundancy_metric="success_rate", n_boot=50)
    # Per task, the pooled correlation counts the 12 sampled bodies (2 leg counts x 2 bins x 3), not the references.
    assert a.tables["correlations"].query("group == 'all'")["n"].max() == 12
    assert any("reference designs" in n for n in a.notes)


def test_a_failed_trial_keeps_its_whole_traceback_and_the_run_keeps_a_log(tmp_path):
    spec, _ = run(tmp_path, BODY.replace("eta_min: 0.75", "eta_min: 0.5"), evaluator=FakeEvaluator(fail_n_legs=(20,)))
    failed = tables(spec)[0].query("state == 'FAIL'")
    assert len(failed)
    for text in failed["traceback"]:
        assert text.startswith("Traceback (most recent call last):")
        assert "run_job" in text and "RuntimeError: fake failure for 20 legs" in text  # outer frames too
    log = (spec.output_dir / "codesign.log").read_text()
    assert f"study {spec.name}: run started" in log and "failed: RuntimeError: fake failure for 20 legs" in log
    assert "complete:" in log and "n_trials reached" in log


def test_a_bug_in_the_driver_stops_the_study_instead_of_failing_trials(tmp_path, monkeypatch):
    from codesign.study import driver

    def broken(self, morph, key):
        raise KeyError("a programming error")

    monkeypatch.setattr(driver._Driver, "_surrogate", broken)
    with pytest.raises(KeyError, match="a programming error"):
        run(tmp_path)
    spec = load_spec(write_spec(tmp_path, BODY))
    trials = journal_trials(spec)
    assert len(trials) == 1 and trials[0].state.name == "FAIL"
    assert "KeyError" in trials[0].user_attrs["error"] and "broken" in trials[0].user_attrs["traceback"]


def test_driver_pid_asks_the_kernel_not_the_lock_file(tmp_path):
    from codesign.study.storage import driver_pid

    assert driver_pid(tmp_path) is None
    (tmp_path / LOCK_FILE).write_text("999999\n")  # left by a killed driver: no flock behind it
    assert driver_pid(tmp_path) is None
    (tmp_path / LOCK_FILE).unlink()
    with DriverLock(tmp_path):
        assert driver_pid(tmp_path) == os.getpid()
    assert driver_pid(tmp_path) is None
    # A rescoring's brief hold of the folder (one table write) is no driver.
    with DriverLock(tmp_path, brief=True):
        assert driver_pid(tmp_path) is None


def test_a_long_holder_refuses_at_once_and_a_brief_one_is_waited_for(tmp_path, monkeypatch):
    import threading
    import time

    from codesign.study import storage
    from codesign.study.storage import driver_pid

    with DriverLock(tmp_path):
        t0 = time.monotonic()
        with pytest.raises(UserError, match=r"another codesign process \(pid \d+\)"):
            with DriverLock(tmp_path, brief=True):
                pass
        assert time.monotonic() - t0 < 1.0
    held = threading.Event()

    def hold():
        with DriverLock(tmp_path, brief=True):
            held.set()
            time.sleep(0.3)

    t = threading.Thread(target=hold)
    t.start()
    held.wait()
    with DriverLock(tmp_path):  # waits for the brief holder, then holds the folder itself
        assert driver_pid(tmp_path) == os.getpid()
    t.join()
    monkeypatch.setattr(storage, "BRIEF_WAIT_S", 0.1)
    with DriverLock(tmp_path, brief=True):
        with pytest.raises(UserError, match="another codesign process"):
            with DriverLock(tmp_path):  # waited its 0.1 s, then refused
                pass


def test_each_part_records_its_numerical_environment_and_a_change_is_said(tmp_path, monkeypatch):
    spec, _ = run(tmp_path, overrides=["n_trials=3"])
    meta_file = spec.output_dir / "meta.json"
    first = json.loads(meta_file.read_text())["runs"][0]["environment"]
    assert set(first) >= {"cpu", "simd", "packages"} and first["packages"]["numpy"] == np.__version__
    notes = io.StringIO()
    run(tmp_path, overrides=["n_trials=5"], stream=notes)  # same machine: nothing to say
    assert "numerical environment" not in notes.getvalue()

    other = {**first, "packages": {**first["packages"], "mujoco": "0.0-other"}}
    monkeypatch.setattr("codesign.study.driver.numerical_environment", lambda: other)
    notes = io.StringIO()
    run(tmp_path, overrides=["n_trials=7"], stream=notes)
    assert "another numerical environment" in notes.getvalue() and "packages.mujoco" in notes.getvalue()
    assert json.loads(meta_file.read_text())["runs"][-1]["environment"] == other
    assert "another numerical environment" in (spec.output_dir / "codesign.log").read_text()

    meta = json.loads(meta_file.read_text())  # a study made before environments were recorded
    for r in meta["runs"]:
        r.pop("environment")
    meta_file.write_text(json.dumps(meta))
    notes = io.StringIO()
    run(tmp_path, overrides=["n_trials=9"], stream=notes)
    assert "recorded no numerical environment" in notes.getvalue()


def test_each_row_names_the_environment_of_the_worker_that_computed_it(tmp_path):
    """A worker in another numerical environment than the driver's (a cluster of unlike nodes) is
    said once, in one line, and its rows name it; meta.json maps every id to its record."""
    from codesign.environment import environment_id
    from codesign.study.executors import SerialExecutor

    class UnlikeNode(SerialExecutor):  # every other trial comes back from a node with another CPU
        def wait(self, timeout_s=None):
            out = []
            for o in super().wait(timeout_s):
                if o.number % 2:
                    env = {**o.environment[1], "cpu": "another CPU"}
                    o = dataclasses.replace(o, worker="node-2", environment=(environment_id(env), env))
                out.append(o)
            return out

    notes = io.StringIO()
    spec, summary = run(tmp_path, overrides=["n_trials=6"], executor=UnlikeNode(FakeEvaluator()), stream=notes)
    meta = json.loads((spec.output_dir / "meta.json").read_text())
    here = environment_id(meta["runs"][-1]["environment"])
    other = environment_id({**meta["runs"][-1]["environment"], "cpu": "another CPU"})
    assert set(meta["environments"]) == {here, other}
    assert meta["environments"][other]["cpu"] == "another CPU"
    _, evaluations = tables(spec)
    trials = {t.number: t.user_attrs["run"]["environment"] for t in journal_trials(spec)
              if t.state.name == "COMPLETE"}
    assert set(trials.values()) == {here, other}
    for trial, env in zip(evaluations.trial, evaluations.environment):
        assert env == (other if trial % 2 else here) == trials[trial]
    said = [line for line in notes.getvalue().splitlines() if "another numerical environment" in line]
    assert len(said) == 1 and "node-2" in said[0] and "cpu: " in said[0] and other in said[0]


def test_rows_and_meta_record_how_the_episodes_were_drawn(tmp_path):
    spec, _ = run(sub(tmp_path, "own"), overrides=["n_trials=3"])
    assert spec.evaluation.draw == "per_body"  # the default for a new study
    _, evaluations = tables(spec)
    assert set(evaluations["eval_draw"]) == {"per_body"}
    assert json.loads((spec.output_dir / "meta.json").read_text())["evaluation_draw"] == "per_body"
    shared, _ = run(sub(tmp_path, "shared"), overrides=["n_trials=3", "evaluation.draw=shared"])
    assert set(tables(shared)[1]["eval_draw"]) == {"shared"}
    assert json.loads((shared.output_dir / "meta.json").read_text())["evaluation_draw"] == "shared"
    assert shared.design_hash() != spec.design_hash()


def test_a_study_made_before_draws_existed_continues_only_as_shared_and_says_how(tmp_path):
    spec, _ = run(tmp_path, overrides=["n_trials=2", "evaluation.draw=shared"])
    study = optuna.load_study(study_name=spec.name, storage=open_storage(spec))
    attrs = study.user_attrs["codesign"]
    del attrs["spec"]["evaluation"]["draw"]  # what a study made before the key existed recorded
    study.set_user_attr("codesign", attrs)
    with pytest.raises(UserError) as info:
        run(tmp_path, overrides=["n_trials=3"])
    assert "changed: evaluation.draw" in str(info.value)
    assert str(info.value).endswith("add evaluation: {draw: shared} to its spec to continue it")
    _, summary = run(tmp_path, overrides=["n_trials=3", "evaluation.draw=shared"])
    assert summary.told == 1


def test_a_per_body_study_needs_an_evaluator_that_takes_the_draw(tmp_path):
    class Old(FakeEvaluator):
        name = "old"

        def evaluate(self, morphology, tasks, *, controllers, train_seed, eval_episodes, eval_seed,
                     task_overrides=None):
            return super().evaluate(morphology, tasks, controllers=controllers, train_seed=train_seed,
                                    eval_episodes=eval_episodes, eval_seed=eval_seed, task_overrides=task_overrides)

    with pytest.raises(UserError, match=r"^evaluation.draw: per_body needs an evaluator that takes eval_draw; "
                                        r"evaluator 'old' does not \(set evaluation.draw: shared\)$"):
        run(sub(tmp_path, "a"), overrides=["n_trials=2"], evaluator=Old())
    spec, _ = run(sub(tmp_path, "b"), overrides=["n_trials=2", "evaluation.draw=shared"], evaluator=Old())
    assert set(tables(spec)[1]["eval_draw"]) == {"shared"}
