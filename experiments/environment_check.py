"""Do a study's evaluations come out the same in this installation? Replays saved policies.

A study run in parts may resume in another numerical environment (``meta.json``: another CPU, or
another MuJoCo, NumPy, SciPy or cmaes version). Training is chaotic in rounding
(``retrain_check.py``), so a retrained score cannot say whether the physics changed. Replaying a
stored policy on its row's own held-out episodes can: the policy is fixed, so any difference is the
simulation's. For ``PER_LEGS`` sampled bodies per leg count (drawn with ``SEED``) whose rows were
computed in environment ``ENV_ID`` (the rows' ``environment`` column, else the ``meta.json`` run
whose interval holds the trial's completion), each saved trained policy is evaluated here on TASK
and compared with the row. The same is done, as the baseline in the same run, for bodies computed
in this installation's own environment: those must match to rounding.

Usage: python experiments/environment_check.py [RESULTS_DIR] [ENV_ID] [TASK] [PER_LEGS] [SEED]
  (default results/redundancy-powered 34825274606d flat 3 0)
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import provenance

from codesign.results.reader import load, morphology_of, sampled, with_designs
from codesign.control.base import evaluate_agent
from codesign.control.registry import get_controller
from codesign.control.pipeline import task_config
from codesign.environment import environment_id, process_environment
from codesign.results.paths import policy_path
from codesign.posthoc.episodes import MATCH_RTOL
from codesign.study.spec import load_spec

METRICS = ("tracking_error_mps", "relative_distance_error", "success_rate", "cot")


def environments_of(root: Path, trials: pd.DataFrame, rows: pd.DataFrame) -> pd.Series:
    """Per row, the id of the environment that computed it: its own column, else its part's run."""
    meta = json.loads((root / "meta.json").read_text())
    runs = [(pd.Timestamp(r["started"]), pd.Timestamp(r.get("finished") or pd.Timestamp.now(tz="UTC")),
             environment_id(r["environment"])) for r in meta.get("runs") or [] if r.get("environment")]
    done = pd.to_datetime(trials.set_index("trial")["datetime_complete"], utc=True)

    def of(row) -> str | None:
        env = getattr(row, "environment", None)
        if isinstance(env, str) and env:
            return env
        t = done.get(row.trial)
        hits = [e for a, b, e in runs if t is not None and not pd.isna(t) and a <= t <= b]
        return hits[-1] if hits else None

    return pd.Series([of(r) for r in rows.itertuples()], index=rows.index, dtype=object)


def main(argv: list[str]) -> None:
    provenance.announce()
    root = Path(argv[0] if argv else "results/redundancy-powered")
    want = argv[1] if len(argv) > 1 else "34825274606d"
    task = argv[2] if len(argv) > 2 else "flat"
    per_legs = int(argv[3]) if len(argv) > 3 else 3
    seed = int(argv[4]) if len(argv) > 4 else 0
    here, env = process_environment()
    print(f"this installation: environment {here} (mujoco {env['packages'].get('mujoco')}, numpy "
          f"{env['packages'].get('numpy')}, cpu {env['cpu']})")
    spec = load_spec(root / "spec.yaml")
    trials, evaluations = load(root, "cmaes")
    rows = sampled(with_designs(trials, evaluations))
    rows = rows[rows["task"] == task].copy()
    rows["env"] = environments_of(root, trials, rows)
    by_trial = trials.set_index("trial")
    cls = get_controller(spec.controller().type)
    rng = np.random.default_rng(seed)
    out = []
    for label, env_id in (("other", want), ("same", here)):
        pool = rows[rows["env"] == env_id]
        if pool.empty:
            print(f"no {task} rows computed in environment {env_id}")
            continue
        picks = pd.concat([g.iloc[rng.choice(len(g), size=min(per_legs, len(g)), replace=False)]
                           for _, g in pool.groupby("n_legs")])
        for ev in picks.itertuples():
            morph = morphology_of(by_trial.loc[ev.trial].to_dict() | {"trial": ev.trial})
            agent = cls().load(policy_path(root, int(ev.trial), task))
            start = time.perf_counter()
            again = evaluate_agent(agent, morph, task_config(task, spec.task_overrides.get(task)),
                                   episodes=int(ev.episodes), seed=int(ev.eval_seed), nthread=1).summary()
            rec = {"set": label, "env": env_id, "trial": ev.trial, "n_legs": ev.n_legs, "eta": ev.eta,
                   "seconds": time.perf_counter() - start}
            for m in METRICS:
                row, now = float(getattr(ev, m)), float(again[m])
                rec[f"diff_{m}"] = now - row
                rec[f"same_{m}"] = (math.isnan(row) and math.isnan(now)) or math.isclose(row, now, rel_tol=MATCH_RTOL,
                                                                                        abs_tol=1e-12)
            out.append(rec)
            print(f"{label} trial {ev.trial} ({ev.n_legs} legs, eta {ev.eta:.3f}, rows of {env_id}): "
                  + ", ".join(f"{m} {rec[f'diff_{m}']:+.2e}" for m in METRICS) + f"; {rec['seconds']:.1f} s",
                  flush=True)
    df = pd.DataFrame(out)
    print(f"== {root}, {task}: saved policies replayed in environment {here}")
    for label, g in df.groupby("set", sort=False):
        what = "rows of this environment (baseline)" if label == "same" else f"rows of environment {want}"
        for m in METRICS:
            d = g[f"diff_{m}"].abs()
            print(f"{what}, {m}: equal to rounding (rel {MATCH_RTOL:g}) on {int(g[f'same_{m}'].sum())} of {len(g)}, "
                  f"|difference| median {d.median():.2e}, max {d.max():.2e}")


if __name__ == "__main__":
    main(sys.argv[1:])
