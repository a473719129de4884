"""Imports go only downward: ``solver`` <- ``smahc_env`` <- ``agents`` <- ``smahc`` (issue 35).

The graph is ``scripts/architecture_graph.py``'s (:mod:`ast`, no module imported): every
import of the four packages, type-only imports (``if TYPE_CHECKING:``) and imports deferred
into a function COUNTED. A module may import its own package and the packages below it; an
edge to a higher layer fails, named with its ``file:line``. Cycles are
``tests/test_import_cycles.py``'s.

The only upward edges allowed are those of the deprecated aliases at the old paths
(``smahc_env.cli`` -> ``smahc.cli``, ...), listed here by name in :data:`ALIASES`; a test
checks that this list is exactly the set of alias modules on disk and the set of
:data:`smahc_env._moved.MOVED`, that each alias imports only its new module, that nothing
in the project, its tests or its scripts imports an alias, and that ``import smahc_env``
loads none of them.

Also here: the diagram of ``docs/architecture.md`` is the one the imports give today, and
the newcomer's path of that page can be read in order (no module on it imports, directly
or through others, a module listed after it).
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

from script_loader import load_script

ROOT = Path(__file__).resolve().parents[1]


G = load_script("architecture_graph")

#: The deprecated aliases (issue 35, for one release), the only modules allowed to import
#: upward (each its new module in ``smahc``).
ALIASES = (
    "smahc_env.cli", "smahc_env.sweep", "smahc_env.figures", "smahc_env.plots",
    "smahc_env.stability_plot", "smahc_env.processes",
    "smahc_env.commands", "smahc_env.commands.agents", "smahc_env.commands.compile",
    "smahc_env.commands.fe", "smahc_env.commands.flutter", "smahc_env.commands.full_order",
    "smahc_env.commands.info", "smahc_env.commands.reproduce", "smahc_env.commands.rom",
    "smahc_env.commands.sma", "smahc_env.commands.sweep", "smahc_env.commands.time_map",
    "smahc_env.reproduce", "smahc_env.reproduce.classical", "smahc_env.reproduce.fullorder",
    "smahc_env.reproduce.jobs", "smahc_env.reproduce.maps", "smahc_env.reproduce.paper",
    "smahc_env.reproduce.report", "smahc_env.reproduce.romfamily",
    "smahc_env.reproduce.rows", "smahc_env.reproduce.settings",
    "smahc_env.reproduce.targets", "smahc_env.reproduce.timemap",
    "smahc_env.reproduce.trends",
)


#: files whose text names the old paths because they describe the aliases
TEXT_EXEMPT = ("smahc_env/__init__.py", "smahc_env/_moved.py", "tests/test_layers.py",
               "scripts/check_move_equality.py")


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    for pkg in G.LAYERS:
        (tmp_path / pkg).mkdir(exist_ok=True)
        (tmp_path / pkg / "__init__.py").write_text("")
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path


# ------------------------------------------------------------------------ the check can fail
def test_layer_check_finds_planted_upward_edges(tmp_path):
    """A synthetic tree with three upward edges (a module-level one, a type-only one, a
    deferred relative one) and one allowed downward edge: the three are found, with their
    ``file:line`` and kind, the downward one is not; an exempt module is skipped only when
    named."""
    root = _plant(tmp_path, {
        "solver/core.py": "import numpy\n",
        "solver/rom/__init__.py": "",
        "solver/rom/model.py": ("from typing import TYPE_CHECKING\n"
                                "if TYPE_CHECKING:\n"
                                "    from smahc_env.env import Env\n"),
        "smahc_env/env.py": "from solver import core\n\ndef f():\n    from agents import ctl\n",
        "agents/ctl.py": "import smahc.cli\nimport smahc_env.env\n",
        "smahc/cli.py": "from agents import ctl\n",
    })
    edges = G.import_edges(root)
    up = G.upward_edges(edges)
    found = {(e.importer, e.imported, e.where, e.deferred, e.type_only) for e in up}
    assert found == {
        ("solver.rom.model", "smahc_env.env", "solver/rom/model.py:3", False, True),
        ("smahc_env.env", "agents.ctl", "smahc_env/env.py:4", True, False),
        ("agents.ctl", "smahc.cli", "agents/ctl.py:1", False, False),
    }, found
    text = G.describe_edges(up)
    assert "solver/rom/model.py:3, type-only" in text
    assert "smahc_env/env.py:4, in a function" in text
    assert {e.importer for e in G.upward_edges(edges, exempt=("agents.ctl",))} == {
        "solver.rom.model", "smahc_env.env"}


def test_walker_finds_a_type_only_cycle_between_layers(tmp_path):
    """A type-only import closing a cycle across two packages is both an upward edge and a
    cycle (the cycle test counts it too)."""
    root = _plant(tmp_path, {
        "smahc_env/a.py": ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                           "    from agents.b import B\n"),
        "agents/b.py": "from smahc_env.a import A\n",
    })
    edges = G.import_edges(root)
    assert G.cycles(edges) == [["agents.b", "smahc_env.a"]]
    assert [(e.importer, e.type_only) for e in G.upward_edges(edges)] == [("smahc_env.a", True)]


def test_planted_diagram(tmp_path):
    """The diagram draws one node per package or subpackage and one arrow per pair of nodes
    with an import between them, and leaves the aliases out."""
    root = _plant(tmp_path, {
        "solver/rom/__init__.py": "",
        "solver/rom/x.py": "import solver\n",
        "agents/a.py": "from solver.rom import x\n",
        "smahc_env/_moved.py": "",
        "smahc_env/cli.py": "import smahc.cli\nfrom smahc_env._moved import reexport\n",
        "smahc/cli.py": "import agents.a\n",
    })
    d = G.diagram(root)
    assert 'solver_rom["solver.rom"]' in d and 'smahc_env["smahc_env"]' in d
    assert "agents --> solver_rom" in d and "solver_rom --> solver" in d
    assert "smahc --> agents" in d
    assert "smahc_env --> smahc" not in d, d


# --------------------------------------------------------------------------- the project
def test_imports_only_downward():
    """No module of a lower layer imports one of a higher layer (type-only and deferred
    imports counted), the named aliases excepted."""
    up = G.upward_edges(G.import_edges(), exempt=ALIASES)
    assert not up, "imports from a lower layer to a higher one:\n" + G.describe_edges(up)


def test_aliases_are_exactly_the_exempt_list():
    """The exempt list is the set of alias modules: those on disk (modules importing
    ``smahc_env._moved``), those of ``MOVED``, and those with an upward edge. Each alias
    imports nothing of the project but its new module and ``smahc_env._moved``."""
    from smahc_env._moved import MOVED

    edges = G.import_edges()
    assert len(set(ALIASES)) == len(ALIASES)
    assert set(ALIASES) == set(MOVED) == G.aliases()
    assert {e.importer for e in G.upward_edges(edges)} == set(ALIASES)
    for alias in ALIASES:
        targets = {e.imported for e in edges if e.importer == alias}
        assert targets == {MOVED[alias], "smahc_env._moved"}, (alias, targets)
        assert MOVED[alias] == "smahc." + alias.split(".", 1)[1]
    # every module of the application that came from smahc_env has an alias
    app = {m for m in G.module_files() if m.startswith("smahc.")} - {"smahc.__main__"}
    assert {MOVED[a] for a in ALIASES} == app


def _python_files():
    for folder in ("solver", "smahc_env", "agents", "smahc", "tests", "scripts"):
        yield from sorted((ROOT / folder).rglob("*.py"))


def test_nothing_imports_an_old_path():
    """No module, test or script imports a deprecated path (the tests of the aliases
    themselves, ``tests/test_moved_aliases.py``, excepted), and no page of the
    documentation and no source's text names one (the records in ``docs/changes`` and
    ``docs/phase2`` keep the names of their time; :data:`TEXT_EXEMPT` describes the
    aliases)."""
    old = set(ALIASES)
    files = G.module_files()
    allowed = {ROOT / "tests" / "test_moved_aliases.py", *(files[a] for a in ALIASES)}
    bad = []
    for path in _python_files():
        text = path.read_text(encoding="utf-8")
        # an old path is imported by its dotted name (the text scan below sees it) or as
        # ``from smahc_env import NAME``, which only the files holding that phrase can do
        if path in allowed or "from smahc_env import" not in text:
            continue
        tree = ast.parse(text)
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            hit = [n for n in names if n in old]
            if hit:
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {hit[0]}")
    pattern = re.compile(r"smahc_env[./](cli|commands|reproduce|sweep|figures|plots"
                         r"|stability_plot|processes)\b")
    # the text of every source (docstrings, strings, comments) too, but for the files that
    # describe the aliases
    describe = {ROOT / p for p in TEXT_EXEMPT} | allowed
    sources = [p for p in _python_files() if p not in describe]
    for doc in [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "Makefile",
                ROOT / ".ci" / "run", *sorted((ROOT / "docs").glob("*.md")), *sources]:
        for i, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
            if pattern.search(line):
                bad.append(f"{doc.relative_to(ROOT)}:{i} names {pattern.search(line)[0]}")
    assert not bad, "\n".join(bad)


def test_import_smahc_env_loads_no_alias_and_no_application():
    """``import smahc_env`` and ``gym.make("smahc/PanelFlutter-v1")``'s registration load
    neither ``smahc`` nor any alias (the shims are not imported by ``smahc_env/__init__``)."""
    code = ("import json, sys, smahc_env, gymnasium as gym; "
            "gym.spec('smahc/PanelFlutter-v1'); "
            "print(json.dumps(sorted(m for m in sys.modules if m == 'smahc' "
            "or m.startswith(('smahc.', 'smahc_env.cli', 'smahc_env.commands', "
            "'smahc_env.reproduce', 'smahc_env.sweep', 'smahc_env._moved')))))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == []
    init = {e.imported for e in G.import_edges() if e.importer == "smahc_env"}
    assert not init & (set(ALIASES) | {"smahc_env._moved"}), init


# ------------------------------------------------------------------ docs/architecture.md
def test_architecture_diagram_is_up_to_date():
    """The committed diagram of ``docs/architecture.md`` is the one the imports give
    (regenerate with ``python scripts/architecture_graph.py --write``)."""
    committed = G.committed_diagram()
    assert committed is not None, "docs/architecture.md has lost its diagram's markers"
    assert committed == G.diagram(), (
        "docs/architecture.md's diagram is out of date: python scripts/architecture_graph.py "
        "--write")


def _newcomer_path() -> list[str]:
    text = G.ARCHITECTURE_DOC.read_text(encoding="utf-8")
    section = text.split("## A newcomer's path", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\d+\. `([a-z_.]+)`", section, re.M)


def test_newcomer_path_reads_in_order():
    """Every module of the newcomer's path exists, and none imports (directly or through
    other modules, type-only and deferred imports counted) a module listed after it: the
    path can be read front to back without reading ahead."""
    path = _newcomer_path()
    assert len(path) >= 8, path
    files = G.module_files()
    missing = [m for m in path if m not in files]
    assert not missing, missing
    graph: dict[str, set[str]] = {}
    for e in G.import_edges():
        graph.setdefault(e.importer, set()).add(e.imported)

    def reach(m):
        seen, todo = set(), [m]
        while todo:
            for n in graph.get(todo.pop(), ()):
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        return seen

    ahead = [(a, b) for i, a in enumerate(path) for b in path[i + 1:] if b in reach(a)]
    assert not ahead, f"modules that need one listed after them: {ahead}"
