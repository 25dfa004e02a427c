"""Rank correlation of leg count and of eta with each task's tracking error across the symmetric
study's designs, from the committed tables (no simulation).

Usage: python experiments/symmetric_legs.py [RESULTS_DIR ...]  (default results/symmetric results/symmetric-v1)
"""
from __future__ import annotations

import sys

import provenance
from scipy.stats import spearmanr

from codesign.results.reader import load, with_designs

if __name__ == "__main__":
    provenance.announce()
    for folder in sys.argv[1:] or ["results/symmetric", "results/symmetric-v1"]:
        trials, evaluations = load(folder)
        ev = with_designs(trials, evaluations)
        for task, rows in ev.groupby("task"):
            legs = spearmanr(rows["n_legs"], rows["tracking_error_mps"]).statistic
            eta = spearmanr(rows["eta"], rows["tracking_error_mps"]).statistic
            print(f"{folder} {task}: {len(rows)} designs, Spearman with tracking error: leg count {legs:+.2f}, "
                  f"eta {eta:+.2f}")
