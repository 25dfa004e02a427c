"""``codesign train``, ``codesign evaluate`` and ``codesign train-prior`` (``render`` is in render_cmd)."""

from __future__ import annotations

import argparse
import math
import sys

from codesign.control.base import DEFAULT_EVAL_EPISODES
from codesign.control.registry import controller_types, make_controller
from codesign.fileio import check_output_file, strict_json
from codesign.config import Context, spec_error, validate
from codesign.config import check_seed
from codesign.config import parse_assignments
from codesign.control.base import evaluate_agent
from codesign.control.prior import load_prior_policy
from codesign.errors import UserError
from codesign.limits import check_count
from codesign.sim.metrics import METRICS
from pathlib import Path
from pydantic import ValidationError
import logging
import time

_TASK_HELP = "flat, leg_failure, payload, terrain or stabilization"


class _EpisodesHelp(str):
    """The help of ``evaluate --episodes``, made from the registered controllers' declared defaults
    when help is printed (argparse formats it with ``%``), so that building the parser loads no
    controller module."""

    def __mod__(self, params: object) -> str:
        own = [f"{make_controller(n).default_episodes()} for {n}" for n in controller_types()
               if make_controller(n).default_episodes() is not None]
        return f"episodes (default: the controller's own{', ' if own else ''}{', '.join(own)}; else {DEFAULT_EVAL_EPISODES})"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a policy for a morphology on a task (CMA-ES, the study protocol)")
    p.add_argument("spec", metavar="SPEC", help="morphology spec or file")
    p.add_argument("--task", default="flat", help=_TASK_HELP)
    p.add_argument("--sim-steps", type=int, default=None,
                   help="training budget in physics steps (default: the study default, 500000)")
    p.add_argument("--generations", type=int, default=None, help="an explicit number of generations instead")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-warm-start", action="store_true", help="start from the hand-written rule, not the prior")
    p.add_argument("--train", action="append", default=[], metavar="KEY=VALUE",
                   help="training protocol key (TrainConfig), e.g. adapt=full or observation=privileged")
    p.add_argument("--eval-episodes", type=int, default=32, help="held-out episodes evaluated after training")
    p.add_argument("--eval-seed", type=int, default=None, help="held-out seed (default: --seed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task override, e.g. payload_kg=[20,20]")
    p.add_argument("--output", "-o", required=True, metavar="P.npz")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_train)

    e = sub.add_parser("evaluate", help="evaluate a saved policy, the packaged prior or any registered controller")
    e.add_argument("spec", metavar="SPEC")
    who = e.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy", metavar="P.npz", help="a saved policy, or 'prior' (the packaged prior, zero-shot)")
    who.add_argument("--controller", metavar="NAME",
                     help="a registered controller (codesign plugins lists them: cmaes, prior, rule, planner, "
                     "planner-full, ...); a learning one learns first (seed --seed); mpc: planner-full")
    e.add_argument("--task", default="flat", help=_TASK_HELP)
    e.add_argument("--episodes", type=int, default=None,
                   help=_EpisodesHelp("episodes (default: the controller's own; else 32)"))
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--split", default="eval", choices=["eval", "val"], help="episode stream (default eval)")
    e.add_argument("--draw", default="per_body", choices=["per_body", "shared"],
                   help="the body's own episodes (per_body, a study's default) or those every body shares (shared)")
    e.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE",
                   help="controller setting, e.g. samples=32 or horizon_s=0.8 (repeatable)")
    e.add_argument("--mpc", action="append", default=[], metavar="KEY=VALUE", help="same as --setting (older name)")
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task override")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=run_evaluate)

    pr = sub.add_parser("train-prior", help="train the warm-start prior across a search space's bodies")
    pr.add_argument("--search-space", default="search_spaces/redundancy.yaml", metavar="FILE.yaml",
                    help="draw training bodies from this search space (default search_spaces/redundancy.yaml)")
    pr.add_argument("--bodies", type=int, default=48, help="training bodies drawn from the search space")
    pr.add_argument("--val-bodies", type=int, default=6, help="held-out bodies (other seeds) for validation")
    pr.add_argument("--thomson", default="6-40:2", help="Thomson layouts added to the training bodies (LO-HI:STEP, "
                    "a comma list, or 'none')")
    pr.add_argument("--task", default="flat", help=_TASK_HELP)
    pr.add_argument("--generations", type=int, default=60, help="generations (default 60)")
    pr.add_argument("--layouts-per-generation", type=int, default=4)
    pr.add_argument("--seed", type=int, default=0)
    pr.add_argument("--sigma0", type=float, default=0.3, help="initial CMA-ES step size (default 0.3)")
    pr.add_argument("--train", action="append", default=[], metavar="KEY=VALUE", help="training protocol key")
    pr.add_argument("--output", "-o", required=True, metavar="P.npz")
    pr.add_argument("--curve", metavar="CURVE.parquet", help="also write the training curve (one row per generation)")
    pr.set_defaults(func=run_train_prior)


