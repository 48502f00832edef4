"""The import architecture: no cycles between modules, no lower layer importing a higher one.

Every ``.py`` file of the installed package is read with :mod:`ast` (the packages and
folders of ``[tool.setuptools]`` in ``pyproject.toml``: ``contopt/``, ``solvers/`` as
``contopt.solvers``, ``verification/`` as ``contopt.verification``) and every import is
resolved to a module of the package: ``import a.b``, ``from a import b`` (the module
``a.b`` when that is a module, else ``a``), relative imports, and
``importlib.import_module("a.b")`` with a literal name; at module level *and* inside
functions (an import hidden in a function is still a dependency, only a later one).
Imports of other packages are not edges.

Layers, lowest first (a module may import its own layer or a lower one)::

    core          contopt.* top-level modules but __init__ and cli, and contopt.runtime
    solvers       contopt.solvers.*
    facade        contopt (its __init__: the public API re-exported from core and solvers)
    robot         contopt.robot.*
    sim           contopt.sim.*
    verification  contopt.verification.* (uses sim's scenarios, runs the CLI in processes)
    bench, report contopt.bench.*, contopt.report.* (one layer; neither imports the other)
    sweep         contopt.sweep.* (the same layer: it uses the report's writers and claims)
    cli           contopt.cli

Rules:

``layer``
    The imported module's layer is not above the importer's. ``if TYPE_CHECKING:``
    imports count here: a type annotation naming a higher layer is still a dependency
    of the design.
``bench/report``
    No import between ``contopt.bench`` and ``contopt.report``.
``runtime``
    ``contopt.runtime`` imports nothing of contopt outside itself.
``cycle``
    No cycle in the graph of imports that run (``if TYPE_CHECKING:`` imports excluded:
    they never execute), within a layer or across layers.

What an edge is, for the cycle rule:

* Importing ``a.b.c`` also runs ``a/__init__`` and ``a/b/__init__``; those implicit
  edges to the parent packages are not counted. So a package whose ``__init__``
  re-exports its submodules, and submodules that import their siblings, is no cycle.
* An explicit import of a package (``from contopt.solvers import make_solver``) is an
  edge to its ``__init__``. When that ``__init__`` is only a re-export (nothing but a
  docstring, imports and dunder assignments such as ``__all__``), the import is seen
  through to the submodule that defines the name: ``from contopt.sim import simulate``
  is an edge to ``contopt.sim.runner``. An ``__init__`` that runs code (defines
  functions, registers solvers) is a module of its own, and a submodule importing
  it back is a cycle: importing that submodule first runs the ``__init__``, which
  imports the submodule while it is half-initialised.
* A self-import is no edge. ``importlib.import_module`` with a computed name (the
  loops that discover the modules of ``solvers/backends`` and ``robot/tasks``) cannot
  be read and is skipped; with a literal name it is an edge like any import.

Every violation is printed, not only the first: a layer violation as
``file:line: importer -> imported [rule: detail]``; a cycle as its chain of modules
and, below, the imports that make it, one ``file:line: importer -> imported`` each
(the shortest cycle through each module of a strongly connected component, each
distinct cycle once).
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
TOP = "contopt"

#: Layers, lowest first: (name, rank). bench and report share a rank.
LAYERS = {
    "core": 0,
    "solvers": 1,
    "facade": 2,
    "robot": 3,
    "interop": 3,
    "sim": 4,
    "verification": 5,
    "bench": 6,
    "report": 6,
    "sweep": 6,
    "cli": 7,
}


def layer(module: str) -> str:
    """The layer of a module of contopt."""
    if module == TOP:
        return "facade"
    if module == f"{TOP}.cli":
        return "cli"
    sub = module.split(".")[1]
    if sub == "runtime":
        return "core"
    if sub in LAYERS and sub not in ("core", "facade", "cli"):
        return sub
    if MODULES[module].parent == MODULES[TOP].parent:  # a top-level module
        return "core"
    raise AssertionError(f"{module}: in no layer; add its subpackage to LAYERS")


@dataclass(frozen=True)
class Edge:
    importer: str
    imported: str
    file: str
    line: int
    type_checking: bool
    in_function: bool

    def where(self) -> str:
        return f"{self.file}:{self.line}: {self.importer} -> {self.imported}"


def modules() -> dict[str, Path]:
    """Every module of the installed package, by name, from pyproject's package list."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs: dict[str, str] = setup.get("package-dir", {})
    found: dict[str, Path] = {}
    for package in setup["packages"]:
        base = max((p for p in dirs if package == p or package.startswith(p + ".")), key=len)
        folder = ROOT / dirs[base] / Path(*package[len(base) :].split(".")[1:])
        for path in sorted(folder.glob("*.py")):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            found[name] = path
    return found


MODULES = modules()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


