"""Train-then-evaluate for one morphology on several tasks: what a study trial runs."""

from __future__ import annotations

import math
import time
from typing import Callable, Sequence

from codesign.control.training import TrainConfig, evaluate, train
from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim.tasks import TASK_NAMES, default_config

__all__ = ["evaluate_morphology", "task_config"]


def task_config(name: str, overrides: dict | None = None):
    cfg = default_config(name)
    return cfg.replace(**overrides) if overrides else cfg


def evaluate_morphology(
    morphology: Morphology,
    tasks: Sequence[str],
    *,
    train_budget_s: float,
    train_seed: int,
    eval_episodes: int,
    eval_seed: int,
    warm_start: bool = True,
    task_overrides: dict | None = None,
    progress: Callable[[str], None] | None = None,
    train_config: TrainConfig | None = None,
    nthread: int | None = None,
) -> list[dict]:
    """Train a policy per task (``train_budget_s`` each) and evaluate it on held-out episodes.

    Returns one dict per task with the metrics, their 95% intervals, episode counts, timings,
    the seeds used and the training ``curve`` (list of per-generation dicts). ``nthread`` caps
    the simulation threads (a study worker passes its CPU share).
    """
    from codesign.sim.runner import EpisodeRunner

    unknown = [t for t in tasks if t not in TASK_NAMES]
    if unknown:
        raise UserError(f"unknown task {unknown[0]!r}; expected one of {', '.join(TASK_NAMES)}")
    overrides = task_overrides or {}
    base = train_config or TrainConfig()
    if nthread is not None:
        base = TrainConfig(**{**base.__dict__, "nthread": int(nthread)})
    runner = EpisodeRunner(morphology, nthread=base.nthread)
    out = []
    for name in tasks:
        cfg = task_config(name, overrides.get(name))
        tc = TrainConfig(**{**base.__dict__, "budget_s": float(train_budget_s), "generations": None,
                            "seed": int(train_seed), "warm_start": bool(warm_start)})
        t0 = time.perf_counter()
        result = train(morphology, cfg, tc, runner=runner,
                       progress=(lambda msg, n=name: progress(f"{n}: {msg}")) if progress else None)
        train_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        ev = evaluate(morphology, cfg, result.params, episodes=int(eval_episodes), seed=int(eval_seed),
                      hidden=tc.hidden, runner=runner)
        eval_s = time.perf_counter() - t1
        summary = ev.summary()
        row = {"task": name}
        for key in ("tracking_error_mps", "relative_distance_error", "success_rate", "cot", "stabilization_distance_m"):
            for suffix in ("", "_lo", "_hi"):
                value = summary.get(key + suffix, math.nan)
                row[key + suffix] = float(value) if value is not None else math.nan
        row.update(episodes=int(summary["episodes"]), diverged_episodes=int(summary["diverged_episodes"]),
                   train_seconds=train_s, eval_seconds=eval_s, train_generations=result.generations,
                   train_seed=int(train_seed), eval_seed=int(eval_seed), curve=list(result.curve))
        out.append(row)
    return out
