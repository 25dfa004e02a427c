"""Replay a study's trial: run an episode again with the policy the study stored for it, and render it.

The policy files follow :func:`codesign.results.paths.policy_path`; the morphology comes from the
trial's row in ``trials.parquet`` and the episode from the held-out stream the study evaluated it on,
so the video shows the robot that was scored, on an episode it was scored on.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from codesign.errors import UserError
from codesign.control.render import render_episode
from codesign.sim.tasks import task_names
import numpy as np

__all__ = ["ReplayedTrial", "trial_policy", "trial_morphology", "trial_eval_seed", "render_trial"]


@dataclass(frozen=True)
class ReplayedTrial:
    """What :func:`render_trial` rendered."""

    trial: int
    task: str
    n_legs: int
    seed: int
    policy: Path


def trial_policy(results_dir: Path, trial: int, task: str | None) -> tuple[Path, str]:
    """The stored policy file of ``trial`` for ``task`` (default: the first task that has one) and that task."""

    from codesign.results.paths import POLICIES_DIR, policy_path
    from codesign.results.store import SPEC_FILE

    if not results_dir.is_dir():
        raise UserError(f"{results_dir}: --trial needs a study's results folder, got no such folder")
    spec_file = results_dir / SPEC_FILE
    if not spec_file.is_file():
        raise UserError(f"{results_dir}: a results folder written by codesign run, got no {SPEC_FILE}")
    from codesign.results.folder import read_spec

    spec = read_spec(results_dir)
    tasks = [task] if task is not None else [str(t) for t in (spec.get("tasks") or ["flat"])]
    for t in tasks:
        path = policy_path(results_dir, trial, t)
        if path.is_file():
            return path, t
    have = sorted(p.name for p in (results_dir / POLICIES_DIR).glob(f"trial-{trial:05d}-*.npz"))
    where = policy_path(results_dir, trial, tasks[0])
    hint = f"; trial {trial} has {', '.join(have)}" if have else (
        f"; the study keeps policies of completed trials only, in {results_dir / POLICIES_DIR}")
    raise UserError(f"{results_dir}: no stored policy for trial {trial}"
                    f"{'' if task is None else f' and task {task}'} (expected {where}){hint}")


def trial_morphology(results_dir: Path, trial: int, meta: dict):
    """The morphology of a study trial: its ``trials.parquet`` row (force limits included), else its policy's meta."""

    from codesign.morphology import Morphology
    from codesign.results.store import TRIALS_FILE

    path = results_dir / TRIALS_FILE
    if path.is_file():
        import pandas as pd

        from codesign.results.reader import morphology_of

        rows = pd.read_parquet(path, columns=["trial", "morphology", "generator", "directions", "force_limits"])
        rows = rows[rows["trial"] == trial]
        if len(rows) and rows["directions"].iloc[0] is not None:
            return morphology_of(rows.iloc[0])
    m = meta.get("morphology") or {}
    if m.get("directions"):
        limits = m.get("force_limits")
        return Morphology(np.asarray(m["directions"], dtype=float).reshape(-1, 3),
                          None if limits is None else np.asarray(limits, dtype=float),
                          name=str(m.get("name") or f"trial-{trial}"), generator=str(m.get("generator") or "custom"))
    raise UserError(f"{results_dir}: trial {trial}: no morphology in {TRIALS_FILE} nor in its policy's metadata")


def trial_eval_seed(results_dir: Path, trial: int, task: str, meta: dict) -> int:
    """The eval-stream seed the study evaluated ``trial`` on ``task`` with (0 when nothing says)."""

    from codesign.results.store import EVALUATIONS_FILE

    path = results_dir / EVALUATIONS_FILE
    if path.is_file():
        import pandas as pd

        ev = pd.read_parquet(path, columns=["trial", "task", "eval_seed"])
        ev = ev[(ev["trial"] == trial) & (ev["task"] == task)]["eval_seed"].dropna()
        if len(ev):
            return int(ev.iloc[0])
    stream = meta.get("eval_stream") or {}
    if "seed" in stream:
        return int(stream["seed"])
    from codesign.results.folder import read_spec

    spec = read_spec(results_dir)
    seed = (spec.get("evaluation") or {}).get("seed")
    if isinstance(seed, int):
        return seed
    if isinstance(spec.get("seed"), int):
        from codesign.study.spec import derive_seed

        return derive_seed(spec["seed"], "eval")  # as StudySpec.eval_seed derives it
    return 0


def _task_overrides(meta: dict, task: str) -> dict | None:
    over = meta.get("task_overrides")
    if not isinstance(over, dict) or not over:
        return None
    # Study-wide overrides are keyed by task; a single training run's are the task's own.
    if isinstance(over.get(task), dict):
        return over[task]

    return None if any(k in task_names() for k in over) else over


def render_trial(results_dir: str | os.PathLike, trial: int, output: str | os.PathLike, *, task: str | None = None,
                 seed: int | None = None, warn: Callable[[str], None] | None = None, **render) -> ReplayedTrial:
    """Render ``trial`` of the study in ``results_dir`` to ``output`` with its stored policy for ``task``
    (default: the study's first task with one); ``render`` goes to
    :func:`~codesign.control.render.render_episode` (``episode``, ``frames``, ``fps``, ``size``)."""
    from codesign.control.io import load_policy

    results_dir = Path(results_dir)
    policy, task = trial_policy(results_dir, int(trial), task)
    meta = load_policy(policy).meta
    morph = trial_morphology(results_dir, int(trial), meta)
    if seed is None:
        seed = trial_eval_seed(results_dir, int(trial), task, meta)
    render_episode(morph, output, policy_path=policy, task=task, seed=seed, task_overrides=_task_overrides(meta, task),
                   warn=warn, **render)
    return ReplayedTrial(int(trial), task, morph.n_legs, int(seed), policy)
