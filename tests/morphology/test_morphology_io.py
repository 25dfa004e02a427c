"""Reading and writing morphologies: .json, .npy, .csv; exact error messages; atomic writes."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from codesign.errors import MorphologyError, UserError
from codesign.morphology import Morphology, load, perturbed, polyhedron, random_directions, save, thomson


def _raises(message: str):
    return pytest.raises(MorphologyError, match=f"^{re.escape(message)}$")


def _no_temp_files(folder):
    return [p.name for p in folder.iterdir() if p.name.endswith(".tmp") or p.name.startswith(".")]


CUSTOM = random_directions(11, 8).with_force_limits(np.linspace(120.0, 375.0, 11))


@pytest.mark.parametrize("morph", [polyhedron("dodecahedron"), thomson(12), perturbed(thomson(20), 0.3, 7), CUSTOM],
                         ids=["dodecahedron", "thomson12", "perturbed", "custom-limits"])
def test_json_round_trip_keeps_everything(tmp_path, morph):
    path = save(morph, tmp_path / "m.json")
    back = load(path)
    assert back == morph  # bit for bit directions and limits
    assert back.name == morph.name and back.generator == morph.generator and back.seed == morph.seed
    assert dict(back.params) == dict(morph.params)
    assert _no_temp_files(tmp_path) == []


def test_json_without_force_limits_gets_the_default(tmp_path):
    d = random_directions(7, 3).directions
    path = tmp_path / "plain.json"
    path.write_text(json.dumps({"directions": d.tolist()}))
    m = load(path)
    np.testing.assert_array_equal(m.directions, d)
    np.testing.assert_array_equal(m.force_limits, np.full(7, 375.0))
    assert m.name == "plain" and m.generator == "file" and m.spec == str(path)
    path.write_text(json.dumps({"directions": d.tolist(), "force_limits": None}))
    assert load(path) == m
    path.write_text(json.dumps({"directions": d.tolist(), "force_limits": list(range(1, 8))}))
    np.testing.assert_array_equal(load(path).force_limits, np.arange(1.0, 8.0))


def test_json_directions_need_not_be_unit(tmp_path):
    path = tmp_path / "raw.json"
    path.write_text(json.dumps({"directions": [[2, 0, 0], [0, 3, 0], [0, 0, 4], [-1, -1, -1]]}))
    np.testing.assert_allclose(np.linalg.norm(load(path).directions, axis=1), 1.0, atol=1e-15)


def test_npy_round_trip(tmp_path):
    m = random_directions(9, 1)
    path = save(m, tmp_path / "m.npy")
    np.testing.assert_array_equal(np.load(path), m.directions)
    assert load(path) == m
    assert _no_temp_files(tmp_path) == []


def test_npy_refuses_to_drop_force_limits(tmp_path):
    path = tmp_path / "m.npy"
    with _raises(f"{path}: .npy stores directions only and would drop the force limits; use .json or .csv"):
        save(CUSTOM, path)
    assert not path.exists() and _no_temp_files(tmp_path) == []


def test_csv_round_trip(tmp_path):
    path = save(CUSTOM, tmp_path / "m.csv")
    header = path.read_text().splitlines()[0]
    assert header == "x,y,z,force_limit"
    assert load(path) == CUSTOM
    assert _no_temp_files(tmp_path) == []


def test_csv_without_force_limit_column(tmp_path):
    path = tmp_path / "legs.csv"
    path.write_text(" X , y ,Z\n1,0,0\n0,1,0\n0,0,1\n-1,-1,-1\n")
    m = load(path)
    assert m.n_legs == 4
    np.testing.assert_array_equal(m.force_limits, np.full(4, 375.0))


def test_csv_without_a_header_is_read_as_x_y_z(tmp_path):
    plain, limits = tmp_path / "plain.csv", tmp_path / "limits.csv"
    plain.write_text("1,0,0\n0,1,0\n0,0,1\n-1,-1,-1\n")
    limits.write_text("1,0,0,300\n0,1,0,300\n0,0,1,200\n-1,-1,-1,200\n")
    assert load(plain).n_legs == 4
    np.testing.assert_array_equal(load(limits).force_limits, [300.0, 300.0, 200.0, 200.0])
    headed = tmp_path / "headed.csv"
    headed.write_text("x,y,z\n" + plain.read_text())
    np.testing.assert_array_equal(load(plain).directions, load(headed).directions)


def test_load_errors(tmp_path):
    missing = tmp_path / "missing.json"
    with _raises(f"{missing}: no such file"):
        load(missing)
    txt = tmp_path / "legs.txt"
    txt.write_text("")
    with _raises(f"{txt}: unsupported file type .txt; expected one of .json, .npy, .csv"):
        load(txt)
    bare = tmp_path / "legs"
    with _raises(f"{bare}: unsupported file type (none); expected one of .json, .npy, .csv"):
        load(bare)

    bad = tmp_path / "bad.json"
    bad.write_text('{"directions": [[1, 0, 0],\n  oops]}')
    with _raises(f"{bad}: invalid JSON at line 2: Expecting value"):
        load(bad)
    bad.write_text("[1, 2, 3]")
    with _raises(f"{bad}: expected an object with key 'directions'"):
        load(bad)
    bad.write_text('{"force_limits": [1, 2, 3, 4]}')
    with _raises(f"{bad}: expected an object with key 'directions'"):
        load(bad)
    bad.write_text('{"directions": [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], "limits": [1, 2, 3, 4]}')
    with _raises(f"{bad}: unknown key 'limits'; expected directions, force_limits"):
        load(bad)
    bad.write_text('{"directions": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}')
    with _raises(f"{bad}: a morphology needs at least 4 legs, got 3"):
        load(bad)
    bad.write_text('{"directions": [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], "force_limits": [1, 2, 3]}')
    with _raises(f"{bad}: force_limits must have one value per leg (4), got shape (3,)"):
        load(bad)
    bad.write_text('{"directions": [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], "force_limits": [1, 2, 3, -4]}')
    with _raises(f"{bad}: force limit 3 must be a positive finite number of newtons, got -4.0"):
        load(bad)
    bad.write_text('{"directions": [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], "params": [1, 2]}')
    with _raises(f"{bad}: params: expected an object, got list"):
        load(bad)

    csv = tmp_path / "bad.csv"
    csv.write_text("a,b,c\n1,2,3\n")
    with _raises(f"{csv}: expected CSV columns x, y, z (and optionally force_limit), got ['a', 'b', 'c']"):
        load(csv)
    csv.write_text("x,y,z\n1,0,0\n0,one,0\n0,0,1\n1,1,1\n")
    with _raises(f"{csv}: non-numeric value: could not convert string to float: 'one'"):
        load(csv)

    npy = tmp_path / "bad.npy"
    np.save(npy, np.ones((5, 2)))
    with _raises(f"{npy}: directions must have shape (n, 3), got (5, 2)"):
        load(npy)
    npy.write_bytes(b"not an npy file")
    with pytest.raises(MorphologyError, match=f"^{re.escape(str(npy))}: cannot read: "):
        load(npy)


def test_save_unsupported_suffix(tmp_path):
    path = tmp_path / "m.yaml"
    with _raises(f"{path}: unsupported file type .yaml; expected one of .json, .npy, .csv"):
        save(CUSTOM, path)
    assert list(tmp_path.iterdir()) == []


def test_save_creates_no_folder_the_caller_did_not_make(tmp_path):
    """Containment (docs/guarantees.md): a missing folder is refused in one line, nothing is made."""
    with pytest.raises(UserError, match="create the folder first"):
        save(CUSTOM, tmp_path / "a" / "b" / "m.json")
    assert not (tmp_path / "a").exists()
    (tmp_path / "a" / "b").mkdir(parents=True)
    assert load(save(CUSTOM, tmp_path / "a" / "b" / "m.json")) == CUSTOM


@pytest.mark.parametrize("suffix", [".json", ".npy", ".csv"])
def test_failed_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch, suffix):
    m = random_directions(6, 2)
    path = save(m, tmp_path / f"m{suffix}")
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    import codesign.fileio

    monkeypatch.setattr(codesign.fileio.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        save(random_directions(6, 3), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"m{suffix}"]


def test_overwrite_is_complete(tmp_path):
    path = tmp_path / "m.json"
    save(thomson(40), path)
    save(Morphology(np.vstack([np.eye(3), -np.eye(3)])), path)
    assert load(path).n_legs == 6
    assert _no_temp_files(tmp_path) == []
