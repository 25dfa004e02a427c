"""One body under the paper's evaluation protocols (its robot study, Fig. S "Simulation evaluations
of Argus with 20 legs across four tasks"), under any registered controllers.

Each :class:`Protocol` sweeps one setting of one registered task over levels and measures what the
paper reports at each:

- ``flat``: the paper's flat protocol (task ``flat_paper``): tracking error at 3 s, commands
  uniform in [-0.8, 0.8]^2 m/s;
- ``legs_off``: exactly k legs disabled (task ``legs_off``, k = 0..4): the velocity kept along the
  command, as a fraction of k = 0's;
- ``payload``: a fixed mass on the core (task ``payload_fixed``, 0-40 kg): the velocity kept, as a
  fraction of 0 kg's;
- ``terrain``: blocks up to a maximum height (task ``terrain``): the success rate;
- ``push``: dropped with random velocities (task ``stabilization``): the distance to rest, beside the
  passive robot's.

The levels of a protocol share their episodes' draws (same seed, same stream): only the swept
setting differs between them, so a retention is a ratio of paired means, with a delta-method
interval. Each controller learns once per protocol, on the protocol's training task (the study's
task of that name) with the ``train``/``val`` streams, and is then scored on the ``eval`` stream.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from codesign import __version__
from codesign.control.base import evaluate_agent
from codesign.control.registry import get_controller, make_controller
from codesign.environment import numerical_environment
from codesign.errors import UserError, did_you_mean
from codesign.morphology import parse
from codesign.results.store import write_table, write_text
from codesign.sim.metrics import mean_interval, rate_interval
from codesign.sim.tasks import load, sample_episodes

__all__ = ["CURVES_FILE", "Protocol", "PROTOCOLS", "protocol", "summarize_protocol", "retention",
           "EPISODE_COLUMNS", "run_robot_eval", "headline_table", "HEADLINES", "shown", "EPISODES_FILE", "SUMMARY_FILE", "COSTS_FILE", "SETTINGS_FILE",
           "LEVELS_FILE", "AGENTS_DIR", "learn_protocol", "evaluate_level", "robot_eval_progress"]

EPISODES_FILE = "robot_eval_episodes.parquet"
SUMMARY_FILE = "robot_eval.parquet"
COSTS_FILE = "robot_eval_costs.parquet"
#: The learning curve of each (body, controller, protocol): the controller's own rows (CMA-ES: one
#: per generation), as a study keeps them in learning_curves.parquet.
CURVES_FILE = "robot_eval_curves.parquet"
SETTINGS_FILE = "robot_eval.json"
#: What each (body, controller, protocol) has finished: a ``learn`` row once the controller learnt
#: (its physics steps and core-seconds) and an ``eval`` row per level scored (its episodes, physics
#: steps and core-seconds), each written after what it records is on disk: a run stopped inside a
#: unit continues at its next level, not at its start.
LEVELS_FILE = "robot_eval_levels.parquet"
#: Where a learning controller's agent of each unit is saved once learnt, so that a continued unit
#: scores the same agent without learning again.
AGENTS_DIR = "agents"

#: The controller whose rows are compared with the paper's passive robot.
PASSIVE = "passive"

#: What one row of the per-episode table holds.
EPISODE_COLUMNS = ("controller", "protocol", "level", "episode", "along_mps", "success", "tracking_error_mps",
                   "stabilization_distance_m", "diverged")


@dataclass(frozen=True)
class Protocol:
    """One sweep of the paper's robot study.

    Attributes:
      name: what the table calls it.
      task: the registered task it evaluates on.
      key: the task setting the levels set (``None``: one level, the task as registered).
      levels: the values of ``key``; the first is the reference a retention divides by.
      measure: the per-episode column summarised (``along_mps`` for a retention).
      retention: whether the row's figure is a fraction of the reference level's.
      train_task: the task a controller learns on.
      paper: the paper's figure at a level (20 legs, its trained policy), where it gives one.
      paper_passive: the same for the passive robot (legs held at home), where it gives one.
      fixed: task settings every level shares (and learning too, where it trains on ``task``).
      unit: the measure's unit as the table prints it.
    """

    name: str
    task: str
    key: str | None
    levels: tuple[Any, ...]
    measure: str
    retention: bool
    train_task: str
    paper: dict[Any, float] = field(default_factory=dict)
    unit: str = ""
    paper_passive: dict[Any, float] = field(default_factory=dict)
    fixed: tuple[tuple[str, Any], ...] = ()

    def task_config(self, level: Any):
        """The task config of one level."""
        overrides = dict(self.fixed)
        if self.key is not None:
            overrides[self.key] = (float(level), float(level)) if self.key == "payload_kg" else level
        return load(self.task, overrides=overrides)

    def learn_config(self):
        """The task config a controller learns on."""
        return load(self.train_task, overrides=dict(self.fixed) if self.train_task == self.task else None)


PROTOCOLS: tuple[Protocol, ...] = (
    Protocol("flat", "flat_paper", None, (None,), "tracking_error_mps", False, "flat", {None: 0.30}, "m/s"),
    Protocol("legs_off", "legs_off", "legs_disabled", (0, 1, 2, 3, 4), "along_mps", True, "leg_failure",
             {2: 0.95, 4: 0.85}, "fraction of k = 0"),
    Protocol("payload", "payload_fixed", "payload_kg", (0.0, 5.0, 10.0, 20.0, 40.0), "along_mps", True, "payload",
             {20.0: 0.857, 40.0: 0.684}, "fraction of 0 kg"),
    Protocol("terrain", "terrain", "terrain_max_height_m", (0.02, 0.04, 0.06, 0.08, 0.10), "success", False,
             "terrain", {0.10: 0.70}, "success rate"),
    # Blocks 1-2 m a side covering about half the corridor (legged_gym's discrete_obstacles density:
    # 20 such blocks on an 8 m x 8 m tile); the paper gives no density, so both are reported.
    Protocol("terrain_dense", "terrain", "terrain_max_height_m", (0.02, 0.04, 0.06, 0.08, 0.10), "success", False,
             "terrain", {0.10: 0.70}, "success rate", fixed=(("terrain_blocks", 8), ("terrain_block_size_m", (1.0, 2.0)))),
    Protocol("push", "stabilization", None, (None,), "stabilization_distance_m", False, "stabilization", {None: 1.5},
             "m", {None: 2.13}),
)


def shown(controller: str, name: str) -> bool:
    """Whether a controller's rows of protocol ``name`` are set beside the paper's: the passive robot
    only where the paper gives a figure of its own (pushes), as it hardly moves otherwise."""
    return controller != PASSIVE or bool(protocol(name).paper_passive)


def protocol(name: str) -> Protocol:
    """The protocol called ``name``."""
    for p in PROTOCOLS:
        if p.name == name:
            return p
    names = [p.name for p in PROTOCOLS]
    raise UserError(f"unknown protocol {name!r}{did_you_mean(name, names)}; protocols are {', '.join(names)}")


def _along_mps(results, batch, duration_s: float) -> np.ndarray:
    """Mean velocity along the command over the episode (m/s), per episode."""
    cmd = batch.command_mps
    speed = np.linalg.norm(cmd, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        along = np.einsum("ij,ij->i", results.displacement_m, cmd) / speed / duration_s
    return np.where(speed > 0, along, np.nan)


def learn_protocol(morphology, proto: Protocol, controller: str, *, seed: int, settings: dict[str, Any] | None = None,
                   sim_steps: int | None = None):
    """``controller`` learnt on the protocol's training task: (its :class:`~codesign.control.base.Learned`,
    ``{"learn_sim_steps", "learn_core_seconds"}``, its learning curve's rows)."""
    t0 = time.process_time()
    learned = make_controller(controller, settings or {}).learn(morphology, proto.learn_config(), seed=seed,
                                                                  sim_steps=sim_steps)
    cost = {"learn_sim_steps": int(learned.sim_steps), "learn_core_seconds": time.process_time() - t0}
    return learned, cost, [{"controller": controller, "protocol": proto.name, **c} for c in learned.curve]


