# SPDX-License-Identifier: Apache-2.0
"""Imports run one way (docs: DESIGN.md, "Layering"): every module imports on its own in a fresh interpreter, in
any order; the module-level imports of sphere_newton form no cycle, between modules or between its
subpackages; sph/ and cloth/ know only Newton, Warp and NumPy (and never each other)."""

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"sphere_newton": ROOT / "sphere_newton", "sphere_envs": ROOT / "envs" / "sphere_envs"}


def module_files() -> dict[str, Path]:
    """Module name -> file of every module of the two packages."""
    out = {}
    for package, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


MODULES = module_files()
OPTIONAL = {"sphere_envs.sb3": "stable_baselines3"}
"""Modules of an optional extra (``.[rl]``) and the package they need: imported only where it is installed."""


def imports_of(name: str, path: Path, module_level: bool) -> set[str]:
    """Absolute names of what ``name`` imports (all of them, or only those run at import time: not inside
    functions, classes or ``if TYPE_CHECKING:``). ``from .a import b`` yields ``pkg.a`` and, if ``pkg.a.b`` is a
    module, that too."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(nodes):
        for node in nodes:
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module
                found.add(target)
                found.update(f"{target}.{alias.name}" for alias in node.names if f"{target}.{alias.name}" in MODULES)
            elif module_level and isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            elif module_level and isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                visit(node.orelse)
            else:
                visit(ast.iter_child_nodes(node))

    visit(tree.body)
    return found


def run_imports(names: list[str]) -> subprocess.CompletedProcess:
    code = "import importlib, sys\nfor name in sys.argv[1:]:\n    importlib.import_module(name)\n"
    return subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("order", ["alphabetical", "reverse"])
def test_every_module_imports_in_a_fresh_interpreter(order):
    missing = {m for m, dep in OPTIONAL.items() if importlib.util.find_spec(dep) is None}
    names = sorted(set(MODULES) - missing, reverse=order == "reverse")
    result = run_imports(names)
    assert result.returncode == 0, result.stderr[-4000:]


def test_module_imports_form_no_cycle():
    # a package is imported before its modules: importing it from one of them (``from . import x``) is no edge
    graph = {
        name: {m for m in imports_of(name, path, module_level=True)
               if m in MODULES and m != name and not name.startswith(m + ".")}
        for name, path in MODULES.items()
    }
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_subpackages_import_one_way():
    """Between the subpackages of sphere_newton (sph, cloth, coupling, scene, validation, bench, viz, and the
    top-level modules) the module-level imports form no cycle: e.g. scene and bench do not import each other."""

    def part(module: str) -> str:
        pieces = module.split(".")
        return ".".join(pieces[:2])

    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        if not name.startswith("sphere_newton."):
            continue
        src = part(name)
        for m in imports_of(name, path, module_level=True):
            if m.startswith("sphere_newton.") and m in MODULES and part(m) != src:
                graph.setdefault(src, set()).add(part(m))
    cycle = find_cycle(graph)
    assert cycle is None, "subpackage import cycle: " + " -> ".join(cycle)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def dfs(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if state.get(nxt) is None:
                found = dfs(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = dfs(node)
            if found:
                return found
    return None


def all_imports_under(folder: str) -> dict[str, set[str]]:
    """Every import (function-local ones too) of each module under ``sphere_newton/<folder>``."""
    prefix = f"sphere_newton.{folder}"
    return {name: imports_of(name, path, module_level=False) for name, path in MODULES.items()
            if name == prefix or name.startswith(prefix + ".")}


@pytest.mark.parametrize(
    ("folder", "forbidden"),
    [
        ("sph", ("coupling", "scene", "cloth", "viz", "bench", "validation", "cli")),
        ("cloth", ("sph", "coupling", "scene", "viz", "bench", "validation", "cli")),
    ],
)
def test_solvers_know_newton_warp_numpy_only(folder, forbidden):
    bad = []
    for name, imported in all_imports_under(folder).items():
        for m in imported:
            if m.startswith("sphere_envs") or any(
                m == f"sphere_newton.{f}" or m.startswith(f"sphere_newton.{f}.") for f in forbidden
            ):
                bad.append(f"{name} imports {m}")
    assert not bad, "\n".join(bad)


def test_collider_gather_is_neutral():
    """The shared collider gather imports only Newton, Warp, NumPy and the standard library."""
    imported = imports_of("sphere_newton.colliders", MODULES["sphere_newton.colliders"], module_level=False)
    ours = sorted(m for m in imported if m.startswith(("sphere_newton", "sphere_envs")))
    assert not ours, ours
