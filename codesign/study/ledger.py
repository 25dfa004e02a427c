"""The cost ledger: what a body of a study will cost before any of its bodies has finished, from the
``core_seconds`` of earlier evaluation rows.

Where the rows come from (in this order, the first that has any matching row wins):

1. this study's own ``evaluations.parquet`` (a study continued in a later part: the same settings,
   most likely the same machine);
2. the ``evaluations.parquet`` of the other results folders beside it (``output/..``: the results
   root, e.g. ``results/``), read one level deep.

A row matches a (controller, task, leg count) of the study when it has the same controller type and
the same leg count, and the same settings apart from the budget keys (:data:`SCALED_KEYS`: the
training budget ``sim_steps``, the evaluation ``episodes``, the ``seed``); rows written before
settings were recorded match on the type alone. Rows of the same task are preferred, else any
task's, and of those the rows at the study's own training budget, else any budget. A row's cost is
scaled to the study's budget: its training share (``train_seconds`` of the
row's wall time) by the ratio of training budgets, its evaluation share by the ratio of evaluated
seconds (episodes x episode length). The estimate of one (controller, task) is the median over the
matching rows; a body's is the sum over the study's controllers and tasks, per leg count. A leg
count no row covers leaves the estimate unknown: the progress line then says "unknown" rather than
guess.

Core-seconds are CPU time on a core of its own; the driver divides the CPUs among what runs on
the machine when it starts (:func:`contention`), since a loaded machine gives each worker less.
How close this comes is measured in REPRODUCTION.md ("The time left, measured").
"""

from __future__ import annotations

import json
import math
import os
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from codesign.control.registry import make_controller
from codesign.errors import UserError
from codesign.results.folder import read_spec
from codesign.results.schema import LEGACY_CONTROLLER
from codesign.results.store import EVALUATIONS_FILE
from codesign.sim.tasks import default_config

__all__ = ["Ledger", "LedgerRow", "SCALED_KEYS", "read_ledger", "body_seconds", "contention"]

#: Settings whose value scales a row's cost instead of ruling it out.
SCALED_KEYS = frozenset({"sim_steps", "episodes", "seed"})
#: At most this many results folders beside the study are read (a results root of thousands of
#: folders would make the start slow for an estimate).
MAX_FOLDERS = 64
_COLUMNS = ("task", "n_legs", "controller_type", "controller_settings", "core_seconds", "train_seconds",
            "eval_seconds", "episodes")


@dataclass(frozen=True)
class LedgerRow:
    """One earlier (body, task, controller) row: its cost and what it was run with."""

    controller_type: str
    n_legs: int
    task: str
    core_seconds: float
    train_share: float  # of the row's wall time, the part spent learning
    budget: float | None  # the training budget (settings' sim_steps), None where not known
    eval_seconds_simulated: float  # episodes x episode length (s)
    settings: dict[str, Any] | None  # None: written before settings were recorded
    source: str  # the results folder it came from


@dataclass(frozen=True)
class Ledger:
    rows: tuple[LedgerRow, ...]
    sources: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.rows)


def _duration(spec: dict[str, Any] | Any, task: str) -> float:
    overrides = spec.get("task_overrides") if isinstance(spec, dict) else spec.task_overrides
    override = ((overrides or {}).get(task) or {}).get("duration_s")
    if isinstance(override, (int, float)) and not isinstance(override, bool):
        return float(override)
    try:
        return float(default_config(task).duration_s)
    except (UserError, KeyError, ValueError):
        return math.nan  # a task this version does not know: its rows are not used


def _spec_budget(spec: dict[str, Any], controller_type: str) -> float | None:
    """The training budget of a legacy row (no settings recorded): its folder spec's ``training.sim_steps``."""
    if controller_type not in ("cmaes", LEGACY_CONTROLLER):
        return None
    training = spec.get("training")
    value = training.get("sim_steps") if isinstance(training, dict) else None
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _folder_rows(folder: Path) -> list[LedgerRow]:
    """The usable rows of one results folder; an unreadable folder gives none (it is only an estimate)."""
    import pyarrow.parquet as pq

    path = folder / EVALUATIONS_FILE
    if not path.is_file():
        return []
    try:
        spec = read_spec(folder)
        schema = pq.read_schema(path)
        columns = [c for c in _COLUMNS if c in schema.names]
        table = pq.read_table(path, columns=columns).to_pylist()
    except (UserError, OSError, ValueError):
        return []  # a damaged folder is another command's concern; the estimate does without it
    rows = []
    for r in table:
        try:
            kind = r.get("controller_type") or LEGACY_CONTROLLER
            core, train, ev = float(r["core_seconds"]), float(r.get("train_seconds") or 0.0), float(r.get("eval_seconds") or 0.0)
            settings = json.loads(r["controller_settings"]) if r.get("controller_settings") else None
            episodes, legs, task = float(r["episodes"]), int(r["n_legs"]), str(r["task"])
        except (KeyError, TypeError, ValueError):
            continue
        if not (math.isfinite(core) and core > 0 and train >= 0 and ev >= 0 and train + ev > 0):
            continue
        budget = settings.get("sim_steps") if isinstance(settings, dict) else _spec_budget(spec, kind)
        rows.append(LedgerRow(kind if kind != LEGACY_CONTROLLER else "cmaes", legs, task, core, train / (train + ev),
                              float(budget) if isinstance(budget, (int, float)) else None,
                              episodes * _duration(spec, task), settings if isinstance(settings, dict) else None,
                              str(folder)))
    return rows


