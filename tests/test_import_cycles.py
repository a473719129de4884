"""No import cycle among the project's modules (issues 23, 35).

The graph is ``scripts/architecture_graph.py``'s: every ``import`` statement of ``solver/``,
``smahc_env/``, ``agents/`` and ``smahc/`` read with :mod:`ast` (no module is imported), an
edge "module A imports module B" between the project's own modules. The test fails on every
strongly connected component of more than one module (or a module importing itself), naming
the modules and the ``file:line`` of each edge.

Two graphs are checked:

* module-level imports only (what runs when a module is imported: a cycle here breaks as
  soon as the import order changes);
* every import, including those deferred into a function body and the type-only ones under
  ``if TYPE_CHECKING:`` (a deferred or a type-only import hides a cycle from the
  interpreter but not from the reader: the two modules still depend on each other and
  cannot be understood, tested or moved one without the other).

``import a.b.c`` is an edge to ``a.b.c``; ``from a.b import c`` an edge to ``a.b.c`` when
that is a module, else to ``a.b``. The implicit import of a module's parent packages is not
an edge (the project's package ``__init__`` files import nothing heavy; an explicit
``from solver import x`` is). Imports by name at run time (``importlib.import_module``: the
CLI's ``COMMAND_MODULES``, the lazy attributes of ``solver.rom``) are not seen; they point
from a registry down to its entries, which do not import it back.

The three cycles it found when it was written (``agents.evaluate <-> agents.sb3``,
``smahc_env.render <-> smahc_env.vector_env``, ``solver.rom.cache <-> solver.rom.reduce``)
were broken by moving the shared piece down (``agents.saved``, ``smahc_env.layout``,
``solver.rom.model``); ``docs/phase2/plan.md`` has the record. Counting the type-only
imports (issue 35) found a fourth, of seven modules (``smahc_env.viz.recorder`` -> its
``streams_*`` -> ``recorder_state`` -> ``recorder``, for the type of ``RecordingSummary``),
broken by moving that type down into ``smahc_env.viz.summary``.
"""

from __future__ import annotations

from pathlib import Path

from script_loader import load_script

ROOT = Path(__file__).resolve().parents[1]


G = load_script("architecture_graph")


def test_walker_finds_a_planted_cycle(tmp_path):
    """The walker is not blind: a two-module cycle through a deferred import is found, and
    so is one through a type-only import (``if TYPE_CHECKING:``); the module-level graph
    sees neither."""
    for pkg in G.LAYERS:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "solver" / "a.py").write_text("from solver import b\n")
    (tmp_path / "solver" / "b.py").write_text("def f():\n    from .a import x\n")
    (tmp_path / "agents" / "c.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import agents.d\n")
    (tmp_path / "agents" / "d.py").write_text("import agents.c\n")
    edges = G.import_edges(tmp_path)
    assert G.cycles(edges) == [["agents.c", "agents.d"], ["solver.a", "solver.b"]]
    text = G.describe_cycles(G.cycles(edges), edges)
    assert "agents/c.py:3, type-only" in text and "solver/b.py:2, in a function" in text
    module_level = [e for e in edges if not (e.deferred or e.type_only)]
    assert G.cycles(module_level) == []


def test_no_module_level_import_cycle():
    edges = [e for e in G.import_edges() if not (e.deferred or e.type_only)]
    comps = G.cycles(edges)
    assert not comps, "module-level import cycles:\n" + G.describe_cycles(comps, edges)


def test_no_import_cycle_including_deferred_and_type_only_imports():
    edges = G.import_edges()
    comps = G.cycles(edges)
    assert not comps, ("import cycles (deferred and type-only imports included):\n"
                       + G.describe_cycles(comps, edges))
