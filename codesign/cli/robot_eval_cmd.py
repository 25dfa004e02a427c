"""``codesign robot-eval SPEC...``: bodies under the paper's robot-study protocols (flat ground at 3 s,
k legs disabled, fixed payloads, obstacle heights, pushes), a table and the paper's figure."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from codesign.config import Context
from codesign.errors import UserError
from codesign.fileio import atomic_write_text
from codesign.limits import check_count


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot-eval", help="bodies under the paper's robot-study protocols; table and figure",
                       description="Learns each controller on each protocol's training task, then scores every "
                                   "level of the protocol on the same evaluation episodes (paired across levels): "
                                   "flat (tracking error at 3 s, commands uniform in [-0.8, 0.8]^2 m/s), legs_off "
                                   "(k = 0..4 legs disabled: velocity kept), payload (0-40 kg: velocity kept), "
                                   "terrain and terrain_dense (obstacles up to 0.02-0.10 m, ours and Isaac Gym's "
                                   "density: success rate) and push (distance to rest). "
                                   "Writes robot_eval_episodes.parquet, robot_eval.parquet (one row per body, "
                                   "controller, protocol and level, with 95% intervals and the paper's 20-leg "
                                   "figure), robot_eval_costs.parquet, robot_eval_curves.parquet (learning curves), "
                                   "robot_eval.json, robot_eval.png/.pdf (the panels of the protocols run) and the "
                                   "paper's headline numbers beside ours (robot_eval.md) into -o. Running the same command again continues where it stopped.")
    p.add_argument("specs", nargs="+", metavar="SPEC", help="morphology specs (thomson:20, dodecahedron, a file, ...)")
    p.add_argument("--controllers", default="prior,passive", metavar="A,B",
                   help="registered controllers, comma-separated (default prior,passive)")
    p.add_argument("--protocols", default=None, metavar="A,B",
                   help="protocols, comma-separated (default all: flat,legs_off,payload,terrain,terrain_dense,push)")
    p.add_argument("--episodes", type=int, default=64, metavar="N",
                   help="evaluation episodes per level (default 64)")
    p.add_argument("--seed", type=int, default=0, help="seed of learning and of the evaluation episodes (default 0)")
    p.add_argument("--sim-steps", type=int, default=None, metavar="N",
                   help="physics steps of each learning run (default: the controller's own budget)")
    p.add_argument("--output", "-o", required=True, metavar="DIR", help="results folder (created; its parent must exist)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="learning runs and levels at once: more than 1 runs them on local Ray workers (default 1)")
    p.add_argument("--address", default=None, help="a Ray cluster to run them on (--workers at once)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def _names(text: str, flag: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not names or any(not n for n in names):
        raise UserError(f"{flag}: comma-separated names, got {text!r}")
    if len(set(names)) != len(names):
        raise UserError(f"{flag}: a name is given twice in {text!r}")
    return names


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from codesign.analysis.figures.robot_eval import robot_eval_figure
    from codesign.control.registry import controller_types
    from codesign.posthoc.robot_eval import SUMMARY_FILE, headline_table, protocol, run_robot_eval

    check_count("--episodes", args.episodes, "episodes", minimum=2)
    if isinstance(args.seed, bool) or args.seed < 0:
        raise UserError(f"--seed: an integer >= 0, got {args.seed}")
    if args.sim_steps is not None:
        check_count("--sim-steps", args.sim_steps, "sim_steps")
    controllers = _names(args.controllers, "--controllers")
    known = controller_types()
    for name in controllers:
        if name not in known:
            raise UserError(f"--controllers: unknown controller {name!r}; registered: {', '.join(known)}")
    protocols = _names(args.protocols, "--protocols") if args.protocols else None
    for name in protocols or ():
        protocol(name)
    out = Path(args.output)
    command = "codesign " + " ".join(shlex.quote(a) for a in sys.argv[1:])

    def progress(line: str) -> None:
        if not args.quiet:
            print(f"codesign robot-eval: {line}", file=sys.stderr, flush=True)

    if args.workers < 1:
        raise UserError(f"--workers: a positive integer, got {args.workers}")
    if args.address is not None:
        from codesign.study.checks import check_ray_address

        check_ray_address(args.address, Context("--address", Path(".")))
    from codesign.plugins import load_plugins

    run_robot_eval(args.specs, controllers, out, episodes=args.episodes, seed=args.seed, protocols=protocols,
                   sim_steps=args.sim_steps, command=command, progress=progress, workers=args.workers,
                   address=args.address, worker_setup=load_plugins)
    summary = pd.read_parquet(out / SUMMARY_FILE)
    written = robot_eval_figure(summary, out / "robot_eval")
    atomic_write_text(out / "robot_eval.md", headline_table(summary))
    figure = f"figure {', '.join(str(w) for w in written)}" if written else "no figure (flat ground has no panel)"
    print(f"{out / SUMMARY_FILE}: {len(summary)} rows; {figure}; headline table {out / 'robot_eval.md'}")
    return 0
