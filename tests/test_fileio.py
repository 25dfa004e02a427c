"""Atomic writes: all or nothing, usual permissions."""

import os

import pytest

from codesign import fileio


def test_write_replaces_and_uses_umask_permissions(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    fileio.atomic_write_text(path, "one")
    fileio.atomic_write_text(path, "two")
    assert path.read_text() == "two"
    mask = os.umask(0)
    os.umask(mask)
    assert (path.stat().st_mode & 0o777) == (0o666 & ~mask)
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.txt"]


def test_failure_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.bin"
    fileio.atomic_write_bytes(path, b"old")
    with pytest.raises(RuntimeError, match="boom"):
        with fileio.atomic_path(path) as tmp:
            tmp.write_bytes(b"half")
            assert tmp.suffix == ".bin" and tmp.parent == tmp_path
            raise RuntimeError("boom")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]
