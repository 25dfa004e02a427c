"""Each held-out episode of a study's stored controllers, replayed from their saved artefacts.

Rows written by a controller before evaluations kept their episodes (the trained policies of the
committed studies) hold only each body's mean and interval. A model with a per-body random effect
needs the episodes themselves. :func:`replay_episodes` loads each body's saved policy
(``policies/trial-NNNNN-TASK.npz``), runs it again on the row's own held-out episodes (the same
``eval_seed``, the same count, the study's task overrides) and adds one row per episode to
``episodes.parquet``.

A replay must be the evaluation it stands for: each body's replayed mean of every metric is checked
against the study's row, and a mismatch stops the run (nothing of that body is written). Rows are
written after every body, and a rerun does only what is missing.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from codesign.errors import UserError, did_you_mean
from codesign.control.base import evaluate_agent

__all__ = ["ReplaySummary", "replay_episodes", "replay_plan", "MATCH_RTOL"]

#: Relative tolerance of the replayed means against the study's row. Floating-point accumulation
#: alone moves the cost of transport of a body by about 1e-9 between runs (work summed over 500
#: control steps); a wrong episode, task override or policy moves a metric by 1e-3 or more.
MATCH_RTOL = 1e-6
_CHECKED = ("tracking_error_mps", "relative_distance_error", "success_rate", "cot")


@dataclass(frozen=True)
class ReplaySummary:
    """How a replay run ended."""

    controller: str
    bodies_done: int
    bodies_left: int
    episodes_written: int
    core_seconds: float


def replay_plan(results_dir: str | Path, controller: str | None = None, *, tasks: tuple[str, ...] | None = None):
    """(spec, controller name, trials table, the study rows still to replay, in trial and task order)."""
    import pandas as pd

    from codesign.results.reader import ALL, controllers, load
    from codesign.results.store import EPISODES_FILE
    from codesign.study.spec import load_spec

    root = Path(results_dir)
    if not (root / "spec.yaml").is_file():
        raise UserError(f"{root}: not a results folder (no spec.yaml)")
    spec = load_spec(root / "spec.yaml")
    trials, evals = load(root, ALL)
    names = controllers(evals)
    name = controller or spec.controller().name
    if name not in names:
        raise UserError(f"{root}: no rows of controller {name!r}{did_you_mean(name, names)}; its controllers are "
                        f"{', '.join(names)}")
    rows = evals[evals.controller == name]
    if tasks:
        bad = [t for t in tasks if t not in set(rows.task)]
        if bad:
            raise UserError(f"{root}: controller {name!r} has no rows of task {bad[0]!r}")
        rows = rows[rows.task.isin(tasks)]
    path = root / EPISODES_FILE
    if path.is_file():
        have = pd.read_parquet(path, columns=["trial", "task", "controller"]).drop_duplicates()
        have = set(zip(have.trial.astype(int), have.task.astype(str), have.controller.astype(str)))
        rows = rows[[(int(t), str(k), name) not in have for t, k in zip(rows.trial, rows.task)]]
    return spec, name, trials, rows.sort_values(["trial", "task"])


def replay_episodes(results_dir: str | Path, controller: str | None = None, *, tasks: tuple[str, ...] | None = None,
                    limit: int | None = None, progress: Callable[[str], None] | None = None) -> ReplaySummary:
    """Add the held-out episodes of ``controller`` (default: the study's first) to
    ``episodes.parquet``, replaying each body's saved artefact (module docs). ``limit``: at most this
    many bodies this run (a body: one trial, all its tasks)."""
    from codesign.study.storage import folder_lock

    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise UserError(f"limit must be a positive integer, got {limit!r}")
    root = Path(results_dir)
    # One writer per folder (see rescore): episodes.parquet is read, extended and replaced per body.
    with folder_lock(root):
        return _replay(root, controller, tasks, limit, progress)


def _replay(root: Path, controller, tasks, limit, progress) -> ReplaySummary:
    import pyarrow as pa

    from codesign.results.reader import morphology_of, row_draw
    from codesign.control.registry import get_controller
    from codesign.control.pipeline import per_episode_record, task_config
    from codesign.results.paths import policy_path
    from codesign.results.store import add_episodes, episodes_table

    spec, name, trials, rows = replay_plan(root, controller, tasks=tasks)
    entry = next((c for c in spec.controllers if c.name == name), None)
    if entry is None:
        raise UserError(f"{root}: controller {name!r} was added by rescoring; its rows keep their episodes")
    cls = get_controller(entry.type)
    if not cls.learned:
        raise UserError(f"{root}: controller {name!r} ({entry.type}) saves no artefact to replay")
    first = spec.controller().name
    numbers = list(dict.fromkeys(int(t) for t in rows.trial))
    todo = numbers if limit is None else numbers[:limit]
    done = written = 0
    core = 0.0
    t0 = time.perf_counter()
    for number in todo:
        trial_row = trials[trials.trial == number].iloc[0]
        morph = morphology_of(trial_row)
        c0 = time.process_time()
        tables = []
        for r in rows[rows.trial == number].itertuples():
            path = policy_path(root, number, r.task, None if name == first else name)
            if not path.is_file():
                raise UserError(f"{path}: no saved artefact for trial {number}, task {r.task} (a study that keeps "
                                "policies writes one per body and task)")
            agent = cls().load(path)
            ev = evaluate_agent(agent, morph, task_config(r.task, spec.task_overrides.get(r.task)),
                                episodes=int(r.episodes), seed=int(r.eval_seed), nthread=1, draw=row_draw(r))
            summary = ev.summary()
            for key in _CHECKED:
                stored, again = float(getattr(r, key)), float(summary[key])
                same = (math.isnan(stored) and math.isnan(again)) or math.isclose(stored, again, rel_tol=MATCH_RTOL,
                                                                                  abs_tol=1e-12)
                if not same:
                    raise RuntimeError(f"{root}: replaying trial {number}, task {r.task} gives {key} {again!r}, the "
                                       f"study's row {stored!r}: the replay is not the evaluation it stands for")
            tables.append(episodes_table(number, r.task, name, int(r.eval_seed), per_episode_record(ev)))
        new = pa.concat_tables(tables)
        add_episodes(root, new)
        done += 1
        written += new.num_rows
        core += time.process_time() - c0
        if progress is not None:
            left = (time.perf_counter() - t0) / done * (len(todo) - done)
            progress(f"episodes {name}: {done}/{len(todo)} bodies (trial {number}), {new.num_rows} episodes, "
                     f"means match the study's rows; about {left / 60:.0f} min left")
    return ReplaySummary(name, done, len(numbers) - done, written, core)