def _overrides(items: list[str], flag: str = "--set") -> dict:

    return parse_assignments(items, flag)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _summary_table(summary: dict) -> str:
    lines = []

    for key in METRICS:
        v = summary.get(key, math.nan)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        lines.append(f"  {key:26s} {v:8.3f}   95% [{summary[key + '_lo']:.3f}, {summary[key + '_hi']:.3f}]")
    lines.append(f"  episodes {summary['episodes']}, diverged {summary['diverged_episodes']}")
    return "\n".join(lines)


def _train_config(args: argparse.Namespace, defaults: dict | None = None, **fixed):
    """TrainConfig from ``defaults``, then the ``--train`` overrides, then ``fixed`` (the command's own options)."""
    from codesign.control.training import TrainConfig

    changes = {**(defaults or {}), **_overrides(args.train, "--train")}
    if "hidden" in changes:
        changes["hidden"] = tuple(changes["hidden"] or ())
    changes.update(fixed)
    return TrainConfig().replace(**changes)


def _check_seed(flag: str, value: int | None) -> None:

    if value is not None:
        want = check_seed(value)
        if want:
            raise UserError(f"{flag}: {want}, got {value}")


def _check_controller_settings(name: str, settings: dict) -> None:
    """``--setting`` values validated against the controller's settings as a spec's ``controllers:``
    entry is (types, ranges, unknown keys), so the same value gets the same one line."""


    from codesign.study.spec import ControllerSpec

    data = {"type": name, **settings}
    ctx = Context("--setting", Path("."))
    try:
        validate(ControllerSpec, data, ctx)
    except ValidationError as exc:
        raise spec_error(exc, ControllerSpec, data, "", ctx) from None


def _controller_failed(name: str, exc: Exception) -> Exception:
    """One line naming the controller whose code raised (``--log-level debug`` prints the traceback)."""

    first = (str(exc).strip().splitlines() or [""])[0]
    return UserError(f"controller {name!r} failed: {type(exc).__name__}: {first} "
                     "(--log-level debug shows the traceback)")