class _Reader(ast.NodeVisitor):
    """The imports of one module, resolved to modules of contopt."""

    def __init__(self, name: str, file: str, is_package: bool) -> None:
        self.name, self.file = name, file
        self.package = name if is_package else name.rpartition(".")[0]
        self.edges: list[Edge] = []
        self._tc = 0
        self._fn = 0

    def _add(self, target: str | None, node: ast.stmt | ast.expr) -> None:
        target = _known(target)
        if target is None or target == self.name:
            return
        edge = Edge(self.name, target, self.file, node.lineno, self._tc > 0, self._fn > 0)
        if edge not in self.edges:
            self.edges.append(edge)

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            self._tc += 1
            for stmt in node.body:
                self.visit(stmt)
            self._tc -= 1
            for stmt in node.orelse:
                self.visit(stmt)
        else:
            self.generic_visit(node)

    def _function(self, node: ast.AST) -> None:
        self._fn += 1
        self.generic_visit(node)
        self._fn -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name, node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = self.absolute(node)
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            if sub in MODULES:
                self._add(sub, node)
            else:
                self._add(see_through(base, alias.name), node)

    def visit_Call(self, node: ast.Call) -> None:
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        if name in ("import_module", "__import__") and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                self._add(arg.value, node)
        self.generic_visit(node)

    def absolute(self, node: ast.ImportFrom) -> str:
        if not node.level:
            return node.module or ""
        parts = self.package.split(".")
        base = ".".join(parts[: len(parts) - node.level + 1])
        return f"{base}.{node.module}" if node.module else base


def _known(target: str | None) -> str | None:
    """The module of contopt that ``target`` names (its longest known prefix), or None."""
    if not target or not (target == TOP or target.startswith(TOP + ".")):
        return None
    while target not in MODULES:
        target = target.rpartition(".")[0]
    return target


@cache
def tree(module: str) -> ast.Module:
    return ast.parse(MODULES[module].read_text(), str(MODULES[module]))


@cache
def reexport_only(module: str) -> bool:
    """An ``__init__`` made of a docstring, imports and dunder assignments only."""
    if MODULES[module].stem != "__init__":
        return False
    for stmt in tree(module).body:
        if isinstance(stmt, ast.Import | ast.ImportFrom):
            continue
        if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
            continue
        if isinstance(stmt, ast.Assign | ast.AnnAssign):
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
            if all(isinstance(t, ast.Name) and t.id.startswith("__") for t in targets):
                continue
        if isinstance(stmt, ast.If) and _is_type_checking(stmt.test):
            continue
        return False
    return True


def see_through(package: str, name: str, depth: int = 0) -> str:
    """The module that defines ``name`` imported from ``package``: ``package`` itself,
    unless it is a re-export-only ``__init__`` that imports ``name`` from a submodule."""
    target = _known(package)
    if target is None or not reexport_only(target) or depth > 10:
        return package
    reader = _Reader(target, "", True)
    for stmt in tree(target).body:
        if isinstance(stmt, ast.ImportFrom):
            for alias in stmt.names:
                if (alias.asname or alias.name) == name:
                    base = reader.absolute(stmt)
                    if f"{base}.{alias.name}" in MODULES:
                        return f"{base}.{alias.name}"
                    return see_through(base, alias.name, depth + 1)
    return package


def read(name: str, source: str, file: str = "", is_package: bool = False) -> list[Edge]:
    """The imports of ``source``, read as the module ``name``."""
    reader = _Reader(name, file or name, is_package)
    reader.visit(ast.parse(source, file or name))
    return reader.edges


@cache
def edges() -> tuple[Edge, ...]:
    """Every import of every module of the package."""
    out: list[Edge] = []
    for name, path in MODULES.items():
        file = str(path.relative_to(ROOT))
        out += read(name, path.read_text(), file, path.stem == "__init__")
    return tuple(out)


def layer_violations(graph: Sequence[Edge]) -> Iterator[str]:
    """The imports that break the ``layer``, ``bench/report`` and ``runtime`` rules."""
    for e in graph:
        a, b = layer(e.importer), layer(e.imported)
        tags = [
            t
            for t, on in (("TYPE_CHECKING", e.type_checking), ("in a function", e.in_function))
            if on
        ]
        note = f" ({', '.join(tags)})" if tags else ""
        if LAYERS[b] > LAYERS[a]:
            yield f"{e.where()} [layer: {a} imports the higher {b}]{note}"
        elif {a, b} == {"bench", "report"}:
            yield f"{e.where()} [bench/report: {a} imports {b}]{note}"
        if e.importer.startswith(f"{TOP}.runtime") and not e.imported.startswith(f"{TOP}.runtime"):
            yield f"{e.where()} [runtime: contopt.runtime imports {b}]{note}"


def cycles(all_edges: Sequence[Edge]) -> list[list[Edge]]:
    """The strongly connected components of the run-time import graph, each as its edges."""
    graph: dict[str, list[Edge]] = {}
    for e in all_edges:
        graph.setdefault(e.imported, [])
        if not e.type_checking:
            graph.setdefault(e.importer, []).append(e)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []
    counter = 0

    def visit(v: str) -> None:  # Tarjan
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for e in graph[v]:
            w = e.imported
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [
        sorted((e for v in comp for e in graph[v] if e.imported in comp), key=Edge.where)
        for comp in sorted(components, key=sorted)
    ]


