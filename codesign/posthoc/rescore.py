"""Re-score a finished study's bodies with another controller, without rerunning anything else.

:func:`rescore` runs a registered controller on every COMPLETE trial of a results folder (the
sampled bodies and the reference designs), on each task, on the study's own held-out episodes
(its ``eval`` seed; the first ``controller.default_episodes()`` of them where the controller
declares a default, else as many as the study's rows) with the trial's own
training seed, and adds one row per body and task to ``rescored.parquet``, merged into
``evaluations.parquet`` under the controller's name. The work goes through the study executors
(:class:`~codesign.study.executors.base.Job`, so a Ray cluster can do it), rows are written after
every body, and a rerun does only what is missing: it resumes after a kill and can run in parts
(``limit``). The study's own rows, its journal and its other tables are never touched; each run
is recorded in ``meta.json`` (``rescores``: controller, times, bodies done, numerical environment),
updated after every body, so a killed run is recorded too.

``saved`` evaluates a study controller's saved artefacts (``policies/``) again, on another draw or
count of episodes, instead of learning anew: the trained policies of a study made on shared draws
scored on each body's own scenarios, with no retraining.

A run in parts that stops short leaves a subset of the bodies scored. In trial order that subset
follows the sampler's drift over the study; ``order="random"`` takes the bodies in one fixed
permutation drawn from the spec's seed (stream ``"rescore"``), so every part so far is a uniform
sample of the study's bodies, and a resumed run continues the same permutation.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from codesign.control.registry import make_controller
from codesign.errors import UserError, did_you_mean
from codesign.fileio import owned_folder, stops_held
from codesign.sim.tasks import EVAL_DRAWS, task_names
from codesign.environment import environment_id, numerical_environment, resume_note, worker_note
import numpy as np

__all__ = ["ORDERS", "RUN_NAME", "RescoreSummary", "add_rescored_curves", "check_run_name", "curves_from_artefacts",
           "rescore", "rescore_plan"]

ORDERS = ("trial", "random")
#: What a rescoring's name may be made of (it names rows, a lock file and saved artefacts).
RUN_NAME = re.compile(r"[A-Za-z0-9._-]+")


def check_run_name(name: str, command: str) -> None:
    """A UserError unless ``name`` (of a rescoring or calibration run) is made of :data:`RUN_NAME`."""
    if not RUN_NAME.fullmatch(str(name)):
        raise UserError(f"{command}: a name of letters, digits, '.', '_' or '-', got {name!r}")


@dataclass(frozen=True)
class RescoreSummary:
    """How a rescoring run ended."""

    controller: str
    bodies_done: int
    bodies_left: int
    rows_written: int
    core_seconds: float
    wall_seconds: float


def _entry(name: str, kind: str, settings: dict[str, Any]) -> dict[str, Any]:
    controller = make_controller(kind, settings)
    return {"type": kind, "name": name, "settings": controller.settings_dict(controller.settings)}


def rescore_plan(results_dir: str | Path, controller: str | None, *, name: str | None = None,
                 settings: dict[str, Any] | None = None, tasks: tuple[str, ...] | None = None,
                 trials: tuple[int, ...] | None = None, order: str = "trial", saved: str | None = None,
                 episodes: int | None = None, like: str | None = None):
    """What :func:`rescore` would do: (spec, entry, per-trial list of (trial row, rows to score: one
    per task, the study's row of that body and task, or of its first task for a task the study did
    not run)), only the (trial, task) pairs without a row of ``name``, the trials in ``order``
    (module docs). With ``saved`` or ``like`` (a study controller's name) the entry is that
    controller's type and settings and the rows its own."""
    import pandas as pd

    from codesign.results.reader import ALL, load
    from codesign.results.store import RESCORED_FILE
    from codesign.study.spec import derive_seed, load_spec

    if order not in ORDERS:
        raise UserError(f"order must be one of {', '.join(ORDERS)}, got {order!r}{did_you_mean(str(order), list(ORDERS))}")
    root = Path(results_dir)
    spec_file = root / "spec.yaml"
    if not spec_file.is_file():
        raise UserError(f"{root}: not a results folder (no spec.yaml)")
    spec = load_spec(spec_file)
    source = spec.controller()
    if saved is not None and like is not None:
        raise UserError(f"{root}: --saved replays a study controller's policies and --like learns anew with its "
                        "settings; give one")
    study_name = saved if saved is not None else like
    if study_name is not None:
        what = "whose artefacts could be replayed" if saved is not None else "whose settings could be used"
        source = next((c for c in spec.controllers if c.name == study_name), None)
        if source is None:
            names = [c.name for c in spec.controllers]
            raise UserError(f"{spec_file}: the study has no controller {study_name!r} {what}"
                            f"{did_you_mean(study_name, names)}; its controllers are {', '.join(names)}")
        if settings:
            raise UserError(f"{root}: --{'saved' if saved is not None else 'like'} {study_name} runs with the study's "
                            "settings of that controller; drop --setting")
        if controller is not None and controller != source.type:
            raise UserError(f"{root}: controller {study_name!r} is of type {source.type!r}, not {controller!r}")
        controller, settings = source.type, source.plain()["settings"]
        if saved is not None and not make_controller(controller, settings).learned:
            raise UserError(f"{root}: controller {saved!r} ({controller}) saves no artefact to replay")
        name = name or (f"{saved}-replay" if saved is not None else f"{like}-again")
    if controller is None:
        raise UserError("rescore needs a controller type (--controller), a study controller's saved artefacts (--saved) "
                        "or its settings (--like)")
    if episodes is not None and (isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1):
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    name = name or controller
    entry = _entry(name, controller, dict(settings or {}))
    if name in [c.name for c in spec.controllers]:
        raise UserError(f"{root}: the study runs a controller named {name!r} itself; give the rescoring another "
                        "name (--name)")
    trials_df, evals = load(root, ALL)
    study = evals[evals.controller == source.name]
    if study.empty:
        raise UserError(f"{root}: no completed trials to rescore")
    want_tasks = tuple(dict.fromkeys(tasks or spec.tasks))
    bad = [t for t in want_tasks if t not in task_names()]
    if bad:
        raise UserError(f"{root}: no task {bad[0]!r}{did_you_mean(bad[0], list(task_names()))}; the registered tasks "
                        f"are {', '.join(task_names())}")
    new = [t for t in want_tasks if t not in spec.tasks]
    if new and saved is not None:
        raise UserError(f"{root}: the study did not run task {new[0]!r}, so {saved!r} saved no policy for it; learn "
                        f"one with --like {saved}")
    done = evals[evals.controller == name]
    rescored = root / RESCORED_FILE
    if rescored.is_file():
        extra = pd.read_parquet(rescored)
        mine = extra[extra.controller == name]
        if len(mine):
            recorded = {_normal(controller, s) for s in mine.controller_settings.dropna()}
            now = json.dumps(make_controller(controller, entry["settings"]).recorded_settings(), sort_keys=True)
            if recorded and recorded != {now}:
                raise UserError(f"{rescored}: controller {name!r} was run with other settings ({sorted(recorded)[0]}); "
                                "a study never mixes settings under one name: give these another --name")
            counts = {int(n) for n in mine.episodes.dropna()}
            count = _episodes(entry, episodes)
            want = {int(n) for n in study.episodes.dropna()} if count is None else {count}
            if counts and counts != want:
                raise UserError(f"{rescored}: controller {name!r} was scored on {sorted(counts)[0]} episodes per body, "
                                f"asked for {sorted(want)[0]}; one name never mixes episode counts: give these another "
                                f"--name (or --episodes {sorted(counts)[0]} to continue)")
        done = pd.concat([done, mine[["trial", "task", "controller"]]], ignore_index=True)
    have = set(zip(done.trial.astype(int), done.task.astype(str)))
    groups = dict(list(study.groupby("trial", sort=True)))
    numbers = sorted(int(t) for t in groups)
    if order == "random":
        # The permutation of every scored trial, not of those left: a resumed run keeps its order.
        rng = np.random.default_rng(derive_seed(spec.seed, "rescore"))
        numbers = [numbers[i] for i in rng.permutation(len(numbers))]
    plan = []
    for trial in numbers:
        if trials is not None and trial not in trials:
            continue
        rows = groups[trial]
        by_task = {str(r.task): r for _, r in rows.iterrows()}
        todo = []
        for t in want_tasks:
            if (trial, t) in have:
                continue
            if t not in by_task:  # a task the study did not run: the body's seeds and count from its first row
                by_task[t] = rows.iloc[0].copy()
                by_task[t]["task"] = t
            todo.append(by_task[t])
        if todo:
            plan.append((trials_df[trials_df.trial == trial].iloc[0], pd.DataFrame(todo).reset_index(drop=True)))
    return spec, entry, plan


def rescore(results_dir: str | Path, controller: str, *, name: str | None = None,
            settings: dict[str, Any] | None = None, tasks: tuple[str, ...] | None = None,
            trials: tuple[int, ...] | None = None, limit: int | None = None, order: str = "trial", executor=None,
            progress: Callable[[str], None] | None = None, draw: str | None = None, episodes: int | None = None,
            saved: str | None = None, like: str | None = None) -> RescoreSummary:
    """Add ``controller``'s rows (under ``name``, default its type) for every body of the study in
    ``results_dir`` that lacks them (module docs). ``limit``: at most this many bodies this run, taken
    in ``order`` ("trial", or "random": one permutation fixed by the spec's seed).
    ``executor``: where the bodies run (default: one at a time in this process). ``draw``: the
    held-out episodes' draw (``per_body`` or ``shared``; None: each study row's own), recorded in
    every row; one name never mixes draws. ``episodes``: held-out episodes per body (default: the
    controller's own count where it declares one, else the study's); one name never mixes counts.
    ``saved``: the name of a study controller whose saved artefacts are evaluated again (on ``draw``,
    ``episodes``) instead of learning anew; ``controller`` may then be None (the type is the study's),
    the rows are named ``saved``-replay unless ``name`` says otherwise, and each keeps what its policy's
    learning cost (physics steps, core-seconds) as the study's row did, plus this evaluation.
    ``like``: the name of a study controller whose type and settings learn anew (e.g. the study's
    trained controller on a task the study did not run; rows named ``like``-again unless ``name``).
    ``tasks`` may name registered tasks the study did not run: each body is then scored on them with
    its own seeds, the study's task overrides and the task's defaults."""
    from codesign.study.storage import DriverLock

    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise UserError(f"limit must be a positive integer, got {limit!r}")
    root = Path(results_dir)
    own = name or (f"{saved}-replay" if saved is not None else f"{like}-again" if like is not None else controller)
    if own is not None:
        check_run_name(own, "rescore")
    if not root.is_dir():
        raise UserError(f"{root}: not a results folder (no spec.yaml)")
    # One run per name (two would score the same bodies); runs of different names share the folder,
    # each writing under a brief hold of its lock that re-reads the tables (_rescore), and a study
    # driver or a replay, which hold the folder throughout, refuse them and are refused by them.
    with DriverLock(root, file=f"rescore-{own or 'unnamed'}.lock"):
        return _rescore(root, controller, name, settings, tasks, trials, limit, order, executor, progress, draw,
                        episodes, saved, like)


def _episodes(entry: dict, episodes: int | None) -> int | None:
    """Held-out episodes per body: those asked for, else the controller's own default where it
    declares one (the planner's 4: what the committed studies' planner rows rest on), else None
    (the study's count, row by row)."""
    if episodes is not None:
        return int(episodes)
    own = make_controller(entry["type"], entry["settings"]).default_episodes()
    return None if own is None else int(own)


def _artefacts(root: Path, source: str, first: str, trial: int, rows) -> dict[str, dict]:
    """Task -> the saved agent of study controller ``source`` for ``trial`` and what its learning
    cost, as its study row recorded them (what :func:`codesign.control.pipeline.evaluate_morphology`
    replays)."""
    from codesign.control.registry import get_controller
    from codesign.results.paths import policy_path

    out = {}
    for r in rows.itertuples():
        path = policy_path(root, trial, r.task, None if source == first else source)
        if not path.is_file():
            raise UserError(f"{path}: no saved artefact for trial {trial}, task {r.task} (a study that keeps policies "
                            "writes one per body and task)")
        cls = get_controller(str(r.controller_type))
        record = json.loads(r.controller_record) if isinstance(r.controller_record, str) else {}
        record.pop("per_episode", None)
        # The learning run's own columns (CMA-ES's train_*), which older rows keep outside the record.
        record.update({k: _plain(getattr(r, k)) for k in _TRAIN_COLUMNS if k not in record and _plain(getattr(r, k, None))
                       is not None})
        core, train, ev = _num(r.core_seconds), _num(r.train_seconds), _num(r.eval_seconds)
        eval_core = _num(getattr(r, "eval_core_seconds", None))
        if eval_core is not None and core is not None:
            train_core = core - eval_core
        else:  # rows written before eval_core_seconds: the wall-time share of learning
            train_core = (core or 0.0) * (train or 0.0) / max((train or 0.0) + (ev or 0.0), 1e-12)
        steps = _num(getattr(r, "train_sim_steps", None))
        if steps is None:  # rows that record only the total
            steps = float(r.sim_steps) - float(r.eval_sim_steps)
        out[str(r.task)] = {"policy": cls().load(path).payload(), "source": str(path.relative_to(root)),
                            "train_sim_steps": int(steps),
                            "train_seconds": train or 0.0, "train_core_seconds": max(train_core, 0.0), "record": record}
    return out


def _jobs(spec, entry: dict, todo, draw: str | None = None, episodes: int | None = None,
          saved: tuple[Path, str] | None = None) -> dict:
    """Trial -> (its trials row, the Job that scores it with the controller ``entry``); ``saved``:
    (results folder, study controller) whose artefacts the jobs replay instead of learning."""
    from codesign.results.reader import morphology_of, row_draw
    from codesign.study.executors import Job

    jobs = {}
    count = _episodes(entry, episodes)
    for trial_row, rows in todo:
        morph = morphology_of(trial_row)
        first = rows.iloc[0]
        n = count if count is not None else int(first.episodes)
        job_entry = entry
        if saved is not None:
            job_entry = {**entry, "artefacts": _artefacts(saved[0], saved[1], spec.controller().name,
                                                          int(trial_row.trial), rows)}
        jobs[int(trial_row.trial)] = (trial_row, Job(
            number=int(trial_row.trial), morphology=morph.to_dict(), tasks=tuple(rows.task.astype(str)),
            controllers=(job_entry,), train_seed=int(first.train_seed), eval_episodes=n,
            eval_seed=int(first.eval_seed), task_overrides={k: dict(v) for k, v in spec.task_overrides.items()},
            eval_draw=draw or row_draw(first), resources={}))
    return jobs


def _save_learned(root: Path, spec, trial_row, name: str, kind: str, results) -> None:
    """The artefact each result learnt (a ``learned`` controller's ``policy``), saved beside the
    study's own (``policies/trial-NNNNN-TASK-NAME.npz``), so that a later rescore can replay it."""
    if not any(r.get("policy") for r in results):
        return
    from codesign.control.io import morphology_fingerprint
    from codesign.control.registry import get_controller
    from codesign.results.paths import policy_path
    from codesign.results.reader import morphology_of

    morph = morphology_of(trial_row)
    meta_morph = {"name": morph.name, "n_legs": int(morph.n_legs), "directions": morph.directions.tolist(),
                  "fingerprint": morphology_fingerprint(morph)}
    cls = get_controller(kind)
    for r in results:
        if not r.get("policy"):
            continue
        agent = cls.agent_from_result(r, {"task": r["task"], "trial": int(trial_row.trial), "study": spec.name,
                                          "seed": r.get("train_seed"), "morphology": meta_morph,
                                          "curve": r.get("curve", []), "controller": name})
        path = policy_path(root, int(trial_row.trial), r["task"], name)
        owned_folder(path.parent)
        agent.save(path)


def _check_outcome(outcome, name: str) -> None:
    """A failed body, or rows of another controller, stop the rescore (a bug, not a user's error)."""
    if outcome.error is not None:
        raise RuntimeError(f"rescoring trial {outcome.number} with {name} failed: {outcome.error}\n"
                           f"{outcome.traceback or ''}")
    wrong = [r.get("controller") for r in outcome.results if r.get("controller") != name]
    if wrong:
        raise RuntimeError(f"rescoring trial {outcome.number}: the evaluator returned rows of controller "
                           f"{wrong[0]!r}, asked for {name!r}")


def _check_draw(root: Path, name: str, draw: str | None) -> None:
    """Refuse a draw other than the one ``name``'s rescored rows were made with (or an unknown one)."""
    import pandas as pd

    from codesign.results.reader import row_draw
    from codesign.results.store import RESCORED_FILE

    if draw is not None and draw not in EVAL_DRAWS:
        raise UserError(f"draw must be one of {', '.join(EVAL_DRAWS)}, got {draw!r}")
    path = root / RESCORED_FILE
    if draw is None or not path.is_file():
        return
    mine = pd.read_parquet(path)
    mine = mine[mine.controller == name]
    made = {row_draw(r) for r in mine.itertuples()}
    if made and made != {draw}:
        raise UserError(f"{path}: controller {name!r} was rescored with the {sorted(made)[0]} draw; a name never mixes "
                        "draws: give these another --name")


def _rescore(root, controller, name, settings, tasks, trials, limit, order, executor, progress,
             draw=None, episodes=None, saved=None, like=None) -> RescoreSummary:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from codesign.results.store import (
        EVALUATIONS_FILE, LEARNING_CURVES_FILE, RESCORED_CURVES_FILE, RESCORED_FILE, conform, curve_rows,
        evaluation_rows, write_meta, write_table,
    )
    from codesign.results.folder import read_meta
    from codesign.study.evaluators import SimEvaluator
    from codesign.study.executors import SerialExecutor
    from codesign.study.storage import DriverLock

    with DriverLock(root, brief=True):
        spec, entry, plan = rescore_plan(root, controller, name=name, settings=settings, tasks=tasks, trials=trials,
                                         order=order, saved=saved, episodes=episodes, like=like)
        _check_draw(root, name or entry["name"], draw)
    name = entry["name"]
    todo = plan if limit is None else plan[:limit]
    owns = executor is None
    executor = executor or SerialExecutor(SimEvaluator(nthread=1))
    rescored_path = root / RESCORED_FILE
    jobs = _jobs(spec, entry, todo, draw, episodes, None if saved is None else (root, saved))
    pending = list(jobs)
    t0, done, written, core = time.perf_counter(), 0, 0, 0.0
    record = {"controller": name, "started": _now(), "updated": _now(), "bodies_done": 0, "bodies_left": len(plan),
              "environment": numerical_environment()}
    environments = {environment_id(record["environment"]): record["environment"]}
    # Which entry of meta.json is this run's: two runs of one process can start within a second.
    run_id = f"{os.getpid()}-{time.time_ns()}"

    def save_meta() -> None:
        """This run's entry and environments into meta.json as it is now (other runs write it too)."""
        meta = read_meta(root)
        meta["environments"] = {**(meta.get("environments") or {}), **environments}
        runs = list(meta.get("rescores") or [])
        mine = {**record, "run": run_id}
        at = next((i for i, r in enumerate(runs) if isinstance(r, dict) and r.get("run") == run_id), None)
        if at is None:
            runs.append(mine)
        else:
            runs[at] = mine  # in place: the entries stay in the order the runs started
        meta["rescores"] = runs
        write_meta(root, meta)

    earlier = [r for r in read_meta(root).get("rescores") or [] if isinstance(r, dict) and r.get("controller") == name]
    text = resume_note(earlier, record["environment"])
    if text and progress is not None:
        progress(f"note: {name}: {text}")
    # A run killed (SIGKILL) between its two writes left rows in rescored.parquet that
    # evaluations.parquet lacks: merged in again before anything else (the lock only when needed).
    keys = ["trial", "task", "controller"]
    orphans = rescored_path.is_file() and not (set(_keys(pq.read_table(rescored_path, columns=keys)))
                                               <= set(_keys(pq.read_table(root / EVALUATIONS_FILE, columns=keys))))
    curves_path, study_curves = root / RESCORED_CURVES_FILE, root / LEARNING_CURVES_FILE
    stray = curves_path.is_file() and not (set(_keys(pq.read_table(curves_path, columns=keys)))
                                           <= (set(_keys(pq.read_table(study_curves, columns=keys)))
                                               if study_curves.is_file() else set()))
    if orphans or stray or todo:
        with stops_held(), DriverLock(root, brief=True):
            if orphans:
                _merge_into_evaluations(root, conform(pq.read_table(rescored_path)))
                if progress is not None:
                    progress(f"note: {root / EVALUATIONS_FILE}: rows of rescored.parquet an interrupted run had "
                             "not merged in yet are merged in again")
            if stray:
                add_rescored_curves(root, None)
                if progress is not None:
                    progress(f"note: {study_curves}: curves of {RESCORED_CURVES_FILE} an interrupted run had not "
                             "merged in yet are merged in again")
            if todo:
                save_meta()
    running: set[int] = set()
    try:
        while pending or running:
            while pending and len(running) < executor.capacity:
                number = pending.pop(0)
                executor.submit(jobs[number][1])
                running.add(number)
            for outcome in executor.wait(timeout_s=1.0):
                running.discard(outcome.number)
                trial_row, job = jobs[outcome.number]
                _check_outcome(outcome, name)
                # The settings asked for, where the evaluator records none: the check above that a
                # name never mixes settings reads them back.
                env = outcome.environment
                if env is not None and env[0] not in environments:
                    environments[env[0]] = env[1]
                    if progress is not None:
                        progress(f"note: {name}: {worker_note(outcome.number, outcome.worker, record['environment'], *env)}")
                _save_learned(root, spec, trial_row, name, entry["type"], outcome.results)
                results = [{**r, "settings": r.get("settings") or entry["settings"],
                            "environment": None if env is None else env[0]} for r in outcome.results]
                new = evaluation_rows(int(trial_row.trial), int(trial_row.n_legs), _num(trial_row.eta),
                                      _num(trial_row.get("eta_exact")), results)
                done += 1
                record.update(updated=_now(), bodies_done=done, bodies_left=len(plan) - done)
                # Both tables and meta.json, or none of them: a stop (Ctrl-C, SIGTERM) waits for all
                # three, so evaluations.parquet never lacks a row rescored.parquet has.
                with stops_held(), DriverLock(root, brief=True):
                    # The tables as they are now: another name's run may have added rows since.
                    table = conform(pq.read_table(rescored_path)) if rescored_path.is_file() else None
                    table = new if table is None else pa.concat_tables([table, new])
                    write_table(table, rescored_path)
                    _merge_into_evaluations(root, table)
                    curves = curve_rows(int(trial_row.trial), results)
                    if curves.num_rows:  # a learning controller's; a planner or a replay learns none
                        add_rescored_curves(root, curves)
                    save_meta()
                written += new.num_rows
                # This run's cost: a replay's row also counts what its policy's learning once cost.
                spent = [float(r["eval_core_seconds"] if saved is not None else r["core_seconds"]) for r in outcome.results]
                core += sum(spent)
                if progress is not None:
                    left = (time.perf_counter() - t0) / done * (len(todo) - done)
                    scores = ", ".join(f"{r['task']} {r['tracking_error_mps']:.3f} m/s" for r in results)
                    progress(f"rescore {name}: {done}/{len(todo)} bodies (trial {outcome.number}, "
                             f"{int(trial_row.n_legs)} legs): {scores}; "
                             f"{sum(spent):.0f} core-s; "
                             f"about {left / 60:.0f} min left")
    finally:
        if owns:
            executor.close()
    return RescoreSummary(name, done, len(plan) - done, written, core, time.perf_counter() - t0)


def _keys(table) -> list[tuple]:
    """(trial, task, controller) of every row of a pyarrow ``table``."""
    return list(zip(*(table.column(c).to_pylist() for c in ("trial", "task", "controller"))))


def _merge_into_evaluations(root: Path, rescored) -> None:
    """evaluations.parquet as the study's own rows plus every row of ``rescored`` (the table
    rescored.parquet holds); call it holding the folder's lock."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from codesign.results.store import EVALUATIONS_FILE, conform, merge_rescored, write_table

    study_rows = conform(pq.read_table(root / EVALUATIONS_FILE))
    names = set(rescored.column("controller").to_pylist())
    keep = [i for i, c in enumerate(study_rows.column("controller").to_pylist()) if c not in names]
    write_table(merge_rescored(study_rows.take(pa.array(keep, pa.int64())), root), root / EVALUATIONS_FILE)


def add_rescored_curves(root: Path, curves) -> None:
    """Add ``curves`` (:data:`~codesign.results.schema.LEARNING_CURVES_SCHEMA` rows of rescored
    controllers; None: none) to rescored_learning_curves.parquet, replacing any of the same trial,
    task and controller, and write learning_curves.parquet as the study's own curves plus every
    rescored one; call it holding the folder's lock."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from codesign.results.store import (
        LEARNING_CURVES_FILE, RESCORED_CURVES_FILE, conform_curves, merge_rescored_curves, write_table,
    )

    path = root / RESCORED_CURVES_FILE
    table = conform_curves(pq.read_table(path)) if path.is_file() else None
    if curves is not None and curves.num_rows:  # else only the merge, as a repair after a kill
        if table is not None:
            new = set(_keys(curves))
            table = table.filter(pa.array([k not in new for k in _keys(table)], pa.bool_()))
        table = curves if table is None else pa.concat_tables([table, conform_curves(curves)])
        write_table(table, path)
    if table is None:
        return
    study = root / LEARNING_CURVES_FILE
    own = conform_curves(pq.read_table(study)) if study.is_file() else table.slice(0, 0)
    rescored_names = pa.array(sorted(set(table.column("controller").to_pylist())), pa.string())
    own = own.filter(pc.invert(pc.is_in(own.column("controller"), value_set=rescored_names)))
    write_table(merge_rescored_curves(own, root), study)


