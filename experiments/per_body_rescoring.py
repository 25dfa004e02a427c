"""What scoring every body on scenarios of its own changes: the same saved policies (or planner
settings) on the study's shared held-out episodes and on each body's own.

For each results folder, for a pair of controller names (default ``cmaes``, the study's rows on the
shared draw, against ``cmaes-per-body``, the same saved policies replayed on per-body draws by
``codesign rescore --saved cmaes --draw per_body``), on the (body, task) pairs both scored: the
median and largest change of a body's tracking error, the Spearman correlation between the two
columns, and per leg count the legs disabled over the episodes (leg failure). Then the leg-count
effects at equal eta under both, with the width of their intervals: on the shared draw the
"episodes as a random draw" row is the one that counts the draw of episodes, on per-body draws the
body-level row does (``codesign conclusions``).

Usage: python experiments/per_body_rescoring.py [RESULTS_DIR ...] [--pair A,B]
  (default results/redundancy-small-v2 and results/symmetric, cmaes,cmaes-per-body)
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import provenance
from scipy.stats import spearmanr

from codesign.analysis.conclusions import conclusions
from codesign.control.pipeline import task_config
from codesign.results.reader import ALL, load
from codesign.sim.tasks import sample_episodes
from codesign.study.spec import load_spec


def _legs_off(record) -> int:
    legs = (json.loads(record).get("per_episode") or {}).get("disabled_legs") if isinstance(record, str) else None
    return sum(len(x) for x in legs) if legs else 0


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("results", nargs="*", default=["results/redundancy-small-v2", "results/symmetric"])
    p.add_argument("--pair", default="cmaes,cmaes-per-body")
    args = p.parse_args()
    a, b = args.pair.split(",")
    provenance.announce()
    for root in args.results:
        trials, evals = load(root, ALL)
        left = evals[evals.controller == a]
        right = evals[evals.controller == b]
        both = left.merge(right, on=["trial", "task"], suffixes=("_a", "_b")).set_index(["trial", "task"])
        print(f"\n{root}: {a} ({', '.join(sorted(set(left.eval_draw)))} draw) against {b} "
              f"({', '.join(sorted(set(right.eval_draw)))} draw)")
        print("task | bodies | episodes a / b | median change, m/s | median abs change | largest abs change | "
              "Spearman a, b")
        for task, g in both.groupby(level="task"):
            d = g.tracking_error_mps_b - g.tracking_error_mps_a
            print(f"{task} | {len(g)} | {int(g.episodes_a.median())} / {int(g.episodes_b.median())} | {d.median():+.4f} | "
                  f"{d.abs().median():.4f} | {d.abs().max():.3f} | "
                  f"{spearmanr(g.tracking_error_mps_a, g.tracking_error_mps_b)[0]:.3f}")
        lf = both[both.index.get_level_values("task") == "leg_failure"]
        if len(lf):
            spec = load_spec(f"{root}/spec.yaml")
            task = task_config("leg_failure", spec.task_overrides.get("leg_failure"))
            cells = []
            for n, g in lf.groupby("n_legs_a"):
                # The rows on a shared draw (the committed ones) do not record their scenarios: drawn again.
                shared = sample_episodes(task, int(n), int(g.eval_seed_a.iloc[0]), range(int(g.episodes_a.iloc[0])))
                own = [_legs_off(r) for r in g.controller_record_b]
                cells.append(f"{int(n)} legs {int(shared.disabled.sum())} (every body) / {np.median(own):g} "
                             f"[{min(own)}, {max(own)}]")
            print(f"leg failure, legs disabled over a body's episodes ({a}: shared; {b}: median [min, max] over "
                  "bodies): " + ", ".join(cells))
        kind = {"redundancy": [root]} if "symmetric" not in root else {"symmetric": root}
        table = conclusions(redundancy=kind.get("redundancy"), symmetric=kind.get("symmetric"), controllers=(a, b))
        legs = table[table.claim.str.contains("legs at equal eta") & ~table.claim.str.contains("minus")]
        if len(legs):
            print("claim | controller | estimate [95% interval] | width")
            for r in legs.itertuples():
                if np.isfinite(r.estimate):
                    print(f"{r.claim} | {r.controller} | {r.estimate:+.3f} [{r.lo:+.3f}, {r.hi:+.3f}] | {r.hi - r.lo:.3f}")


if __name__ == "__main__":
    main()
