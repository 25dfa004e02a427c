"""One progress line on stderr: trials done, pruned, failed and running, rate and time left.

On a terminal the line is rewritten in place (``\\r``); otherwise (logs, CI) a full line is
printed every ``interval_s`` seconds, so logs stay readable.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import TextIO

__all__ = ["Counts", "Progress", "format_duration"]


@dataclass
class Counts:
    """Trials by state; ``failed`` leaves out the interrupted ones (they are redone)."""

    complete: int = 0
    pruned: int = 0
    failed: int = 0
    interrupted: int = 0
    running: int = 0

    @property
    def finished(self) -> int:
        return self.complete + self.pruned + self.failed


def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    minutes, s = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes}m{s:02d}s"
    hours, m = divmod(minutes, 60)
    return f"{hours}h{m:02d}m"


class Progress:
    """Args:
      name: the study name at the start of the line.
      n_trials: the target number of finished trials.
      stream: where to write (default stderr); ``enabled=False`` writes nothing.
      interval_s: seconds between lines when ``stream`` is not a terminal.
    """

    def __init__(self, name: str, n_trials: int, stream: TextIO | None = None, enabled: bool = True,
                 interval_s: float = 30.0) -> None:
        if not (isinstance(interval_s, (int, float)) and interval_s >= 0):
            raise ValueError(f"interval_s must be a number >= 0, got {interval_s!r}")
        self.name = name
        self.n_trials = int(n_trials)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = 0.25 if self.tty else float(interval_s)
        self._start = time.monotonic()
        self._start_counts: Counts | None = None
        self._last = -math.inf
        self._width = 0

    def line(self, counts: Counts, open_slots: int | None = None) -> str:
        if self._start_counts is None:
            self._start_counts = Counts(**vars(counts))
        elapsed = max(time.monotonic() - self._start, 1e-9)
        done_now = counts.finished - self._start_counts.finished
        rate = done_now / elapsed * 60.0
        if open_slots is not None:
            completes_now = counts.complete - self._start_counts.complete
            left = open_slots / (completes_now / elapsed) if completes_now else math.inf
            limit = (self.n_trials - counts.finished) / (done_now / elapsed) if done_now else math.inf
            left = min(left, limit)
            slots = f", {open_slots} quota slots open"
        else:
            left = (self.n_trials - counts.finished) / (done_now / elapsed) if done_now else math.inf
            slots = ""
        return (f"{self.name}: {counts.finished}/{self.n_trials} finished (complete {counts.complete}, "
                f"pruned {counts.pruned}, failed {counts.failed}), {counts.running} running{slots} | "
                f"{rate:.1f} trials/min | elapsed {format_duration(elapsed)}, left ~{format_duration(left)}")

    def update(self, counts: Counts, open_slots: int | None = None, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self._start_counts is None:
            self._start_counts = Counts(**vars(counts))
        if not force and now - self._last < self.interval_s:
            return
        self._last = now
        text = self.line(counts, open_slots)
        if self.tty:
            pad = max(self._width - len(text), 0)
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self, counts: Counts, open_slots: int | None = None) -> None:
        if not self.enabled:
            return
        self.update(counts, open_slots, force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
