"""The code, the examples and the experiments pass ``ruff check`` with the rules configured in
pyproject.toml (a test extra)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_ruff_check_passes():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--output-format", "concise", "codesign", "tests",
                           "examples", "experiments"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_experiments_use_only_public_names_of_the_package():
    """Scripts in experiments/ import no ``_private`` name from codesign (modules or attributes)."""
    import ast

    found = []
    for path in sorted((REPO / "experiments").rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        modules = {}  # local name -> codesign module it refers to
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("codesign"):
                parts = node.module.split(".")
                found += [f"{path.name}: {node.module}" for p in parts if p.startswith("_")]
                found += [f"{path.name}: {node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
                modules.update({a.asname or a.name: f"{node.module}.{a.name}" for a in node.names})
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("codesign"):
                        found += [f"{path.name}: {a.name}" for p in a.name.split(".") if p.startswith("_")]
                        modules[a.asname or a.name.split(".")[0]] = a.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and node.value.id in modules):
                found.append(f"{path.name}:{node.lineno}: {modules[node.value.id]}.{node.attr}")
    assert found == []
