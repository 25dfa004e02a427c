from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from codesign.analysis import pareto_front, pareto_mask
from codesign.errors import UserError


def _brute_force(values: np.ndarray, sense: list[int]) -> list[int]:
    """Positions of non-dominated rows, O(n^2), sense +1 maximise / -1 minimise."""
    keep = []
    for i, a in enumerate(values):
        if np.isnan(a).any():
            continue
        dominated = False
        for j, b in enumerate(values):
            if i == j or np.isnan(b).any():
                continue
            no_worse = all((bj >= aj) if s > 0 else (bj <= aj) for aj, bj, s in zip(a, b, sense))
            better = any((bj > aj) if s > 0 else (bj < aj) for aj, bj, s in zip(a, b, sense))
            if no_worse and better:
                dominated = True
                break
        if not dominated:
            keep.append(i)
    return keep


# Small integer grids make ties (identical vectors and equal coordinates) common.
_value = st.one_of(st.integers(0, 4).map(float), st.just(float("nan")))


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n_obj=st.integers(1, 3), n=st.integers(0, 25))
def test_front_equals_brute_force(data, n_obj, n):
    rows = data.draw(st.lists(st.lists(_value, min_size=n_obj, max_size=n_obj), min_size=n, max_size=n))
    sense = data.draw(st.lists(st.sampled_from([1, -1]), min_size=n_obj, max_size=n_obj))
    values = np.array(rows, dtype=float).reshape(n, n_obj)
    cols = [f"m{k}" for k in range(n_obj)]
    # A shuffled, non-default index must come back unchanged.
    index = data.draw(st.permutations(list(range(100, 100 + n))))
    df = pd.DataFrame(values, columns=cols, index=index)
    front = pareto_front(df, maximize=[c for c, s in zip(cols, sense) if s > 0],
                         minimize=[c for c, s in zip(cols, sense) if s < 0])
    expected = [index[i] for i in _brute_force(values, sense)]
    assert front.index.tolist() == expected
    pd.testing.assert_frame_equal(front, df.loc[expected])


def test_identical_vectors_are_all_kept():
    df = pd.DataFrame({"eta": [0.9, 0.9, 0.5, 0.9], "err": [0.1, 0.1, 0.05, 0.2]}, index=list("abcd"))
    front = pareto_front(df, maximize=["eta"], minimize=["err"])
    assert front.index.tolist() == ["a", "b", "c"]


def test_nan_rows_are_left_out_and_cannot_dominate():
    df = pd.DataFrame({"eta": [np.nan, 0.5, 0.6], "err": [0.0, 0.3, np.nan]})
    assert pareto_front(df, maximize="eta", minimize="err").index.tolist() == [1]
    nullable = df.astype("Float64")
    assert pareto_front(nullable, maximize="eta", minimize="err").index.tolist() == [1]


def test_large_input_uses_blocks_consistently():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 30, size=(1300, 2)).astype(float)
    mask = pareto_mask(x)  # more rows than one comparison block
    ref = [not np.any(np.all(x <= xi, axis=1) & np.any(x < xi, axis=1)) for xi in x]
    assert mask.tolist() == ref
    assert 1 <= mask.sum() < len(x)


@pytest.mark.parametrize("kwargs,msg", [
    ({}, "pareto_front: give at least one column to maximize or minimize"),
    ({"maximize": ["eta"], "minimize": ["eta"]}, "pareto_front: column 'eta' is both maximized and minimized"),
    ({"maximize": ["cot"]}, "pareto_front: no column 'cot'; columns are eta, err, name"),
    ({"minimize": ["name"]}, "pareto_front: column 'name' must be numeric, got str"),
])
def test_arguments_are_checked(kwargs, msg):
    df = pd.DataFrame({"eta": [0.5], "err": [0.1], "name": ["x"]})
    with pytest.raises(UserError) as exc:
        pareto_front(df, **kwargs)
    assert str(exc.value) == msg
