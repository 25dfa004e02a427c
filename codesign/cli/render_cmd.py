"""``codesign render``: one episode as a video (.mp4, .gif) or a strip of frames (.png).

``codesign render SPEC --policy P.npz`` renders a morphology with a saved policy;
``codesign render RESULTS_DIR --trial N`` renders a study's trial with the policy the study kept
for it (``RESULTS_DIR/policies/``, see :func:`codesign.results.paths.policy_path`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from codesign.config import check_seed
from codesign.control.render import check_output, render_episode
from codesign.errors import UserError
from codesign.fileio import check_output_file
from codesign.limits import check_count
from codesign.posthoc.render import render_trial

_TASK_HELP = "flat, leg_failure, payload, terrain or stabilization"


def add_parser(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("render", help="render an episode to .mp4, .gif or a .png strip of frames",
                       description="Render one held-out episode with the robot's tracking camera and the velocity "
                                   "command drawn as a green arrow. SPEC is a morphology (with --policy), or a "
                                   "study's results folder (with --trial N).")
    r.add_argument("spec", metavar="SPEC|RESULTS_DIR")
    r.add_argument("--policy", metavar="P.npz", help="policy file, or 'prior' for the packaged prior "
                                                     "(default: the passive robot)")
    r.add_argument("--trial", type=int, metavar="N", help="render trial N of the study in RESULTS_DIR with its stored policy")
    r.add_argument("--task", default=None, help=f"{_TASK_HELP} (default: flat, or the trial's first task)")
    r.add_argument("--seed", type=int, default=None,
                   help="eval-stream seed (default 0, or the seed the trial was evaluated with)")
    r.add_argument("--episode", type=int, default=0)
    r.add_argument("--frames", type=int, default=8, help="frames in a .png strip")
    r.add_argument("--fps", type=int, default=25, help="video frames per second, 1-25 (real time; default 25)")
    r.add_argument("--size", default="480x360", metavar="WxH", help="video frame size (default 480x360)")
    r.add_argument("--output", "-o", required=True, metavar="FILE.mp4|FILE.gif|FILE.png")
    r.set_defaults(func=run)


def _size(text: str) -> tuple[int, int]:

    w, sep, h = text.lower().partition("x")
    try:
        if sep:
            return int(w), int(h)
    except ValueError:
        pass
    raise UserError(f"--size: expected WIDTHxHEIGHT, e.g. 480x360, got {text!r}")


#: Largest frame (8K): a bigger one is a typo that would allocate gigabytes per frame.
_MAX_SIDE = 7680


def _bounded(size: tuple[int, int], text: str) -> tuple[int, int]:

    if not all(16 <= v <= _MAX_SIDE for v in size):
        raise UserError(f"--size: width and height in [16, {_MAX_SIDE}] pixels, got {text!r}")
    return size


def _note(msg: str) -> None:
    print(f"codesign render: note: {msg}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:

    check_count("--frames", args.frames, "frames")
    check_count("--episode", args.episode, "episodes", minimum=0)
    if args.seed is not None and check_seed(args.seed):
        raise UserError(f"--seed: {check_seed(args.seed)}, got {args.seed}")
    check_output(args.output)
    check_output_file(args.output)
    size = _bounded(_size(args.size), args.size)
    if args.trial is None:
        path = render_episode(args.spec, args.output, policy_path=args.policy, task=args.task or "flat",
                              seed=0 if args.seed is None else args.seed, episode=args.episode, frames=args.frames,
                              fps=args.fps, size=size, warn=_note)
        print(f"wrote {path}")
        return 0
    if args.policy:
        raise UserError("--policy and --trial exclude each other: --trial uses the policy the study stored")

    shown = render_trial(Path(args.spec), args.trial, args.output, task=args.task, seed=args.seed,
                         episode=args.episode, frames=args.frames, fps=args.fps, size=size, warn=_note)
    print(f"wrote {args.output} (trial {args.trial}, {shown.task}, {shown.n_legs} legs, eval seed {shown.seed}, "
          f"episode {args.episode})")
    return 0
