"""The project's import graph, read with :mod:`ast`, and the diagram of ``docs/architecture.md``.

::

    python scripts/architecture_graph.py            # print the diagram (mermaid)
    python scripts/architecture_graph.py --write    # rewrite it in docs/architecture.md
    python scripts/architecture_graph.py --check    # exit 1 when the committed one differs
    python scripts/architecture_graph.py --edges    # every edge between packages, file:line

The graph: every ``import`` statement of the packages ``solver``, ``smahc_env``, ``agents``
and ``smahc`` (no module is imported), an edge "module A imports module B" between the
project's own modules. ``import a.b.c`` is an edge to ``a.b.c``; ``from a.b import c`` an
edge to ``a.b.c`` when that is a module, else to ``a.b``; relative imports are resolved.
Each edge records where it is (``file:line``), whether it is deferred (inside a function)
and whether it is type-only (under ``if TYPE_CHECKING:``). The implicit import of a
module's parent packages is not an edge; imports by name at run time
(``importlib.import_module``) are not seen.

``tests/test_import_cycles.py`` (no cycle) and ``tests/test_layers.py`` (imports only
downward: ``solver`` <- ``smahc_env`` <- ``agents`` <- ``smahc``; the diagram up to date)
use these functions. The diagram groups the modules by package and subpackage and draws an
arrow ``A --> B`` when a module of ``A`` imports one of ``B``; the deprecated aliases of
:mod:`smahc_env._moved` are left out (they point up on purpose, for one release).
"""

from __future__ import annotations

import argparse
import ast
import functools
import re
import sys
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
#: The project's packages, lowest layer first: each may import only those before it.
LAYERS: tuple[str, ...] = ("solver", "smahc_env", "agents", "smahc")
ARCHITECTURE_DOC = ROOT / "docs" / "architecture.md"
BEGIN = "<!-- architecture_graph.py: begin (generated, do not edit) -->"
END = "<!-- architecture_graph.py: end -->"


class Edge(NamedTuple):
    """``importer`` imports ``imported`` at ``where`` (``file:line``)."""

    importer: str
    imported: str
    where: str
    deferred: bool
    type_only: bool


