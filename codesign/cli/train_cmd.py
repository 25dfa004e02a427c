"""``codesign train``, ``codesign evaluate``, ``codesign render`` and ``codesign train-prior``."""

from __future__ import annotations

import argparse
import json
import math
import sys

_TASK_HELP = "flat, leg_failure, payload, terrain or stabilization"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a policy for a morphology on a task (CMA-ES)")
    p.add_argument("spec", metavar="SPEC", help="morphology spec or file")
    p.add_argument("--task", default="flat", help=_TASK_HELP)
    p.add_argument("--budget-s", type=float, default=90.0, help="wall-clock training budget (default 90)")
    p.add_argument("--generations", type=int, default=None, help="stop after this many generations")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-warm-start", action="store_true", help="start from random parameters, not the prior")
    p.add_argument("--eval-episodes", type=int, default=64, help="held-out episodes evaluated after training")
    p.add_argument("--eval-seed", type=int, default=None, help="held-out seed (default: --seed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task override, e.g. payload_kg=[20,20]")
    p.add_argument("--output", "-o", required=True, metavar="P.npz")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_train)

    e = sub.add_parser("evaluate", help="evaluate a saved policy on held-out episodes")
    e.add_argument("spec", metavar="SPEC")
    e.add_argument("--policy", required=True, metavar="P.npz")
    e.add_argument("--task", default="flat", help=_TASK_HELP)
    e.add_argument("--episodes", type=int, default=64)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task override")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=run_evaluate)

    r = sub.add_parser("render", help="render an episode to .mp4 (needs ffmpeg) or a .png strip of frames")
    r.add_argument("spec", metavar="SPEC")
    r.add_argument("--policy", metavar="P.npz", help="policy (default: the passive robot)")
    r.add_argument("--task", default="flat", help=_TASK_HELP)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--episode", type=int, default=0)
    r.add_argument("--frames", type=int, default=8, help="frames in a .png strip")
    r.add_argument("--output", "-o", required=True, metavar="FILE.mp4|FILE.png")
    r.set_defaults(func=run_render)

    pr = sub.add_parser("train-prior", help="train the warm-start prior across Thomson layouts")
    pr.add_argument("--legs", default="6-40:2", help="leg counts: LO-HI:STEP or a comma list (default 6-40:2)")
    pr.add_argument("--task", default="flat", help=_TASK_HELP)
    pr.add_argument("--budget-s", type=float, default=None, help="wall-clock budget (not reproducible)")
    pr.add_argument("--generations", type=int, default=100, help="generations (default 100; reproducible)")
    pr.add_argument("--layouts-per-generation", type=int, default=3)
    pr.add_argument("--seed", type=int, default=0)
    pr.add_argument("--sigma0", type=float, default=0.5, help="initial CMA-ES step size (default 0.5)")
    pr.add_argument("--output", "-o", required=True, metavar="P.npz")
    pr.set_defaults(func=run_train_prior)


