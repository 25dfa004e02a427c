"""Which commit and command produced an experiment's output.

Every script here calls :func:`announce` first, so a log made with ``python experiments/x.py ... |
tee LOG`` starts with the commit and the command; a script that writes a file also calls
:func:`stamp` on it, which writes ``<file>.provenance`` beside it. A dirty tree is flagged: its
output cannot be reproduced from the commit alone.
"""
from __future__ import annotations

import datetime as dt
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def commit() -> str:
    """``<sha>``, ``<sha>+dirty`` when tracked files differ from it, or ``unknown`` outside git.

    ``experiments/output/`` does not count: a log redirected onto its committed copy is changed
    before the script starts, and it is output, not input."""
    sha = _git("rev-parse", "HEAD")
    if sha is None:
        return "unknown"
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)experiments/output")
    return f"{sha}+dirty" if dirty else sha


def command(argv: list[str] | None = None) -> str:
    """The command line as it can be pasted back into a shell, from the repository root."""
    argv = list(sys.argv if argv is None else argv)
    if argv:
        script = Path(argv[0]).resolve()
        if script.is_relative_to(ROOT):
            argv[0] = str(script.relative_to(ROOT))
    return shlex.join(["python", *argv])


def header(argv: list[str] | None = None) -> str:
    """One line: commit, command and UTC time."""
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return f"# commit {commit()}  command: {command(argv)}  at {now}"


def announce(argv: list[str] | None = None) -> str:
    """Print :func:`header` (the first line of the script's log) and return it."""
    line = header(argv)
    print(line, flush=True)
    return line


def stamp(path: str | Path, argv: list[str] | None = None) -> Path:
    """Write ``<path>.provenance`` (the header line) beside an output file; returns its path."""
    out = Path(f"{path}.provenance")
    out.write_text(header(argv) + "\n")
    return out
