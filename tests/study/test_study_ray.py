"""The Ray executor: the same study as the serial one, node ids per trial, two-node clusters."""

from __future__ import annotations

import os
import sys

import pandas as pd
import pytest

from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec

from study_fixtures import write_spec

ray = pytest.importorskip("ray")

BODY = """\
seed: 3
n_trials: 6
tasks: [flat]
surrogate: {prune: {eta_min: 0.7}}
evaluation: {episodes: 4}
executor: {type: ray, workers: 2}
"""
SPACE = "leg_counts: [12, 20]\nfamilies:\n  - type: perturbed\n    base: fibonacci\n    scale_rad: [0.0, 0.12]\n"
TIMING = ["surrogate_seconds", "train_seconds", "eval_seconds", "wall_seconds", "datetime_start", "datetime_complete", "worker"]


class _CrashingEvaluator(FakeEvaluator):
    """Kills its worker process outright for 20-leg robots (a segfault, an OOM kill)."""

    def evaluate(self, morphology, *args, **kwargs):
        if morphology.n_legs == 20:
            os._exit(3)
        return super().evaluate(morphology, *args, **kwargs)


def test_ray_runs_the_same_study_as_serial_and_survives_a_dead_worker(tmp_path):
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import the test module
    (tmp_path / "serial").mkdir()
    (tmp_path / "ray").mkdir()
    serial = load_spec(write_spec(tmp_path / "serial", BODY, space=SPACE), ["executor.type=serial"])
    run_study(serial, FakeEvaluator(), progress=False)
    spec = load_spec(write_spec(tmp_path / "ray", BODY, space=SPACE))
    summary = run_study(spec, _CrashingEvaluator(delay_s=0.2), progress=False)
    assert not ray.is_initialized()  # the executor started Ray, so it shut it down
    a = pd.read_parquet(serial.output_dir / "trials.parquet")
    b = pd.read_parquet(spec.output_dir / "trials.parquet")
    crashed = b["state"].eq("FAIL")
    assert summary.counts.failed == crashed.sum() >= 1 and (b.loc[crashed, "n_legs"] == 20).all()
    assert b.loc[crashed, "error"].str.startswith("worker lost: ").all()
    # trials are asked in the same order with the same seeds, so everything but timings, workers
    # and the crashed trials' outcome matches the in-process run
    ok = ~crashed
    pd.testing.assert_frame_equal(a[ok].drop(columns=TIMING).reset_index(drop=True),
                                  b[ok].drop(columns=TIMING).reset_index(drop=True))
    done = b[b["state"] == "COMPLETE"]
    assert len(done) >= 2 and done["worker"].str.fullmatch(r"[0-9a-f]{56}").all()  # Ray node ids


@pytest.mark.slow
def test_two_node_cluster_runs_trials_on_both_nodes(tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
        nodes = {n["NodeID"] for n in ray.nodes() if n["Alive"]}
        assert len(nodes) == 2
        body = BODY.replace("n_trials: 6", "n_trials: 8").replace("eta_min: 0.7", "eta_min: 0.0")
        spec = load_spec(write_spec(tmp_path, body, space=SPACE), [f"executor.address={cluster.address}"])
        summary = run_study(spec, FakeEvaluator(delay_s=0.5), progress=False)
        trials = pd.read_parquet(spec.output_dir / "trials.parquet")
        done = trials[trials["state"] == "COMPLETE"]
        assert summary.counts.complete == len(done) >= 4
        assert set(done["worker"]) == nodes  # one CPU per node and two trials at once: both nodes work
        assert ray.is_initialized()  # the executor joined an existing connection and left it open
    finally:
        ray.shutdown()
        cluster.shutdown()
