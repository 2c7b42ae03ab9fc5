"""The package graph the README describes, checked on the source so that it cannot erode.

Data flows one way: ``models -> fmu -> cosim -> studies -> pneumo_cli`` on top of ``common``, the
controller on ``common`` only (it sees numbers, no FMU or model). Inside a package no two modules
import each other, directly or around a loop, and no name a package's ``__init__`` binds hides one
of its modules (``cosim.sweep`` the function over ``cosim/sweep.py`` the module: after
``import cosim.sweep``, ``cosim.sweep.run_sweep`` raised AttributeError).

Every import counts, also those inside functions (a lazy import is still a dependency); imports
under ``if TYPE_CHECKING:`` are annotations only and do not count.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: what each package may import besides itself (the standard library and third parties aside)
ALLOWED = {
    "common": set(),
    "controller": {"common"},
    "models": {"common"},
    "fmu": {"common", "models"},
    "cosim": {"common", "models", "fmu", "controller"},
    "studies": {"common", "models", "fmu", "controller", "cosim"},
    "pneumo_cli": {"common", "models", "fmu", "controller", "cosim", "studies"},
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in ALLOWED:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _import_nodes(tree: ast.AST):
    """Every Import/ImportFrom of ``tree``, at any depth, except under ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                stack.extend(child.orelse)
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child
            stack.append(child)


def imports_of(name: str) -> set[str]:
    """The project modules (or packages) that module ``name`` imports."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in _import_nodes(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module
            # ``from pkg import mod`` depends on pkg.mod; ``from pkg import func`` on pkg
            targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in MODULES else src for a in node.names]
        for t in targets:
            while t and t not in MODULES and "." in t:
                t = t.rsplit(".", 1)[0]  # import a.b.c of a function c: a.b
            if t in MODULES and t != name:
                out.add(t)
    return out


GRAPH = {name: imports_of(name) for name in MODULES}


def _top(name: str) -> str:
    return name.split(".")[0]


def test_the_graph_sees_the_packages():
    """The checks below are not vacuous: every package is found and known edges are seen."""
    assert {_top(m) for m in MODULES} == set(ALLOWED)
    assert "cosim.master" in GRAPH["cosim.runner"] or "cosim.isolation" in GRAPH["cosim.runner"]
    assert "cosim.runner" in GRAPH["studies.report"]           # a lazy import inside a function
    assert "models.linearization" not in GRAPH["models.discretize"]  # only under TYPE_CHECKING


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_layering(package):
    """A package imports only the packages below it (README: the package table)."""
    bad = sorted(f"{m} -> {t}" for m, ts in GRAPH.items() if _top(m) == package
                 for t in ts if _top(t) != package and _top(t) not in ALLOWED[package])
    assert not bad, f"imports against the layering {ALLOWED[package]}: {bad}"


def _cycle(nodes: set[str], edges: dict[str, set[str]]) -> list[str] | None:
    """One import cycle among ``nodes`` (a list of modules, first repeated last), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(n):
        state[n] = 1
        path.append(n)
        for t in sorted(edges[n] & nodes):
            if state.get(t) == 1:
                return path[path.index(t):] + [t]
            if t not in state:
                found = visit(t)
                if found:
                    return found
        path.pop()
        state[n] = 2
        return None

    for n in sorted(nodes):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_cycle_finder_finds_a_cycle():
    assert _cycle({"a", "b", "c"}, {"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a", "b"}, {"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_no_cycle_inside_a_package(package):
    """No module of ``package`` imports, through others of it, a module that imports it. A
    package's ``__init__`` (which gathers the API from its modules) is left out: its modules
    never import it back (``from . import x`` is the module x)."""
    nodes = {m for m in MODULES if _top(m) == package and m != package}
    assert not any(package in GRAPH[m] for m in nodes), \
        f"a module of {package} imports {package}/__init__.py: {sorted(m for m in nodes if package in GRAPH[m])}"
    cycle = _cycle(nodes, GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("package", sorted(m for m, p in MODULES.items() if p.name == "__init__.py"))
def test_no_name_shadows_a_module(package):
    """No name bound in a package's ``__init__`` is also one of its modules or sub-packages."""
    path = MODULES[package]
    tree = ast.parse(path.read_text())
    bound = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            is_sub = isinstance(node, ast.ImportFrom) and node.level == 1 and node.module is None
            bound |= {a.asname or a.name.split(".")[0] for a in node.names if not (is_sub and a.asname is None)}
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, ast.Assign):
            bound |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    children = {m.rsplit(".", 1)[1] for m in MODULES if m.rsplit(".", 1)[0] == package and m != package}
    assert not bound & children, f"{package}/__init__.py binds {sorted(bound & children)}, also its modules' names"
