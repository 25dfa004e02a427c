"""``codesign run SPEC``: run a study, or continue it where it stopped.

SIGINT (Ctrl-C) and SIGTERM stop the driver the same way: the tables are written, the executor
is shut down, and one line on stderr gives the command that continues the study (exit status
130 or 143).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import signal
import sys
import threading
from pathlib import Path
import yaml


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run or continue a study (studies/*.yaml)",
                       description="Run the study described by SPEC (see docs/study-spec.md), or continue it: "
                                   "completed and pruned trials are kept, interrupted ones are redone.")
    p.add_argument("spec", metavar="SPEC", help="study spec YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a spec key, e.g. --set training.sim_steps=200000 (VALUE is read as YAML); repeatable")
    p.add_argument("--output", "-o", metavar="DIR", help="results folder (the same as --set output=DIR)")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster address (overrides executor.address)")
    p.add_argument("--fake", action="store_true",
                   help="dry run with the FAKE evaluator (no simulation, made-up results) into results/<name>-fake "
                        "unless the spec sets output")
    p.add_argument("--check", action="store_true", help="validate and print the resolved spec; run and write nothing")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from codesign.study.evaluators import make_evaluator
    from codesign.study.progress import format_duration
    from codesign.study.spec import load_spec

    overrides = list(args.overrides)
    if args.output is not None:
        overrides.append(f"output={json.dumps(args.output)}")  # a JSON string is YAML, so DIR stays a string
    if args.address is not None:
        # Through the spec, so that the address is checked (reached within the timeout) like the spec's own.
        overrides.append(f"executor.address={json.dumps(args.address)}")
    spec = load_spec(args.spec, overrides)
    # Each Ray trial gets its CPU share for MuJoCo's threads; a serial run uses every core.
    share = max(1, int(spec.executor.cpus_per_trial)) if spec.executor.type == "ray" else None
    evaluator = make_evaluator("fake") if args.fake else make_evaluator("sim", nthread=share)
    if args.fake and spec.output is None:
        spec = dataclasses.replace(spec, output_dir=Path("results") / f"{spec.name}-fake")
    if args.check:
        from codesign.study.storage import masked_url

        resolved = spec.to_dict()
        if resolved.get("storage") is not None:
            resolved["storage"] = masked_url(resolved["storage"])  # a terminal or a CI log is no place for a password
        print(yaml.safe_dump(resolved, sort_keys=False), end="")
        print(f"# output folder: {spec.output_dir}")
        return 0
    if spec.needs_simulation:
        evaluator.check_available()
    import optuna

    from codesign.plugins import load_plugins
    from codesign.study.driver import run_study
    from codesign.study.executors import make_executor

    # Optuna's own INFO line per trial repeats the progress line; quiet for this command only.
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)

    # The executor is made here, not in the driver, so that the signal handlers go in after
    # ray.init: Ray's C++ failure handler would otherwise catch SIGTERM and print a stack dump.
    executor = make_executor(spec.executor, evaluator, worker_setup=load_plugins) if spec.needs_simulation else None
    stopper = _stop_on_signal()
    try:
        with stopper:
            summary = run_study(spec, evaluator, executor=executor, progress=not args.quiet)
    except KeyboardInterrupt:
        return _stopped(stopper.signum, args, spec.output_dir)
    finally:
        optuna.logging.set_verbosity(verbosity)
        if executor is not None:
            executor.close()
    c = summary.counts
    fake = " [FAKE evaluator: made-up numbers, no simulation]" if evaluator.fake else ""
    print(f"{spec.name}: {c.complete} complete, {c.pruned} pruned, {c.failed} failed ({summary.stopped}); "
          f"{summary.told} trials told in {format_duration(summary.wall_seconds)}; results in {summary.output_dir}{fake}")
    if spec.audit is not None and not evaluator.fake and c.complete:
        stopper = _stop_on_signal()
        try:
            with stopper:
                _audit(spec)
        except KeyboardInterrupt:
            return _stopped(stopper.signum, args, spec.output_dir)
    return 0


def _stopped(signum: int | None, args: argparse.Namespace, output_dir: Path) -> int:
    name, status = ("SIGTERM", 143) if signum == signal.SIGTERM else ("SIGINT", 130)
    print(f"codesign run: stopped by {name}; continue with: {continue_command(args, output_dir)}",
          file=sys.stderr, flush=True)
    return status


def _audit(spec) -> None:
    """The spec's ``audit:`` section, run once the study's trials are done (it resumes like the study)."""
    from codesign.analysis.audit_figures import write_audit_figures
    from codesign.posthoc.audit import AuditConfig, write_audit

    cfg = AuditConfig.from_spec(spec.audit)
    df, _ = write_audit(spec.output_dir, cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
    write_audit_figures(df, spec.output_dir, planner=(AuditConfig().mpc_samples, AuditConfig().mpc_horizon_s))
    print(f"{spec.name}: audit of {df.trial.nunique()} bodies written to {spec.output_dir / 'audit.parquet'}")


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread. A KeyboardInterrupt, so that no ``except Exception`` swallows it
    and so that Ray, when the signal lands inside ``ray.wait``, turns it into an interrupt (any other
    exception there comes out as a SystemError and a traceback); Ray re-raises it as a plain
    KeyboardInterrupt, so which signal it was is kept by :class:`_stop_on_signal` (``signum``)."""


_RAISED = -1


def _in_storage(frame) -> bool:
    while frame is not None:
        if str(frame.f_globals.get("__name__", "")).startswith("optuna.storages"):
            return True
        frame = frame.f_back
    return False


class _stop_on_signal:
    """SIGINT and SIGTERM stop the study as Ctrl-C does: an exception unwinds the driver (tables written,
    executor closed). It is raised once the main thread is outside Optuna's storage code, whose journal
    lock turns an exception raised inside it into another one (an OSError that would fail the trial
    being prepared and let the study run on)."""

    _RETRY_S = 0.02

    def __enter__(self) -> _stop_on_signal:
        self._pending: int | None = None
        self.signum: int | None = None  # the first signal received (None: Ctrl-C from the terminal's own handler)
        self._active = threading.current_thread() is threading.main_thread()  # only it may set handlers
        if self._active:
            self._previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
            self._previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._retry)
        return self

    def _on_signal(self, signum, frame) -> None:
        if self._pending is None:
            self._pending = self.signum = signum
            self._raise_when_safe(frame)

    def _retry(self, signum, frame) -> None:
        if self._pending not in (None, _RAISED):
            self._raise_when_safe(frame)

    def _raise_when_safe(self, frame) -> None:
        if _in_storage(frame):
            signal.setitimer(signal.ITIMER_REAL, self._RETRY_S)
            return
        signum, self._pending = self._pending, _RAISED  # later signals wait for the unwinding to finish
        raise _Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    def __exit__(self, *exc) -> None:
        if self._active:
            signal.setitimer(signal.ITIMER_REAL, 0)
            for s, handler in self._previous.items():
                signal.signal(s, handler)


def continue_command(args: argparse.Namespace, output_dir: Path) -> str:
    """The ``codesign run`` command line that continues this study: same spec, overrides and evaluator."""
    argv = ["codesign", "run", args.spec]
    for item in args.overrides:
        if item.partition("=")[0].strip() != "output":
            argv += ["--set", item]
    if args.address is not None:
        argv += ["--address", args.address]
    if args.fake:
        argv.append("--fake")
    if args.quiet:
        argv.append("--quiet")
    argv += ["-o", str(output_dir)]
    return shlex.join(argv)
