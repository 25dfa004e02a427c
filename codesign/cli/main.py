"""The ``codesign`` command line.

Sub-commands live in sibling modules, each with ``add_parser(subparsers)`` and
``run(args) -> int``; heavy libraries are imported inside ``run`` so that ``--help`` and
argument errors stay fast. A :class:`~codesign.errors.UserError` becomes one line on stderr and
exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

# Our arrays are small and parallelism comes from MuJoCo's threads and the executors; a
# multi-threaded BLAS would only spin on the same cores. Must be set before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from codesign import __version__  # noqa: E402 (after the BLAS thread settings above)
from codesign.errors import UserError  # noqa: E402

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
    "rescore": "rescore_cmd",
    "episodes": "episodes_cmd",
    "calibrate": "calibrate_cmd",
    "conclusions": "conclusions_cmd",
    "plugins": "plugins_cmd",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="codesign", description="Co-design robot morphologies with their controllers.")
    parser.add_argument("--version", action="version", version=f"codesign {__version__}")
    parser.add_argument("--log-level", default="warning", choices=LOG_LEVELS,
                        help="what codesign's log shows on stderr (default warning; a study also keeps an INFO "
                             "log, codesign.log, in its results folder)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS.values():
        importlib.import_module(f"codesign.cli.{module}").add_parser(sub)
    return parser


LOG_LEVELS = ("debug", "info", "warning", "error")


@contextlib.contextmanager
def _stderr_log(level: str):
    """codesign's log records at ``level`` and up on stderr, undone on return, so ``main`` can be
    called in-process (tests, notebooks) without changing anyone's logging for good."""
    import logging

    handler = logging.StreamHandler(sys.stderr)
    handler.setLevel(getattr(logging, level.upper()))
    handler.setFormatter(logging.Formatter("codesign: %(levelname)s: %(message)s"))
    ours = logging.getLogger("codesign")
    old = ours.level
    ours.addHandler(handler)
    if old == logging.NOTSET or old > handler.level:
        ours.setLevel(handler.level)
    try:
        yield
    finally:
        ours.removeHandler(handler)
        ours.setLevel(old)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with _stderr_log(args.log_level):
            # Plug-ins register their controllers, tasks and families before any command reads a spec.
            from codesign.plugins import load_plugins

            load_plugins()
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