def shortest_cycle(start: str, component: list[Edge]) -> list[Edge]:
    """A shortest cycle through ``start`` made of the edges of ``component``."""
    out: dict[str, list[Edge]] = {}
    for e in component:
        out.setdefault(e.importer, []).append(e)
    paths: dict[str, list[Edge]] = {start: []}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for e in out.get(v, []):
                if e.imported == start:
                    return [*paths[v], e]
                if e.imported not in paths:
                    paths[e.imported] = [*paths[v], e]
                    nxt.append(e.imported)
        frontier = nxt
    raise AssertionError(f"no cycle through {start}")


def cycle_violations(graph: Sequence[Edge]) -> Iterator[str]:
    """One entry per distinct shortest cycle through each module of a component."""
    for component in cycles(graph):
        seen: set[frozenset[tuple[str, str]]] = set()
        for start in sorted({e.importer for e in component}):
            cycle = shortest_cycle(start, component)
            key = frozenset((e.importer, e.imported) for e in cycle)
            if key in seen:
                continue
            seen.add(key)
            chain = " -> ".join([cycle[0].importer, *(e.imported for e in cycle)])
            lines = [
                f"    {e.where()}" + (" (in a function)" if e.in_function else "") for e in cycle
            ]
            yield f"[cycle: {chain}]\n" + "\n".join(lines)


def _fail(what: str, found: list[str]) -> None:
    if found:
        pytest.fail(f"{len(found)} {what}:\n" + "\n".join(found), pytrace=False)


def test_the_package_is_read():
    assert len(MODULES) > 50 and {TOP, f"{TOP}.cli", f"{TOP}.solvers.registry"} <= set(MODULES)
    assert {layer(m) for m in MODULES} == set(LAYERS)
    got = {(e.importer, e.imported) for e in edges()}
    assert (f"{TOP}.solvers", f"{TOP}.solvers.registry") in got


def test_imports_are_resolved():
    """In functions, relative, dynamic, ``from package import module``, TYPE_CHECKING,
    the see-through of a re-export-only ``__init__``; other packages are no edge."""
    source = """
import numpy, contopt.stack
from contopt.solvers import backends, make_solver
from ..solvers import registry
from . import runner
from .scenario import Scenario
from typing import TYPE_CHECKING
if TYPE_CHECKING:
    from contopt.report.build import Plan
def f():
    from contopt.sim import simulate
    import importlib
    importlib.import_module("contopt.bench.common")
    importlib.import_module(f"contopt.{f}")
"""
    got = {e.imported: e for e in read(f"{TOP}.sim.loop", source)}
    assert set(got) == {
        f"{TOP}.stack",
        f"{TOP}.solvers.backends",  # a submodule: that module
        f"{TOP}.solvers",  # a name of a package that runs code: its __init__
        f"{TOP}.solvers.registry",
        f"{TOP}.sim.runner",  # from . import runner; from contopt.sim import simulate
        f"{TOP}.sim.scenario",
        f"{TOP}.report.build",
        f"{TOP}.bench.common",
    }
    assert got[f"{TOP}.report.build"].type_checking
    assert got[f"{TOP}.bench.common"].in_function and not got[f"{TOP}.stack"].in_function
    assert reexport_only(f"{TOP}.sim") and not reexport_only(f"{TOP}.solvers")


def _edges(*pairs: tuple[str, str], type_checking: bool = False) -> list[Edge]:
    return [Edge(a, b, "x.py", i, type_checking, False) for i, (a, b) in enumerate(pairs)]


def test_the_rules_catch_what_they_must():
    bad = _edges(
        (f"{TOP}.stack", f"{TOP}.sim.loop"),  # core -> sim
        (f"{TOP}.solvers.qp", TOP),  # solvers -> facade
        (f"{TOP}.bench.common", f"{TOP}.report.write"),
        (f"{TOP}.report.write", f"{TOP}.bench.common"),
        (f"{TOP}.runtime.processes", f"{TOP}.exceptions"),
    ) + _edges((f"{TOP}.robot.model", f"{TOP}.sim.loop"), type_checking=True)
    found = list(layer_violations(bad))
    assert len(found) == 6, found
    good = _edges(
        (TOP, f"{TOP}.solvers"),
        (f"{TOP}.robot.model", TOP),
        (f"{TOP}.report.build", f"{TOP}.verification.runner"),
        (f"{TOP}.cli", f"{TOP}.report"),
        (f"{TOP}.runtime", f"{TOP}.runtime.processes"),
    )
    assert not list(layer_violations(good))
    ring = _edges(("a", "b"), ("b", "c"), ("c", "a"), ("c", "d"))
    assert [sorted({e.importer for e in c}) for c in cycles(ring)] == [["a", "b", "c"]]
    assert len(list(cycle_violations(ring))) == 1
    assert not cycles(_edges(("a", "b")) + _edges(("b", "a"), type_checking=True))


def test_no_lower_layer_imports_a_higher_one():
    _fail(
        "import(s) break the layers (core <- solvers <- facade <- robot <- sim "
        "<- verification <- bench | report <- cli)",
        list(layer_violations(edges())),
    )


def test_no_import_cycles():
    _fail("import cycle(s)", list(cycle_violations(edges())))
