"""Surrogate pruning: decide from geometry and isotropy alone whether a trial is worth simulating.

Rules, cheapest first: infeasible geometry (legs closer than the minimum angle), a duplicate of
an earlier morphology (by :meth:`Morphology.key`), isotropy floors (``eta_min``,
``eta_exact_min``) and quotas per isotropy bin and leg count. A quota counts the trials that are
COMPLETE or running in that bin; a FAIL frees its slot, so the study refills it.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from codesign.study.spec import PruneSpec, QuotaSpec

__all__ = ["Pruning", "quota_bin", "reason_kind", "REASON_KINDS"]

#: The rule behind a prune reason, by the reason's first words (see :func:`reason_kind`).
REASON_KINDS = {
    "infeasible geometry": "infeasible geometry", "duplicate of": "duplicate", "eta_exact ": "eta_exact_min",
    "eta ": "eta_min", "quota full": "quota full", "outside quota range": "outside quota range",
}


def reason_kind(reason: str) -> str:
    """Which rule pruned a trial, from its ``prune_reason`` (``"other"`` for reasons not made here)."""
    return next((kind for head, kind in REASON_KINDS.items() if reason.startswith(head)), "other")


def quota_bin(value: float, quotas: QuotaSpec) -> int | None:
    """Index of ``value``'s equal-width bin over ``quotas.range`` (half-open, the last closed), or None outside."""
    low, high = quotas.range
    if not math.isfinite(value) or value < low or value > high:
        return None
    return min(int((value - low) / (high - low) * quotas.bins), quotas.bins - 1)


def _bin_label(index: int, quotas: QuotaSpec) -> str:
    low, high = quotas.range
    width = (high - low) / quotas.bins
    a, b = low + index * width, low + (index + 1) * width
    return f"[{a:.3g}, {b:.3g}{']' if index == quotas.bins - 1 else ')'}"


@dataclass
class _Slot:
    group: int | None
    bin: int


