"""Shared fixtures of the sim tests (helpers live in the test modules: ``conftest`` is not importable)."""

from __future__ import annotations

import pytest

from codesign.morphology import parse


@pytest.fixture(scope="session")
def dodeca():
    return parse("dodecahedron")


@pytest.fixture(scope="session")
def icosa():
    return parse("icosahedron")
