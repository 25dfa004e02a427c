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
from codesign.control.base import evaluate_agent

__all__ = ["calibrate", "calibration_table", "compare_controllers", "CALIBRATION_COLUMNS"]

#: Columns of ``calibration_<name>.parquet``, one row per task and leg count.
CALIBRATION_COLUMNS = ("task", "n_legs", "bodies", "spearman", "median_gap_mps", "slope", "slope_full",
                       "median_gain_over_prior_mps", "not_worse_than_prior", "median_core_seconds")
_EPISODES = re.compile(r"(?:^|,)mpc=(\d+)(?:,|$)")


def _audit_episodes(config: str) -> int:
    match = _EPISODES.search(str(config))
    if match is None:
        raise UserError(f"audit row config {config!r} does not say how many episodes the planner ran (mpc=N)")
    return int(match.group(1))


def calibrate(results_dir: str | os.PathLike, controller: str = "planner", *, name: str | None = None,
              settings: dict[str, Any] | None = None, progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Run ``controller`` on the audit panel of ``results_dir`` (module docs); returns the per-body rows."""
    from codesign.study.storage import folder_lock

    root = Path(results_dir)
    with folder_lock(root):  # one writer per folder
        return _calibrate(root, controller, name, settings, progress)


def _calibrate(results_dir: Path, controller: str, name: str | None, settings: dict[str, Any] | None,
               progress: Callable[[str], None] | None) -> pd.DataFrame:
    from codesign.results.reader import load, morphology_of, row_draw
    from codesign.control.registry import make_controller
    from codesign.control.pipeline import task_config
    from codesign.results.store import write_table
    from codesign.study.spec import load_spec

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
    trials, _ = load(root)
    ctrl = make_controller(controller, settings or {})
    prior = make_controller("prior")
    out_path = root / f"calibration_{name}_bodies.parquet"
    done = pd.read_parquet(out_path) if out_path.is_file() else pd.DataFrame()
    now = json.dumps(ctrl.settings_dict(ctrl.settings), sort_keys=True)
    if len(done) and {json.dumps(ctrl.settings_dict(ctrl.settings_from(json.loads(t))), sort_keys=True)
                      for t in done.settings} != {now}:
        raise UserError(f"{out_path}: made with other {controller} settings; move it away or give another --name")
    rows = done.to_dict("records") if len(done) else []
    have = {(int(r["trial"]), str(r["task"])) for r in rows}
    todo = [r for r in audit.itertuples() if (int(r.trial), str(r.task)) not in have
            and math.isfinite(float(r.mpc_tracking_error_mps))]
    t0 = time.perf_counter()
    for k, r in enumerate(todo):
        morph = morphology_of(trials[trials.trial == r.trial].iloc[0])
        tcfg = task_config(str(r.task), (spec.task_overrides or {}).get(str(r.task)))
        episodes = _audit_episodes(r.config)
        seed, draw = int(r.eval_seed), row_draw(r)  # the audit row's episodes, drawn as its study row's were
        c0 = time.process_time()
        learned = ctrl.learn(morph, tcfg, seed=seed)
        res = evaluate_agent(learned.agent, morph, tcfg, episodes=episodes, seed=seed, draw=draw)
        core = time.process_time() - c0
        base = evaluate_agent(prior.learn(morph, tcfg, seed=seed).agent, morph, tcfg, episodes=episodes, seed=seed,
                              draw=draw)
        summary, prior_summary = res.summary(), base.summary()
        rows.append({"trial": int(r.trial), "task": str(r.task), "n_legs": int(r.n_legs), "eta": float(r.eta),
                     "episodes": episodes, "eval_seed": seed, "eval_draw": draw, "controller": name, "settings": now,
                     "tracking_error_mps": float(summary["tracking_error_mps"]),
                     "relative_distance_error": float(summary["relative_distance_error"]),
                     "success_rate": float(summary["success_rate"]),
                     "full_tracking_error_mps": float(r.mpc_tracking_error_mps),
                     "prior_tracking_error_mps": float(prior_summary["tracking_error_mps"]),
                     "sim_steps": int(learned.sim_steps + res.sim_steps), "core_seconds": core,
                     "full_samples": int(r.mpc_samples) if hasattr(r, "mpc_samples") else None})
        write_table(pa.Table.from_pandas(pd.DataFrame(rows), preserve_index=False), out_path)
        if progress is not None:
            last = rows[-1]
            left = (time.perf_counter() - t0) / (k + 1) * (len(todo) - k - 1)
            progress(f"calibrate {name} {k + 1}/{len(todo)}: trial {r.trial} ({r.n_legs} legs, eta {r.eta:.2f}) "
                     f"{r.task}: {last['tracking_error_mps']:.3f} m/s, planner-full {last['full_tracking_error_mps']:.3f}, "
                     f"prior {last['prior_tracking_error_mps']:.3f} ({core:.0f} core-s; about {left / 60:.0f} min left)")
    if not rows:
        raise UserError(f"{audit_file}: the audit panel is empty")
    return pd.DataFrame(rows)


def calibration_table(bodies: pd.DataFrame) -> pd.DataFrame:
    """Per task and leg count (and all leg counts, ``n_legs`` 0): the columns of :data:`CALIBRATION_COLUMNS`."""
    out = []
    groups = [((task, int(n)), g) for (task, n), g in bodies.groupby(["task", "n_legs"], sort=True)]
    groups += [((task, 0), g) for task, g in bodies.groupby("task", sort=True)]
    for (task, n), g in groups:
        te, full, prior = (g[c].to_numpy(float) for c in ("tracking_error_mps", "full_tracking_error_mps",
                                                          "prior_tracking_error_mps"))
        out.append({"task": task, "n_legs": n, "bodies": len(g), "spearman": spearman(te, full),
                    "median_gap_mps": float(np.nanmedian(te - full)), "slope": theil_sen(g.eta, te),
                    "slope_full": theil_sen(g.eta, full), "median_gain_over_prior_mps": float(np.nanmedian(prior - te)),
                    "not_worse_than_prior": float(np.mean(te <= prior + 1e-12)),
                    "median_core_seconds": float(np.nanmedian(g.core_seconds))})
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