def evaluate_level(agent, morphology, proto: Protocol, controller: str, level, *, episodes: int,
                   seed: int) -> tuple[list[dict[str, Any]], int, float]:
    """One level's ``episodes`` evaluation episodes of ``seed`` under ``agent``: (the per-episode rows
    (:data:`EPISODE_COLUMNS`), their physics steps, their core-seconds). A level's episodes do not
    depend on which levels were scored before it (a new session per call)."""
    t0 = time.process_time()
    task = proto.task_config(level)
    results = evaluate_agent(agent, morphology, task, episodes=episodes, seed=seed)
    batch = sample_episodes(task, morphology.n_legs, seed, range(episodes), "eval")
    along = _along_mps(results, batch, task.duration_s)
    rows = [{"controller": controller, "protocol": proto.name, "level": math.nan if level is None else float(level),
             "episode": e, "along_mps": float(along[e]), "success": bool(results.success[e]),
             "tracking_error_mps": float(results.tracking_error_mps[e]),
             "stabilization_distance_m": float(results.stabilization_distance_m[e]),
             "diverged": bool(results.diverged[e])} for e in range(episodes)]
    return rows, int(results.sim_steps), time.process_time() - t0


def retention(values: np.ndarray, reference: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """``mean(values) / mean(reference)`` of paired episodes, with a delta-method interval.

    The variance of the ratio R is var(values - R reference) / (n mean(reference)^2), a t interval
    with n - 1 degrees of freedom; pairs with a missing value on either side are left out."""
    from scipy import stats

    a, b = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    n = len(a)
    if n < 2 or b.mean() <= 0:
        return math.nan, math.nan, math.nan
    r = a.mean() / b.mean()
    se = np.std(a - r * b, ddof=1) / math.sqrt(n) / b.mean()
    h = stats.t.ppf(0.5 + confidence / 2, n - 1) * se
    return float(r), float(r - h), float(r + h)


def summarize_protocol(rows: Sequence[dict[str, Any]], proto: Protocol) -> list[dict[str, Any]]:
    """One row per controller and level: the measure's mean (or rate) with a 95% interval, the
    retention against the reference level where the protocol has one, and the paper's figure."""
    out = []
    controllers = list(dict.fromkeys(r["controller"] for r in rows if r["protocol"] == proto.name))
    for controller in controllers:
        mine = [r for r in rows if r["protocol"] == proto.name and r["controller"] == controller]

        def column(level, key, mine=mine):
            picked = sorted((r for r in mine if _same(r["level"], level)), key=lambda r: r["episode"])
            return np.array([float(r[key]) for r in picked])

        reference = column(proto.levels[0], proto.measure)
        for level in proto.levels:
            values = column(level, proto.measure)
            if proto.measure == "success":
                mean, low, high = rate_interval(values.astype(bool))
            else:
                mean, low, high = mean_interval(values[np.isfinite(values)])
            row = {"protocol": proto.name, "controller": controller, "task": proto.task, "setting": proto.key or "",
                   "level": math.nan if level is None else float(level), "episodes": int(len(values)),
                   "measure": proto.measure, "mean": mean, "low": low, "high": high,
                   "diverged": int(column(level, "diverged").sum()),
                   "figure": mean, "figure_low": low, "figure_high": high, "unit": proto.unit,
                   "paper": (proto.paper_passive if controller == PASSIVE else proto.paper).get(level, math.nan)}
            if proto.retention:
                row["figure"], row["figure_low"], row["figure_high"] = retention(values, reference)
            out.append(row)
    return out


#: The paper's headline numbers of its 20-leg robot: (protocol, level, what the row says).
HEADLINES = (("flat", None, "flat: tracking error at 3 s (m/s)"),
             ("legs_off", 2, "2 legs disabled: velocity kept"),
             ("legs_off", 4, "4 legs disabled: velocity kept"),
             ("payload", 20.0, "20 kg payload: velocity kept"),
             ("payload", 40.0, "40 kg payload: velocity kept"),
             ("terrain", 0.10, "obstacles up to 0.10 m: success"),
             ("terrain_dense", 0.10, "dense obstacles up to 0.10 m: success"),
             ("push", None, "push: distance to rest (m)"))


def headline_table(summary) -> str:
    """The paper's headline numbers beside ours, as a Markdown table: one row per headline, one
    column per body and controller (figure and 95% interval), the paper's 20-leg figure first.
    The passive robot appears only on the push row, where the paper gives its figure."""
    columns = list(dict.fromkeys(zip(summary["body"], summary["controller"])))
    head = "| | paper (20 legs) | " + " | ".join(f"{b}, {c}" for b, c in columns) + " |"
    lines = [head, "|" + "---|" * (len(columns) + 2)]
    for name, level, text in HEADLINES:
        rows = summary[(summary["protocol"] == name)
                       & (summary["level"].isna() if level is None else summary["level"] == float(level))]
        if rows.empty:
            continue
        passive = rows["controller"] == PASSIVE
        paper = " / ".join(f"{v:.3g}" for v in rows.loc[~passive, "paper"].dropna().unique()) or "-"
        paper += "".join(f" (passive {v:.3g})" for v in rows.loc[passive, "paper"].dropna().unique())
        cells = []
        for body, controller in columns:
            r = rows[(rows["body"] == body) & (rows["controller"] == controller)]
            if r.empty or not shown(controller, name):
                cells.append("")
                continue
            r = r.iloc[0]
            cells.append(f"{r['figure']:.3f} [{r['figure_low']:.3f}, {r['figure_high']:.3f}]")
        if any(cells):
            lines.append(f"| {text} | {paper} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _same(stored: float, level: Any) -> bool:
    return (level is None and math.isnan(stored)) or (level is not None and stored == float(level))


def _write(rows: list[dict[str, Any]], path: Path) -> None:
    import pandas as pd

    write_table(pd.DataFrame(rows), path)


def _read_rows(path: Path) -> list[dict[str, Any]]:
    import pandas as pd

    return pd.read_parquet(path).to_dict("records") if path.exists() else []


def _level_key(level) -> float | None:
    """A level as a key that NaN (a protocol of one level) matches itself with."""
    return None if level is None or (isinstance(level, float) and math.isnan(level)) else float(level)


def _agent_path(out: Path, spec: str, controller: str, protocol_name: str) -> Path:
    """Where a learning controller's agent of a unit is saved: the body spec made a file name, cut
    short, with a hash of the whole spec (two specs never share a file, however long or alike)."""
    tag = hashlib.sha1(spec.encode()).hexdigest()[:8]
    return out / AGENTS_DIR / f"{re.sub(r'[^A-Za-z0-9._-]+', '_', spec)[:60]}-{tag}-{controller}-{protocol_name}.npz"


def _unit_agent(out: Path, spec: str, morphology, proto: Protocol, controller: str, mine: list[dict], *, seed: int,
                sim_steps: int | None):
    """(agent, learn cost) of a unit that learnt in an earlier run (its learn row in ``mine``): a
    learning controller's saved agent, another's made again (it learns nothing: free and the same);
    (None, None) where the unit has not learnt yet, or its saved agent is gone (it learns again)."""
    learnt = [r for r in mine if r["stage"] == "learn"]
    if not learnt:
        return None, None
    cost = {"learn_sim_steps": int(learnt[-1]["sim_steps"]), "learn_core_seconds": float(learnt[-1]["core_seconds"])}
    if get_controller(controller).learned:
        path = _agent_path(out, spec, controller, proto.name)
        if not path.is_file():
            return None, None
        return make_controller(controller).load(path), cost
    learned, _, _ = learn_protocol(morphology, proto, controller, seed=seed, sim_steps=sim_steps)
    return learned.agent, cost


def _unit(row: dict) -> tuple:
    return row["body"], row["controller"], row["protocol"]


def _save(rows: list[dict], out: Path, name: str, rank: dict[tuple, int]) -> None:
    """Write one of the folder's tables with its rows by unit (``rank``: the units in the order the
    folder first held them, then this run's), then (learn first) level and episode; stable, so a
    curve's generations keep their order."""
    def order(row: dict) -> tuple:
        level = _level_key(row.get("level"))
        return (rank.setdefault(_unit(row), len(rank)), row.get("stage") != "learn",
                -math.inf if level is None else level, row.get("episode", -1))

    rows.sort(key=order)
    _write(rows, out / name)


def _run_units(out: Path, units: list, morphologies: dict, tables: dict, pool, *, runs: list[dict], episodes: int,
               seed: int, sim_steps: int | None, progress: Callable[[str], None] | None) -> None:
    """Learn and score ``units`` (body spec, controller, protocol) on ``pool``, writing each result as
    it comes back: a unit's learn row after its agent and curve, a level's row after its episodes,
    the unit's cost row after its last level. Work is handed out in unit order (a unit's learning
    before its levels), so a stopped run leaves few units half done."""
    # Tables list units in the order the folder's runs asked for them (each run's bodies x
    # controllers x protocols), not in the order work finished: a parallel run stopped early and
    # continued writes what an unstopped one writes. Units no recorded run names come first.
    rank: dict[tuple, int] = {}
    asked = [(b, c, p) for run in runs for b in run.get("bodies", []) for c in run.get("controllers", [])
             for p in run.get("protocols", [])]
    for name in (EPISODES_FILE, COSTS_FILE, CURVES_FILE, LEVELS_FILE):
        for r in tables[name]:
            if _unit(r) not in asked:
                rank.setdefault(_unit(r), len(rank))
    for unit in asked:
        rank.setdefault(unit, len(rank))

    def finish(i: int) -> None:
        """Unit ``i``'s cost row, once its every level is on disk."""
        st = state[i]
        spec, controller, name = st["unit"]
        if any(_level_key(v) not in st["scored"] for v in st["proto"].levels):
            return
        levels = [st["scored"][_level_key(v)] for v in st["proto"].levels]
        cost = {**st["learn"], "eval_sim_steps": sum(int(r["sim_steps"]) for r in levels),
                "eval_core_seconds": sum(float(r["core_seconds"]) for r in levels)}
        tables[COSTS_FILE].append({**st["meta"], "controller": controller, "protocol": name, **cost})
        _save(tables[COSTS_FILE], out, COSTS_FILE, rank)  # last: a unit counts as done once its levels are on disk
        if progress is not None:
            progress(f"{spec}: {controller} {name} written ({cost['eval_sim_steps']:,} physics steps)")

    calls: list[tuple] = []  # (unit index, level index or -1 to learn, the call)
    state: dict[int, dict] = {}
    for i, (spec, controller, proto) in enumerate(units):
        unit = (spec, controller, proto.name)
        morphology = morphologies[spec]
        mine = [r for r in tables[LEVELS_FILE] if _unit(r) == unit]
        scored = {_level_key(r["level"]): r for r in mine if r["stage"] == "eval"}
        # Rows of a level this unit had not finished (a run stopped between writing them and
        # recording the level) are dropped: the level is scored again, once.
        tables[EPISODES_FILE][:] = [r for r in tables[EPISODES_FILE] if _unit(r) != unit or _level_key(r["level"]) in scored]
        agent, learn = _unit_agent(out, spec, morphology, proto, controller, mine, seed=seed, sim_steps=sim_steps)
        if learn is None and scored:
            # Its levels were scored by an agent that is gone (its file deleted): the unit starts over,
            # so that one agent scores all of it.
            scored = {}
            for name in (EPISODES_FILE, LEVELS_FILE):
                tables[name][:] = [r for r in tables[name] if _unit(r) != unit]
            _save(tables[LEVELS_FILE], out, LEVELS_FILE, rank)
        state[i] = {"unit": unit, "proto": proto, "morphology": morphology, "agent": agent, "learn": learn,
                    "scored": scored, "meta": {"body": spec, "n_legs": morphology.n_legs}}
        if learn is None:
            calls.append((i, -1, partial(learn_protocol, morphology, proto, controller, seed=seed, sim_steps=sim_steps)))
        else:
            calls += _level_calls(i, state[i], episodes, seed)
            finish(i)  # stopped after its last level was recorded, before its cost row
    calls.sort(key=lambda c: c[:2])
    while calls or pool.pending:
        while calls and pool.pending < pool.capacity:
            i, j, call = calls.pop(0)
            pool.submit((i, j), call)
        for (i, j), value in pool.wait(timeout_s=1.0):
            st = state[i]
            spec, controller, name = st["unit"]
            if j < 0:
                learned, st["learn"], curve = value
                st["agent"] = learned.agent
                if get_controller(controller).learned:
                    path = _agent_path(out, spec, controller, name)
                    path.parent.mkdir(exist_ok=True)
                    st["agent"].save(path)
                tables[CURVES_FILE][:] = [r for r in tables[CURVES_FILE] if _unit(r) != st["unit"]]
                if curve:
                    tables[CURVES_FILE] += [{**st["meta"], **c} for c in curve]
                    _save(tables[CURVES_FILE], out, CURVES_FILE, rank)
                tables[LEVELS_FILE].append({**st["meta"], "controller": controller, "protocol": name, "stage": "learn",
                                            "level": math.nan, "episodes": 0, "sim_steps": st["learn"]["learn_sim_steps"],
                                            "core_seconds": st["learn"]["learn_core_seconds"]})
                _save(tables[LEVELS_FILE], out, LEVELS_FILE, rank)
                calls = sorted(calls + _level_calls(i, st, episodes, seed), key=lambda c: c[:2])
                finish(i)
                continue
            level = st["proto"].levels[j]
            rows, steps, core_s = value
            tables[EPISODES_FILE] += [{**st["meta"], **r} for r in rows]
            _save(tables[EPISODES_FILE], out, EPISODES_FILE, rank)
            st["scored"][_level_key(level)] = row = {
                **st["meta"], "controller": controller, "protocol": name, "stage": "eval",
                "level": math.nan if level is None else float(level), "episodes": int(episodes), "sim_steps": steps,
                "core_seconds": core_s}
            tables[LEVELS_FILE].append(row)
            _save(tables[LEVELS_FILE], out, LEVELS_FILE, rank)  # after its episodes: the level counts as done
            proto = st["proto"]
            if progress is not None:
                progress(f"{spec}: {controller} {name} {'' if level is None else f'{proto.key}={level} '}done "
                         f"({core_s:,.0f} core-s)")
            finish(i)


def _level_calls(i: int, st: dict, episodes: int, seed: int) -> list[tuple]:
    """The calls that score unit ``i``'s levels not scored yet (its agent known)."""
    proto, (_, controller, _) = st["proto"], st["unit"]
    return [(i, j, partial(evaluate_level, st["agent"], st["morphology"], proto, controller, level, episodes=episodes,
                           seed=seed))
            for j, level in enumerate(proto.levels) if _level_key(level) not in st["scored"]]


def _runs(earlier: dict) -> list[dict]:
    """The runs a folder's settings record: its ``runs``, or (a folder written before they were kept)
    the one run its top-level keys name."""
    if "runs" in earlier:
        return list(earlier["runs"])
    keys = ("bodies", "controllers", "protocols", "command", "codesign", "environment")
    return [{k: earlier[k] for k in keys if k in earlier}] if earlier else []


def robot_eval_progress(out: str | Path) -> dict[str, Any]:
    """Where a robot evaluation folder stands: every unit (body, controller, protocol) its runs asked
    for, with the levels done of the protocol's and their core-seconds; the totals; and the time
    left, estimated from the mean core-seconds of the levels already scored with the same controller
    and protocol, else with the same controller on any protocol (None where neither has been:
    nothing to estimate from), plus, for a unit that has not learnt yet, the mean learning run of
    the same controller (and protocol where there is one).

    Units finished before levels were recorded (no :data:`LEVELS_FILE` rows) count as done with their
    cost row's core-seconds.
    """
    out = Path(out)
    path = out / SETTINGS_FILE
    if not path.is_file():
        raise UserError(f"{out}: a robot evaluation folder (codesign robot-eval -o), got no {SETTINGS_FILE}")
    try:
        settings = json.loads(path.read_text())
    except ValueError as exc:
        raise UserError(f"{path}: JSON written by codesign robot-eval, got {exc}") from None
    costs = {(r["body"], r["controller"], r["protocol"]): r for r in _read_rows(out / COSTS_FILE)}
    levels = _read_rows(out / LEVELS_FILE)
    asked: dict[tuple, None] = {}
    for run in _runs(settings):
        for body in run.get("bodies", []):
            for controller in run.get("controllers", []):
                for name in run.get("protocols", []):
                    asked[(body, controller, name)] = None
    for unit in costs:  # a unit on disk that no recorded run names (an older folder's) is still shown
        asked.setdefault(unit, None)
    per_level: dict[tuple, list[float]] = {}
    per_learn: dict[tuple, list[float]] = {}
    for r in levels:
        into = per_level if r["stage"] == "eval" else per_learn
        into.setdefault((r["controller"], r["protocol"]), []).append(float(r["core_seconds"]))
    for unit, r in costs.items():
        if not any(_unit(x) == unit for x in levels):
            per_learn.setdefault(unit[1:], []).append(float(r["learn_core_seconds"]))
    for unit, r in costs.items():
        if not any((x["body"], x["controller"], x["protocol"]) == unit for x in levels):
            n = len(protocol(unit[2]).levels)
            per_level.setdefault(unit[1:], []).extend([float(r["eval_core_seconds"]) / n] * n)
    units, left_s, unknown = [], 0.0, 0
    for unit in asked:
        body, controller, name = unit
        n = len(protocol(name).levels)
        mine = [r for r in levels if (r["body"], r["controller"], r["protocol"]) == unit]
        core_s = sum(float(r["core_seconds"]) for r in mine)
        if unit in costs:
            done = n
            if not mine:
                core_s = float(costs[unit]["learn_core_seconds"]) + float(costs[unit]["eval_core_seconds"])
        else:
            done = len({_level_key(r["level"]) for r in mine if r["stage"] == "eval"})
        state = "done" if unit in costs else "in progress" if mine else "not started"
        units.append({"body": body, "controller": controller, "protocol": name, "state": state, "levels_done": done,
                      "levels": n, "core_seconds": core_s})
        if state != "done":
            seen = per_level.get((controller, name)) or [v for (c, _), vs in per_level.items() if c == controller
                                                         for v in vs]
            if seen:
                left_s += (n - done) * float(np.mean(seen))
            else:
                unknown += 1
            if not any(r["stage"] == "learn" for r in mine):  # and its learning, where it has not learnt yet
                learnt = per_learn.get((controller, name)) or [v for (c, _), vs in per_learn.items() if c == controller
                                                               for v in vs]
                left_s += float(np.mean(learnt)) if learnt else 0.0
    return {"folder": str(out), "episodes": settings.get("episodes"), "seed": settings.get("seed"), "units": units,
            "done": sum(u["state"] == "done" for u in units), "in_progress": sum(u["state"] == "in progress" for u in units),
            "not_started": sum(u["state"] == "not started" for u in units),
            "core_seconds": sum(u["core_seconds"] for u in units),
            "core_seconds_left": None if unknown else left_s, "units_without_estimate": unknown}


def run_robot_eval(bodies: Sequence[str], controllers: Sequence[str], out: str | Path, *, episodes: int, seed: int,
                   protocols: Sequence[str] | None = None, sim_steps: int | None = None, command: str = "",
                   progress: Callable[[str], None] | None = None, workers: int = 1, address: str | None = None,
                   worker_setup: Callable[[], object] | None = None, pool=None) -> Path:
    """Every body (a morphology SPEC) under every protocol and controller, into folder ``out``.

    Writes :data:`EPISODES_FILE` (one row per body, controller, protocol, level and episode),
    :data:`CURVES_FILE` (each learning controller's curve per body and protocol),
    :data:`SUMMARY_FILE` (:func:`summarize_protocol` per body), :data:`COSTS_FILE` (physics steps
    and core-seconds per body, controller and protocol) and :data:`SETTINGS_FILE` (what was asked,
    the package version and the machine; ``runs`` keeps every run's command, protocols and start,
    so a folder continued with other protocols still names each command that wrote it) and
    :data:`LEVELS_FILE` (what each unit has finished). Each level of a unit (body, controller,
    protocol) is written as it finishes, a learning controller's agent is saved under
    :data:`AGENTS_DIR` once learnt, and running the same command again skips the units and levels
    already there (a unit is scored by the agent it learnt first); a folder made with other
    episodes or seed is refused rather than mixed.

    The learning runs and the levels run on ``pool`` (default: :func:`codesign.study.executors.make_pool`
    of ``workers`` and ``address``: this process, or Ray workers on this machine or a cluster, each
    calling ``worker_setup`` first); every table is written by this process, in (body, controller,
    protocol, level, episode) order whatever order the work finishes in, so the folder does not
    depend on how many workers made it.
    """
    out = Path(out)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 2:
        raise UserError(f"--episodes: at least 2 episodes per level (an interval needs two), got {episodes!r}")
    chosen = [protocol(p) for p in (protocols or [p.name for p in PROTOCOLS])]
    morphologies = {spec: parse(spec) for spec in bodies}
    settings = {"episodes": int(episodes), "seed": int(seed), "sim_steps": sim_steps}
    settings_path = out / SETTINGS_FILE
    earlier: dict = {}
    if settings_path.exists():
        earlier = json.loads(settings_path.read_text())
        differ = {k: (earlier.get(k), v) for k, v in settings.items() if earlier.get(k) != v}
        if differ:
            k, (old, new) = next(iter(differ.items()))
            raise UserError(f"{out}: holds a robot evaluation with {k} {old!r}, not {new!r}; continue it with the "
                            "same settings or choose another -o")
    elif not out.parent.is_dir():
        raise UserError(f"-o {out}: its parent folder {out.parent} does not exist")
    out.mkdir(exist_ok=True)
    this = {"bodies": list(bodies), "controllers": list(controllers), "protocols": [p.name for p in chosen],
            "command": command, "codesign": __version__, "environment": numerical_environment(),
            "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    write_text(json.dumps({**settings, **this, "runs": [*_runs(earlier), this]}, indent=2, sort_keys=True) + "\n",
               settings_path)
    tables = {name: _read_rows(out / name) for name in (EPISODES_FILE, COSTS_FILE, CURVES_FILE, LEVELS_FILE)}
    done = {_unit(r) for r in tables[COSTS_FILE]}
    units = [(spec, controller, proto) for spec in morphologies for controller in controllers for proto in chosen
             if (spec, controller, proto.name) not in done]
    owns = pool is None
    if owns:
        from codesign.study.executors import make_pool

        pool = make_pool(workers, address, worker_setup)
    try:
        _run_units(out, units, morphologies, tables, pool, runs=[*_runs(earlier), this], episodes=episodes, seed=seed,
                   sim_steps=sim_steps, progress=progress)
    finally:
        if owns:
            pool.close()
    finished = {_unit(r) for r in tables[COSTS_FILE]}
    episode_rows = [r for r in tables[EPISODES_FILE] if _unit(r) in finished]  # a half-done unit of an earlier run waits
    summary = []
    for spec in dict.fromkeys(r["body"] for r in episode_rows):
        mine = [r for r in episode_rows if r["body"] == spec]
        for proto in PROTOCOLS:  # every protocol the folder holds, this run's or an earlier one's
            summary += [{"body": spec, "n_legs": mine[0]["n_legs"], **row} for row in summarize_protocol(mine, proto)]
    _write(summary, out / SUMMARY_FILE)
    return out
