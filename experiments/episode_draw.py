"""How much of each leg-count effect is the study's draw of evaluation episodes?

Every body of a study plays the same held-out episodes (one ``eval_seed`` per study), so the
conclusion table's body-level intervals hold for those episodes. ``codesign conclusions`` adds a row
per leg-count claim that counts the draw as random
(:func:`codesign.analysis.conclusions.episode_draw_effect`); this script prints what that row rests
on: the effect fitted on each episode alone, the episode and body standard errors, and both
intervals, on the pairs both controllers scored.

Usage: python experiments/episode_draw.py [RESULTS_DIR ...]
  (default results/redundancy-small-v2 results/redundancy-powered)
"""
from __future__ import annotations

import sys
from pathlib import Path

import provenance

from codesign.analysis.conclusions import ETA_FIXED, PAIRS, common_rows, episode_draw_effect, episode_rows
from codesign.results.reader import ALL, load, load_episodes, sampled, with_designs
from codesign.analysis.models import leg_effects

METRIC = "tracking_error_mps"
CONTROLLERS = ("cmaes", "planner")


def main(argv: list[str]) -> None:
    provenance.announce()
    roots = [Path(a) for a in argv] or [Path("results/redundancy-small-v2"), Path("results/redundancy-powered")]
    print(f"leg-count effect on {METRIC} (m/s) at eta {ETA_FIXED:g}; 95% intervals")
    print("study | task | controller | pair | K | estimate | bodies only | per-episode effects | se bodies "
          "| se episodes | episodes as a random draw (df)")
    for root in roots:
        trials, evals = load(root, ALL)
        evals = common_rows(evals, CONTROLLERS)
        replayed = load_episodes(root)
        for task in ("flat", "leg_failure"):
            for controller in CONTROLLERS:
                rows = sampled(with_designs(trials, evals[(evals.controller == controller) & (evals.task == task)]))
                if rows.empty:
                    continue
                mine = None if replayed is None else replayed[replayed.controller == controller]
                episodes = episode_rows(rows, METRIC, replayed=mine)
                eff = leg_effects(rows, METRIC, eta_at=(ETA_FIXED,), smooth="poly3", pairs=PAIRS, rank=False)
                for a, b in PAIRS:
                    h = eff[(eff.group_a == a) & (eff.group_b == b) & eff.eta.notna()].iloc[0]
                    d = episode_draw_effect(episodes, METRIC, a, b, effect=h.effect, se=h.se)
                    each = " ".join(f"{v:+.3f}" for v in d["per_episode"]) if d["k"] <= 4 else (
                        f"{min(d['per_episode']):+.3f}..{max(d['per_episode']):+.3f}")
                    print(f"{root.name} | {task} | {controller} | {a} -> {b} | {d['k']} | {h.effect:+.3f} | "
                          f"[{h.lo:+.3f}, {h.hi:+.3f}] | {each} | {h.se:.3f} | {d['se_episodes']:.3f} | "
                          f"[{d['lo']:+.3f}, {d['hi']:+.3f}] ({d['df']:.0f})")


if __name__ == "__main__":
    main(sys.argv[1:])
