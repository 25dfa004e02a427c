"""The ``codesign`` command line.

Sub-commands live in sibling modules, each with ``add_parser(subparsers)`` and
``run(args) -> int``; heavy libraries are imported inside ``run`` so that ``--help`` and
argument errors stay fast. A :class:`~codesign.errors.UserError` becomes one line on stderr and
exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Our arrays are small and parallelism comes from MuJoCo's threads and the executors; a
# multi-threaded BLAS would only spin on the same cores. Must be set before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from codesign import __version__
from codesign.errors import UserError

# name -> module under codesign.cli; order is the order in --help.
COMMANDS = {
    "isotropy": "isotropy_cmd",
    "model": "model_cmd",
    "train": "train_cmd",
    "render": "render_cmd",
    "run": "run_cmd",
    "dashboard": "dashboard_cmd",
    "status": "status_cmd",
    "audit": "audit_cmd",
    "bench": "bench_cmd",
    "analyze": "analyze_cmd",
    "power": "power_cmd",
    "figures": "figures_cmd",
    "plot": "plot_cmd",
    "report": "report_cmd",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="codesign", description="Co-design robot morphologies with their controllers.")
    parser.add_argument("--version", action="version", version=f"codesign {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in COMMANDS.items():
        importlib.import_module(f"codesign.cli.{module}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"codesign {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"codesign {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``codesign ... | head``): not an error of ours.
        sys.stdout = open(os.devnull, "w")
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
