"""No import cycle among the project's modules (issue 23).

The test walks every ``import`` statement of ``solver/``, ``smahc_env/`` and ``agents/``
with :mod:`ast` (no module is imported), builds the graph "module A imports module B" of the
project's own modules and fails on every strongly connected component of more than one
module (or a module importing itself), naming the modules and the ``file:line`` of each edge.

Two graphs are checked:

* module-level imports only (what runs when a module is imported: a cycle here breaks as
  soon as the import order changes);
* every import, including those deferred into a function body (a deferred import hides a
  cycle from the interpreter but not from the reader: the two modules still depend on each
  other and cannot be understood, tested or moved one without the other).

Imports under ``if TYPE_CHECKING:`` are ignored (they never run). ``import a.b.c`` is an
edge to ``a.b.c``; ``from a.b import c`` an edge to ``a.b.c`` when that is a module, else to
``a.b``. The implicit import of a module's parent packages is not an edge (the project's
package ``__init__`` files import nothing heavy; an explicit ``from solver import x`` is).
Imports by name at run time (``importlib.import_module``: the CLI's ``COMMAND_MODULES``, the
lazy attributes of ``solver.rom``) are not seen; they point from a registry down to its
entries, which do not import it back.

The three cycles it found when it was written (``agents.evaluate <-> agents.sb3``,
``smahc_env.render <-> smahc_env.vector_env``, ``solver.rom.cache <-> solver.rom.reduce``)
were broken by moving the shared piece down (``agents.saved``, ``smahc_env.layout``,
``solver.rom.model``); ``docs/phase2/plan.md`` has the record.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("solver", "smahc_env", "agents", "smahc")


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` under the project's packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Yield ``(node, deferred)`` for every import statement, skipping TYPE_CHECKING blocks."""

    def walk(node, deferred):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.orelse:
                    yield from walk_one(sub, deferred)
                continue
            yield from walk_one(child, deferred)

    def walk_one(node, deferred):
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, deferred
            return
        inner = deferred or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef
                                       | ast.Lambda)
        yield from walk(node, inner)

    yield from walk(tree, False)


def import_edges(root: Path = ROOT) -> list[tuple[str, str, str, bool]]:
    """Every edge ``(importer, imported, "file:line", deferred)`` between project modules."""
    files = module_files(root)
    edges = []
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node, deferred in _imports(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                for a in node.names:
                    sub = f"{mod}.{a.name}"
                    targets.append(sub if sub in files else mod)
            where = f"{path.relative_to(root).as_posix()}:{node.lineno}"
            for t in targets:
                if t in files and (name, t, where, deferred) not in edges:
                    edges.append((name, t, where, deferred))
    return edges


def cycles(edges) -> list[list[str]]:
    """Strongly connected components with more than one module, or a self-import (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for a, b, *_ in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph[v]:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(out)


def describe(comps, edges) -> str:
    lines = []
    for comp in comps:
        members = set(comp)
        lines.append("cycle: " + " <-> ".join(comp))
        for a, b, where, deferred in edges:
            if a in members and b in members:
                lines.append(f"    {a} -> {b}  ({where}{', in a function' if deferred else ''})")
    return "\n".join(lines)


def test_walker_finds_a_planted_cycle(tmp_path):
    """The walker is not blind: a two-module cycle through a deferred import is found, one
    through a TYPE_CHECKING import is not."""
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "solver" / "a.py").write_text("from solver import b\n")
    (tmp_path / "solver" / "b.py").write_text("def f():\n    from .a import x\n")
    (tmp_path / "agents" / "c.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import agents.d\n")
    (tmp_path / "agents" / "d.py").write_text("import agents.c\n")
    edges = import_edges(tmp_path)
    assert cycles(edges) == [["solver.a", "solver.b"]]
    assert cycles([e for e in edges if not e[3]]) == []


def test_no_module_level_import_cycle():
    edges = [e for e in import_edges() if not e[3]]
    comps = cycles(edges)
    assert not comps, "module-level import cycles:\n" + describe(comps, edges)


def test_no_import_cycle_including_deferred_imports():
    edges = import_edges()
    comps = cycles(edges)
    assert not comps, "import cycles (deferred imports included):\n" + describe(comps, edges)
