"""How honest the progress line's time left is: run a study, read every progress line it draws, and
compare the time left it showed at 10%, 25%, 50% and 75% of the run's wall time with the time the run
really had left.

    python experiments/time_left_accuracy.py OUT_DIR -- run studies/quick.yaml [--set KEY=VALUE ...]

The command after ``--`` is run as ``codesign ...`` (give its ``-o``: where the results folder is
decides which earlier rows the cost ledger reads, :mod:`codesign.study.ledger`), on a pseudo terminal, so that the progress line is redrawn four times a second (on a pipe it is one line every
30 s). The wall time runs from the start of the process to its exit. Writes ``OUT_DIR/lines.json``
(every line with its time) and ``OUT_DIR/accuracy.md`` (the table, with the git commit and the
command) and prints the table. The ratio is shown / true; "unknown" is no estimate.
"""

from __future__ import annotations

import json
import os
import pty
import re
import select
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FRACTIONS = (0.10, 0.25, 0.50, 0.75)
_LEFT = re.compile(r"elapsed (\S+), left (unknown|[~>]\S+)(?: \(from (\d+) earlier rows\))?")


def seconds(text: str) -> float:
    """``1h02m``, ``3m05s`` or ``42s`` in seconds."""
    total = 0.0
    for value, unit in re.findall(r"(\d+)([hms])", text):
        total += int(value) * {"h": 3600, "m": 60, "s": 1}[unit]
    return total


def run(argv: list[str]) -> tuple[list[dict], float, int]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "codesign.cli.main", *argv]
    master, slave = pty.openpty()
    start = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=slave, close_fds=True)
    os.close(slave)
    lines, buf = [], b""
    while True:
        ready, _, _ = select.select([master], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # the child closed the terminal
                chunk = b""
            if not chunk:
                break
            buf += chunk
            now = time.monotonic() - start
            *done, buf = re.split(rb"[\r\n]", buf)
            for raw in done:
                text = raw.decode("utf-8", "replace").strip()
                match = _LEFT.search(text)
                if match:
                    shown = None if match.group(2) == "unknown" else seconds(match.group(2)[1:])
                    lines.append({"t": round(now, 2), "left": shown, "kind": match.group(2)[:1],
                                  "ledger_rows": match.group(3), "line": text})
        elif proc.poll() is not None:
            break
    rc = proc.wait()
    wall = time.monotonic() - start
    os.close(master)
    return lines, wall, rc


def table(lines: list[dict], wall: float) -> list[dict]:
    rows = []
    for f in FRACTIONS:
        at = f * wall
        shown = [line for line in lines if line["t"] <= at]
        last = shown[-1] if shown else None
        true = wall - at
        est = None if last is None else last["left"]
        rows.append({"fraction": f, "at_s": round(at, 1), "true_left_s": round(true, 1),
                     "shown": "no line yet" if last is None else ("unknown" if est is None else
                                                                 f"{last['kind']}{est:.0f} s"
                                                                 + (" (ledger)" if last["ledger_rows"] else "")),
                     "ratio": None if est is None else round(est / true, 2)})
    return rows


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") != 1:
        print(__doc__, file=sys.stderr)
        return 2
    out = Path(argv[0])
    out.mkdir(exist_ok=True)  # the experiment's own output folder, named by its user (its parent must exist)
    command = argv[2:]
    # The code that runs is the code at the start (a commit made during the run is not it).
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    commit += " (with uncommitted changes)" if dirty else ""
    load = os.getloadavg()[0]
    lines, wall, rc = run(command)
    rows = table(lines, wall)
    md = [f"commit {commit}; command: codesign {' '.join(command)}; exit {rc}; "
          f"wall {wall:.1f} s; {len(lines)} progress lines; load average at the start {load:.1f}, at the end "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs", "",
          "| at (% of wall) | at (s) | true time left (s) | shown | shown / true |", "|---|---|---|---|---|"]
    md += [f"| {r['fraction']:.0%} | {r['at_s']} | {r['true_left_s']} | {r['shown']} | "
           f"{'-' if r['ratio'] is None else r['ratio']} |" for r in rows]
    if lines:
        first = lines[0]
        true = wall - first["t"]
        shown = "unknown" if first["left"] is None else f"{first['kind']}{first['left']:.0f} s"
        ratio = "-" if first["left"] is None else f"{first['left'] / true:.2f}"
        md.append(f"| first line | {first['t']:.1f} | {true:.1f} | {shown}"
                  f"{' (ledger)' if first['ledger_rows'] and first['left'] is not None else ''} | {ratio} |")
    (out / "lines.json").write_text(json.dumps({"wall_s": wall, "rc": rc, "lines": lines}, indent=1) + "\n")
    (out / "accuracy.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