def _overrides(items: list[str]) -> dict:
    import yaml

    from codesign.errors import UserError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UserError(f"--set: expected KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise UserError(f"--set {key}: cannot parse value {value!r}") from None
    return out


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _summary_table(summary: dict) -> str:
    lines = []
    for key in ("tracking_error_mps", "relative_distance_error", "success_rate", "cot", "stabilization_distance_m"):
        v = summary.get(key, math.nan)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        lines.append(f"  {key:26s} {v:8.3f}   95% [{summary[key + '_lo']:.3f}, {summary[key + '_hi']:.3f}]")
    lines.append(f"  episodes {summary['episodes']}, diverged {summary['diverged_episodes']}")
    return "\n".join(lines)


def run_train(args: argparse.Namespace) -> int:
    from codesign.control.io import morphology_fingerprint, save_policy
    from codesign.control.pipeline import task_config
    from codesign.control.training import TrainConfig, evaluate, train
    from codesign.morphology import parse

    morph = parse(args.spec)
    task = task_config(args.task, _overrides(args.set))
    cfg = TrainConfig(budget_s=args.budget_s, generations=args.generations, seed=args.seed,
                      warm_start=not args.no_warm_start)
    result = train(morph, task, cfg, progress=None if args.json else _stderr)
    eval_seed = args.seed if args.eval_seed is None else args.eval_seed
    ev = evaluate(morph, task, result.params, episodes=args.eval_episodes, seed=eval_seed, hidden=cfg.hidden)
    summary = ev.summary()
    meta = {
        "morphology": {"name": morph.name, "spec": morph.spec, "n_legs": morph.n_legs,
                       "fingerprint": morphology_fingerprint(morph), "directions": morph.directions.tolist()},
        "task": args.task, "task_overrides": _overrides(args.set), "seed": args.seed, "budget_s": args.budget_s,
        "generations": result.generations, "train_seconds": result.seconds, "init": result.init,
        "train_stream": {"split": "train", "seed": args.seed, "episodes": [0, result.train_episodes]},
        "eval_stream": {"split": "eval", "seed": eval_seed, "episodes": [0, args.eval_episodes]},
        "curve": result.curve, "eval": summary,
    }
    save_policy(args.output, result.params, cfg.hidden, meta)
    report = {"output": args.output, "task": args.task, "generations": result.generations,
              "train_seconds": result.seconds, "init": result.init,
              "train_seeds": meta["train_stream"], "eval_seeds": meta["eval_stream"], **summary}
    if args.json:
        print(json.dumps(report))
    else:
        print(f"trained {morph.name} on {args.task}: {result.generations} generations in {result.seconds:.1f} s "
              f"(start: {result.init}); wrote {args.output}")
        print(f"held-out evaluation (split eval, seed {eval_seed}, episodes 0-{args.eval_episodes - 1}; "
              f"training used split train, seed {args.seed}, episodes 0-{result.train_episodes - 1}):")
        print(_summary_table(summary))
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from codesign.control.io import check_policy, load_policy
    from codesign.control.pipeline import task_config
    from codesign.control.training import evaluate
    from codesign.morphology import parse

    morph = parse(args.spec)
    saved = load_policy(args.policy)
    for note in check_policy(saved, morph, args.task):
        _stderr(f"codesign evaluate: note: {args.policy}: {note}")
    task = task_config(args.task, _overrides(args.set))
    ev = evaluate(morph, task, saved.params, episodes=args.episodes, seed=args.seed, hidden=saved.hidden)
    summary = ev.summary()
    if args.json:
        print(json.dumps({"task": args.task, "eval_seeds": {"split": "eval", "seed": args.seed,
                                                            "episodes": [0, args.episodes]}, **summary}))
    else:
        print(f"{morph.name} on {args.task}, {args.policy} (split eval, seed {args.seed}, episodes 0-{args.episodes - 1}):")
        print(_summary_table(summary))
    return 0


def run_render(args: argparse.Namespace) -> int:
    from codesign.control.render import render_episode

    path = render_episode(args.spec, args.output, policy_path=args.policy, task=args.task, seed=args.seed,
                          episode=args.episode, frames=args.frames)
    print(f"wrote {path}")
    return 0


def run_train_prior(args: argparse.Namespace) -> int:
    from codesign.control.io import save_policy
    from codesign.control.training import TrainConfig, train_prior
    from codesign.errors import UserError

    legs = _leg_counts(args.legs)
    cfg = TrainConfig(budget_s=args.budget_s, generations=args.generations, seed=args.seed, warm_start=False,
                      sigma0=args.sigma0)
    result, layouts = train_prior(legs, args.task, cfg, args.layouts_per_generation, progress=_stderr)
    if not result.curve:
        raise UserError("train-prior: the budget ended before the first generation")
    meta = {"morphology": {"name": "thomson prior", "layouts": layouts}, "task": args.task, "seed": args.seed,
            "budget_s": args.budget_s, "generations": result.generations, "train_seconds": result.seconds,
            "command": f"codesign train-prior --legs {args.legs} --task {args.task} --generations {args.generations} "
                       f"--layouts-per-generation {args.layouts_per_generation} --seed {args.seed} "
                       f"--sigma0 {args.sigma0:g} -o {args.output}",
            "curve": result.curve}
    save_policy(args.output, result.params, cfg.hidden, meta)
    print(f"wrote {args.output}: {result.generations} generations in {result.seconds:.0f} s over {len(layouts)} layouts")
    return 0


def _leg_counts(text: str) -> list[int]:
    from codesign.errors import UserError

    try:
        if "-" in text:
            span, _, step = text.partition(":")
            lo, hi = (int(v) for v in span.split("-"))
            return list(range(lo, hi + 1, int(step or 1)))
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"--legs: expected LO-HI:STEP or a comma list of integers, got {text!r}") from None
