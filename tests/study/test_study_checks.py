"""What ``--check`` refuses: sizes over their limits, non-finite numbers, storage URLs,
output folders, sampler option types, duplicate keys; the masked password; the time-left estimate."""

from __future__ import annotations

import io
import math

import pytest

from codesign.cli.main import main
from codesign.errors import SpecError, UserError
from codesign.study.progress import Costs, Counts, Progress
from codesign.study.spec import load_spec
from study.study_fixtures import write_spec


FAMILY = "families: [{type: perturbed, base: fibonacci, scale_rad: [0.0, 0.4]}]"


@pytest.fixture
def spec(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return write_spec(tmp_path, "tasks: [flat]\n")


def test_a_study_without_cmaes_is_not_held_to_the_cmaes_defaults(spec, monkeypatch):
    import codesign.study.checks as checks

    # Only the evaluation batch is left to check: the prior learns nothing, in no population.
    seen = []
    monkeypatch.setattr(checks, "batch_bytes", lambda episodes, *a: seen.append(episodes) or 0.0)
    load_spec(spec, ["controllers=[{type: prior}]", "evaluation.episodes=7"])
    assert seen == [7]


@pytest.mark.parametrize("item,want", [
    ("evaluation.episodes=1000000000", "evaluation.episodes: at most 16384 episodes of one training, validation or "
                                       "evaluation batch (the limit CODESIGN_MAX_EPISODES=16384; raise it with "
                                       "CODESIGN_MAX_EPISODES=N in the environment), got 1000000000"),
    ("surrogate.n_directions=1000000000", "surrogate.n_directions: at most 1000000 sampled directions"),
    ("training.population=100000000", "training.population: at most 4096 CMA-ES population"),
    ("controllers=[{type: prior}, {type: cmaes, population: 100000000}]",
     "controllers[1].population: at most 4096 CMA-ES population"),
    ("controllers=[{type: planner, episodes: 100000000}]", "controllers[0].episodes: at most 16384 episodes"),
    (f"search_space={{leg_counts: [1000], {FAMILY}}}", "search_space: at most 128 legs of one morphology"),
    ("executor.cpus_per_trial=.inf", "executor.cpus_per_trial: a finite number, got .inf"),
    ("executor.cpus_per_trial=1e400", "executor.cpus_per_trial: a finite number, got .inf"),
    ("surrogate.prune.eta_min=.nan", "surrogate.prune.eta_min: a finite number, got .nan"),
    ("storage=foo://bar", "storage: an Optuna storage URL with a database scheme SQLAlchemy knows"),
    ('storage="postgresql://u:secret@127.0.0.1:1/db"', "got postgresql://***@127.0.0.1:1/db"),
    ("output=../../etc", "output: a folder inside the working directory"),
    ("output=/proc/nope", "output: a folder that can be written"),
    ("surrogate.prune.quotas.foo=1", "one of the keys metric, by, bins, range, per_bin, got unknown key 'foo'"),
    ("task_overrides.flat.duration_s=1000000", "batches that fit in memory"),
])
def test_check_refuses_what_the_run_would_crash_on(spec, item, want):
    with pytest.raises(SpecError) as err:
        load_spec(spec, [item])
    assert want in str(err.value)
    assert "secret" not in str(err.value)


def test_a_limit_is_set_by_its_environment_variable(spec, monkeypatch):
    monkeypatch.setenv("CODESIGN_MAX_EPISODES", "16")
    with pytest.raises(SpecError, match=r"at most 16 episodes .*the limit CODESIGN_MAX_EPISODES=16"):
        load_spec(spec, ["evaluation.episodes=32"])
    monkeypatch.setenv("CODESIGN_MAX_EPISODES", "64")
    assert load_spec(spec, ["evaluation.episodes=32"]).evaluation.episodes == 32
    monkeypatch.setenv("CODESIGN_MAX_EPISODES", "many")
    with pytest.raises(UserError, match="CODESIGN_MAX_EPISODES: an integer limit"):
        load_spec(spec, ["evaluation.episodes=32"])


def test_a_paper_scale_study_passes(spec):
    out = load_spec(spec, [f"search_space={{leg_counts: [12, 20, 32], {FAMILY}}}", "evaluation.episodes=256", "n_trials=20000"])
    assert out.evaluation.episodes == 256


def test_an_existing_file_as_output_is_refused_and_left_alone(spec, tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SpecError, match="output: a results folder, not an existing file"):
        load_spec(spec, ["output=afile"])
    assert (tmp_path / "afile").read_text() == "x"


def test_sampler_options_are_checked_by_type(spec):
    with pytest.raises(SpecError, match=r"sampler.options.n_startup_trials: an integer \(optuna's TPESampler"):
        load_spec(spec, ["sampler.type=tpe", "sampler.options={n_startup_trials: abc}"])
    assert load_spec(spec, ["sampler.type=tpe", "sampler.options={n_startup_trials: 5}"]).sampler.options[
        "n_startup_trials"] == 5


def test_duplicate_keys_are_refused_with_both_lines(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = write_spec(tmp_path, "training:\n  episodes: 2\n  episodes: 3\n")
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert "each key once in a mapping, got 'episodes' again (first on line" in str(err.value)


def test_check_masks_the_storage_password(spec, capsys, tmp_path):
    url = f"sqlite:///{tmp_path}/s.db?password=hunter2"
    assert main(["run", str(spec), "--check", "--set", f"storage={url}"]) == 0
    out = capsys.readouterr().out
    assert "hunter2" not in out and "password=***" in out
    assert not (tmp_path / "s.db").exists()  # --check writes nothing


def test_time_left_counts_quota_slots_not_n_trials():
    # The main study: 1535 open slots, a body costs 75 s of a worker, two workers, pruning at 2 ms a trial
    # with one cell in nine hit (the rarest decides how many trials are still to ask).
    costs = Costs(capacity=2)
    for _ in range(10):
        costs.body(75.0)
    for _ in range(90):
        costs.pruned(0.002)
        costs.submitted()
    costs.to_fill = lambda: (1535 * 9.0, False)
    left, bound = costs.left(open_slots=1535, trials_left=20000 - 100, running=2)
    assert not bound
    # The two running bodies are about half done (37.5 s each); then 768 and 767 bodies on the two workers.
    assert left == pytest.approx(37.5 + 768 * 75.0 + (1535 * 9 - 1535) * 0.002)
    assert 15 * 3600 < left < 17 * 3600  # about 16 h, not the ~500 h that counting n_trials gave


def test_time_left_is_unknown_before_any_body_finishes_without_a_ledger():
    p = Progress("s", 100, stream=io.StringIO())
    p.costs.submitted(0, 12)
    line = p.line(Counts(running=1), open_slots=10)
    assert "left unknown" in line
    assert p.estimate(Counts(running=1), open_slots=10)["left_s"] is None
    p2 = Progress("s", 100, stream=io.StringIO())
    assert p2.costs.left(10, 100, 0) == (math.inf, False)
    assert "left unknown" in p2.line(Counts(), open_slots=None)  # no quotas: no guess from the trial rate either


def test_time_left_from_the_ledger_before_the_first_body_and_measured_after():
    # 12 trials, no quotas, two workers; the ledger says 12-leg bodies cost 10 s and 20-leg ones 20 s.
    costs = Costs(capacity=2, ledger={12: 10.0, 20: 20.0}, ledger_rows=8, leg_counts=(12, 20))
    costs.pruned(0.001)
    costs.submitted(1, 12)
    costs.submitted(2, 20)
    assert costs.source == "ledger"
    left, bound = costs.left(None, trials_left=12 - 1 - 2, running=2)
    # One trial in three pruned so far: 6 of the 9 left are bodies at 15 s (the mean over the space's leg
    # counts), 3 prunes at 1 ms; the running ones take their leg count's figure: 10 s and 20 s.
    # Workers free at 10 and 20 s, then each body of 15 s to the first free one: 10+15*3=55, 20+15*3=65.
    assert not bound
    assert left == pytest.approx(65.0 + 3 * 0.001, abs=0.05)
    # Once bodies finish, the measured mean takes over, with the ledger counted as one more body.
    costs.body(30.0, 1)
    costs.body(30.0, 2)
    assert costs.source == "measured"
    assert costs.per_body() == pytest.approx((30.0 + 30.0 + 15.0) / 3)
    # A leg count the ledger lacks leaves it unused: unknown until a body finishes.
    partial = Costs(capacity=2, ledger={12: 10.0}, ledger_rows=4, leg_counts=(12, 20))
    partial.submitted(1, 12)
    assert partial.source is None and partial.left(None, 5, 1) == (math.inf, False)


def test_a_running_body_counts_what_is_left_of_it(monkeypatch):
    clock = [1000.0]
    monkeypatch.setattr("codesign.study.progress.time.monotonic", lambda: clock[0])
    costs = Costs(capacity=1, ledger={12: 40.0}, ledger_rows=2, leg_counts=(12,))
    costs.submitted(7, 12)
    clock[0] += 30.0
    assert costs.left(None, 0, 1)[0] == pytest.approx(10.0)  # 40 s expected, 30 s done
    assert costs.left(None, 0, 1)[1] is False
    # Past the ledger's figure: this machine is slower than the ledger's by at least that much, so every
    # body is expected to take as long (a tenth of it left for the running one) and the figure is a bound.
    clock[0] += 100.0
    assert costs.left(None, 0, 1) == (pytest.approx(13.0), True)
    assert costs.left(None, 2, 1) == (pytest.approx(13.0 + 130.0 * 2), True)
    # Once a body of this run has been measured, a long one is only given a tenth more.
    costs.body(40.0, 7)
    costs.submitted(8, 12)
    clock[0] += 100.0
    assert costs.left(None, 0, 1) == (pytest.approx(4.0), False)


@pytest.mark.parametrize("probe, want", [
    ("print('imported', flush=True)\nimport time\ntime.sleep(60)\n", "none answered"),
    ("print('imported', flush=True)\nraise ConnectionError('no GCS at that address')\n",
     "ray.init failed: ConnectionError: no GCS at that address"),
    ("raise ImportError('broken ray')\n", "Ray could not be imported"),
])
def test_a_ray_address_is_proven_by_ray_init_within_the_timeout(probe, want, monkeypatch):
    """The probe is Ray's own ray.init in a process of its own, killed when time is up (here a stand-in
    script, so that no Ray is imported): a TCP port that accepts connections proves nothing."""
    import time

    import codesign.study.checks as checks
    from codesign.config import Context

    monkeypatch.setattr(checks, "_RAY_PROBE", probe)
    start = time.monotonic()
    with pytest.raises(SpecError) as err:
        checks.check_ray_address("127.0.0.1:9", Context("s.yaml", None), timeout_s=1.0)
    assert time.monotonic() - start < 5.0
    assert want in str(err.value) and "within 1 s" in str(err.value)
    monkeypatch.setattr(checks, "_RAY_PROBE", "print('imported')\nprint('connected')\n")
    checks.check_ray_address("127.0.0.1:9", Context("s.yaml", None), timeout_s=1.0)  # it answered: no error


def test_a_probe_past_its_timeout_is_killed_with_its_children(monkeypatch, tmp_path):
    import time

    import codesign.study.checks as checks
    from codesign.config import Context

    pids = tmp_path / "pids"
    # The probe starts a child of its own (as ray.init may) and both hang.
    monkeypatch.setattr(checks, "_RAY_PROBE", (
        "import os, subprocess, sys, time\n"
        f"child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        f"open({str(pids)!r}, 'w').write(f'{{os.getpid()}} {{child.pid}}')\n"
        "print('imported', flush=True)\ntime.sleep(60)\n"))
    with pytest.raises(SpecError, match="none answered"):
        checks.check_ray_address("127.0.0.1:9", Context("s.yaml", None), timeout_s=1.0)
    time.sleep(0.5)
    for pid in map(int, pids.read_text().split()):
        try:
            state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            continue  # gone
        assert state == "Z", (pid, state)  # dead, waiting for init to reap it (a container's init may not)


@pytest.mark.slow
def test_an_address_where_nothing_answers_is_refused_within_the_timeout(spec):
    """127.0.0.1:9: on machines that accept any TCP connection, only ray.init tells; Ray's own retries
    would go on for minutes."""
    import time

    start = time.monotonic()
    with pytest.raises(SpecError, match="executor.address: a Ray cluster that ray.init connects to within 2 s"):
        load_spec(spec, ["executor.type=ray", "executor.address=127.0.0.1:9", "executor.connect_timeout_s=2"])
    assert time.monotonic() - start < 2 + 20  # the timeout plus Ray's import on a loaded 2-core machine
