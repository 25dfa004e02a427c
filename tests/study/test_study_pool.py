"""Pools: work other than a study's trials (a robot evaluation's units) in this process or on Ray
workers, one interface (``submit(key, fn, *args)``, ``wait``, ``capacity``, ``pending``)."""

from __future__ import annotations

import os

import pytest

from codesign.errors import UserError
from codesign.study.executors import SerialPool, make_pool

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # as test_study_ray: a loopback-only instance


def _user_error(text):
    raise UserError(text)


def test_one_worker_and_no_address_run_in_this_process_when_waited_for():
    pool = make_pool(1)
    assert isinstance(pool, SerialPool) and pool.capacity == 1
    ran = []
    pool.submit("a", lambda x: ran.append(x) or x * 2, 21)
    assert ran == [] and pool.pending == 1
    assert pool.wait() == [("a", 42)] and ran == [21] and pool.pending == 0
    assert pool.wait() == []
    pool.submit("b", _user_error, "bad input")
    with pytest.raises(RuntimeError, match="one call at a time"):
        pool.submit("c", abs, 1)
    with pytest.raises(UserError, match="bad input"):
        pool.wait()


@pytest.mark.parametrize("workers", [0, -1, True, 1.5])
def test_workers_must_be_a_positive_integer(workers):
    with pytest.raises(UserError, match="--workers: a positive integer"):
        make_pool(workers)


@pytest.mark.slow  # starts a local Ray instance (11-19 s on 2 cores); run with -m slow
def test_ray_workers_hand_back_each_call_by_key_and_raise_what_a_call_raised():
    pytest.importorskip("ray")
    pool = make_pool(2)
    try:
        assert type(pool).__name__ == "RayPool" and pool.capacity == 2
        pool.submit(("x", 1), pow, 2, 10)
        pool.submit(("x", 2), pow, 3, 2)
        got = {}
        while pool.pending:
            got.update(pool.wait(timeout_s=30))
        assert got == {("x", 1): 1024, ("x", 2): 9}
        # Calls a worker can import (not this test module): a spec that names no body, a domain error.
        from codesign.morphology import parse
        import math

        pool.submit("user", parse, "no-such-body")
        with pytest.raises(UserError, match="no-such-body"):
            while True:
                pool.wait(timeout_s=30)
        pool.submit("bug", math.sqrt, -1.0)
        with pytest.raises(RuntimeError, match=r"call 'bug' failed on a worker: ValueError: math domain error(.|\n)*Traceback"):
            while True:
                pool.wait(timeout_s=30)
    finally:
        pool.close()
