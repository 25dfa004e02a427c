"""The ``codesign`` command line.

Sub-commands live in sibling modules, each with ``add_parser(subparsers)`` and
``run(args) -> int``; heavy libraries are imported inside ``run`` so that ``--help`` and
argument errors stay fast. A :class:`~codesign.errors.UserError` becomes one line on stderr and
exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import logging
import os
import re
import sys
import traceback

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
    "robot-eval": "robot_eval_cmd",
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

#: OSErrors of the machine the user chose, not bugs of ours: one line, not a traceback.
_USER_ERRNOS = {
    errno.EROFS: "the file system is read-only; write somewhere else (-o)",
    errno.ENOSPC: "the disk is full; free some space and run the same command again (what was written before is intact)",
    errno.EDQUOT: "the disk quota is used up; free some space and run the same command again",
    errno.EACCES: "permission denied; write somewhere you may (-o), or change the folder's permissions",
    errno.EPERM: "operation not permitted here; write somewhere else (-o)",
    errno.ENAMETOOLONG: "a name is longer than the file system takes (255 bytes a name, 4096 a path)",
}


def _os_errno(exc: OSError) -> int | None:
    """The errno of ``exc``, also when a library (pyarrow) put it only in the message."""
    if exc.errno is not None:
        return exc.errno
    found = re.search(r"errno[ =:]?\s*(\d+)", str(exc), re.IGNORECASE)
    return int(found.group(1)) if found else None


def _os_error_line(exc: OSError) -> str | None:
    code = _os_errno(exc)
    if code not in _USER_ERRNOS:
        return None
    where = exc.filename if exc.filename is not None else None
    what = exc.strerror or os.strerror(code)
    return f"{where}: {what}: {_USER_ERRNOS[code]}" if where else f"{what}: {_USER_ERRNOS[code]}"


@contextlib.contextmanager
def _stderr_log(level: str):
    """codesign's log records at ``level`` and up on stderr, undone on return, so ``main`` can be
    called in-process (tests, notebooks) without changing anyone's logging for good."""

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
        if args.log_level == "debug" and exc.__cause__ is not None:
            traceback.print_exception(exc.__cause__, file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (``codesign ... | head``): not an error of ours.
        sys.stdout = open(os.devnull, "w")
        return 0
    except OSError as exc:
        line = _os_error_line(exc)
        if line is None:
            raise
        print(f"codesign {args.command}: error: {line}", file=sys.stderr)
        if args.log_level == "debug":
            traceback.print_exception(exc, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"codesign {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
