"""``codesign bench ...``: speed against a baseline measured in the same run."""

from __future__ import annotations

import argparse
import importlib
import os
from codesign.config import check_seed
from codesign.errors import UserError
from codesign.limits import check_count

# bench target -> (module under codesign.bench, help)
TARGETS = {
    "isotropy": ("isotropy", "batched isotropy against a straightforward numpy einsum"),
    "sim": ("sim", "batched closed-loop evaluator against a raw single-thread mj_step loop"),
    "train": ("train", "CMA-ES training per task (and PPO at equal wall time with --ppo)"),
    "planner": ("planner", "the study-scale planner's cost per body and task, against planner-full on the same episodes"),
    "estimation": ("estimation", "the sensing planner's leg-failure flags and friction estimates against each episode's truth"),
    "protocol": ("protocol", "training protocol variants compared body by body on a panel of a results folder"),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks (rates and ratios against a same-run baseline)")
    bsub = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, (module, help_text) in TARGETS.items():
        bp = bsub.add_parser(name, help=help_text, description=help_text)
        importlib.import_module(f"codesign.bench.{module}").add_arguments(bp)
        bp.add_argument("--json", action="store_true", help="print one JSON object")
        bp.set_defaults(func=run, bench_module=module)


#: Size options of the bench targets and the limit each goes through (codesign.limits, as for run).
_SIZES = {"episodes": ("--episodes", "episodes"), "raw_episodes": ("--raw-episodes", "episodes"),
          "directions": ("--directions", "directions"), "sim_steps": ("--sim-steps", "sim_steps")}


def run(args: argparse.Namespace) -> int:

    for attr, (flag, limit) in _SIZES.items():
        if getattr(args, attr, None) is not None:
            check_count(flag, getattr(args, attr), limit)
    seed = getattr(args, "seed", None)
    if isinstance(seed, int) and check_seed(seed):
        raise UserError(f"--seed: {check_seed(seed)}, got {seed}")
    if getattr(args, "single_thread", False):
        # Must happen before numpy loads its BLAS; the bench modules import numpy lazily.
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    return importlib.import_module(f"codesign.bench.{args.bench_module}").run(args)
