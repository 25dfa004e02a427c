"""The Ray executor: the same study as the serial one, node ids per trial, two-node clusters."""

from __future__ import annotations

import ipaddress
import json
import os
import subprocess
import sys
import textwrap

import pandas as pd
import pytest

from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec

from study_fixtures import write_spec

# This module imports Ray before any executor does, so it sets what the executor sets for its own
# first import: without it a local instance would listen on every interface and be refused.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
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


@pytest.mark.slow  # starts a local Ray instance (11-19 s on 2 cores); run with -m slow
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
    # Each row names the environment of the worker process that computed it (this machine's here).
    from codesign.environment import environment_id, numerical_environment

    evaluations = pd.read_parquet(spec.output_dir / "evaluations.parquet")
    assert set(evaluations["environment"]) == {environment_id(numerical_environment())}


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


# Listening TCP sockets of a process tree, from /proc (no psutil); run in a fresh interpreter so
# that Ray is first imported by the executor, as in ``codesign run``.
_LISTENERS = textwrap.dedent("""\
    import json, os, time
    from codesign.study.evaluators import FakeEvaluator
    from codesign.study.executors.ray_executor import RayExecutor

    def tree(root):
        parents = {}
        for p in filter(str.isdigit, os.listdir("/proc")):
            try:
                parents[int(p)] = int(open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[1])
            except OSError:
                pass
        mine, grew = {root}, True
        while grew:
            new = {p for p, pp in parents.items() if pp in mine} - mine
            mine |= new
            grew = bool(new)
        return mine

    def listeners(pids):
        inodes = {}
        for pid in pids:
            try:
                for fd in os.listdir(f"/proc/{pid}/fd"):
                    link = os.readlink(f"/proc/{pid}/fd/{fd}")
                    if link.startswith("socket:["):
                        inodes[link[8:-1]] = open(f"/proc/{pid}/comm").read().strip()
            except OSError:
                pass
        out = []
        for table in ("tcp", "tcp6"):
            for line in open(f"/proc/net/{table}").read().splitlines()[1:]:
                f = line.split()
                if f[3] == "0A" and f[9] in inodes:  # 0A: LISTEN
                    raw = bytes.fromhex(f[1].split(":")[0])
                    words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
                    out.append([inodes[f[9]], words.hex()])
        return out

    ex = RayExecutor(FakeEvaluator(), workers=1)
    import ray
    assert ray.get(ray.remote(lambda: 1).remote()) == 1  # a worker process is up and listening too
    time.sleep(2.0)
    print(json.dumps(listeners(tree(os.getpid()))))
    ex.close()
""")


def _loopback(hex_address: str) -> bool:
    ip = ipaddress.ip_address(bytes.fromhex(hex_address))
    return (getattr(ip, "ipv4_mapped", None) or ip).is_loopback


@pytest.mark.slow  # starts a local Ray instance (11-19 s on 2 cores); run with -m slow
def test_a_local_ray_instance_listens_on_loopback_only():
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_ADDRESS")}
    proc = subprocess.run([sys.executable, "-c", _LISTENERS], capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    names = {name for name, _ in found}
    assert {"gcs_server", "raylet"} <= names, found  # the check sees Ray's servers at all
    exposed = [(name, str(ipaddress.ip_address(bytes.fromhex(a)))) for name, a in found if not _loopback(a)]
    assert exposed == []


def test_a_local_instance_that_cannot_be_confined_is_refused_before_it_starts():
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_ADDRESS")}
    script = textwrap.dedent("""\
        import ray  # imported first, with clusters enabled: Ray would listen on every interface
        from codesign.errors import UserError
        from codesign.study.evaluators import FakeEvaluator
        from codesign.study.executors.ray_executor import RayExecutor
        if ray.util.get_node_ip_address().startswith("127."):
            print("SKIP: this machine has no other interface")
        else:
            try:
                RayExecutor(FakeEvaluator())
            except UserError as exc:
                print(exc, ray.is_initialized())
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    if proc.stdout.startswith("SKIP"):
        pytest.skip(proc.stdout.strip())
    assert proc.stdout.startswith("executor.address: null starts a local Ray instance on 127.0.0.1 only, but Ray was "
                                  "imported before codesign could confine it and would listen on ")
    assert proc.stdout.strip().endswith("or start a cluster yourself and give its address False")


def _ray_processes_of(driver: int) -> list[int]:
    """PIDs started with the DRIVER_ENV tag of process ``driver`` (any age)."""
    from pathlib import Path

    from codesign.study.executors.ray_executor import DRIVER_ENV

    key = f"{DRIVER_ENV}={driver}:".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if any(item.startswith(key) for item in (entry / "environ").read_bytes().split(b"\0")):
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


@pytest.mark.slow  # two studies on local Ray instances (about 60 s on 2 cores); run with -m slow
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="finds processes through /proc (Linux)")
def test_no_ray_process_of_a_killed_run_outlives_the_next_runs_start_by_10_s(tmp_path):
    """Ray's reaper stops most of a local instance when its driver is SIGKILLed, but its agents live
    on; the next run's executor stops them before it starts its own instance."""
    import signal
    import time

    quick = os.path.join(os.path.dirname(__file__), "..", "..", "studies", "quick.yaml")
    argv = [sys.executable, "-m", "codesign.cli.main", "run", quick, "--quiet", "--set", "executor.type=ray"]
    first = subprocess.Popen([*argv, "-o", str(tmp_path / "a"), "--set", "n_trials=60"], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 90
    while len(_ray_processes_of(first.pid)) < 4 and time.monotonic() < deadline:
        time.sleep(0.5)
    assert len(_ray_processes_of(first.pid)) >= 4, "the first run's Ray instance did not start"
    os.kill(first.pid, signal.SIGKILL)
    first.wait()
    time.sleep(5)
    left = _ray_processes_of(first.pid)
    assert left, "Ray stopped every process of the killed run itself: this test no longer tests anything"
    second = subprocess.Popen([*argv, "-o", str(tmp_path / "b"), "--set", "n_trials=1"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    started = time.monotonic()
    while _ray_processes_of(first.pid) and time.monotonic() - started < 10:
        time.sleep(0.2)
    survivors = _ray_processes_of(first.pid)
    _, err = second.communicate(timeout=300)
    assert survivors == [], f"still alive 10 s after the next run started: {survivors}"
    assert second.returncode == 0, err
