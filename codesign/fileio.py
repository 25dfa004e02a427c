"""Atomic file writes: a reader sees the old file or the new one, never half of one.

Every writer in the package goes through :func:`atomic_path` (write to a temporary file in the
same folder, then ``os.replace``). The result gets the usual ``0666 & ~umask`` permissions,
not the ``0600`` of a bare temporary file.

No writer creates a folder the user did not name: :func:`atomic_path` needs the file's folder to
exist, a folder named for output may be created only inside an existing one
(:func:`check_output_folder`), and a folder a command keeps inside the one it was pointed at
(``figures/``, ``analysis/``, ``policies/``) is made by :func:`owned_folder`, never its parents.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import tempfile
import threading
from pathlib import Path
from typing import Iterator
from codesign.errors import UserError

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "check_output_file", "check_output_folder",
           "owned_folder", "stops_held", "strict_json"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    The temporary file keeps ``path``'s suffix (or ``suffix``) so that libraries choosing a
    format by extension still do. On any exception it is removed and ``path`` is untouched.
    """
    path = Path(path)
    if not path.parent.is_dir():
        what = "is a file" if path.parent.exists() else "does not exist"
        raise UserError(f"{path}: a file in an existing folder ({path.parent} {what}; create the folder first)")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def stops_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back while the block runs, then delivered as they would have been.

    For files that must agree with each other, each written atomically: a stop landing between two
    of them would leave one without the other. The block's own handlers only note a signal (Python
    runs handlers in the main thread, whichever thread the signal reached); on leaving, the previous
    handlers come back and a noted signal is raised again, so Ctrl-C still interrupts and SIGTERM
    still ends the process, once the files agree. Python lets only the main thread set handlers:
    elsewhere the block runs with the process's handlers as they are. SIGKILL cannot be held; a
    reader that joins such files must repair or refuse a disagreement itself.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []
    stops = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: noted.append(signum)) for s in stops}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if noted:
            signal.raise_signal(noted[0])


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def check_output_file(path: str | Path, flag: str = "--output") -> Path:
    """A file a user named for writing: its folder must exist (a command creates no folders the user did
    not ask for: a typo in ``-o /nonexistent/dir/x.mp4`` is an error, not a new tree) and it must not be a
    folder. A one-line :class:`~codesign.errors.UserError` otherwise."""

    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise UserError(f"{flag}: a file in an existing folder, got {path} ({parent} {what}; create the folder first)")
    if path.is_dir():
        raise UserError(f"{flag}: a file, got the folder {path}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{flag}: a file in a folder you can write, got {path} ({parent} is not writable)")
    return path


def check_output_folder(path: str | Path, flag: str = "--output") -> Path:
    """A folder a user named for a command's output: it may be created, but only inside an existing
    folder, and it must not be a file. A one-line :class:`~codesign.errors.UserError` otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag}: a folder, got the file {path}")
    parent = path.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise UserError(f"{flag}: a folder inside an existing folder, got {path} ({parent} {what}; create the folder "
                        "first)")
    return path


def owned_folder(path: str | Path) -> Path:
    """Make a folder a command keeps inside the one it was pointed at (``DIR/figures``, ``DIR/analysis``,
    ``DIR/policies``), never its parents: a missing ``DIR`` is a one-line :class:`UserError`."""
    path = Path(path)
    if not path.parent.is_dir():
        raise UserError(f"{path.parent}: an existing folder, got no such folder (nothing is created above "
                        f"{path.name}/)")
    if path.exists() and not path.is_dir():
        raise UserError(f"{path}: a folder, got a file")
    try:
        path.mkdir(exist_ok=True)
    except OSError as exc:
        raise UserError(f"{path}: a folder that can be created ({exc.strerror or exc})") from None
    return path


def _finite_or_none(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):
        return _finite_or_none(value.tolist())
    return value


def strict_json(obj, **kwargs) -> str:
    """``obj`` as strict JSON: a missing number (NaN, an infinity) is ``null``, as every JSON parser
    takes it (``json.dumps`` would write ``NaN``, which strict parsers refuse)."""
    default = kwargs.pop("default", None)
    if default is not None:
        # What ``default`` makes of an unknown object may itself hold a NaN.
        kwargs["default"] = lambda value: _finite_or_none(default(value))
    return json.dumps(_finite_or_none(obj), allow_nan=False, **kwargs)
