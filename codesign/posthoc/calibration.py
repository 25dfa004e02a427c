"""Calibrate a controller against the audit's yardstick, and compare any two controllers' scores.

:func:`calibrate` runs a registered controller on the audit panel of a results folder
(``audit.parquet``: its ``mpc_*`` columns are ``planner-full``, the predictive-sampling reference
that plans on each episode's own model), on the same held-out episodes (the study's ``eval``
seed, the first ``mpc_episodes``), and the packaged prior on those episodes too. Rows are written
body by body to ``calibration_<name>_bodies.parquet`` (a rerun does only what is missing), and
per task and leg count :func:`calibration_table` gives the Spearman correlation with the
yardstick, the median gap (controller minus yardstick, m/s of tracking error), the Theil-Sen
slope of tracking error per unit eta under each, and how the controller does against the prior.

:func:`compare_controllers` does the same comparison between two controllers' rows of a
study's ``evaluations.parquet`` (no simulation).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from codesign.errors import UserError
from codesign.posthoc.agreement import spearman, theil_sen
from codesign.posthoc.rescore import check_run_name
from codesign.control.base import evaluate_agent

__all__ = ["calibrate", "calibration_table", "compare_controllers", "CALIBRATION_COLUMNS"]

#: Columns of ``calibration_<name>.parquet``, one row per task and leg count.
CALIBRATION_COLUMNS = ("task", "n_legs", "bodies", "spearman", "median_gap_mps", "slope", "slope_full",
                       "median_gain_over_prior_mps", "not_worse_than_prior", "median_core_seconds", "seeds",
                       "seed_spread_mps", "median_gap_seed_min_mps", "median_gap_seed_max_mps", "spearman_seed_min",
                       "spearman_seed_max", "study_median_abs_diff_mps")
_EPISODES = re.compile(r"(?:^|,)mpc=(\d+)(?:,|$)")


def _audit_episodes(config: str) -> int:
    match = _EPISODES.search(str(config))
    if match is None:
        raise UserError(f"audit row config {config!r} does not say how many episodes the planner ran (mpc=N)")
    return int(match.group(1))


def calibrate(results_dir: str | os.PathLike, controller: str = "planner", *, name: str | None = None,
              settings: dict[str, Any] | None = None, progress: Callable[[str], None] | None = None,
              tasks: tuple[str, ...] | None = None, seeds: int = 1, limit: int | None = None) -> pd.DataFrame:
    """Run ``controller`` on the audit panel of ``results_dir`` (module docs); returns the per-body rows.

    ``tasks``: the tasks to calibrate on (None: the audit panel's). On a task the audit did not run
    (leg failure, say), the panel's bodies play the same count of their study rows' episodes and
    ``planner-full`` with the audit's settings and seed is run on them as the yardstick
    (``full_source``: ``calibration``; ``audit`` where the audit's own scores are used).
    ``seeds``: planner seeds per body (``controller_seed`` 0, 1, ...: the controller learns with
    the episodes' seed plus that), so :func:`calibration_table` can give the seed-to-seed spread
    the gaps are read against. ``limit``: at most this many new (body, task, seed) rows this call.
    """
    from codesign.study.storage import folder_lock

    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise UserError(f"seeds must be an integer >= 1, got {seeds!r}")
    own = name or controller
    check_run_name(own, "calibrate")
    root = Path(results_dir)
    # One run per name; it writes only its own calibration_NAME files, so it holds no lock on the
    # folder and a study driver or rescoring may write the folder's tables meanwhile (their writes are
    # atomic: what it reads is one version or the next).
    with folder_lock(root, file=f"calibrate-{own}.lock"):
        return _calibrate(root, controller, name, settings, progress, tasks, seeds, limit)


def _panel(audit: pd.DataFrame, evaluations: pd.DataFrame, tasks: tuple[str, ...] | None) -> list[dict]:
    """(trial, task) cells to calibrate: the audit's rows, and for a task it did not run, the panel's
    bodies on that task with their study row's seed and draw and the audit's episode count."""
    from codesign.results.reader import row_draw

    have = set(audit.task.astype(str))
    wanted = tuple(tasks) if tasks else tuple(sorted(have))
    cells = []
    bodies = audit.drop_duplicates("trial")
    for task in wanted:
        if task in have:
            for r in audit[audit.task == task].itertuples():
                if math.isfinite(float(r.mpc_tracking_error_mps)):
                    cells.append({"trial": int(r.trial), "task": task, "n_legs": int(r.n_legs), "eta": float(r.eta),
                                  "episodes": _audit_episodes(r.config), "eval_seed": int(r.eval_seed),
                                  "eval_draw": row_draw(r), "full": float(r.mpc_tracking_error_mps),
                                  "full_samples": int(r.mpc_samples) if hasattr(r, "mpc_samples") else None})
            continue
        rows = evaluations[evaluations.task == task]
        if rows.empty:
            raise UserError(f"no study rows of task {task!r} to calibrate on (have {', '.join(sorted(have))})")
        for b in bodies.itertuples():
            row = rows[rows.trial == b.trial]
            if row.empty:
                continue
            row = row.iloc[0]
            cells.append({"trial": int(b.trial), "task": task, "n_legs": int(b.n_legs), "eta": float(b.eta),
                          "episodes": _audit_episodes(b.config), "eval_seed": int(row.eval_seed),
                          "eval_draw": row_draw(row), "full": None,
                          "full_samples": int(b.mpc_samples) if hasattr(b, "mpc_samples") else None,
                          "full_horizon_s": float(b.mpc_horizon_s) if hasattr(b, "mpc_horizon_s") else None,
                          "full_knots": int(b.mpc_knots) if hasattr(b, "mpc_knots") else None})
    return cells


def _calibrate(results_dir: Path, controller: str, name: str | None, settings: dict[str, Any] | None,
               progress: Callable[[str], None] | None, tasks: tuple[str, ...] | None = None, seeds: int = 1,
               limit: int | None = None) -> pd.DataFrame:
    from codesign.results.reader import load, morphology_of
    from codesign.control.registry import make_controller
    from codesign.control.pipeline import task_config
    from codesign.results.store import write_table
    from codesign.study.spec import AuditSpec, load_spec

    import pyarrow as pa

    root = Path(results_dir)
    name = name or controller
    audit_file = root / "audit.parquet"
    if not audit_file.is_file():
        raise UserError(f"{root}: no audit.parquet (run codesign audit {root} first)")
    audit = pd.read_parquet(audit_file)
    if "mpc_tracking_error_mps" not in audit or not np.isfinite(audit.mpc_tracking_error_mps.astype(float)).any():
        raise UserError(f"{audit_file}: no planner-full (mpc_*) scores to calibrate against")
    spec = load_spec(root / "spec.yaml")
    trials, evaluations = load(root)
    ctrl = make_controller(controller, settings or {})
    prior = make_controller("prior")
    out_path = root / f"calibration_{name}_bodies.parquet"
    done = pd.read_parquet(out_path) if out_path.is_file() else pd.DataFrame()
    now = json.dumps(ctrl.settings_dict(ctrl.settings), sort_keys=True)
    if len(done) and {json.dumps(ctrl.settings_dict(ctrl.recorded_settings_from(json.loads(t))), sort_keys=True)
                      for t in done.settings} != {now}:
        raise UserError(f"{out_path}: made with other {controller} settings; move it away or give another --name")
    rows = done.to_dict("records") if len(done) else []
    for r in rows:  # rows written before seeds and sources were recorded: seed 0, the audit's yardstick
        r.setdefault("controller_seed", 0)
        r.setdefault("full_source", "audit")
    have = {(int(r["trial"]), str(r["task"]), int(r["controller_seed"])) for r in rows}
    cells = _panel(audit, evaluations, tasks)
    todo = [(c, j) for c in cells for j in range(seeds) if (c["trial"], c["task"], j) not in have]
    todo = todo if limit is None else todo[:limit]
    full_cache = {(int(r["trial"]), str(r["task"])): float(r["full_tracking_error_mps"]) for r in rows}
    t0 = time.perf_counter()
    for k, (cell, j) in enumerate(todo):
        morph = morphology_of(trials[trials.trial == cell["trial"]].iloc[0])
        tcfg = task_config(cell["task"], (spec.task_overrides or {}).get(cell["task"]))
        episodes, seed, draw = cell["episodes"], cell["eval_seed"], cell["eval_draw"]
        c0 = time.process_time()
        learned = ctrl.learn(morph, tcfg, seed=seed + j)
        res = evaluate_agent(learned.agent, morph, tcfg, episodes=episodes, seed=seed, draw=draw)
        core = time.process_time() - c0
        base = evaluate_agent(prior.learn(morph, tcfg, seed=seed).agent, morph, tcfg, episodes=episodes, seed=seed,
                              draw=draw)
        full, source = cell["full"], "audit"
        if full is None:
            source = "calibration"
            full = full_cache.get((cell["trial"], cell["task"]))
            if full is None:
                # The audit's reference planner, with the settings its own rows record.
                given = {"samples": cell["full_samples"], "horizon_s": cell["full_horizon_s"],
                         "knots": cell["full_knots"]}
                audit_seed = (spec.audit or AuditSpec()).seed  # the audit's own seed, as its mpc_* rows used
                yardstick = make_controller("planner-full", seed=int(audit_seed),
                                            **{k: v for k, v in given.items() if v is not None})
                full = float(evaluate_agent(yardstick.learn(morph, tcfg, seed=seed).agent, morph, tcfg,
                                            episodes=episodes, seed=seed, draw=draw).tracking_error_mps.mean())
                full_cache[(cell["trial"], cell["task"])] = full
        summary, prior_summary = res.summary(), base.summary()
        rows.append({"trial": cell["trial"], "task": cell["task"], "n_legs": cell["n_legs"], "eta": cell["eta"],
                     "episodes": episodes, "eval_seed": seed, "eval_draw": draw, "controller": name, "settings": now,
                     "controller_seed": j, "tracking_error_mps": float(summary["tracking_error_mps"]),
                     "relative_distance_error": float(summary["relative_distance_error"]),
                     "success_rate": float(summary["success_rate"]),
                     "full_tracking_error_mps": full, "full_source": source,
                     "prior_tracking_error_mps": float(prior_summary["tracking_error_mps"]),
                     "sim_steps": int(learned.sim_steps + res.sim_steps), "core_seconds": core,
                     "full_samples": cell["full_samples"],
                     "per_episode_tracking_error_mps": [float(v) for v in res.tracking_error_mps]})
        write_table(pa.Table.from_pandas(pd.DataFrame(rows), preserve_index=False), out_path)
        if progress is not None:
            last = rows[-1]
            left = (time.perf_counter() - t0) / (k + 1) * (len(todo) - k - 1)
            progress(f"calibrate {name} {k + 1}/{len(todo)}: trial {cell['trial']} ({cell['n_legs']} legs, eta "
                     f"{cell['eta']:.2f}) {cell['task']} seed {j}: {last['tracking_error_mps']:.3f} m/s, planner-full "
                     f"{full:.3f}, prior {last['prior_tracking_error_mps']:.3f} ({core:.0f} core-s; about "
                     f"{left / 60:.0f} min left)")
    if not rows:
        raise UserError(f"{audit_file}: the audit panel is empty")
    return pd.DataFrame(rows)


def calibration_table(bodies: pd.DataFrame, study: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per task and leg count (and all leg counts, ``n_legs`` 0): the columns of :data:`CALIBRATION_COLUMNS`.

    A body's score is its mean over the controller's seeds; ``seed_spread_mps`` is the median over
    bodies of its seeds' standard deviation (NaN with one seed): the noise floor of every gap.
    ``median_gap_seed_min_mps`` / ``_max_mps`` and ``spearman_seed_min`` / ``_max``: the median gap
    and the Spearman of each seed alone, at their lowest and highest over the seeds every body of
    the group has (NaN with one): how far a calibration of one seed can land from another's.
    ``study``: the study's own rows of the same controller (``evaluations.parquet``); where they
    were scored on the same episodes, ``study_median_abs_diff_mps`` is the median of
    |calibration seed 0 - study row| over those bodies.
    """
    bodies = bodies.copy()
    if "controller_seed" not in bodies:
        bodies["controller_seed"] = 0
    per_body = (bodies.groupby(["task", "n_legs", "trial"], sort=True)
                .agg(eta=("eta", "first"), te=("tracking_error_mps", "mean"), sd=("tracking_error_mps", "std"),
                     seeds=("controller_seed", "nunique"), full=("full_tracking_error_mps", "first"),
                     prior=("prior_tracking_error_mps", "first"), core=("core_seconds", "median")).reset_index())
    seed0 = bodies[bodies.controller_seed == 0].set_index(["task", "trial"])
    out = []
    groups = [((task, int(n)), g) for (task, n), g in per_body.groupby(["task", "n_legs"], sort=True)]
    groups += [((task, 0), g) for task, g in per_body.groupby("task", sort=True)]
    for (task, n), g in groups:
        te, full, prior = (g[c].to_numpy(float) for c in ("te", "full", "prior"))
        mine = bodies[(bodies.task == task) & bodies.trial.isin(g.trial)]
        complete = [r.drop_duplicates("trial") for _, r in mine.groupby("controller_seed") if r.trial.nunique() == len(g)]
        gaps, rhos = [], []
        for r in complete if len(complete) > 1 else ():
            gaps.append(float(np.nanmedian(r.tracking_error_mps - r.full_tracking_error_mps)))
            rhos.append(spearman(r.tracking_error_mps.to_numpy(float), r.full_tracking_error_mps.to_numpy(float)))
        agree = math.nan
        if study is not None and len(study):
            s = study[study.task == task].set_index("trial")
            diffs = [abs(float(seed0.loc[(task, t), "tracking_error_mps"]) - float(s.loc[t, "tracking_error_mps"]))
                     for t in g.trial if (task, t) in seed0.index and t in s.index
                     and int(s.loc[t, "episodes"]) == int(seed0.loc[(task, t), "episodes"])]
            agree = float(np.median(diffs)) if diffs else math.nan
        out.append({"task": task, "n_legs": n, "bodies": len(g), "spearman": spearman(te, full),
                    "median_gap_mps": float(np.nanmedian(te - full)), "slope": theil_sen(g.eta, te),
                    "slope_full": theil_sen(g.eta, full), "median_gain_over_prior_mps": float(np.nanmedian(prior - te)),
                    "not_worse_than_prior": float(np.mean(te <= prior + 1e-12)),
                    "median_core_seconds": float(np.nanmedian(g.core)), "seeds": int(g.seeds.max()),
                    "seed_spread_mps": float(np.nanmedian(g.sd)) if g.seeds.max() > 1 else math.nan,
                    "median_gap_seed_min_mps": min(gaps, default=math.nan),
                    "median_gap_seed_max_mps": max(gaps, default=math.nan),
                    "spearman_seed_min": min(rhos, default=math.nan), "spearman_seed_max": max(rhos, default=math.nan),
                    "study_median_abs_diff_mps": agree})
    return pd.DataFrame(out, columns=list(CALIBRATION_COLUMNS))


def compare_controllers(evaluations: pd.DataFrame, a: str, b: str, metric: str = "tracking_error_mps") -> pd.DataFrame:
    """Per task and leg count: how controller ``b``'s scores of the same bodies relate to ``a``'s
    (``evaluations`` with both controllers' rows): bodies, Spearman, median of b - a, how often b
    is better (lower, or higher for success), and each one's Theil-Sen slope per unit eta."""
    higher = metric == "success_rate"
    want = evaluations[evaluations.controller.isin([a, b])]
    wide = want.pivot_table(index=["trial", "task", "n_legs", "eta"], columns="controller", values=metric).reset_index()
    missing = [c for c in (a, b) if c not in wide]
    if missing:
        raise UserError(f"no rows of controller {missing[0]!r} (have {', '.join(sorted(set(evaluations.controller)))})")
    wide = wide.dropna(subset=[a, b])
    out = []
    for (task, n), g in wide.groupby(["task", "n_legs"], sort=True):
        diff = g[b].to_numpy(float) - g[a].to_numpy(float)
        out.append({"task": task, "n_legs": int(n), "bodies": len(g), f"spearman_{metric}": spearman(g[a], g[b]),
                    f"median_diff_{metric}": float(np.median(diff)),
                    "b_better": float(np.mean(diff > 0 if higher else diff < 0)),
                    f"slope_{a}": theil_sen(g.eta, g[a]), f"slope_{b}": theil_sen(g.eta, g[b]), "a": a, "b": b})
    return pd.DataFrame(out)
