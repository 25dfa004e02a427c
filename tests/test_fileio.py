"""Atomic writes: all or nothing, usual permissions."""

import os

import pytest

from codesign import fileio


def test_write_replaces_and_uses_umask_permissions(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    path.parent.mkdir()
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


def test_no_writer_creates_a_folder_it_was_not_named(tmp_path):
    from codesign.errors import UserError

    missing = tmp_path / "a" / "b"
    with pytest.raises(UserError, match=f"{missing} does not exist"):
        fileio.atomic_write_text(missing / "c.txt", "x")
    with pytest.raises(UserError, match=f"{missing} does not exist"):
        fileio.check_output_folder(missing / "c")
    assert fileio.check_output_folder(tmp_path / "c") == tmp_path / "c"  # may be made: its parent exists
    # A folder a command keeps inside the one it was pointed at is made, never the folders above it.
    with pytest.raises(UserError, match=f"{missing}: an existing folder"):
        fileio.owned_folder(missing / "figures")
    assert fileio.owned_folder(tmp_path / "figures").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures"]


def test_a_figure_is_saved_only_into_an_existing_folder(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from codesign.analysis.style import save
    from codesign.errors import UserError

    fig = plt.figure()
    with pytest.raises(UserError, match="does not exist"):
        save(fig, tmp_path / "a" / "b" / "c.png")
    assert list(tmp_path.iterdir()) == []
    assert save(fig, tmp_path / "c.png") == [tmp_path / "c.png"]
    plt.close(fig)


def test_a_stop_inside_stops_held_waits_for_the_block_and_is_then_delivered(tmp_path, ctrl_c):
    import os
    import signal

    written = []
    with pytest.raises(KeyboardInterrupt):
        with fileio.stops_held():
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C between two writes that must agree
            for name in ("a.txt", "b.txt"):
                fileio.atomic_write_text(tmp_path / name, "x")
                written.append(name)
    assert written == ["a.txt", "b.txt"] and (tmp_path / "b.txt").is_file()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler as it was