def curves_from_artefacts(results_dir: str | Path, name: str) -> int:
    """The learning curves of rescored controller ``name``'s rows that learnt a policy, read from the
    policies they saved (``policies/trial-NNNNN-TASK-NAME.npz``, whose meta keeps the curve) and added
    to the folder's tables (:func:`add_rescored_curves`), for rows rescored before the curves were
    tabled; rows whose curves are tabled already are left alone. Returns the number of rows' curves added."""
    import pyarrow.parquet as pq

    from codesign.control.io import load_policy
    from codesign.results.paths import policy_path
    from codesign.results.store import RESCORED_CURVES_FILE, RESCORED_FILE, curve_rows
    from codesign.study.storage import DriverLock

    root = Path(results_dir)
    path = root / RESCORED_FILE
    if not path.is_file():
        raise UserError(f"{root}: no {RESCORED_FILE}: nothing was rescored here")
    keys = ["trial", "task", "controller"]
    rows = [k for k in _keys(pq.read_table(path, columns=keys)) if k[2] == name]
    if not rows:
        raise UserError(f"{path}: no rows of controller {name!r}")
    curves = root / RESCORED_CURVES_FILE
    have = {k for k in _keys(pq.read_table(curves, columns=keys)) if k[2] == name} if curves.is_file() else set()
    learnt = [(t, k) for t, k, _ in rows if (t, k, name) not in have and policy_path(root, t, k, name).is_file()]
    if not learnt and not have:
        raise UserError(f"{root / 'policies'}: no saved policies of {name!r} (a replay or a planner learns none)")
    tables = []
    for trial, task in learnt:
        saved = load_policy(policy_path(root, trial, task, name))
        table = curve_rows(trial, [{"task": task, "controller": name, "curve": saved.meta.get("curve") or []}])
        if table.num_rows:  # a policy saved without its curve has none to give
            tables.append(table)
    if tables:
        import pyarrow as pa

        with stops_held(), DriverLock(root, brief=True):
            add_rescored_curves(root, pa.concat_tables(tables))
    return len(tables)


#: The columns of a study row that describe how its artefact was learnt (kept by a replay's row).
_TRAIN_COLUMNS = ("train_generations", "train_sim_steps", "train_hit_wall_cap", "train_init", "train_val_metric",
                  "train_init_val", "train_val", "train_chosen_generation")


def _plain(value: Any) -> Any:
    """A table cell as JSON-ready data; None for a missing one."""
    import pandas as pd

    if value is None or (np.ndim(value) == 0 and pd.isna(value)):
        return None
    return value.item() if isinstance(value, np.generic) else value


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _normal(controller: str, text: str) -> str:
    """Recorded settings as the controller reads them now (settings added since take their defaults)."""
    from codesign.control.registry import get_controller

    cls = get_controller(controller)
    data = json.loads(text)
    try:
        settings = cls.recorded_settings_from(data)
    except UserError:
        # Recorded in the controller's own form (CMA-ES records the TrainConfig it ran): compared as is.
        return json.dumps(data, sort_keys=True)
    return json.dumps(make_controller(controller, cls.settings_dict(settings)).recorded_settings(), sort_keys=True)


def _num(value: Any) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
