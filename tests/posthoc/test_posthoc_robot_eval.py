"""The paper's robot-study protocols on one body: paired retention intervals, the tables written,
a run that continues where it stopped, and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from codesign.errors import UserError
from codesign.posthoc.robot_eval import (
    COSTS_FILE,
    EPISODES_FILE,
    PROTOCOLS,
    SETTINGS_FILE,
    SUMMARY_FILE,
    headline_table,
    protocol,
    retention,
    run_robot_eval,
    summarize_protocol,
)


def test_retention_of_identical_pairs_is_one_with_no_width():
    x = np.array([0.5, 0.6, 0.7, 0.8])
    r, low, high = retention(x, x)
    assert r == pytest.approx(1.0) and low == pytest.approx(1.0) and high == pytest.approx(1.0)


def test_retention_interval_covers_the_true_ratio():
    """Paired draws with a true ratio of 0.9: the 95% interval covers it about 95% of the time."""
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(400):
        ref = rng.normal(0.8, 0.1, 40)
        val = 0.9 * ref + rng.normal(0, 0.05, 40)
        _, low, high = retention(val, ref)
        hits += low <= 0.9 <= high
    assert 0.91 <= hits / 400 <= 0.99


def test_retention_leaves_out_pairs_with_a_missing_side():
    r, _, _ = retention(np.array([1.0, np.nan, 2.0, 4.0]), np.array([2.0, 2.0, np.nan, 4.0]))
    assert r == pytest.approx(5.0 / 6.0)


def test_summary_carries_the_paper_figure_and_the_passive_one():
    push = protocol("push")
    rows = [{"controller": c, "protocol": "push", "level": math.nan, "episode": e, "along_mps": math.nan,
             "success": False, "tracking_error_mps": math.nan, "stabilization_distance_m": 1.0 + e,
             "diverged": False} for c in ("prior", "passive") for e in range(3)]
    out = {r["controller"]: r for r in summarize_protocol(rows, push)}
    assert out["prior"]["paper"] == 1.5 and out["passive"]["paper"] == 2.13
    assert out["prior"]["figure"] == pytest.approx(2.0) and out["prior"]["episodes"] == 3


def test_every_protocol_names_a_registered_task():
    from codesign.sim.tasks import task_names

    for p in PROTOCOLS:
        assert p.task in task_names() and p.train_task in task_names()
        for level in p.levels:
            p.task_config(level)


def test_unknown_protocol_suggests_one():
    with pytest.raises(UserError, match="unknown protocol 'legs_of'.*legs_off"):
        protocol("legs_of")


def test_a_small_run_writes_its_tables_and_continues(tmp_path):
    out = tmp_path / "eval"
    said: list[str] = []
    run_robot_eval(["thomson:12"], ["passive"], out, episodes=2, seed=1, protocols=["flat"], progress=said.append,
                   command="first")
    episodes = pd.read_parquet(out / EPISODES_FILE)
    assert len(episodes) == 2 and set(episodes["protocol"]) == {"flat"}
    assert np.isfinite(episodes["tracking_error_mps"]).all()
    assert json.loads((out / SETTINGS_FILE).read_text())["episodes"] == 2
    said.clear()
    run_robot_eval(["thomson:12"], ["passive"], out, episodes=2, seed=1, protocols=["flat", "push"],
                   progress=said.append, command="second")
    # Every run's command stays on record, not only the last one's.
    settings = json.loads((out / SETTINGS_FILE).read_text())
    assert [(r["command"], r["protocols"]) for r in settings["runs"]] == [("first", ["flat"]),
                                                                        ("second", ["flat", "push"])]
    assert settings["command"] == "second" and all("started" in r and "environment" in r for r in settings["runs"])
    assert not any("flat" in line for line in said) and any("push written" in line for line in said)
    episodes2 = pd.read_parquet(out / EPISODES_FILE)
    pd.testing.assert_frame_equal(episodes2[episodes2["protocol"] == "flat"].reset_index(drop=True), episodes)
    summary = pd.read_parquet(out / SUMMARY_FILE)
    assert set(summary["protocol"]) == {"flat", "push"}
    assert len(pd.read_parquet(out / COSTS_FILE)) == 2


def test_a_folder_written_before_runs_were_kept_keeps_its_one_run_first(tmp_path):
    out = tmp_path / "eval"
    out.mkdir()
    legacy = {"episodes": 2, "seed": 1, "sim_steps": None, "bodies": ["thomson:12"], "controllers": ["passive"],
              "protocols": ["flat"], "command": "codesign robot-eval thomson:12 ...", "codesign": "0.1.0",
              "environment": {"python": "3.11"}}
    (out / SETTINGS_FILE).write_text(json.dumps(legacy))
    run_robot_eval(["thomson:12"], ["passive"], out, episodes=2, seed=1, protocols=["push"], command="later")
    runs = json.loads((out / SETTINGS_FILE).read_text())["runs"]
    assert runs[0] == {k: legacy[k] for k in ("bodies", "controllers", "protocols", "command", "codesign",
                                              "environment")}
    assert [r["command"] for r in runs] == [legacy["command"], "later"]


def test_a_folder_of_other_settings_is_refused(tmp_path):
    out = tmp_path / "eval"
    run_robot_eval(["thomson:12"], ["passive"], out, episodes=2, seed=1, protocols=["flat"])
    with pytest.raises(UserError, match="holds a robot evaluation with episodes 2, not 3"):
        run_robot_eval(["thomson:12"], ["passive"], out, episodes=3, seed=1, protocols=["flat"])


def test_the_command_line_writes_the_figure(tmp_path, capsys):
    from codesign.cli.main import main

    out = tmp_path / "eval"
    assert main(["robot-eval", "thomson:12", "--controllers", "passive", "--protocols", "flat", "--episodes", "2",
                 "-o", str(out), "--quiet"]) == 0
    assert "robot_eval.parquet: 1 rows; no figure (flat ground has no panel)" in capsys.readouterr().out
    assert not (out / "robot_eval.png").exists()
    assert main(["robot-eval", "thomson:12", "--controllers", "passive", "--protocols", "flat,push", "--episodes", "2",
                 "-o", str(out), "--quiet"]) == 0
    assert (out / "robot_eval.png").stat().st_size > 0 and (out / "robot_eval.pdf").exists()
    assert "robot_eval.parquet: 2 rows; figure" in capsys.readouterr().out
    table = (out / "robot_eval.md").read_text().splitlines()
    assert table[0] == "| | paper (20 legs) | thomson:12, passive |"
    # The passive robot has no flat headline: the paper gives it on pushes only.
    assert len(table) == 3 and table[2].startswith("| push: distance to rest (m) |")


@pytest.mark.parametrize("argv, message", [
    (["--controllers", "nope"], "--controllers: unknown controller 'nope'"),
    (["--protocols", "flat,flat"], "--protocols: a name is given twice"),
    (["--episodes", "1"], "--episodes: an integer >= 2, got 1"),
    (["--seed", "-1"], "--seed: an integer >= 0, got -1"),
])
def test_the_command_line_refuses_bad_input_in_one_line(tmp_path, capsys, argv, message):
    from codesign.cli.main import main

    assert main(["robot-eval", "thomson:12", "-o", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "x").exists()


def test_the_headline_table_puts_the_paper_beside_each_body():
    summary = pd.DataFrame([
        {"body": "thomson:20", "controller": "cmaes", "protocol": "legs_off", "level": 2.0, "figure": 0.8,
         "figure_low": 0.75, "figure_high": 0.85, "paper": 0.95},
        {"body": "thomson:20", "controller": "passive", "protocol": "push", "level": math.nan, "figure": 0.9,
         "figure_low": 0.8, "figure_high": 1.0, "paper": 2.13},
        {"body": "thomson:20", "controller": "cmaes", "protocol": "push", "level": math.nan, "figure": 0.6,
         "figure_low": 0.5, "figure_high": 0.7, "paper": 1.5}])
    lines = headline_table(summary).splitlines()
    assert lines[0] == "| | paper (20 legs) | thomson:20, cmaes | thomson:20, passive |"
    assert lines[2] == "| 2 legs disabled: velocity kept | 0.95 | 0.800 [0.750, 0.850] |  |"
    assert lines[3] == "| push: distance to rest (m) | 1.5 (passive 2.13) | 0.600 [0.500, 0.700] | 0.900 [0.800, 1.000] |"


def test_a_learning_controller_s_curve_is_kept_per_body_and_protocol(tmp_path):
    from codesign.posthoc.robot_eval import CURVES_FILE

    out = tmp_path / "eval"
    run_robot_eval(["thomson:12"], ["passive"], out, episodes=2, seed=1, protocols=["flat"], sim_steps=3000)
    assert not (out / CURVES_FILE).exists()  # nothing learnt, nothing to keep
    run_robot_eval(["thomson:12"], ["passive", "cmaes"], out, episodes=2, seed=1, protocols=["flat"], sim_steps=3000)
    curves = pd.read_parquet(out / CURVES_FILE)
    assert set(curves.controller) == {"cmaes"} and set(curves.protocol) == {"flat"} and set(curves.body) == {"thomson:12"}
    assert {"generation", "best"} <= set(curves.columns) and len(curves) >= 1


class _Stop(Exception):
    """Stands for a kill: raised from inside a run."""


def _stop_at(monkeypatch, call: int, target: str = "evaluate_agent"):
    """Make the ``call``-th call of robot_eval's ``target`` raise :class:`_Stop`; returns the calls' log."""
    import codesign.posthoc.robot_eval as robot_eval

    real, calls = getattr(robot_eval, target), []

    def spy(*args, **kwargs):
        calls.append(args)
        if len(calls) == call:
            raise _Stop(f"stopped at call {call}")
        return real(*args, **kwargs)

    monkeypatch.setattr(robot_eval, target, spy)
    return calls


def _episodes_of(out):
    return pd.read_parquet(out / EPISODES_FILE).sort_values(["controller", "protocol", "level", "episode"]).reset_index(
        drop=True)


def test_a_run_stopped_inside_a_unit_continues_at_its_next_level_with_the_agent_it_learnt(tmp_path, monkeypatch):
    """Stopped while scoring the third of legs_off's five levels: the next run scores the last three
    only, with the agent learnt before the stop (saved: the controller does not learn again), and
    the folder ends as a run without a stop leaves it. With its saved agent deleted instead, the
    unit starts over (learns again and scores all five levels): that copy is the run without a stop
    the first is compared with. (A controller that learns nothing is made again: the next test.)"""
    from codesign.control.registry import get_controller
    from codesign.posthoc.robot_eval import AGENTS_DIR, LEVELS_FILE

    controller = "cmaes"
    kw = dict(episodes=2, seed=1, protocols=["legs_off"], sim_steps=2000)
    out = tmp_path / "stopped"
    with monkeypatch.context() as m:
        _stop_at(m, 3)
        with pytest.raises(_Stop):
            run_robot_eval(["octahedron"], [controller], out, **kw)
    levels = pd.read_parquet(out / LEVELS_FILE)
    assert levels.stage.tolist() == ["learn", "eval", "eval"] and not (out / COSTS_FILE).exists()
    assert sorted(pd.read_parquet(out / EPISODES_FILE).level.unique()) == [0.0, 1.0]
    (saved,) = (out / AGENTS_DIR).iterdir()
    assert saved.name.startswith("octahedron-") and saved.name.endswith("-cmaes-legs_off.npz")
    import shutil

    gone = tmp_path / "agent-gone"
    shutil.copytree(out, gone)
    shutil.rmtree(gone / AGENTS_DIR)
    with monkeypatch.context() as m:
        calls = _stop_at(m, 0)
        m.setattr(get_controller(controller), "learn", lambda *a, **k: pytest.fail("learnt again"))
        run_robot_eval(["octahedron"], [controller], out, **kw)
    assert len(calls) == 3  # levels 2, 3 and 4
    # Its saved agent deleted, the unit starts over rather than mixing two agents' levels.
    with monkeypatch.context() as m:
        calls = _stop_at(m, 0)
        run_robot_eval(["octahedron"], [controller], gone, **kw)
    assert len(calls) == 5 and pd.read_parquet(gone / LEVELS_FILE).stage.tolist() == ["learn"] + ["eval"] * 5
    whole = gone
    pd.testing.assert_frame_equal(_episodes_of(out), _episodes_of(whole))
    costs, whole_costs = pd.read_parquet(out / COSTS_FILE), pd.read_parquet(whole / COSTS_FILE)
    assert len(costs) == 1
    for key in ("learn_sim_steps", "eval_sim_steps"):
        assert costs[key].tolist() == whole_costs[key].tolist()
    pd.testing.assert_frame_equal(pd.read_parquet(out / SUMMARY_FILE), pd.read_parquet(whole / SUMMARY_FILE))


def _killed_writing(monkeypatch, when, out, protocol_name):
    """A passive robot-eval of ``protocol_name`` into ``out`` killed at the first table write that
    ``when(rows, path)`` picks, before that write."""
    import codesign.posthoc.robot_eval as robot_eval

    real = robot_eval._write

    def write(rows, path):
        if when(rows, path):
            raise _Stop(f"killed before writing {path.name}")
        return real(rows, path)

    with monkeypatch.context() as m:
        m.setattr(robot_eval, "_write", write)
        with pytest.raises(_Stop):
            run_robot_eval(["octahedron"], ["passive"], out, episodes=2, seed=1, protocols=[protocol_name])


def test_a_level_whose_rows_were_written_but_not_recorded_is_scored_again_once(tmp_path, monkeypatch):
    """Stopped between writing a level's episodes and recording the level: the next run drops those
    rows and scores the level again, so no episode is in the table twice; a controller that learns
    nothing keeps no agent (it is made again)."""
    from codesign.posthoc.robot_eval import AGENTS_DIR, LEVELS_FILE

    out = tmp_path / "eval"
    _killed_writing(monkeypatch, lambda rows, path: path.name == LEVELS_FILE and any(r["stage"] == "eval" for r in rows),
                    out, "payload")
    assert len(pd.read_parquet(out / EPISODES_FILE)) == 2  # the first level's rows, not recorded
    with monkeypatch.context() as m:
        calls = _stop_at(m, 0)
        run_robot_eval(["octahedron"], ["passive"], out, episodes=2, seed=1, protocols=["payload"])
    assert len(calls) == 5  # the unrecorded level again, and the four after it
    episodes = pd.read_parquet(out / EPISODES_FILE)
    assert len(episodes) == 2 * 5 and not episodes.duplicated(["protocol", "level", "episode"]).any()
    assert not (out / AGENTS_DIR).exists()


def test_progress_counts_units_and_levels_and_estimates_the_rest_from_the_same_controller(tmp_path, monkeypatch,
                                                                                         capsys):
    from codesign.cli.main import main
    from codesign.posthoc.robot_eval import robot_eval_progress

    out = tmp_path / "eval"
    run_robot_eval(["octahedron"], ["passive"], out, episodes=2, seed=1, protocols=["push"])
    with monkeypatch.context() as m:
        _stop_at(m, 3)
        with pytest.raises(_Stop):
            run_robot_eval(["octahedron"], ["passive"], out, episodes=2, seed=1, protocols=["push", "payload", "legs_off"])
    p = robot_eval_progress(out)
    states = {u["protocol"]: (u["state"], u["levels_done"], u["levels"]) for u in p["units"]}
    assert states == {"push": ("done", 1, 1), "payload": ("in progress", 2, 5), "legs_off": ("not started", 0, 5)}
    levels = pd.read_parquet(out / "robot_eval_levels.parquet")
    payload = levels[(levels.protocol == "payload") & (levels.stage == "eval")].core_seconds
    everything = levels[levels.stage == "eval"].core_seconds
    learns = levels[levels.stage == "learn"].core_seconds
    # payload's 3 levels left at payload's mean; legs_off's 5 (no level scored yet) at the controller's
    # mean, and its learning (not begun) at the controller's mean learning run.
    assert p["core_seconds_left"] == pytest.approx(3 * payload.mean() + 5 * everything.mean() + learns.mean())
    assert p["core_seconds"] == pytest.approx(levels.core_seconds.sum())
    assert main(["status", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "  octahedron  passive  push: done (1 of 1 levels, " + f"{p['units'][0]['core_seconds']:,.0f} core-s)"
    assert lines[-1].startswith("3 units asked: 1 done, 1 in progress, 1 not started;") and "core-hours left" in lines[-1]
    assert main(["status", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["in_progress"] == 1
    with pytest.raises(UserError, match="a robot evaluation folder .* got no robot_eval.json"):
        robot_eval_progress(tmp_path)
    # A run of the finished protocol alone summarises it alone: the half-done payload unit waits.
    run_robot_eval(["octahedron"], ["passive"], out, episodes=2, seed=1, protocols=["push"])
    assert set(pd.read_parquet(out / SUMMARY_FILE).protocol) == {"push"}


class _ReversePool:
    """Runs the calls in flight in the reverse of their order when waited for, three at a time: work
    that finishes out of order, as it does on several workers."""

    capacity = 3

    def __init__(self):
        self.calls = []

    @property
    def pending(self):
        return len(self.calls)

    def submit(self, key, fn, *args):
        self.calls.append((key, fn, args))

    def wait(self, timeout_s=None):
        done, self.calls = self.calls[::-1], []
        return [(key, fn(*args)) for key, fn, args in done]

    def close(self):
        self.calls = []


def test_work_that_finishes_out_of_order_writes_the_folder_a_single_process_writes(tmp_path):
    """Levels of one unit finished in reverse (units finished out of order: the parallel-run test below)."""
    kw = dict(episodes=2, seed=1, protocols=["payload"])
    run_robot_eval(["octahedron"], ["passive"], tmp_path / "one", **kw)
    run_robot_eval(["octahedron"], ["passive"], tmp_path / "many", pool=_ReversePool(), **kw)
    for name in (EPISODES_FILE, SUMMARY_FILE):
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "many" / name), pd.read_parquet(tmp_path / "one" / name))
    for name in (COSTS_FILE, "robot_eval_levels.parquet"):
        a, b = pd.read_parquet(tmp_path / "many" / name), pd.read_parquet(tmp_path / "one" / name)
        pd.testing.assert_frame_equal(a.drop(columns=a.filter(like="core_seconds").columns),
                                      b.drop(columns=b.filter(like="core_seconds").columns))


@pytest.mark.slow  # starts a local Ray instance (about 15 s on 2 cores); run with -m slow
def test_two_ray_workers_write_the_folder_one_process_writes(tmp_path, capsys):
    from codesign.cli.main import main

    argv = ["robot-eval", "octahedron", "--controllers", "passive,cmaes", "--protocols", "legs_off", "--episodes", "2",
            "--sim-steps", "2000", "--quiet"]
    assert main([*argv, "-o", str(tmp_path / "one")]) == 0
    assert main([*argv, "-o", str(tmp_path / "two"), "--workers", "2"]) == 0
    for name in (EPISODES_FILE, SUMMARY_FILE):
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "two" / name), pd.read_parquet(tmp_path / "one" / name))


def test_a_unit_stopped_after_its_last_level_gets_its_cost_row_without_scoring_again(tmp_path, monkeypatch):
    out = tmp_path / "eval"
    _killed_writing(monkeypatch, lambda rows, path: path.name == COSTS_FILE, out, "push")
    assert not (out / COSTS_FILE).exists()
    with monkeypatch.context() as m:
        calls = _stop_at(m, 0)
        run_robot_eval(["octahedron"], ["passive"], out, episodes=2, seed=1, protocols=["push"])
    assert calls == [] and len(pd.read_parquet(out / COSTS_FILE)) == 1 and len(pd.read_parquet(out / EPISODES_FILE)) == 2


class _StopAfterOnePool(_ReversePool):
    """Two calls in flight; the first wait runs the last one submitted, the second is a kill."""

    capacity = 2

    def __init__(self):
        super().__init__()
        self.waits = 0

    def wait(self, timeout_s=None):
        self.waits += 1
        if self.waits > 1:
            raise _Stop("killed while work was in flight")
        key, fn, args = self.calls.pop()
        return [(key, fn(*args))]


def test_a_parallel_run_stopped_early_and_continued_lists_units_in_the_order_asked_for(tmp_path):
    """The second unit's work finished first, then the run was killed: continued, the folder lists
    the units in the command's order, as an unstopped run does, not in the order work finished."""
    from codesign.posthoc.robot_eval import LEVELS_FILE

    kw = dict(episodes=2, seed=1, protocols=["push", "flat"])
    run_robot_eval(["octahedron"], ["passive"], tmp_path / "one", **kw)
    with pytest.raises(_Stop):
        run_robot_eval(["octahedron"], ["passive"], tmp_path / "two", pool=_StopAfterOnePool(), **kw)
    assert pd.read_parquet(tmp_path / "two" / LEVELS_FILE).protocol.tolist() == ["flat"]  # the second unit first
    run_robot_eval(["octahedron"], ["passive"], tmp_path / "two", **kw)
    for name in (EPISODES_FILE, SUMMARY_FILE, LEVELS_FILE):
        a, b = pd.read_parquet(tmp_path / "two" / name), pd.read_parquet(tmp_path / "one" / name)
        pd.testing.assert_frame_equal(a.drop(columns=a.filter(like="core_seconds").columns),
                                      b.drop(columns=b.filter(like="core_seconds").columns))
