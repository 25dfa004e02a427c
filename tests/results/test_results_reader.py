from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from codesign.analysis import EVALUATIONS_DTYPES, TRIALS_DTYPES, load, load_learning_curves, morphology_of, with_designs
from codesign.results.store import write_table
from codesign.errors import UserError
from codesign.isotropy import dynamic_isotropy


def _copy(results_dir, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(results_dir, dst)
    return dst


def test_load_gives_documented_dtypes(results_dir):
    trials, evaluations = load(results_dir)
    for col, want in TRIALS_DTYPES.items():
        assert trials[col].dtype == pd.api.types.pandas_dtype(want), col
    for col, want in EVALUATIONS_DTYPES.items():
        assert evaluations[col].dtype == pd.api.types.pandas_dtype(want), col
    assert list(trials["state"].cat.categories) == ["COMPLETE", "PRUNED", "FAIL", "RUNNING"]
    assert trials["objective_tracking_error_mps"].dtype == np.float64
    assert trials["param_scale_rad"].dtype == np.float64
    # Nulls: strings are pd.NA, floats NaN, integers nullable.
    assert trials.loc[trials["state"] == "COMPLETE", "prune_reason"].isna().all()
    assert trials["prune_reason"].dropna().str.startswith(("eta below", "duplicate")).all()
    assert trials["eta_mvee"].isna().all()
    assert trials.loc[trials["state"] == "FAIL", "datetime_complete"].isna().all()
    assert trials["trial"].is_monotonic_increasing and trials.index.equals(pd.RangeIndex(len(trials)))
    d = trials.loc[0, "directions"]
    assert isinstance(d, np.ndarray) and d.dtype == np.float64 and d.shape == (3 * trials.loc[0, "n_legs"],)
    assert set(evaluations["trial"]) <= set(trials.loc[trials["state"] == "COMPLETE", "trial"])


def test_morphology_of_rebuilds_the_stored_design(results_dir):
    trials, _ = load(results_dir)
    for _, row in trials.head(5).iterrows():
        m = morphology_of(row)
        assert m.n_legs == row["n_legs"]
        assert dynamic_isotropy(m) == pytest.approx(row["eta"], abs=1e-12)


def test_with_designs_marks_symmetric_rows(results_dir):
    trials, evaluations = load(results_dir)
    ev = with_designs(trials, evaluations)
    assert len(ev) == len(evaluations)
    assert ev.loc[ev["symmetric"], "generator"].eq("thomson").all()
    assert ev["symmetric"].any() and not ev["symmetric"].all()


def test_missing_folder_and_file(tmp_path):
    with pytest.raises(UserError) as exc:
        load(tmp_path / "nope")
    assert str(exc.value) == f"results folder {str(tmp_path / 'nope')!r} does not exist"
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError) as exc:
        load(tmp_path / "empty")
    assert str(exc.value) == f"{tmp_path / 'empty' / 'trials.parquet'}: file not found"


def test_missing_column_names_file_and_column(results_dir, tmp_path):
    root = _copy(results_dir, tmp_path)
    path = root / "evaluations.parquet"
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["cot_hi"]), path)
    with pytest.raises(UserError) as exc:
        load(root)
    assert str(exc.value) == f"{path}: missing column 'cot_hi'"


def test_several_missing_columns_are_listed(results_dir, tmp_path):
    root = _copy(results_dir, tmp_path)
    path = root / "trials.parquet"
    pq.write_table(pq.read_table(path).drop_columns(["eta", "worker"]), path)
    with pytest.raises(UserError) as exc:
        load(root)
    assert str(exc.value) == f"{path}: missing column 'eta' (and 1 more: worker)"


def _rewrite(path, column, array):
    table = pq.read_table(path)
    i = table.schema.get_field_index(column)
    pq.write_table(table.set_column(i, column, array), path)


def test_bad_values_are_named(results_dir, tmp_path):
    root = _copy(results_dir, tmp_path)
    path = root / "trials.parquet"
    n = pq.read_table(path).num_rows
    _rewrite(path, "state", pa.array(["DONE"] * n))
    with pytest.raises(UserError) as exc:
        load(root)
    assert str(exc.value) == f"{path}: column 'state': unknown value 'DONE'; expected one of COMPLETE, PRUNED, FAIL, RUNNING"

    root = _copy(results_dir, tmp_path / "b")
    path = root / "trials.parquet"
    _rewrite(path, "n_legs", pa.array([None] + [12] * (n - 1), pa.int64()))
    with pytest.raises(UserError) as exc:
        load(root)
    assert str(exc.value) == f"{path}: column 'n_legs': 1 null value(s); expected int64 without nulls"

    root = _copy(results_dir, tmp_path / "c")
    path = root / "trials.parquet"
    _rewrite(path, "eta", pa.array(["high"] * n))
    with pytest.raises(UserError) as exc:
        load(root)
    assert str(exc.value) == f"{path}: column 'eta': expected float64, got str"


def test_directions_length_must_match_leg_count(results_dir, tmp_path):
    root = _copy(results_dir, tmp_path)
    path = root / "trials.parquet"
    table = pq.read_table(path)
    dirs = table.column("directions").to_pylist()
    dirs[0] = dirs[0][:-3]
    _rewrite(path, "directions", pa.array(dirs, pa.list_(pa.float64())))
    with pytest.raises(UserError) as exc:
        load(root)
    assert str(exc.value) == f"{path}: column 'directions': trial 0 has 33 values; expected 3 x n_legs = 36"


def test_duplicate_trials_are_rejected(results_dir, tmp_path):
    root = _copy(results_dir, tmp_path)
    path = root / "evaluations.parquet"
    table = pq.read_table(path)
    pq.write_table(pa.concat_tables([table, table.slice(0, 1)]), path)
    with pytest.raises(UserError, match=r"evaluations.parquet: duplicate rows for trial, task, controller = 0, flat, cmaes$"):
        load(root)


def test_unreadable_parquet(results_dir, tmp_path):
    root = _copy(results_dir, tmp_path)
    (root / "trials.parquet").write_text("not parquet")
    with pytest.raises(UserError, match=r"trials.parquet: not a readable Parquet file"):
        load(root)


def test_learning_curves(results_dir, tmp_path):
    curves = load_learning_curves(results_dir)
    assert curves is not None and list(curves.columns) == ["trial", "task", "generation", "best", "mean",
                                                           "evaluations", "seconds"]
    assert curves["generation"].dtype == np.int64 and curves["task"].dtype == "string"
    root = _copy(results_dir, tmp_path)
    (root / "learning_curves.parquet").unlink()
    assert load_learning_curves(root) is None


def test_write_table_is_atomic_and_round_trips(tmp_path):
    df = pd.DataFrame({"a": [1, 2], "b": pd.array(["x", None], dtype="string"), "c": [0.5, np.nan]})
    (tmp_path / "sub").mkdir()
    out = write_table(df, tmp_path / "sub" / "t.parquet")
    assert out == tmp_path / "sub" / "t.parquet"
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["t.parquet"]
    back = pd.read_parquet(out)
    assert back["a"].tolist() == [1, 2] and back["b"].isna().tolist() == [False, True]


def test_write_table_leaves_the_old_file_when_writing_fails(tmp_path):
    good = pd.DataFrame({"a": [1]})
    path = write_table(good, tmp_path / "t.parquet")
    bad = pd.DataFrame({"a": [object()]})  # pyarrow cannot convert this
    import pyarrow as pa

    with pytest.raises((pa.ArrowException, TypeError, ValueError)):
        write_table(bad, path)
    assert pd.read_parquet(path)["a"].tolist() == [1]
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]
