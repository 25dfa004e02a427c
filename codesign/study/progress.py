"""One progress line on stderr: trials done, pruned, failed and running, rate and time left.

On a terminal the line is rewritten in place (``\\r``); otherwise (logs, CI) a full line is
printed every ``interval_s`` seconds, so logs stay readable.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

__all__ = ["Costs", "Counts", "Progress", "format_duration"]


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


@dataclass
class Costs:
    """What the work left costs, as measured by the driver: wall seconds per simulated body (a job's
    run on a worker) and per pruned trial (the surrogate, in the driver), and how many bodies run at once.

    With quotas the study ends when every slot is full, so the time left is the open slots times the
    cost per body (divided among the workers) plus the trials still to prune on the way; counting
    ``n_trials`` instead would count thousands of trials that are pruned in milliseconds."""

    capacity: int = 1
    body_seconds: float = 0.0
    bodies: int = 0
    prune_seconds: float = 0.0
    prunes: int = 0
    admitted: int = 0
    first_submit: float | None = None

    def body(self, seconds: float) -> None:
        if math.isfinite(seconds) and seconds >= 0:
            self.body_seconds += seconds
            self.bodies += 1

    def pruned(self, seconds: float) -> None:
        self.prune_seconds += seconds
        self.prunes += 1

    def submitted(self) -> None:
        self.admitted += 1
        if self.first_submit is None:
            self.first_submit = time.monotonic()

    #: Sampled trials still to ask before every quota is full (the driver sets it to its pruning's
    #: :meth:`~codesign.study.pruning.Pruning.trials_to_fill`).
    to_fill: Callable[[], tuple[float, bool]] | None = None

    def left(self, open_slots: int, trials_left: int, running: int) -> tuple[float, bool]:
        """(seconds left, whether it is only a lower bound: no body has finished yet, or a quota cell
        has not been hit yet)."""
        trials_left = max(trials_left, 0)
        need, unsure = self.to_fill() if self.to_fill is not None else (math.inf, True)
        if not math.isfinite(need):  # nothing asked yet: the prune ratio so far, else n_trials bounds it
            ratio = self.prunes / self.admitted if self.admitted else 0.0
            need = open_slots * (1.0 + ratio) if self.admitted else trials_left
        to_ask = min(need, trials_left)
        fill = min(open_slots, to_ask) * (to_ask / need if need else 1.0)
        to_prune = max(to_ask - fill, 0.0)
        per_prune = self.prune_seconds / self.prunes if self.prunes else 0.0
        if self.bodies:
            per_body, bound = self.body_seconds / self.bodies, unsure
        elif self.first_submit is not None:
            per_body, bound = time.monotonic() - self.first_submit, True  # the first body takes at least this long
        else:
            return math.inf, False
        # The running bodies are about half done; the new ones share the workers.
        bodies = fill + 0.5 * running
        return bodies * per_body / max(self.capacity, 1) + to_prune * per_prune, bound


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
        #: Filled by the driver; without measurements the estimate falls back to the trial rate.
        self.costs = Costs()

    def line(self, counts: Counts, open_slots: int | None = None) -> str:
        if self._start_counts is None:
            self._start_counts = Counts(**vars(counts))
        elapsed = max(time.monotonic() - self._start, 1e-9)
        done_now = counts.finished - self._start_counts.finished
        rate = done_now / elapsed * 60.0
        bound = False
        if open_slots is not None:
            trials_left = self.n_trials - counts.finished - counts.running
            left, bound = self.costs.left(open_slots, trials_left, counts.running)
            if not math.isfinite(left) and done_now:
                left = trials_left / (done_now / elapsed)
            slots = f", {open_slots} quota slots open"
        else:
            left = (self.n_trials - counts.finished) / (done_now / elapsed) if done_now else math.inf
            slots = ""
        return (f"{self.name}: {counts.finished}/{self.n_trials} finished (complete {counts.complete}, "
                f"pruned {counts.pruned}, failed {counts.failed}), {counts.running} running{slots} | "
                f"{rate:.1f} trials/min | elapsed {format_duration(elapsed)}, left {'>' if bound else '~'}{format_duration(left)}")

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