def module_files(root: Path = ROOT, packages: tuple[str, ...] = LAYERS) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` under ``packages``."""
    out = {}
    for pkg in packages:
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
    """Yield ``(node, deferred, type_only)`` for every import statement of ``tree``."""

    def walk(node, deferred, type_only):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.body:
                    yield from walk_one(sub, deferred, True)
                for sub in child.orelse:
                    yield from walk_one(sub, deferred, type_only)
                continue
            yield from walk_one(child, deferred, type_only)

    def walk_one(node, deferred, type_only):
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, deferred, type_only
            return
        inner = deferred or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef
                                       | ast.Lambda)
        yield from walk(node, inner, type_only)

    yield from walk(tree, False, False)


def import_edges(root: Path = ROOT, packages: tuple[str, ...] = LAYERS) -> tuple[Edge, ...]:
    """Every edge between the modules of ``packages`` (type-only and deferred included).

    Cached per ``(root, packages)`` (the sources are read once per process).
    """
    return _edges(Path(root), tuple(packages))


@functools.lru_cache(maxsize=8)
def _edges(root: Path, packages: tuple[str, ...]) -> tuple[Edge, ...]:
    files = module_files(root, packages)
    edges: list[Edge] = []
    seen = set()
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node, deferred, type_only in _imports(tree):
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
                edge = Edge(name, t, where, deferred, type_only)
                if t in files and edge not in seen:
                    seen.add(edge)
                    edges.append(edge)
    return tuple(edges)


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


def _kind(edge: Edge) -> str:
    return ", ".join(k for k, on in (("in a function", edge.deferred),
                                     ("type-only", edge.type_only)) if on)


def describe_cycles(comps, edges) -> str:
    """The cycles ``comps`` and each of their edges with its ``file:line``."""
    lines = []
    for comp in comps:
        members = set(comp)
        lines.append("cycle: " + " <-> ".join(comp))
        for e in edges:
            if e.importer in members and e.imported in members:
                kind = _kind(e)
                lines.append(f"    {e.importer} -> {e.imported}  ({e.where}"
                             f"{', ' + kind if kind else ''})")
    return "\n".join(lines)


def layer(module: str, layers: tuple[str, ...] = LAYERS) -> int:
    """Index in ``layers`` of the package holding ``module``."""
    return layers.index(module.split(".", 1)[0])


def upward_edges(edges, exempt=(), layers: tuple[str, ...] = LAYERS) -> list[Edge]:
    """The edges from a lower layer to a higher one, except those from modules in ``exempt``."""
    exempt = set(exempt)
    return [e for e in edges if e.importer not in exempt
            and layer(e.imported, layers) > layer(e.importer, layers)]


def describe_edges(edges) -> str:
    """One line per edge: ``importer -> imported  (file:line, kind)``."""
    out = []
    for e in edges:
        kind = _kind(e)
        out.append(f"{e.importer} -> {e.imported}  ({e.where}{', ' + kind if kind else ''})")
    return "\n".join(out)


# ------------------------------------------------------------------------------ the diagram
def group(module: str, subpackages) -> str:
    """The diagram's node of ``module``: its subpackage (one of ``subpackages``, e.g.
    ``solver.rom``) when it is in one, else its top-level package."""
    parts = module.split(".")
    sub = ".".join(parts[:2])
    return sub if sub in subpackages else parts[0]


def _node_id(name: str) -> str:
    return name.replace(".", "_")


def aliases(root: Path = ROOT) -> set[str]:
    """The deprecated alias modules: those that import :mod:`smahc_env._moved`."""
    out = set()
    for e in import_edges(root):
        if e.imported == "smahc_env._moved":
            out.add(e.importer)
    return out


def diagram(root: Path = ROOT) -> str:
    """The mermaid diagram of the packages and subpackages and the imports between them.

    A node per package or subpackage (no module count: a new module changes the diagram
    only when it adds an arrow between two nodes).
    """
    files = module_files(root)
    skip = aliases(root) | {"smahc_env._moved"}
    subs = {m for m, p in files.items() if p.name == "__init__.py" and m.count(".") == 1
            and m not in skip}
    groups: dict[str, int] = {}
    for m in files:
        if m not in skip:
            groups[group(m, subs)] = groups.get(group(m, subs), 0) + 1
    arrows = sorted({(group(e.importer, subs), group(e.imported, subs))
                     for e in import_edges(root)
                     if e.importer not in skip and e.imported not in skip
                     and group(e.importer, subs) != group(e.imported, subs)})
    lines = ["```mermaid", "flowchart TD"]
    for pkg in reversed(LAYERS):
        lines.append(f"    subgraph {pkg}_layer [{pkg}]")
        for g in sorted(g for g in groups if g.split(".")[0] == pkg):
            lines.append(f'        {_node_id(g)}["{g}"]')
        lines.append("    end")
    for a, b in arrows:
        lines.append(f"    {_node_id(a)} --> {_node_id(b)}")
    lines.append("```")
    return "\n".join(lines) + "\n"


def committed_diagram(doc: Path = ARCHITECTURE_DOC) -> str | None:
    """The diagram between the markers of ``doc``, or None when the markers are missing."""
    text = doc.read_text(encoding="utf-8")
    m = re.search(re.escape(BEGIN) + r"\n(.*?)" + re.escape(END), text, re.S)
    return m.group(1) if m else None


def write_diagram(doc: Path = ARCHITECTURE_DOC, root: Path = ROOT) -> bool:
    """Rewrite the diagram between the markers of ``doc``; whether it changed."""
    from solver.io import write_atomic

    text = doc.read_text(encoding="utf-8")
    new = re.sub(re.escape(BEGIN) + r"\n.*?" + re.escape(END),
                 lambda _: f"{BEGIN}\n{diagram(root)}{END}", text, flags=re.S)
    if BEGIN not in text:
        raise SystemExit(f"{doc}: markers {BEGIN!r} ... {END!r} missing")
    if new != text:
        write_atomic(doc, new)
    return new != text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="rewrite docs/architecture.md")
    mode.add_argument("--check", action="store_true", help="exit 1 when it is out of date")
    mode.add_argument("--edges", action="store_true", help="print every edge between packages")
    args = ap.parse_args(argv)
    if args.write:
        print("docs/architecture.md:", "updated" if write_diagram() else "up to date")
        return 0
    if args.check:
        ok = committed_diagram() == diagram()
        print("docs/architecture.md: diagram", "up to date" if ok else
              "OUT OF DATE (python scripts/architecture_graph.py --write)")
        return 0 if ok else 1
    if args.edges:
        edges = [e for e in import_edges() if layer(e.importer) != layer(e.imported)]
        print(describe_edges(edges))
        return 0
    sys.stdout.write(diagram())
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
