"""Train-then-evaluate for one morphology on several tasks: what a study trial runs."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any, Callable, Sequence

import numpy as np

from codesign.control.base import Learned, evaluate_agent
from codesign.control.registry import make_controller
from codesign.sim.metrics import METRICS  # per-task metrics every result carries (each with _lo, _hi)
from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim.tasks import default_config, task_names

__all__ = ["evaluate_morphology", "task_config", "per_episode_record", "METRICS"]


def task_config(name: str, overrides: dict | None = None):
    cfg = default_config(name)
    return cfg.replace(**overrides) if overrides else cfg


def evaluate_morphology(
    morphology: Morphology,
    tasks: Sequence[str],
    *,
    controllers: Sequence[Mapping[str, Any]],
    train_seed: int,
    eval_episodes: int | None,
    eval_seed: int,
    eval_draw: str = "shared",
    task_overrides: dict | None = None,
    progress: Callable[[str], None] | None = None,
    nthread: int | None = None,
) -> list[dict]:
    """Score ``morphology`` on each task under each controller (the same budget for every body).

    ``controllers``: ``{"type", "name", "settings"}`` entries (a study's ``controllers:``); an entry
    with ``artefacts`` (task -> what :func:`_replayed` reads) evaluates those saved agents instead of
    learning (a rescore of a study's saved policies on other episodes).
    ``eval_episodes``: held-out episodes each controller is scored on (None: each controller's own
    default, :meth:`~codesign.control.base.Controller.eval_episodes`); ``eval_draw``: whether they are
    the episodes every body shares or this body's own (:data:`~codesign.sim.tasks.EVAL_DRAWS`,
    recorded in each dict). Returns one dict per task and
    controller, task-major: the metrics and their 95% intervals, episode counts, ``controller``
    (its name), ``controller_type``, ``sim_steps`` (every physics step the controller simulated
    for this body and task: learning, held-out episodes and planning rollouts), ``core_seconds``,
    ``settings`` (:meth:`~codesign.control.base.Controller.recorded_settings`) and the controller's
    own ``record`` (CMA-ES's ``train_*`` keys); rows of a
    learning controller also carry its learning ``curve`` and the returned ``policy``. ``nthread`` caps the simulation
    threads (a study worker passes its CPU share).
    """
    unknown = [t for t in tasks if t not in task_names()]
    if unknown:
        raise UserError(f"unknown task {unknown[0]!r}; expected one of {', '.join(task_names())}")
    overrides = task_overrides or {}
    made = [(str(entry.get("name", entry["type"])), make_controller(entry["type"], dict(entry.get("settings") or {})))
            for entry in controllers]
    entry_of = {str(entry.get("name", entry["type"])): entry for entry in controllers}
    out = []
    for name in tasks:
        cfg = task_config(name, overrides.get(name))
        for label, controller in made:
            say = (lambda msg, n=name, c=label: progress(f"{n} [{c}]: {msg}")) if progress else None
            t0, c0 = time.perf_counter(), time.process_time()
            saved = (entry_of[label].get("artefacts") or {}).get(name)
            if saved is not None:
                learned = _replayed(controller, saved)
            else:
                kwargs = {"seed": int(train_seed), "nthread": nthread, "progress": say}
                learned = controller.learn(morphology, cfg, **kwargs)
            learn_s = time.perf_counter() - t0
            t1, c1 = time.perf_counter(), time.process_time()
            episodes = controller.eval_episodes(None if eval_episodes is None else int(eval_episodes))
            ev = evaluate_agent(learned.agent, morphology, cfg, episodes=episodes, seed=int(eval_seed), nthread=nthread,
                                draw=eval_draw)
            eval_s = time.perf_counter() - t1
            summary = ev.summary()
            row: dict[str, Any] = {"task": name, "controller": label, "controller_type": controller.name}
            for key in METRICS:
                for suffix in ("", "_lo", "_hi"):
                    value = summary.get(key + suffix, math.nan)
                    row[key + suffix] = float(value) if value is not None else math.nan
            eval_core = float(time.process_time() - c1)
            # A replayed artefact's row states what its policy cost when it was learnt (steps and
            # core-seconds, as the study row did) plus this evaluation: the row means what a study row means.
            train_s = learn_s if saved is None else float(saved.get("train_seconds") or 0.0)
            core = float(time.process_time() - c0) if saved is None else learned.core_seconds + eval_core
            row.update(episodes=int(summary["episodes"]), diverged_episodes=int(summary["diverged_episodes"]),
                       train_seconds=train_s, eval_seconds=eval_s, train_seed=int(train_seed), eval_seed=int(eval_seed),
                       eval_draw=ev.draw, eval_sim_steps=int(ev.sim_steps), sim_steps=int(learned.sim_steps + ev.sim_steps),
                       core_seconds=core, eval_core_seconds=eval_core,
                       settings=controller.recorded_settings(),
                       record={**learned.record, **learned.agent.describe(), "per_episode": per_episode_record(ev)})
            if controller.learned and saved is None:
                # What the driver keeps beside the row: the learning curve and the artefact to save.
                row.update(curve=list(learned.curve), policy=learned.agent.payload())
            out.append(row)
    return out


def _replayed(controller, saved: Mapping[str, Any]):
    """The :class:`~codesign.control.base.Learned` of an artefact saved by an earlier run: ``saved``
    holds its ``policy`` (the agent's payload), the physics steps and core-seconds its learning cost
    (``train_sim_steps``, ``train_core_seconds``) and the earlier run's ``record``."""
    if not controller.learned:
        raise UserError(f"controller {controller.name!r} saves no artefact to replay")
    agent = controller.agent_from_result({"policy": saved["policy"]}, {})
    record = {**dict(saved.get("record") or {}), "replayed_from": str(saved.get("source", ""))}
    return Learned(agent, int(saved.get("train_sim_steps") or 0), float(saved.get("train_core_seconds") or 0.0), record)


def per_episode_record(ev) -> dict[str, list]:
    """Each held-out episode's metrics (NaN as None), so that models with a per-body random effect
    can be fitted to episode-level rows later, and the legs it disabled (``disabled_legs``, leg
    indices: its failure scenario) and, where the task draws them, its ground friction, payload and
    the core's centre-of-mass offset (the truth an estimating controller's ``estimates`` are measured against); in episode order."""
    out: dict[str, list] = {}
    for key, values in ev.per_episode().items():
        out[key] = [None if not math.isfinite(float(v)) else float(v) for v in values]
    out["diverged"] = [bool(v) for v in ev.diverged]
    if ev.disabled is not None:
        out["disabled_legs"] = [[int(i) for i in np.flatnonzero(row)] for row in ev.disabled]
    # The physics an estimating controller is measured against, where the task draws it.
    if ev.friction is not None and np.isfinite(ev.friction).any():
        out["friction"] = [None if not math.isfinite(float(v)) else float(v) for v in ev.friction]
    if ev.payload_kg is not None and (ev.payload_kg > 0).any():
        out["payload_kg"] = [float(v) for v in ev.payload_kg]
    if ev.core_com_m is not None and np.any(ev.core_com_m != 0):
        out["core_com_m"] = [[float(x) for x in row] for row in ev.core_com_m]
    return out