def run_train(args: argparse.Namespace) -> int:
    from codesign.control.io import morphology_fingerprint, save_policy
    from codesign.control.pipeline import task_config
    from codesign.control.training import evaluate, train
    from codesign.morphology import parse

    _check_seed("--seed", args.seed)
    _check_seed("--eval-seed", args.eval_seed)
    check_count("--eval-episodes", args.eval_episodes, "episodes")
    check_output_file(args.output, "-o")  # before training, not after
    if args.sim_steps is not None:
        check_count("--sim-steps", args.sim_steps, "sim_steps")
    if args.generations is not None:
        check_count("--generations", args.generations, "sim_steps")
    morph = parse(args.spec)
    task = task_config(args.task, _overrides(args.set))
    fixed = {"seed": args.seed}
    if args.no_warm_start:
        fixed["warm_start"] = False
    if args.sim_steps is not None:
        fixed["sim_steps"] = args.sim_steps
    if args.generations is not None:
        fixed["generations"] = args.generations
    cfg = _train_config(args, **fixed)
    result = train(morph, task, cfg, progress=None if args.json else _stderr)
    eval_seed = args.seed if args.eval_seed is None else args.eval_seed
    ev = evaluate(morph, task, result.params, episodes=args.eval_episodes, seed=eval_seed, hidden=cfg.hidden,
                  branch=cfg.branch, observation=cfg.observation)
    summary = ev.summary()
    meta = {
        "morphology": {"name": morph.name, "spec": morph.spec, "n_legs": morph.n_legs,
                       "fingerprint": morphology_fingerprint(morph), "directions": morph.directions.tolist()},
        "task": args.task, "task_overrides": _overrides(args.set), "seed": args.seed,
        "observation": cfg.observation, "training": cfg.to_dict(), **result.record(),
        "train_seconds": result.seconds,
        "train_stream": {"split": "train", "seed": args.seed, "episodes": [0, result.train_episodes]},
        "val_stream": {"split": "val", "seed": args.seed, "episodes": [0, cfg.val_episodes]},
        "eval_stream": {"split": "eval", "seed": eval_seed, "episodes": [0, args.eval_episodes]},
        "curve": result.curve, "eval": summary,
    }
    save_policy(args.output, result.params, cfg.hidden, meta, branch=cfg.branch)
    report = {"output": args.output, "task": args.task, "generations": result.generations,
              "sim_steps": result.sim_steps, "core_seconds": result.core_seconds, "train_seconds": result.seconds,
              "init": result.init, "init_val": result.init_val, "val": result.val,
              "chosen_generation": result.chosen_generation, "val_metric": result.val_metric,
              "hit_wall_cap": result.hit_wall_cap, "observation": cfg.observation,
              "train_seeds": meta["train_stream"], "val_seeds": meta["val_stream"], "eval_seeds": meta["eval_stream"],
              **summary}
    if args.json:
        print(strict_json(report))
    else:
        print(f"trained {morph.name} on {args.task}: {result.generations} generations, {result.sim_steps} physics steps, "
              f"{result.core_seconds:.1f} core-s (start: {result.init}; val {result.val_metric} "
              f"{result.init_val:+.3f} -> {result.val:+.3f}){' [wall-clock cap hit]' if result.hit_wall_cap else ''}; "
              f"wrote {args.output}")
        print(f"held-out evaluation (split eval, seed {eval_seed}, episodes 0-{args.eval_episodes - 1}; "
              f"training used split train, validation split val, seed {args.seed}):")
        print(_summary_table(summary))
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from codesign.control.pipeline import per_episode_record, task_config
    from codesign.control.training import evaluate
    from codesign.morphology import parse

    _check_seed("--seed", args.seed)
    if args.episodes is not None:
        check_count("--episodes", args.episodes, "episodes")
    morph = parse(args.spec)
    task = task_config(args.task, _overrides(args.set))
    extra: dict = {}
    if args.controller is not None:

        from codesign.control.registry import make_controller

        name = "planner-full" if args.controller == "mpc" else args.controller
        settings = {**_overrides(args.mpc, "--mpc"), **_overrides(args.setting, "--setting")}
        try:
            controller = make_controller(name, **settings)
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 (a plug-in's settings class: the spec's check names the key)
            _check_controller_settings(name, settings)
            raise _controller_failed(name, exc) from exc
        # What the controller took must be what a spec's ``controllers:`` entry would take.
        _check_controller_settings(name, settings)
        episodes = controller.eval_episodes(args.episodes)
        check_count("--episodes", episodes, "episodes")
        c0 = time.process_time()
        try:
            learned = controller.learn(morph, task, seed=args.seed, progress=None if args.json else _stderr)
            ev = evaluate_agent(learned.agent, morph, task, episodes=episodes, seed=args.seed, split=args.split,
                                draw=args.draw)
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 (a controller's own code, a plug-in's say: named in one line)
            raise _controller_failed(name, exc) from exc
        core = time.process_time() - c0
        who = name
        extra = {"controller_settings": controller.settings_dict(controller.settings),
                 "learn_sim_steps": int(learned.sim_steps), "planning_sim_steps": int(ev.planning_sim_steps),
                 "eval_sim_steps": int(ev.sim_steps), "core_seconds": core,
                 "record": {**learned.record, **learned.agent.describe()}}
        sim_steps = int(learned.sim_steps + ev.sim_steps)
    else:
        episodes = args.episodes if args.episodes is not None else 32
        from codesign.control.io import check_policy, load_policy

        if args.policy == "prior":
            saved = load_prior_policy("proprio")
            if saved is None:
                raise UserError("--policy prior: this installation ships no prior (run codesign train-prior)")
            who = "packaged prior (zero-shot)"
        else:
            saved = load_policy(args.policy)
            for note in check_policy(saved, morph, args.task):
                _stderr(f"codesign evaluate: note: {args.policy}: {note}")
            who = args.policy
        ev = evaluate(morph, task, saved.params, episodes=episodes, seed=args.seed, hidden=saved.hidden,
                      branch=saved.branch, observation=saved.observation, split=args.split, draw=args.draw)
        sim_steps = int(ev.sim_steps)
    summary = ev.summary()
    seeds = {"split": args.split, "seed": args.seed, "episodes": [0, episodes], "draw": args.draw}
    if args.json:
        print(strict_json({"task": args.task, "controller": who, "eval_seeds": seeds, "sim_steps": sim_steps,
                          **extra, **summary, "per_episode": per_episode_record(ev)}))
    else:
        print(f"{morph.name} on {args.task}, {who} (split {args.split}, seed {args.seed}, {args.draw} draw, "
              f"episodes 0-{episodes - 1}):")
        print(_summary_table(summary))
        if extra:
            print(f"{sim_steps} physics steps ({extra['learn_sim_steps']} learning, {extra['planning_sim_steps']} "
                  f"planning), {extra['core_seconds']:.1f} core-seconds")
    return 0


