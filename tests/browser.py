"""Headless Chromium for the browser tests (Debian's ``chromium`` package); tests skip without it."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

# Without the background-networking flags Chromium keeps dialling Google's hosts, which a
# closed test network refuses, many times a second.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--mute-audio")


def chromium() -> str:
    """Path of the Chromium binary, or skip the test with the reason."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("headless Chromium not found (Debian: apt-get install -y chromium)")


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        return subprocess.run([chromium(), *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True,
                              text=True, timeout=timeout)


def dump_dom(url: str, *, budget_ms: int = 15000, timeout: float = 90) -> str:
    """The DOM after the page's scripts ran for up to ``budget_ms`` of virtual time."""
    proc = _run([f"--virtual-time-budget={budget_ms}", "--dump-dom", url], timeout)
    return proc.stdout


def screenshot(url: str, path: Path, *, size: tuple[int, int] = (1280, 2400), budget_ms: int = 5000,
               timeout: float = 90) -> Path:
    _run([f"--virtual-time-budget={budget_ms}", f"--window-size={size[0]},{size[1]}", f"--screenshot={path}", url],
         timeout)
    if not Path(path).is_file():
        pytest.fail(f"Chromium wrote no screenshot of {url}")
    return Path(path)
