"""Is the audit's 10x reference noisy because it picks the best of many checkpoints?

At 10x the budget the retrain validates every 3 generations, so it returns the best of about 58
checkpoints scored on 12 validation episodes (the study's run: about 4). This retrains the audited
bodies of results/redundancy-small-v2 at 10x with val_every scaled by 10 (as many checks as the
study) and compares, on the study's own eval episodes, with the study's score and the audit's 10x.

Usage: python experiments/long_selection.py N_LEGS
"""
import sys

import numpy as np
import pandas as pd
import provenance
from scipy.stats import spearmanr

from codesign.results.reader import load, morphology_of
from codesign.control.pipeline import task_config
from codesign.control.training import evaluate, train
from codesign.sim.runner import EpisodeRunner
from codesign.study.spec import load_spec

provenance.announce()
R = "results/redundancy-small-v2"
legs = int(sys.argv[1])
audit = pd.read_parquet(f"{R}/audit.parquet")
audit = audit[audit.n_legs == legs].sort_values("eta")
spec = load_spec(f"{R}/spec.yaml")
trials, ev = load(R)
base = spec.training.train_config(0)
tcfg = task_config("flat", (spec.task_overrides or {}).get("flat"))
out = []
for row in audit.itertuples():
    e = ev[(ev.trial == row.trial) & (ev.task == "flat")].iloc[0]
    morph = morphology_of(trials[trials.trial == row.trial].iloc[0])
    runner = EpisodeRunner(morph, nthread=1)
    cfg = base.replace(sim_steps=int(round(base.sim_steps * 10)), seed=int(e.train_seed), max_wall_s=None,
                       val_every=base.val_every * 10, nthread=1)
    res = train(morph, tcfg, cfg, runner=runner)
    s = evaluate(morph, tcfg, res.params, episodes=int(e.episodes), seed=int(e.eval_seed), runner=runner).summary()
    out.append((row.trial, row.eta, row.study_tracking_error_mps, row.long_tracking_error_mps, s["tracking_error_mps"]))
    print(f"trial {row.trial} eta {row.eta:.2f}: study {row.study_tracking_error_mps:.3f}  10x (val_every 3) "
          f"{row.long_tracking_error_mps:.3f}  10x (val_every 30) {s['tracking_error_mps']:.3f}  "
          f"checks {sum(np.isfinite(r['val']) for r in res.curve)}", flush=True)
a = np.array(out, dtype=float)
print(f"{legs} legs: Spearman(study, 10x every 3) {spearmanr(a[:, 2], a[:, 3]).statistic:.2f}; "
      f"Spearman(study, 10x every 30) {spearmanr(a[:, 2], a[:, 4]).statistic:.2f}; "
      f"median |gap| {np.median(np.abs(a[:, 2] - a[:, 3])):.3f} vs {np.median(np.abs(a[:, 2] - a[:, 4])):.3f} m/s")
