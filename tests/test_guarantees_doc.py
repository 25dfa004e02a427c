"""docs/guarantees.md names, for each promise, the test that checks it: every test it names exists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_test_the_guarantees_page_names_exists():
    text = (REPO / "docs" / "guarantees.md").read_text()
    named: list[tuple[str, str]] = []
    current = None
    for path, name in re.findall(r"`(tests/[\w/]+\.py)?::(\w+)`", text):
        current = path or current
        named.append((current, name))
    assert len(named) >= 10
    for path, name in named:
        tree = ast.parse((REPO / path).read_text())
        defined = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert name in defined, f"{path}::{name}"