def _pool(args: argparse.Namespace):
    """(training bodies, validation bodies): search-space draws (validation ones from other seeds) and Thomson layouts."""

    import optuna

    from codesign.morphology import thomson
    from codesign.study.search_space import load_search_space
    from codesign.study.spec import derive_seed

    space = load_search_space(args.search_space)
    limit = getattr(space.constraints, "min_leg_angle_deg", None)

    def draw(count: int, stream: int) -> list:
        quiet = logging.getLogger("optuna")
        level = quiet.level
        quiet.setLevel(logging.WARNING)  # "A new study created in memory" is noise here
        try:
            study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=derive_seed(args.seed, "sampler", stream)))
        finally:
            quiet.setLevel(level)
        out, tries = [], 0
        while len(out) < count:
            tries += 1
            if tries > 50 * count:
                raise UserError(f"train-prior: cannot draw {count} bodies that meet the search space's constraints")
            trial = study.ask()
            # Only asked, never told: this in-memory study is a seeded source of parameters.
            m = space.sample(trial, derive_seed(args.seed, "morphology", stream, tries))
            if limit is not None and math.degrees(m.min_leg_angle_rad()) < limit:
                continue
            out.append(m)
        return out

    train_bodies = draw(args.bodies, 1) if args.bodies else []
    if args.thomson != "none":
        train_bodies += [thomson(n) for n in _leg_counts(args.thomson)]
    val_bodies = draw(args.val_bodies, 2) if args.val_bodies else []
    if not train_bodies:
        raise UserError("train-prior: no training bodies (--bodies 0 and --thomson none)")
    return train_bodies, val_bodies


def run_train_prior(args: argparse.Namespace) -> int:
    from codesign.control.io import save_policy
    from codesign.control.training import train_prior

    check_output_file(args.output, "-o")  # before training, not after
    train_bodies, val_bodies = _pool(args)
    # The prior's budget is its generation count; no wall-clock cap unless asked (--train max_wall_s=S).
    cfg = _train_config(args, {"max_wall_s": None}, generations=args.generations, seed=args.seed, sigma0=args.sigma0,
                        warm_start=False, adapt="full")
    result = train_prior(train_bodies, args.task, cfg, args.layouts_per_generation, val_morphologies=val_bodies,
                         progress=_stderr)
    if not result.curve:
        raise UserError("train-prior: no generation ran")
    if result.hit_wall_cap:
        _stderr(f"codesign train-prior: warning: stopped by max_wall_s after {result.generations} of "
                f"{args.generations} generations; this prior is not reproducible")
    command = " ".join(["codesign", "train-prior", *sys.argv[2:]]) if sys.argv[1:2] == ["train-prior"] else ""
    meta = {"morphology": {"name": "prior", "train_bodies": [m.spec for m in train_bodies],
                           "val_bodies": [m.spec for m in val_bodies]},
            "task": args.task, "seed": args.seed, "observation": cfg.observation, "training": cfg.to_dict(),
            **result.record(), "train_seconds": result.seconds, "command": command, "curve": result.curve}
    save_policy(args.output, result.params, cfg.hidden, meta, branch=cfg.branch)
    if args.curve:
        import pyarrow as pa

        from codesign.results.store import write_table

        write_table(pa.Table.from_pylist([{k: v for k, v in row.items() if k != "layouts"} for row in result.curve]),
                    args.curve)
    print(f"wrote {args.output}: {result.generations} generations, {result.sim_steps} physics steps, "
          f"{result.core_seconds:.0f} core-s over {len(train_bodies)} bodies; val {result.val_metric} on "
          f"{len(val_bodies)} held-out bodies {result.init_val:+.3f} -> {result.val:+.3f} (generation "
          f"{result.chosen_generation})")
    return 0


def _leg_counts(text: str) -> list[int]:

    try:
        if "-" in text:
            span, _, step = text.partition(":")
            lo, hi = (int(v) for v in span.split("-"))
            return list(range(lo, hi + 1, int(step or 1)))
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"--legs: expected LO-HI:STEP or a comma list of integers, got {text!r}") from None
