"""One progress line on stderr: trials done, pruned, failed and running, rate and time left.

On a terminal the line is rewritten in place (``\\r``); otherwise (logs, CI) a full line is
printed every ``interval_s`` seconds, so logs stay readable.
"""

from __future__ import annotations

import heapq
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

__all__ = ["Costs", "Counts", "Progress", "format_duration", "time_left_text", "PROGRESS_FILE"]

#: The running driver's latest estimate in its results folder (:meth:`Progress.estimate` as JSON,
#: with ``updated`` and ``pid``), read by ``codesign status``; removed when the run ends.
PROGRESS_FILE = "progress.json"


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
    """What the work left costs: wall seconds per simulated body (a job's run on a worker, measured
    by the driver, or before any has finished the cost ledger's estimate, :mod:`codesign.study.ledger`)
    and per pruned trial (the surrogate, in the driver), and how many bodies run at once.

    With quotas the study ends when every slot is full, so the bodies left are the open slots plus the
    trials still to prune on the way; counting ``n_trials`` instead would count thousands of trials
    that are pruned in milliseconds. Without quotas the trials left are split into bodies and prunes
    at the prune ratio seen so far. The bodies are then laid on the workers one after another (the
    running ones first, with what is left of them), and the time left is when the last one ends."""

    capacity: int = 1
    body_seconds: float = 0.0
    bodies: int = 0
    prune_seconds: float = 0.0
    prunes: int = 0
    admitted: int = 0
    first_submit: float | None = None
    #: Expected seconds of one body per leg count from the cost ledger, and how many rows it came from;
    #: ``leg_counts`` the search space's (a leg count the ledger lacks leaves it unused).
    ledger: dict[int, float] = field(default_factory=dict)
    ledger_rows: int = 0
    leg_counts: tuple[int, ...] = ()
    #: How many times slower than the ledger's core-seconds a body runs on this machine now (the driver
    #: sets it to the load, :func:`codesign.study.ledger.contention`); None: as fast.
    slowdown: Callable[[], float] | None = None
    #: Sampled trials still to ask before every quota is full (the driver sets it to its pruning's
    #: :meth:`~codesign.study.pruning.Pruning.trials_to_fill`).
    to_fill: Callable[[], tuple[float, bool]] | None = None
    _started: dict[int, tuple[float, int | None]] = field(default_factory=dict)

    def body(self, seconds: float, number: int | None = None) -> None:
        self._started.pop(number, None)
        if math.isfinite(seconds) and seconds >= 0:
            self.body_seconds += seconds
            self.bodies += 1

    def ended(self, number: int) -> None:
        """A body that ended without a cost to count (its trial failed)."""
        self._started.pop(number, None)

    def pruned(self, seconds: float) -> None:
        self.prune_seconds += seconds
        self.prunes += 1

    def submitted(self, number: int | None = None, n_legs: int | None = None) -> None:
        self.admitted += 1
        now = time.monotonic()
        if self.first_submit is None:
            self.first_submit = now
        if number is not None:
            self._started[number] = (now, n_legs)

    def _ledger_body(self, n_legs: int | None = None) -> float | None:
        """The ledger's seconds of a body (of ``n_legs``, else the mean over the space's leg counts)."""
        slow = self.slowdown() if self.slowdown is not None else 1.0
        if n_legs is not None and n_legs in self.ledger:
            return self.ledger[n_legs] * slow
        counts = self.leg_counts or tuple(self.ledger)
        if not counts or any(n not in self.ledger for n in counts):
            return None
        return slow * sum(self.ledger[n] for n in counts) / len(counts)

    @property
    def source(self) -> str | None:
        """Where the cost per body comes from: ``measured`` (bodies of this study), ``ledger`` (earlier
        rows only) or None (unknown)."""
        if self.bodies:
            return "measured"
        return "ledger" if self._ledger_body() is not None else None

    def per_body(self) -> float | None:
        """Seconds of one body: the measured mean, the ledger's estimate counted as one more body while
        few have finished; None when neither is known."""
        prior = self._ledger_body()
        if self.bodies:
            if prior is None:
                return self.body_seconds / self.bodies
            return (self.body_seconds + prior) / (self.bodies + 1)
        return prior

    def left(self, open_slots: int | None, trials_left: int, running: int) -> tuple[float, bool]:
        """(seconds left, whether it is only a lower bound: a quota cell has not been hit yet);
        ``inf`` when it is unknown (no body has finished and the ledger has no estimate)."""
        trials_left = max(trials_left, 0)
        if open_slots is None:
            seen = self.prunes + self.admitted
            ratio = self.prunes / seen if seen else 0.0
            fill, to_prune, unsure = trials_left * (1.0 - ratio), trials_left * ratio, False
        else:
            need, unsure = self.to_fill() if self.to_fill is not None else (math.inf, True)
            if not math.isfinite(need):  # nothing asked yet: the prune ratio so far, else n_trials bounds it
                ratio = self.prunes / self.admitted if self.admitted else 0.0
                need = open_slots * (1.0 + ratio) if self.admitted else trials_left
            need = max(need, open_slots)  # every open slot takes one trial at least
            to_ask = min(need, trials_left)
            fill = min(open_slots, to_ask) * (to_ask / need if need else 1.0)
            to_prune = max(to_ask - fill, 0.0)
        per_body = self.per_body()
        if per_body is None:
            return math.inf, False
        if not self.bodies:
            # Only the ledger to go by: a body running longer than it said shows this machine slower
            # than the ledger's, by at least that much; the figure is then a lower bound.
            over = self._overrun()
            per_body, unsure = per_body * over, unsure or over > 1.0
        per_prune = self.prune_seconds / self.prunes if self.prunes else 0.0
        return self._makespan(per_body, running, fill) + to_prune * per_prune, unsure

    def _overrun(self) -> float:
        """The longest a running body has run, as a multiple of its ledger figure (at least 1)."""
        now, over = time.monotonic(), 1.0
        for start, n_legs in self._started.values():
            expected = self._ledger_body(n_legs)
            if expected:
                over = max(over, (now - start) / expected)
        return over

    def _makespan(self, per_body: float, running: int, new: float) -> float:
        """When the last body ends: the running ones finish what is left of them (a body is expected to
        take ``per_body``, or its leg count's ledger figure scaled like the measured mean; one past it
        is given a tenth more), then each new body goes to the first free worker."""
        now = time.monotonic()
        prior = self._ledger_body()
        slots = []
        for start, n_legs in list(self._started.values())[:running]:
            expected = per_body
            own = self._ledger_body(n_legs)
            if own is not None and prior:
                expected = per_body * own / prior  # a 32-leg body costs more than a 12-leg one
            slots.append(max(expected - (now - start), 0.1 * expected))
        slots += [0.5 * per_body] * max(running - len(slots), 0)  # untracked: about half done
        capacity = max(self.capacity, 1)
        slots += [0.0] * max(capacity - len(slots), 0)
        n_new = int(round(new))
        if n_new > 100_000:  # a long queue: the work shared among the workers
            return (sum(slots) + n_new * per_body) / len(slots)
        heapq.heapify(slots)
        for _ in range(n_new):
            heapq.heappush(slots, heapq.heappop(slots) + per_body)
        return max(slots) if slots else 0.0

