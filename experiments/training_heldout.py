"""What per-body training adds on held-out episodes, from the committed tables (no simulation).

Per study: on the audited bodies (``audit.parquet``), the study's trained policy against the
packaged prior with no training (``prior_*``), both scored on the study's own ``eval`` episodes;
differences are untrained minus trained, so positive means training helped. Then which checkpoint
training returned (``train_chosen_generation`` of ``evaluations.parquet``: -1 is the start, the
others the validation checks), against a uniform choice, chi-square; the rank correlation of eta
with each score; and, over all bodies, how often and by how much the returned checkpoint's
validation score beats the start's (what training reports, on the episodes it chose on).

Usage: python experiments/training_heldout.py [RESULTS_DIR ...]
  (default results/redundancy-small-v2 results/redundancy-powered results/symmetric)
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import provenance
from scipy import stats

from codesign.posthoc.audit import AUDIT_FILE
from codesign.results.reader import load, sampled, with_designs

METRICS = (("relative_distance_error", "relative distance error"), ("tracking_error_mps", "tracking error (m/s)"))


def gain(untrained: pd.Series, trained: pd.Series) -> str:
    d = (untrained - trained).to_numpy(dtype=float)
    d = d[np.isfinite(d)]
    n = len(d)
    half = float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    return (f"{n} bodies: median {np.median(d):+.4f}, mean {d.mean():+.4f}, 95% t interval "
            f"[{d.mean() - half:+.4f}, {d.mean() + half:+.4f}]; training better on {int((d > 0).sum())}, worse on "
            f"{int((d < 0).sum())}, equal on {int((d == 0).sum())}")


def report(root: Path) -> None:
    print(f"== {root}")
    audit = pd.read_parquet(root / AUDIT_FILE)
    episodes = sorted(set(audit["eval_episodes"].astype(int)))
    for task, rows in audit.groupby("task"):
        print(f"{task}, audited bodies, untrained (prior, zero shot) minus trained, on {episodes} eval episodes:")
        for col, name in METRICS:
            print(f"  {name}: {gain(rows[f'prior_{col}'], rows[f'study_{col}'])}")
        for col, name in METRICS:
            rho = {k: stats.spearmanr(rows["eta"], rows[f"{k}_{col}"]).statistic for k in ("prior", "study")}
            same = stats.spearmanr(rows[f"prior_{col}"], rows[f"study_{col}"]).statistic
            print(f"  Spearman(eta, {name}): untrained {rho['prior']:+.2f}, trained {rho['study']:+.2f}; "
                  f"Spearman(untrained, trained) {same:+.2f}")
    trials, evaluations = load(root)
    ev = sampled(with_designs(trials, evaluations))  # the study's sampled bodies, references left out
    ev = ev[np.isfinite(ev["train_init_val"].to_numpy(dtype=float)) & ev["eta"].notna()]
    print("validation score (higher is better) of the returned checkpoint against the start, per task and leg count:")
    few = []
    for (task, legs), grp in ev.groupby(["task", "n_legs"]):
        if len(grp) < 3:  # the symmetric study has one body per leg count: no rank correlation to give
            few.append(grp)
            continue
        up = grp["train_val"] - grp["train_init_val"]
        rho0 = stats.spearmanr(grp["eta"], grp["train_init_val"]).statistic
        rho1 = stats.spearmanr(grp["eta"], grp["train_val"]).statistic
        print(f"  {task} {legs} legs: improved in {(up > 0).mean():.0%} of {len(grp)} runs, median gain "
              f"{up.median():+.3f}; Spearman(eta, val score) start {rho0:+.2f}, returned {rho1:+.2f}")
    if few:
        pooled = pd.concat(few)
        up = pooled["train_val"] - pooled["train_init_val"]
        print(f"  {len(few)} task and leg count groups of fewer than 3 runs, pooled: improved in {(up > 0).mean():.0%} "
              f"of {len(pooled)} runs, median gain {up.median():+.3f}")
    chosen = evaluations["train_chosen_generation"].dropna().astype(int)
    counts = chosen.value_counts().sort_index()
    test = stats.chisquare(counts.to_numpy())
    print(f"returned checkpoint (generation: runs), all {len(chosen)} body-task runs: {counts.to_dict()}; "
          f"chi-square against uniform over the {len(counts)} candidates: {test.statistic:.2f}, p = {test.pvalue:.3f}")
    for task, grp in evaluations.groupby("task"):
        # Every candidate counts, a never-chosen one as 0: dropping it would test fewer categories.
        c = grp["train_chosen_generation"].dropna().astype(int).value_counts().reindex(counts.index, fill_value=0)
        print(f"  {task}: {c.to_dict()}, p = {stats.chisquare(c.to_numpy()).pvalue:.3f}")


if __name__ == "__main__":
    provenance.announce()
    for folder in sys.argv[1:] or ["results/redundancy-small-v2", "results/redundancy-powered", "results/symmetric"]:
        report(Path(folder))
