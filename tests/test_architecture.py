"""The package's layers hold: the import-linter contract in pyproject.toml passes, no module is part
of an import cycle, and an import inside a function is only ever of a heavy module.

An import inside a function hides a dependency from a reader and from the layers contract's
author; it is there only to keep ``import codesign`` and the light commands fast. So a module may
be imported lazily only when importing it loads a heavy library: one of :data:`HEAVY` directly, or
a codesign module whose module-level imports reach one. Everything else goes at the top.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "codesign"

#: Third-party packages that cost an import's worth of time or memory (tenths of a second to seconds
#: each, measured with ``python -X importtime``), or that are optional extras: these, and codesign
#: modules that load them, are the only modules a function may import.
HEAVY = frozenset({
    "mujoco", "ray", "optuna", "optuna_dashboard", "matplotlib", "mpl_toolkits", "pyarrow", "pandas", "scipy",
    "cvxpy", "clarabel", "statsmodels", "patsy", "sqlalchemy", "PIL", "imageio", "imageio_ffmpeg", "gymnasium",
    "dm_control", "stable_baselines3", "torch", "cmaes", "robot_descriptions", "psycopg2", "pymysql",
    "hypothesis", "grimp", "importlinter",
})


@dataclass(frozen=True)
class Import:
    """One import statement's target as resolved from the module that runs it."""

    module: str  # the importing module
    target: str  # the imported module (a submodule where ``from pkg import sub`` names one)
    line: int
    in_function: bool


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> Iterator[str]:
    if isinstance(node, ast.Import):
        yield from (a.name for a in node.names)
        return
    base = node.module or ""
    if node.level:
        package = module.split(".")
        if not _modules()[module].name == "__init__.py":
            package = package[:-1]
        package = package[: len(package) - (node.level - 1)]
        base = ".".join(package + ([base] if base else []))
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        yield sub if sub in _modules() else base


def _walk(module: str, node: ast.AST, in_function: bool) -> Iterator[Import]:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            continue  # annotations only: never runs
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            for target in _targets(module, child):
                yield Import(module, target, child.lineno, in_function)
        yield from _walk(module, child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                                          ast.Lambda)))


@cache
def imports() -> tuple[Import, ...]:
    """Every import statement of the package, resolved."""
    found: list[Import] = []
    for module, path in _modules().items():
        found += _walk(module, ast.parse(path.read_text(), filename=str(path)), False)
    return tuple(found)


def _with_parents(target: str) -> list[str]:
    """Importing ``a.b.c`` runs ``a``, ``a.b`` and ``a.b.c``."""
    parts = target.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


@cache
def loads_heavy(module: str) -> bool:
    """Whether importing ``module`` (third-party or codesign) loads a :data:`HEAVY` package."""
    seen: set[str] = set()
    stack = [module]
    while stack:
        current = stack.pop()
        for name in _with_parents(current):
            if name in seen:
                continue
            seen.add(name)
            if name.split(".")[0] in HEAVY:
                return True
            if name in _modules():
                stack += [i.target for i in imports() if i.module == name and not i.in_function]
    return False


def lazy_imports_of_light_modules() -> list[Import]:
    """Imports inside functions whose target loads nothing heavy (what must move to the top)."""
    return [i for i in imports() if i.in_function and not loads_heavy(i.target)]


def cycles() -> list[list[str]]:
    """Strongly connected groups of codesign modules over every import (Tarjan's algorithm)."""
    edges: dict[str, set[str]] = {m: set() for m in _modules()}
    for i in imports():
        for name in _with_parents(i.target):
            if name in edges and name != i.module and not i.module.startswith(name + "."):
                edges[i.module].add(name)  # a module's own packages are already running when it is imported
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(edges)))

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return groups


def test_import_linter_layers_contract_is_kept():
    pytest.importorskip("importlinter")
    proc = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
                           "sys.exit(lint_imports_command())"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "layers KEPT" in proc.stdout


def test_no_module_is_part_of_an_import_cycle():
    assert cycles() == []


def test_functions_import_only_heavy_modules():
    lazy = [f"{_modules()[i.module].relative_to(REPO)}:{i.line} imports {i.target}"
            for i in lazy_imports_of_light_modules()]
    assert lazy == [], "imports inside functions of modules that load nothing heavy (move them to the top):\n" + \
        "\n".join(lazy)


def test_the_heavy_check_tells_heavy_from_light():
    """The rule's own check: a codesign module that loads MuJoCo at its top is heavy, the error module
    and the standard library are not (so the function-import test could fail)."""
    assert loads_heavy("mujoco") and loads_heavy("codesign.sim.robot")
    assert not loads_heavy("codesign.errors") and not loads_heavy("json")


def test_the_cycle_check_finds_a_cycle(monkeypatch):
    fake = (Import("codesign.a", "codesign.b", 1, True), Import("codesign.b", "codesign.a", 1, False))
    monkeypatch.setattr(sys.modules[__name__], "imports", lambda: fake)
    monkeypatch.setattr(sys.modules[__name__], "_modules", lambda: {"codesign.a": Path("a.py"),
                                                                   "codesign.b": Path("b.py")})
    assert cycles() == [["codesign.a", "codesign.b"]]
