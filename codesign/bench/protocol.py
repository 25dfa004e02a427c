"""``codesign bench protocol``: training protocol variants compared body by body on a panel.

The panel is drawn from a results folder: by default its COMPLETE bodies the packaged prior fails
on (the study's own flat tracking error above ``--fails-above`` m/s, i.e. the trained policy
barely moves them) with eta in ``--eta``, spread over the leg counts and eta. Each variant
(``--variant KEY=VALUE[,KEY=VALUE]``: ``TrainConfig`` keys changed from the study's protocol as its
``spec.yaml`` records it; ``study`` is that protocol, ``current`` this version's defaults at the
study's budget) trains every body with the study's training seed, and is scored on the ``--split`` stream
(``val`` by default: choices are made there; ``eval`` is for reported numbers only) together
with the prior with no training (zero shot). It prints one row per body and variant, and per
variant the median score, the median gain over zero shot and on how many bodies it beats the
first variant.
"""

from __future__ import annotations

import argparse
import math

from codesign.fileio import strict_json
from codesign.config import parse_assignments
from codesign.control.policy import SharedLegPolicy
from codesign.errors import UserError
import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("results", metavar="DIR", help="results folder the panel is drawn from")
    p.add_argument("--variant", action="append", default=None, metavar="KEY=V[,KEY=V]",
                   help="a training variant (repeatable): 'study' (the folder's protocol), 'current' (this "
                        "version's defaults at the study's budget) or TrainConfig keys changed from the study's; "
                        "default: study and current")
    p.add_argument("--trials", default=None, help="comma-separated trial numbers (default: drawn, see --size)")
    p.add_argument("--size", type=int, default=3, help="bodies per leg count when drawn (default 3)")
    p.add_argument("--eta", nargs=2, type=float, default=(0.45, 0.9), metavar=("LOW", "HIGH"))
    p.add_argument("--fails-above", type=float, default=0.5,
                   help="draw bodies whose study flat tracking error exceeds this (m/s; default 0.5)")
    p.add_argument("--task", default="flat")
    p.add_argument("--split", choices=("val", "eval"), default="val")
    p.add_argument("--seed", type=int, default=99, help="seed of the scoring episodes (default 99)")
    p.add_argument("--episodes", type=int, default=32, help="scoring episodes per body (default 32)")
    p.add_argument("--sim-steps", type=int, default=None, help="training budget (default: the study's)")


def _variant(text: str) -> tuple[str, dict]:

    if text in ("study", "current"):
        return text, {}
    return text, parse_assignments(text.split(","), "--variant")


def failing_bodies(trials, evaluations, task: str, size: int, eta: tuple[float, float], fails_above: float) -> list[int]:
    """Trial numbers: per leg count, ``size`` bodies spread over eta among those the study failed on."""

    ev = evaluations[(evaluations["task"] == task).fillna(False).to_numpy(dtype=bool)]
    ev = ev[(ev["tracking_error_mps"] > fails_above) & (ev["eta"] >= eta[0]) & (ev["eta"] <= eta[1])]
    picks: list[int] = []
    for _, group in ev.sort_values("eta").groupby("n_legs"):
        idx = np.unique(np.linspace(0, len(group) - 1, min(size, len(group))).round().astype(int))
        picks += [int(t) for t in group["trial"].to_numpy()[idx]]
    return picks


def _summary(rows: list[dict], variants: list[tuple[str, dict]]) -> list[dict]:
    """Per variant: medians over the panel's bodies, the gain over zero shot, and on how many bodies
    its distance error beats the first variant's."""
    summary = []
    first = variants[0][0]
    for name, _ in variants:
        mine = [r for r in rows if r["variant"] == name]
        ref = {r["trial"]: r for r in rows if r["variant"] == first}
        gain = [r["zero_shot_tracking_error_mps"] - r["tracking_error_mps"] for r in mine]
        summary.append({
            "variant": name, "bodies": len(mine),
            "median_tracking_error_mps": float(np.median([r["tracking_error_mps"] for r in mine])),
            "median_relative_distance_error": float(np.median([r["relative_distance_error"] for r in mine])),
            "median_success_rate": float(np.median([r["success_rate"] for r in mine])),
            "median_gain_over_zero_shot_mps": float(np.median(gain)),
            f"rde_better_than_{first}": int(sum(r["relative_distance_error"] < ref[r["trial"]]["relative_distance_error"]
                                                for r in mine)),
            "max_core_seconds": float(max(r["core_seconds"] for r in mine)),
        })
    return summary