class Pruning:
    """The pruning rules of a study and the state they need (seen morphologies, quota counts).

    Args:
      rules: the spec's ``surrogate.prune`` section.
      min_leg_angle_deg: the geometry limit (the rule's value or the search space's constraint).
      groups: the leg counts the search space can produce (to know when every quota is full).
    """

    def __init__(self, rules: PruneSpec, min_leg_angle_deg: float, groups: Sequence[int]) -> None:
        if not isinstance(rules, PruneSpec):
            raise TypeError(f"rules must be a PruneSpec, got {type(rules).__name__}")
        if not (math.isfinite(min_leg_angle_deg) and 0 <= min_leg_angle_deg < 180):
            raise ValueError(f"min_leg_angle_deg must be in [0, 180), got {min_leg_angle_deg!r}")
        if not groups:
            raise ValueError(f"groups must name at least one leg count, got {groups!r}")
        self.rules = rules
        self.min_leg_angle_deg = float(min_leg_angle_deg)
        self.groups = tuple(sorted(set(int(g) for g in groups)))
        self._seen: dict[str, int] = {}
        self._counts: dict[tuple[int | None, int], int] = defaultdict(int)
        self._slots: dict[int, _Slot] = {}
        # How often a sampled trial lands in each quota cell, for the time-left estimate.
        self._asked = 0
        self._hits: dict[tuple[int | None, int], int] = defaultdict(int)

    # -- decisions -------------------------------------------------------------------------
    def reason(self, key: str, n_legs: int, min_leg_angle_deg: float, surrogate: Mapping[str, float]) -> str | None:
        """Why a trial is pruned, or None to run it.

        Args:
          key: the morphology's fingerprint (:func:`codesign.study.driver.morphology_key`).
          n_legs: its leg count; min_leg_angle_deg: its smallest angle between legs.
          surrogate: its surrogate metrics (those the rules use must be present).
        """
        angle = min_leg_angle_deg
        self._asked += 1
        if angle < self.min_leg_angle_deg:
            return f"infeasible geometry: min leg angle {angle:.2f} deg < {self.min_leg_angle_deg:.2f} deg (feet touch)"
        if self.rules.duplicates and key in self._seen:
            return f"duplicate of trial {self._seen[key]}"
        for rule, metric in (("eta_min", "eta"), ("eta_exact_min", "eta_exact")):
            floor = getattr(self.rules, rule)
            if floor is not None and not surrogate[metric] >= floor:
                return f"{metric} {surrogate[metric]:.4f} < {rule} {floor:g}"
        quotas = self.rules.quotas
        if quotas is not None:
            value = surrogate[quotas.metric]
            index = quota_bin(value, quotas)
            low, high = quotas.range
            if index is None:
                return f"outside quota range: {quotas.metric} {value:.4f} not in [{low:g}, {high:g}]"
            group = self._group(n_legs)
            self._hits[(group, index)] += 1
            if self._counts[(group, index)] >= quotas.per_bin:
                who = f"n_legs {n_legs}, " if group is not None else ""
                return f"quota full: {who}{quotas.metric} bin {_bin_label(index, quotas)} has {quotas.per_bin}"
        return None

    def _group(self, n_legs: int) -> int | None:
        return n_legs if self.rules.quotas is not None and self.rules.quotas.by == "n_legs" else None

    # -- state updates ---------------------------------------------------------------------
    def seen(self, number: int, key: str) -> None:
        """Remember a morphology (first trial number wins) so later copies are duplicates."""
        self._seen.setdefault(key, number)

    def admit(self, number: int, key: str, n_legs: int, surrogate: Mapping[str, float]) -> None:
        """A trial goes to simulation (or is COMPLETE): it takes its quota slot."""
        self.seen(number, key)
        quotas = self.rules.quotas
        if quotas is None or number in self._slots:
            return
        index = quota_bin(surrogate[quotas.metric], quotas)
        if index is None:
            return
        slot = _Slot(self._group(n_legs), index)
        self._slots[number] = slot
        self._counts[(slot.group, slot.bin)] += 1

    def release(self, number: int) -> None:
        """A running trial FAILed: its quota slot opens again."""
        slot = self._slots.pop(number, None)
        if slot is not None:
            self._counts[(slot.group, slot.bin)] -= 1

    # -- quota summary ---------------------------------------------------------------------
    def _cells(self) -> list[tuple[int | None, int]]:
        quotas = self.rules.quotas
        groups: Sequence[int | None] = self.groups if quotas.by == "n_legs" else (None,)
        return [(g, b) for g in groups for b in range(quotas.bins)]

    def full(self) -> bool:
        """Whether every quota bin of every group is full (then every further trial would be pruned)."""
        if self.rules.quotas is None:
            return False
        return all(self._counts[c] >= self.rules.quotas.per_bin for c in self._cells())

    def open_slots(self) -> int | None:
        """Quota slots still open over all groups and bins (None without quotas)."""
        if self.rules.quotas is None:
            return None
        return sum(max(self.rules.quotas.per_bin - self._counts[c], 0) for c in self._cells())

    def trials_to_fill(self) -> tuple[float, bool]:
        """(sampled trials still to ask before every quota is full, whether that is only a lower bound).

        Each open cell fills at the rate it has been hit so far, and the rarest decides; a cell never
        hit yet is counted as if its first hit were next (its rate is below one in the trials asked),
        which makes the figure a lower bound. ``(inf, True)`` before any trial was asked."""
        if self.rules.quotas is None or not self._asked:
            return math.inf, True
        need, bound = 0.0, False
        for cell in self._cells():
            left = self.rules.quotas.per_bin - self._counts[cell]
            if left <= 0:
                continue
            hits = self._hits[cell]
            bound = bound or not hits
            need = max(need, left * self._asked / max(hits, 1))
        return need, bound

    def counts(self) -> dict[tuple[int | None, int], int]:
        return dict(self._counts)
