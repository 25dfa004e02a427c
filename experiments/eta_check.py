"""The progress line's time left against the truth (issue 25), on the main study's search space and
quotas with the FAKE evaluator standing in for simulation: each body costs ``DELAY_S`` seconds of a
worker, so the truth is known when the run ends.

    python experiments/eta_check.py [PER_BIN] [DELAY_S] [OUT_DIR]

runs ``studies/redundancy.yaml`` with ``surrogate.prune.quotas.per_bin=PER_BIN`` (default 4: 96 slots
over 3 leg counts x 8 bins), a serial executor, into a temporary folder, records every progress
line with its time, and writes ``OUT_DIR/eta.txt`` (default ``experiments/output/eta_check``): the
git commit, the command and, for lines spread over the run, the estimate, the truth and their ratio.
"""

from __future__ import annotations

import io
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from codesign.study import driver
from codesign.study.driver import run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.progress import Progress
from codesign.study.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]


def _seconds(line: str) -> float | None:
    m = re.search(r"left [~>](\S+)", line)
    if m is None or m.group(1) == "?":
        return None
    h = re.fullmatch(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", m.group(1))
    if h is None:
        return None
    hours, minutes, secs = (int(x) if x else 0 for x in h.groups())
    return hours * 3600.0 + minutes * 60.0 + secs


class _Lines(io.StringIO):
    def __init__(self) -> None:
        super().__init__()
        self.lines: list[tuple[float, str]] = []

    def write(self, text: str) -> int:
        self.lines += [(time.monotonic(), line) for line in text.splitlines() if "left" in line]
        return len(text)

    def isatty(self) -> bool:
        return False


def main(argv: list[str]) -> int:
    per_bin = int(argv[0]) if argv else 4
    delay = float(argv[1]) if len(argv) > 1 else 1.0
    out_dir = Path(argv[2]) if len(argv) > 2 else ROOT / "experiments" / "output" / "eta_check"
    stream = _Lines()
    with tempfile.TemporaryDirectory() as tmp:
        spec = load_spec(ROOT / "studies" / "redundancy.yaml", [
            f"surrogate.prune.quotas.per_bin={per_bin}", f"output={tmp}/out", "executor={type: serial}"])
        make = driver.Progress
        driver.Progress = lambda *a, **k: Progress(*a, **{**k, "interval_s": 1.0})  # a line a second
        try:
            start = time.monotonic()
            summary = run_study(spec, FakeEvaluator(delay_s=delay), stream=stream)
            end = time.monotonic()
        finally:
            driver.Progress = make
    total = end - start
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    rows = [f"commit {commit}", f"command: python experiments/eta_check.py {' '.join(argv)}".rstrip(),
            f"run: {summary.counts.complete} complete, {summary.counts.pruned} pruned ({summary.stopped}) in {total:.0f} s; "
            f"one body = {delay:g} s of the serial worker",
            "elapsed_s  estimate_s  truth_s  ratio  line"]
    lines = stream.lines
    for t, line in lines[:: max(1, len(lines) // 20)]:
        est, truth = _seconds(line), end - t
        ratio = est / truth if est is not None and truth > 0 else float("nan")
        rows.append(f"{t - start:9.0f}  {est if est is not None else float('nan'):10.0f}  {truth:7.0f}  {ratio:5.2f}  "
                    f"{line.split('|')[-1].strip()}")
    within = [(_seconds(line) or 0) / (end - t) for t, line in lines if 0.25 * total <= t - start <= 0.9 * total]
    if within:
        rows.append(f"between 25% and 90% of the run: ratio estimate/truth in [{min(within):.2f}, {max(within):.2f}] "
                    f"over {len(within)} lines")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "eta.txt").write_text("\n".join(rows) + "\n")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
