"""Train-then-evaluate for one morphology on several tasks: what a study trial runs."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any, Callable, Sequence

from codesign.sim.metrics import METRICS  # per-task metrics every result carries (each with _lo, _hi)
from codesign.control.training import TrainConfig, evaluate, train
from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim.tasks import default_config, task_names

__all__ = ["evaluate_morphology", "task_config", "METRICS"]




def task_config(name: str, overrides: dict | None = None):
    cfg = default_config(name)
    return cfg.replace(**overrides) if overrides else cfg


def evaluate_morphology(
    morphology: Morphology,
    tasks: Sequence[str],
    *,
    training: TrainConfig | Mapping[str, Any] | None = None,
    train_seed: int,
    eval_episodes: int,
    eval_seed: int,
    task_overrides: dict | None = None,
    progress: Callable[[str], None] | None = None,
    nthread: int | None = None,
) -> list[dict]:
    """Train a policy per task (the ``training`` protocol, same budget for every body) and evaluate it.

    Returns one dict per task with the metrics, their 95% intervals, episode counts, timings,
    the simulation budget actually used (``train_sim_steps``, ``core_seconds``), whether the
    wall-clock cap was hit, the seeds, the training ``curve`` and the returned ``policy``
    (parameters, architecture, observation mode). ``nthread`` caps the simulation threads (a
    study worker passes its CPU share).
    """
    from codesign.sim.runner import EpisodeRunner

    unknown = [t for t in tasks if t not in task_names()]
    if unknown:
        raise UserError(f"unknown task {unknown[0]!r}; expected one of {', '.join(task_names())}")
    overrides = task_overrides or {}
    if training is None:
        base = TrainConfig()
    elif isinstance(training, TrainConfig):
        base = training
    else:
        base = TrainConfig().replace(**{k: (tuple(v) if k == "hidden" else v) for k, v in training.items()})
    base = base.replace(seed=int(train_seed), **({"nthread": int(nthread)} if nthread is not None else {}))
    runner = EpisodeRunner(morphology, nthread=base.nthread)
    out = []
    for name in tasks:
        cfg = task_config(name, overrides.get(name))
        t0, c0 = time.perf_counter(), time.process_time()
        result = train(morphology, cfg, base, runner=runner,
                       progress=(lambda msg, n=name: progress(f"{n}: {msg}")) if progress else None)
        train_s = time.perf_counter() - t0
        t1, c1 = time.perf_counter(), time.process_time()
        ev = evaluate(morphology, cfg, result.params, episodes=int(eval_episodes), seed=int(eval_seed),
                      hidden=base.hidden, branch=base.branch, observation=base.observation, runner=runner)
        eval_s = time.perf_counter() - t1
        summary = ev.summary()
        row: dict[str, Any] = {"task": name}
        for key in METRICS:
            for suffix in ("", "_lo", "_hi"):
                value = summary.get(key + suffix, math.nan)
                row[key + suffix] = float(value) if value is not None else math.nan
        row.update(episodes=int(summary["episodes"]), diverged_episodes=int(summary["diverged_episodes"]),
                   train_seconds=train_s, eval_seconds=eval_s, train_seed=int(train_seed), eval_seed=int(eval_seed),
                   eval_sim_steps=int(ev.sim_steps), core_seconds=float(time.process_time() - c0),
                   eval_core_seconds=float(time.process_time() - c1), **result.record(),
                   curve=list(result.curve),
                   policy={"params": result.params.tolist(), "hidden": list(base.hidden), "branch": base.branch,
                           "observation": base.observation})
        out.append(row)
    return out