def read_ledger(output_dir: Path) -> Ledger:
    """The rows of the study's own folder if it has any, else those of the folders beside it."""
    own = _folder_rows(output_dir)
    if own:
        return Ledger(tuple(own), (str(output_dir),))
    parent = output_dir.parent
    try:
        siblings = sorted(p for p in parent.iterdir() if p.is_dir() and p != output_dir)[:MAX_FOLDERS]
    except OSError:
        siblings = []
    rows = [r for p in siblings for r in _folder_rows(p)]
    return Ledger(tuple(rows), tuple(sorted({r.source for r in rows})))


def _same_settings(row: dict[str, Any] | None, mine: dict[str, Any]) -> bool:
    if row is None:
        return True  # written before settings were recorded: the type decides
    keys = (set(row) | set(mine)) - SCALED_KEYS
    return all(row.get(k) == mine.get(k) for k in keys)


def _scaled(row: LedgerRow, budget: float | None, eval_seconds: float) -> float | None:
    """The row's core-seconds at this study's budget, or None when the row cannot be scaled."""
    train = 1.0
    if row.train_share > 0.05 and (budget is not None or row.budget is not None):
        if budget is None or row.budget is None or row.budget <= 0:
            return None  # one side's budget is unknown: the ratio is
        train = budget / row.budget
    if not (math.isfinite(row.eval_seconds_simulated) and row.eval_seconds_simulated > 0 and math.isfinite(eval_seconds)):
        return None
    return row.core_seconds * (row.train_share * train + (1.0 - row.train_share) * eval_seconds / row.eval_seconds_simulated)


def body_seconds(ledger: Ledger, spec: Any) -> dict[int, float]:
    """Expected core-seconds of one body per leg count of the study's search space; a leg count is left
    out when some (controller, task) of it has no matching row."""
    out: dict[int, float] = {}
    entries = []
    for c in spec.controllers:
        controller = make_controller(c.type, c.settings)
        mine = controller.recorded_settings()
        budget = mine.get("sim_steps")
        episodes = controller.eval_episodes(spec.evaluation.episodes)
        entries.append((c.type, mine, float(budget) if isinstance(budget, (int, float)) else None, episodes))
    for n_legs in spec.search_space.leg_count_values():
        total = 0.0
        for kind, mine, budget, episodes in entries:
            candidates = [r for r in ledger.rows if r.controller_type == kind and r.n_legs == n_legs
                          and _same_settings(r.settings, mine)]
            for task in spec.tasks:
                simulated = episodes * _duration(spec, task)
                same = [r for r in candidates if r.task == task] or candidates
                # A body's cost is not proportional to its budget (a fixed part: the start-up search, the
                # model's compile), so rows run at this very budget are taken when there are any.
                same = [r for r in same if r.budget == budget] or same
                costs = [v for v in (_scaled(r, budget, simulated) for r in same) if v is not None]
                if not costs:
                    total = math.nan
                    break
                total += statistics.median(costs)
            if not math.isfinite(total):
                break
        if math.isfinite(total):
            out[int(n_legs)] = total
    return out


def contention(workers: int) -> float:
    """How many times longer a core-second takes in wall time on this machine now: the processes
    already running (the 1-minute load average, this driver included) plus ``workers`` new ones, over
    the CPUs this process may use; at least 1. 1 where the load is not known."""
    try:
        load = os.getloadavg()[0]
        cpus = len(os.sched_getaffinity(0))
    except (OSError, AttributeError):
        return 1.0
    return max(1.0, (load + max(workers, 0)) / max(cpus, 1))
