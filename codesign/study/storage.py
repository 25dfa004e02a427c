"""Where a study lives on disk: its Optuna storage (the journal file by default), the journal's
repair after a crash, and the driver lock that keeps one ``codesign run`` per results folder.

The lock is an exclusive ``flock`` on ``driver.lock``: the kernel drops it when the driver dies,
even by SIGKILL, so :func:`driver_pid` asks the kernel rather than trusting the file's pid.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from codesign.errors import UserError
import contextlib
import fcntl
import re
import time

if TYPE_CHECKING:  # annotations only: the spec module imports the checks that import this one
    from codesign.study.spec import StudySpec

__all__ = ["JOURNAL_FILE", "LOCK_FILE", "journal_path", "open_storage", "driver_pid", "DriverLock", "folder_lock",
           "clear_stale_journal_lock", "repair_journal_tail", "masked_url"]

JOURNAL_FILE = "optuna.journal"
LOCK_FILE = "driver.lock"


def journal_path(spec: StudySpec) -> Path:
    """The study's journal file, as an absolute path.

    Optuna's journal lock is a symlink whose target is this path: a relative target resolves
    against the link's own folder, so a lock left by a killed driver would dangle, and Optuna's
    wait for a dangling lock spins at full CPU without ever reaching its 30 s grace period.
    """
    return (spec.output_dir / JOURNAL_FILE).absolute()


def open_storage(spec: StudySpec) -> Any:
    """The Optuna storage of a study: the journal file in the output folder unless ``storage`` names a URL."""
    import optuna

    if spec.storage is None:
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(str(journal_path(spec))))
    return optuna.storages.get_storage(spec.storage)


def clear_stale_journal_lock(path: Path, note: Callable[[str], None]) -> None:
    """Remove Optuna's journal lock (and its half-renamed copies) left by a driver that was killed.

    Only called under the driver lock: no other codesign process can be appending to this
    journal (workers never touch the storage), so any lock found here is stale.
    """
    lock = Path(str(path) + ".lock")
    stale = [lock] if os.path.lexists(lock) else []
    stale += sorted(path.parent.glob(glob.escape(lock.name) + "*.rename"))
    for p in stale:
        p.unlink(missing_ok=True)
    if stale:
        note(f"{lock}: removed the journal lock left by a stopped run")


def repair_journal_tail(path: Path, note: Callable[[str], None]) -> None:
    """Cut a torn last record (a kill or power cut mid-append) so that the journal reads again.

    Every record is one JSON line. A last line without its newline is torn: it is dropped (or,
    if it parses, only its newline was lost and that is restored). A bad line with complete lines
    after it is not a torn tail but damage this cannot undo, and is refused.
    """
    from codesign.results.folder import refuse_outside_links, split_records

    refuse_outside_links(path.parent, (path.name,))  # the truncation below would cut the link's target
    if not path.is_file():
        return
    data = path.read_bytes()
    # Every record is checked before Optuna replays it: its replay asserts on an unknown op_code and
    # raises KeyError on a record without its keys.
    end, lines, bad = split_records(data)
    if bad is not None:
        raise UserError(f"{path}: line {bad[0] + 1} of {len(lines)} is not a journal record ({bad[1]}; damaged, not "
                        "just a torn end); restore the journal from a copy or use another output folder")
    tail = data[end:]
    if not tail:
        return
    with open(path, "r+b", opener=_no_follow) as fh:
        if _is_record(tail):
            fh.seek(len(data))
            fh.write(b"\n")
            what = "restored the newline of its last record"
        else:
            fh.truncate(end)
            shown = tail[:60].decode("utf-8", "replace") + ("..." if len(tail) > 60 else "")
            what = f"dropped its torn last record ({len(tail)} bytes: {shown}); interrupted trials are redone"
        fh.flush()
        os.fsync(fh.fileno())
    note(f"{path}: {what}")


def _is_record(line: bytes) -> bool:
    from codesign.results.folder import record_problem

    return record_problem(line) is None


def _no_follow(path: str, flags: int) -> int:
    # A link swapped in after the check above still is not followed.
    return os.open(path, flags | os.O_NOFOLLOW)


def masked_url(url: str | None) -> str:
    """``url`` with its credentials (``user:password@``, a ``password=`` query value) as ``***``."""

    if url is None:
        return JOURNAL_FILE
    head, sep, tail = url.partition("://")
    authority, slash, rest = tail.partition("/")
    if "@" in authority:  # do not copy a password into meta.json or a log
        authority = "***@" + authority.rsplit("@", 1)[1]
    rest = re.sub(r"(?i)((?:password|passwd|pwd|secret|token)=)[^&;]*", r"\1***", rest)
    return head + sep + authority + slash + rest


def driver_pid(directory: str | Path) -> int | None:
    """The pid of the ``codesign run`` driving the study in ``directory``, or ``None`` when none is.

    Asks the kernel, as the driver's own lock does: a lock file a killed driver left behind holds
    no ``flock``, so it reads as not running whatever pid it names."""

    path = Path(directory) / LOCK_FILE
    try:
        fh = open(path, encoding="utf-8")
    except FileNotFoundError:
        return None
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            words = fh.read().split()
            if words[1:2] == [BRIEF]:
                return None  # one table write of a rescoring, not a driver
            return int(words[0]) if words and words[0].isdigit() else -1
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        return None


def folder_lock(directory: Path, file: str = LOCK_FILE) -> Any:
    """:class:`DriverLock` on ``directory`` (on ``file``) when it is a folder, else a no-op (the
    caller's own check then says what is wrong with the path): one writer per results folder, or
    per name with a file of that name's own."""

    return DriverLock(directory, file=file) if directory.is_dir() else contextlib.nullcontext()


#: What a brief holder of a folder's lock writes after its pid: one write of a rescoring run that
#: others of its kind wait for (:data:`BRIEF_WAIT_S`), where any other holder is refused at once.
BRIEF = "brief"
#: How long a brief lock waits for another brief holder, seconds (a table write takes well under 1 s).
BRIEF_WAIT_S = 60.0


class DriverLock:
    """An exclusive ``flock`` on ``driver.lock`` (or ``file``); the kernel drops it when the process
    dies, even by SIGKILL. ``brief``: a short hold (one table write of a rescoring). Whoever finds a
    brief holder waits for it (up to :data:`BRIEF_WAIT_S`); a long holder (a study driver, a replay)
    refuses everyone at once: rescorings of different names can then share a folder. Because the file is
    removed on release, a lock taken on a file that was meanwhile removed is retaken on the new one."""

    def __init__(self, directory: Path, *, file: str = LOCK_FILE, brief: bool = False) -> None:
        self.path = directory / file
        self.brief = brief
        self._fh: Any = None

    def __enter__(self) -> "DriverLock":
        deadline = time.monotonic() + BRIEF_WAIT_S
        while True:
            fh = open(self.path, "a+", encoding="utf-8")
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().split()
                fh.close()
                # An empty file: its holder has the lock and is writing its pid this moment.
                if (not holder or holder[1:2] == [BRIEF]) and time.monotonic() < deadline:
                    time.sleep(0.05)
                    continue
                pid = holder[0] if holder else "?"
                raise UserError(f"{self.path.parent}: another codesign process (pid {pid}) is writing this results "
                                "folder (codesign run, rescore or episodes); wait for it to finish or stop it "
                                "first") from None
            try:
                same = os.fstat(fh.fileno()).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            fh.close()  # the holder before us removed this file: lock the one now at the path
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}{' ' + BRIEF if self.brief else ''}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc: Any) -> None:
        self.path.unlink(missing_ok=True)
        self._fh.close()
