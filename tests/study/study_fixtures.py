"""Small, fast study helpers: Fibonacci-based search spaces (no Thomson solve) and spec writers."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

SPACE = """\
leg_counts: [12, 20]
families:
  - type: perturbed
    base: fibonacci
    scale_rad: [0.0, 0.4]
"""


def write_spec(directory: Path, body: str = "", *, name: str = "t", space: str = SPACE, output: str | None = "out") -> Path:
    """A spec file (and its search space) in ``directory``; ``body`` adds or replaces top-level keys."""
    (directory / "space.yaml").write_text(space)
    head = {"name": name, "search_space": "space.yaml", "executor": "{type: serial}"}
    if output is not None:
        head["output"] = str(directory / output)
    text = textwrap.dedent(body)
    lines = [f"{k}: {v}" for k, v in head.items() if not any(line.startswith(f"{k}:") for line in text.splitlines())]
    path = directory / f"{name}.yaml"
    path.write_text("\n".join(lines) + "\n" + text)
    return path


@pytest.fixture
def spec_file(tmp_path: Path):
    return lambda body="", **kw: write_spec(tmp_path, body, **kw)


def _parts(message: str) -> tuple[str, str, str, str]:
    """(file, key path, what was expected, the value after 'got') of a ``<file>: <key>: <expected>, got <value>`` line."""
    file, key, rest = message.split(": ", 2)
    expected, _, got = rest.rpartition(", got ")
    return file, key, expected, got


def assert_names_key_and_value(actual: str, want: str) -> None:
    """The message names the same file, key path and bad value as ``want``, on one line; a close-match
    hint in ``want`` is in it too. The wording of what was expected is free."""
    assert "\n" not in actual
    file, key, expected, got = _parts(actual)
    want_file, want_key, want_expected, want_got = _parts(want)
    assert (file, key, got) == (want_file, want_key, want_got), actual
    assert expected, actual
    hint = re.search(r"\(did you mean '[^']*'\?\)", want_expected)
    assert hint is None or hint.group(0) in expected, actual
