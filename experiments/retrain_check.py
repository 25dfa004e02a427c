"""Does this installation reproduce a study's trained scores? Retrains a seeded sample of its bodies.

For ``PER_LEGS`` sampled bodies per leg count (drawn with ``SEED``), the study's own protocol,
budget and seeds (the row's ``train_seed`` and ``eval_seed``, the spec's training settings and task
overrides) retrain and evaluate each body on TASK here; the same body retrained with the next
training seed (``codesign.posthoc.audit.reseed``, as the audit does) is the baseline in the same
run: how far one run's luck moves a score. Prints per body and a summary: how many scores are
identical to the row's, and the median and largest differences of each against the row.

Usage: python experiments/retrain_check.py [RESULTS_DIR] [TASK] [PER_LEGS] [SEED]
  (default results/redundancy-powered flat 3 0)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import provenance

from codesign.posthoc.audit import reseed
from codesign.results.reader import load, morphology_of, sampled
from codesign.control import evaluate_morphology
from codesign.study.spec import load_spec

METRICS = ("tracking_error_mps", "relative_distance_error")


def main(argv: list[str]) -> None:
    provenance.announce()
    root = Path(argv[0] if argv else "results/redundancy-powered")
    task = argv[1] if len(argv) > 1 else "flat"
    per_legs = int(argv[2]) if len(argv) > 2 else 3
    seed = int(argv[3]) if len(argv) > 3 else 0
    spec = load_spec(root / "spec.yaml")
    trials, evaluations = load(root, "cmaes")
    rows = sampled(evaluations)
    rows = rows[rows["task"] == task]
    rng = np.random.default_rng(seed)
    picks = pd.concat([g.iloc[rng.choice(len(g), size=min(per_legs, len(g)), replace=False)]
                       for _, g in rows.groupby("n_legs")])
    by_trial = trials.set_index("trial")
    out = []
    for ev in picks.itertuples():
        morph = morphology_of(by_trial.loc[ev.trial].to_dict() | {"trial": ev.trial})
        scores = {}
        for label, train_seed in (("here", int(ev.train_seed)), ("reseed", reseed(int(ev.train_seed)))):
            start = time.perf_counter()
            res = evaluate_morphology(morph, [task], controllers=[c.plain() for c in spec.controllers][:1],
                                      train_seed=train_seed, eval_episodes=spec.evaluation.episodes,
                                      eval_seed=int(ev.eval_seed), task_overrides=dict(spec.task_overrides),
                                      nthread=1)[0]
            scores[label] = res
            scores[f"{label}_s"] = time.perf_counter() - start
        rec = {"trial": ev.trial, "n_legs": ev.n_legs, "eta": ev.eta}
        for m in METRICS:
            row = float(getattr(ev, m))
            rec[f"row_{m}"] = row
            for label in ("here", "reseed"):
                rec[f"{label}_{m}"] = float(scores[label][m])
                rec[f"{label}_diff_{m}"] = float(scores[label][m]) - row
        rec["here_chosen"] = scores["here"]["record"].get("train_chosen_generation")
        rec["row_chosen"] = ev.train_chosen_generation
        out.append(rec)
        print(f"trial {ev.trial} ({ev.n_legs} legs, eta {ev.eta:.3f}): tracking error row {rec['row_tracking_error_mps']:.4f}, "
              f"here {rec['here_tracking_error_mps']:.4f} ({rec['here_diff_tracking_error_mps']:+.4f}), "
              f"next seed {rec['reseed_tracking_error_mps']:.4f} ({rec['reseed_diff_tracking_error_mps']:+.4f}); "
              f"chosen checkpoint row {rec['row_chosen']:.0f}, here {rec['here_chosen']}; "
              f"{scores['here_s']:.0f} + {scores['reseed_s']:.0f} s", flush=True)
    df = pd.DataFrame(out)
    print(f"== {root}, {task}, {len(df)} bodies")
    for m in METRICS:
        for label, name in (("here", "same seeds, this installation"), ("reseed", "next training seed")):
            d = df[f"{label}_diff_{m}"].abs()
            print(f"{m}, {name} against the row: identical on {int((d == 0).sum())} of {len(d)}, "
                  f"|difference| median {d.median():.4f}, max {d.max():.4f}")


if __name__ == "__main__":
    main(sys.argv[1:])
