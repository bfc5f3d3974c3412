"""The package layout: every module imports, there is no import cycle, library code never imports a CLI.

The graph is built from the source with :mod:`ast` and holds *every* import statement of a module,
module level and function local alike (a function-local import is still a dependency: it only defers
the cycle); imports under ``if TYPE_CHECKING:`` are annotations and are left out.  ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``.

One kind of edge is left out on purpose: a function-local import of a package's ``_builtin`` module.
That is a registry loading its built-in entries (``camgeo.cameras.base`` -> ``camgeo.cameras._builtin``),
the same path a plugin takes; the built-ins depend on the registry, not the other way round.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path
from typing import Dict, List, Set, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("camgeo", "dac_models")


def _module_files() -> Dict[str, Path]:
    out: Dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _module_files()


def _resolve(mod: str, is_pkg: bool, level: int, target: str) -> str:
    if level == 0:
        return target
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _edges(mod: str, path: Path) -> List[Tuple[str, bool]]:
    """``(imported module, function local)`` for every import in ``mod`` that lands in our packages."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    is_pkg = path.name == "__init__.py"
    local: Set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            local.update(id(n) for n in ast.walk(node) if n is not node)
    typing_only: Set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            typing_only.update(id(n) for b in node.body for n in ast.walk(b))
    out: List[Tuple[str, bool]] = []
    for node in ast.walk(tree):
        names: List[str] = []
        if id(node) in typing_only:
            continue  # annotations only: never imported at run time
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(mod, is_pkg, node.level, node.module or "")
            for a in node.names:
                sub = f"{base}.{a.name}"
                names.append(sub if sub in MODULES else base)
        for name in names:
            # "import a.b.c" makes a dependency on the deepest module of ours it names
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != mod:
                out.append((name, id(node) in local))
    return out


def _graph() -> Dict[str, Set[str]]:
    graph: Dict[str, Set[str]] = {m: set() for m in MODULES}
    for mod, path in MODULES.items():
        for dst, in_function in _edges(mod, path):
            if in_function and dst.rsplit(".", 1)[-1] == "_builtin":
                continue  # a registry loading its built-ins (see the module docstring)
            graph[mod].add(dst)
    return graph


def _cycles(graph: Dict[str, Set[str]]) -> List[List[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    on: Set[str] = set()
    comps: List[List[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def _is_cli(mod: str) -> bool:
    """A command-line module: ``...cli``, anything inside a ``cli`` package, or a ``__main__``."""
    parts = mod.split(".")
    return "cli" in parts or parts[-1] == "__main__"


def test_the_checker_sees_a_cycle_and_a_function_local_import():
    # the graph itself must be able to fail: a known function-local edge, and a synthetic cycle
    assert ("dac_models.demo", True) in _edges("dac_models.cli.demo", MODULES["dac_models.cli.demo"])
    assert ("camgeo.cameras.base", False) in _edges("camgeo.cameras.pinhole", MODULES["camgeo.cameras.pinhole"])
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_no_library_module_imports_a_cli_module():
    bad = []
    for mod, deps in _graph().items():
        if _is_cli(mod):
            continue
        for dst in deps:
            if not _is_cli(dst):
                continue
            # a package re-exporting its own entry point (``dac_models.train.main``) keeps old paths working
            if MODULES[mod].name == "__init__.py" and dst.rpartition(".")[0] == mod:
                continue
            bad.append(f"{mod} imports {dst}")
    assert bad == []


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if not m.endswith("__main__")))
def test_every_module_imports(mod):
    if mod.startswith("dac_models"):
        pytest.importorskip("torch")
    importlib.import_module(mod)


#: dac_models modules that may import torch at module top level: the network itself.
_TORCH_TOP_LEVEL = ("dac_models.backbones", "dac_models.heads", "dac_models.ops", "dac_models.model",
                    "dac_models.losses", "dac_models.weights.official", "dac_models.export.graph")


def _top_level_torch_imports(path: Path) -> List[int]:
    """Line numbers of module-level ``import torch`` / ``from torch ...`` (TYPE_CHECKING blocks left out)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    lines: List[int] = []

    def visit(body: List[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "torch" for a in node.names):
                lines.append(node.lineno)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "torch":
                lines.append(node.lineno)
            elif isinstance(node, ast.If) and "TYPE_CHECKING" not in ast.unparse(node.test):
                visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                for h in node.handlers:
                    visit(h.body)
                visit(node.orelse)
                visit(node.finalbody)

    visit(tree.body)
    return lines


def test_torch_only_at_top_level_of_network_modules():
    # docs/contributing.md, "The torch-import rule"
    allowed = [m for m in MODULES if any(m == a or m.startswith(a + ".") for a in _TORCH_TOP_LEVEL)]
    assert "dac_models.model" in allowed and _top_level_torch_imports(MODULES["dac_models.model"])
    bad = [f"{mod}:{line}" for mod, path in MODULES.items() if mod not in allowed
           for line in _top_level_torch_imports(path)]
    assert bad == []
