"""Pruning rules: geometry, duplicates, isotropy floors and quotas per bin and leg count."""

from __future__ import annotations

import math

import pytest

from codesign.study.pruning import Pruning, quota_bin, reason_kind
from codesign.study.spec import PruneSpec, QuotaSpec

GOOD = {"eta": 0.8, "eta_exact": 0.79}


def rules(**kw) -> PruneSpec:
    return PruneSpec(**kw)


def test_geometry_first_then_duplicates():
    p = Pruning(rules(eta_min=0.9), 16.6, [12])
    assert p.reason("k", 12, 10.0, GOOD) == "infeasible geometry: min leg angle 10.00 deg < 16.60 deg (feet touch)"
    assert p.reason("k", 12, 16.6, GOOD) == "eta 0.8000 < eta_min 0.9"  # the limit itself is allowed
    p.seen(3, "k")
    assert p.reason("k", 12, 20.0, GOOD) == "duplicate of trial 3"
    p.seen(5, "k")  # the first trial with a morphology keeps the name
    assert p.reason("k", 12, 20.0, GOOD) == "duplicate of trial 3"
    assert p.reason("k", 12, 10.0, GOOD).startswith("infeasible geometry")


def test_duplicates_can_be_allowed():
    p = Pruning(rules(duplicates=False), 0.0, [12])
    p.admit(0, "k", 12, GOOD)
    assert p.reason("k", 12, 30.0, GOOD) is None


def test_isotropy_floors():
    p = Pruning(rules(eta_min=0.5, eta_exact_min=0.8), 0.0, [12])
    assert p.reason("a", 12, 30.0, {"eta": 0.49, "eta_exact": 0.9}) == "eta 0.4900 < eta_min 0.5"
    assert p.reason("a", 12, 30.0, {"eta": 0.9, "eta_exact": 0.7}) == "eta_exact 0.7000 < eta_exact_min 0.8"
    assert p.reason("a", 12, 30.0, {"eta": math.nan, "eta_exact": 0.9}) == "eta nan < eta_min 0.5"
    assert p.reason("a", 12, 30.0, {"eta": 0.5, "eta_exact": 0.8}) is None


def test_quota_bins_are_half_open_except_the_last():
    q = QuotaSpec(bins=4, range=(0.2, 1.0), per_bin=1)
    assert [quota_bin(v, q) for v in (0.2, 0.3999, 0.4, 0.9999, 1.0)] == [0, 0, 1, 3, 3]
    assert quota_bin(0.1999, q) is None and quota_bin(1.0001, q) is None and quota_bin(math.nan, q) is None


def test_quota_per_leg_count_counts_running_and_complete_and_frees_failures():
    p = Pruning(rules(quotas=QuotaSpec(bins=2, range=(0.0, 1.0), per_bin=2)), 0.0, [12, 20])
    low = {"eta": 0.2, "eta_exact": 0.2}
    p.admit(0, "a", 12, low)
    p.admit(1, "b", 12, low)
    assert p.reason("c", 12, 30.0, low) == "quota full: n_legs 12, eta bin [0, 0.5) has 2"
    assert p.reason("c", 20, 30.0, low) is None  # another leg count has its own quota
    assert p.reason("c", 12, 30.0, {"eta": 1.0}) is None
    assert p.open_slots() == 6 and not p.full()
    p.release(1)  # trial 1 FAILed: its slot opens
    assert p.reason("c", 12, 30.0, low) is None
    p.release(1)  # releasing twice changes nothing
    assert p.open_slots() == 7
    for i, (n, eta) in enumerate([(12, 0.2), (12, 0.9), (12, 0.9), (20, 0.1), (20, 0.3), (20, 0.6), (20, 1.0)]):
        p.admit(10 + i, f"x{i}", n, {"eta": eta})
    assert p.full() and p.open_slots() == 0
    assert p.reason("new", 20, 30.0, {"eta": 0.7}) == "quota full: n_legs 20, eta bin [0.5, 1] has 2"


def test_quota_outside_range_and_ungrouped():
    p = Pruning(rules(quotas=QuotaSpec(bins=1, range=(0.25, 0.93), per_bin=1, by=None)), 0.0, [12, 20])
    assert p.reason("a", 12, 30.0, {"eta": 0.2}) == "outside quota range: eta 0.2000 not in [0.25, 0.93]"
    p.admit(0, "a", 12, {"eta": 0.5})
    assert p.reason("b", 20, 30.0, {"eta": 0.6}) == "quota full: eta bin [0.25, 0.93] has 1"
    assert p.full()


def test_admitting_out_of_range_takes_no_slot():
    p = Pruning(rules(quotas=QuotaSpec(bins=1, range=(0.5, 1.0), per_bin=1)), 0.0, [12])
    p.admit(0, "a", 12, {"eta": 0.1})
    assert p.open_slots() == 1


def test_without_quotas_nothing_is_ever_full():
    p = Pruning(rules(), 0.0, [12])
    assert not p.full() and p.open_slots() is None


@pytest.mark.parametrize("args, message", [
    ((None, 1.0, [12]), "rules must be a PruneSpec, got NoneType"),
    ((PruneSpec(), -1.0, [12]), "min_leg_angle_deg must be in [0, 180), got -1.0"),
    ((PruneSpec(), math.nan, [12]), "min_leg_angle_deg must be in [0, 180), got nan"),
    ((PruneSpec(), 1.0, []), "groups must name at least one leg count, got []"),
])
def test_constructor_checks(args, message):
    with pytest.raises((TypeError, ValueError)) as info:
        Pruning(*args)
    assert str(info.value) == message


def test_every_reason_names_its_rule():
    q = QuotaSpec(bins=1, range=(0.5, 0.6), per_bin=1)
    p = Pruning(rules(eta_min=0.9, quotas=q), 20.0, [12])
    p.seen(0, "dup")
    p.admit(1, "full", 12, {"eta": 0.55})
    kinds = [reason_kind(p.reason(k, 12, a, s)) for k, a, s in [
        ("x", 10.0, {"eta": 1.0}), ("dup", 30.0, {"eta": 1.0}), ("x", 30.0, {"eta": 0.1}),
    ]]
    loose = Pruning(rules(eta_exact_min=0.9, quotas=q), 0.0, [12])
    loose.admit(1, "full", 12, {"eta": 0.55})
    kinds += [reason_kind(loose.reason("x", 12, 30.0, s)) for s in (
        {"eta": 0.95, "eta_exact": 0.1}, {"eta": 0.95, "eta_exact": 0.95}, {"eta": 0.55, "eta_exact": 0.95})]
    assert kinds == ["infeasible geometry", "duplicate", "eta_min", "eta_exact_min", "outside quota range", "quota full"]
    assert reason_kind("something else") == "other"