def run(args: argparse.Namespace) -> int:

    from codesign.control.pipeline import task_config
    from codesign.control.training import TrainConfig, evaluate, start_params, train
    from codesign.results.reader import load, morphology_of
    from codesign.sim.runner import EpisodeRunner
    from codesign.study.spec import load_spec

    trials, evaluations = load(args.results)
    spec = load_spec(f"{args.results}/spec.yaml")
    seeds = {int(r.trial): int(r.train_seed) for r in evaluations[evaluations["task"] == args.task].itertuples()}
    if args.trials:
        try:
            picks = [int(t) for t in args.trials.split(",") if t.strip()]
        except ValueError:
            raise UserError(f"--trials: comma-separated trial numbers, got {args.trials!r}") from None
    else:
        picks = failing_bodies(trials, evaluations, args.task, args.size, tuple(args.eta), args.fails_above)
    missing = [t for t in picks if t not in seeds]
    if missing:
        raise UserError(f"--trials: trial {missing[0]} has no {args.task} evaluation in {args.results}")
    if not picks:
        raise UserError(f"{args.results}: no bodies match the panel (task {args.task}, eta {args.eta}, "
                        f"tracking error above {args.fails_above})")
    variants = [_variant(v) for v in (args.variant or ["study", "current"])]
    base = spec.training.train_config(0)
    current = TrainConfig(sim_steps=base.sim_steps, max_wall_s=base.max_wall_s)
    if args.sim_steps is not None:
        base, current = base.replace(sim_steps=args.sim_steps), current.replace(sim_steps=args.sim_steps)
    task = task_config(args.task, (spec.task_overrides or {}).get(args.task))
    by_trial = trials.set_index("trial")
    prior = start_params(SharedLegPolicy(()), base)[0]  # the same zero-shot start for every body
    rows = []
    for number in picks:
        row = by_trial.loc[number]
        morph = morphology_of(row.to_dict() | {"trial": number})
        runner = EpisodeRunner(morph)
        zero = evaluate(morph, task, prior, episodes=args.episodes, seed=args.seed, runner=runner, split=args.split)
        zs = zero.summary()
        for name, changes in variants:
            cfg = (current if name == "current" else base).replace(seed=seeds[number], **changes)
            result = train(morph, task, cfg, runner=runner)
            ev = evaluate(morph, task, result.params, episodes=args.episodes, seed=args.seed, runner=runner,
                          split=args.split, hidden=cfg.hidden, branch=cfg.branch,
                          observation=cfg.observation).summary()
            rows.append({"trial": number, "n_legs": int(row["n_legs"]), "eta": float(row["eta"]), "variant": name,
                         "zero_shot_tracking_error_mps": zs["tracking_error_mps"],
                         "zero_shot_relative_distance_error": zs["relative_distance_error"],
                         "tracking_error_mps": ev["tracking_error_mps"],
                         "relative_distance_error": ev["relative_distance_error"],
                         "success_rate": ev["success_rate"], "train_sim_steps": result.sim_steps,
                         "core_seconds": result.core_seconds, "chosen_generation": result.chosen_generation})
            if not args.json:
                r = rows[-1]
                print(f"trial {number:5d}  {r['n_legs']:2d} legs  eta {r['eta']:.3f}  {name:24s} "
                      f"tracking {r['tracking_error_mps']:.3f} (zero shot {r['zero_shot_tracking_error_mps']:.3f}) m/s  "
                      f"RDE {r['relative_distance_error']:.3f}  success {r['success_rate']:.3f}  "
                      f"steps {r['train_sim_steps']}  core {r['core_seconds']:.1f} s", flush=True)
    first = variants[0][0]
    summary = _summary(rows, variants)
    if args.json:
        print(strict_json({"results": args.results, "task": args.task, "split": args.split, "seed": args.seed,
                          "episodes": args.episodes, "trials": picks, "rows": rows, "summary": summary},
                         default=lambda v: None if isinstance(v, float) and math.isnan(v) else float(v)))
    else:
        print(f"\n{args.task}, {len(picks)} bodies, {args.episodes} '{args.split}' episodes of seed {args.seed}:")
        for s in summary:
            print(f"  {s['variant']:24s} median tracking {s['median_tracking_error_mps']:.3f} m/s  "
                  f"RDE {s['median_relative_distance_error']:.3f}  success {s['median_success_rate']:.3f}  "
                  f"gain over zero shot {s['median_gain_over_zero_shot_mps']:+.3f} m/s  "
                  f"RDE better than {first} on {s[f'rde_better_than_{first}']}/{s['bodies']}  "
                  f"max core {s['max_core_seconds']:.1f} s")
    return 0