def time_left_text(seconds: float | None, bound: bool, source: str, ledger_rows: int | None,
                   marks: tuple[str, str] = ("~", ">")) -> str:
    """The time left as the progress line and ``codesign status`` say it: ``marks`` (about, at least)
    before the duration, where the figure came from, or why there is none."""
    if seconds is None:
        return "unknown (no body finished yet, no earlier rows to go by)"
    text = f"{marks[1] if bound else marks[0]}{format_duration(seconds)}"
    if source == "ledger":
        text += f" (from {ledger_rows} earlier rows)"
    return text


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

    def estimate(self, counts: Counts, open_slots: int | None = None) -> dict[str, Any]:
        """The time left as the line shows it: ``left_s`` (None: unknown), ``bound`` (only a lower
        bound), ``source`` (``measured``, ``ledger`` or None) and what it was computed from."""
        elapsed = max(time.monotonic() - self._start, 1e-9)
        trials_left = self.n_trials - counts.finished - counts.running
        left, bound = self.costs.left(open_slots, trials_left, counts.running)
        return {"left_s": left if math.isfinite(left) else None, "bound": bool(bound), "source": self.costs.source,
                "ledger_rows": self.costs.ledger_rows, "elapsed_s": elapsed, "finished": counts.finished,
                "running": counts.running, "n_trials": self.n_trials, "open_quota_slots": open_slots}

    def line(self, counts: Counts, open_slots: int | None = None) -> str:
        if self._start_counts is None:
            self._start_counts = Counts(**vars(counts))
        est = self.estimate(counts, open_slots)
        elapsed = est["elapsed_s"]
        done_now = counts.finished - self._start_counts.finished
        rate = done_now / elapsed * 60.0
        slots = f", {open_slots} quota slots open" if open_slots is not None else ""
        left = time_left_text(est["left_s"], est["bound"], est["source"], est.get("ledger_rows"))
        return (f"{self.name}: {counts.finished}/{self.n_trials} finished (complete {counts.complete}, "
                f"pruned {counts.pruned}, failed {counts.failed}), {counts.running} running{slots} | "
                f"{rate:.1f} trials/min | elapsed {format_duration(elapsed)}, left {left}")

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
