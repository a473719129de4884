"""Every code block of ``docs/*.md`` runs, or is checked, as the README's are (issue 35).

The fenced blocks of each page, by info string:

``python``
    executed as written in a fresh interpreter (working directory a new temporary one, the
    checkout on ``PYTHONPATH``, one ROM / flutter-table cache shared by the module, empty at
    its start), exit status 0 required.
``toml``
    a panel configuration: written to a file and loaded with ``solver.config.load_config``
    (every key validated).
``""`` (plain), ``sh``, ``shell``, ``console``
    shell lines. A line ``$ smahc ...`` followed by its documented output is RUN in this
    process (``smahc.cli.main``) and its exit status (the ``# exit N`` comment) and first
    stderr line compared with the page; these are the pages' error examples, each ends
    before any computation. Its ``# no rerun`` comment runs it with ``rerun`` hidden. Every
    other ``smahc ...`` line is PARSED by the command's own parser and checked by its
    ``preflight`` (the checks every command runs before working; a bad option, value or
    output directory fails here), not run: they are the pages' long runs (``reproduce``,
    ``benchmark --episodes 100``, ``train``). A ``python scripts/NAME.py ...`` line: the
    script exists and defines each option used. ``make TARGET``: a Makefile target.
``text``, ``mermaid``
    not code (a drawing; the mermaid diagram of ``docs/architecture.md`` is checked against
    the imports by ``tests/test_layers.py``).

A block may be skipped by the line ``<!-- docs-test: skip -->`` just before its fence, only
for a run too long for the suite; :data:`SKIPPED` lists how many each page skips, and the
test of that list fails when a page adds or removes one. Any other info string fails.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
SKIP_MARKER = "<!-- docs-test: skip -->"
#: blocks skipped per page (every other page: none)
SKIPPED: dict[str, int] = {}
PYTHON, TOML, SHELL, NOT_CODE = ("python",), ("toml",), ("", "sh", "shell", "console"), (
    "text", "mermaid")
#: files the pages' shell examples name, created in their working directory
FIXTURES = {
    # docs/reliability.md: `smahc modes big.toml  # [mesh] nx = ny = 100000`
    "big.toml": ('[panel]\na = 0.381\nb = 0.305\nh = 0.0013\n[laminate]\n'
                 'layup = [0, 90, 90, 0]\nmaterial = "graphite_epoxy"\n'
                 '[mesh]\nnx = 100000\nny = 100000\n'),
}


@dataclass(frozen=True)
class Block:
    page: str
    line: int
    info: str
    text: str
    skipped: bool

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of ``path`` with their info string and first line."""
    out, current, info, start, skip = [], None, "", 0, False
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    for i, line in enumerate(lines, 1):
        if line.startswith("```"):
            if current is None:
                current, info, start = [], line[3:].strip(), i
                skip = i > 1 and lines[i - 2].strip() == SKIP_MARKER
            else:
                out.append(Block(path.name, start, info, "".join(current), skip))
                current = None
        elif current is not None:
            current.append(line)
    assert current is None, f"{path.name}: unclosed code block at line {start}"
    return out


ALL = [b for page in DOCS for b in blocks(page)]


def _of(kinds):
    return [pytest.param(b, id=b.id) for b in ALL if b.info in kinds and not b.skipped]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("docs_cache")


def _env(cache: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["SMAHC_CACHE_DIR"] = str(cache)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env["MPLBACKEND"] = "Agg"
    return env


# ------------------------------------------------------------------------- the inventory
def test_every_block_has_a_known_kind():
    """No block escapes: each info string is one this module runs or checks."""
    known = set(PYTHON + TOML + SHELL + NOT_CODE)
    bad = [f"{b.id} ```{b.info}" for b in ALL if b.info not in known]
    assert not bad, f"code blocks of an unknown kind: {bad}"
    assert any(b.info in PYTHON for b in ALL) and any(b.info in SHELL for b in ALL)


def test_skipped_blocks_are_the_listed_ones():
    """How many blocks each page skips (the marker is for long runs only)."""
    counts: dict[str, int] = {}
    for b in ALL:
        if b.skipped:
            counts[b.page] = counts.get(b.page, 0) + 1
    print("docs code blocks skipped per page:", counts or "none",
          "| blocks per page:", {p.name: len(blocks(p)) for p in DOCS})
    assert counts == SKIPPED


def test_block_reader_sees_markers_and_kinds(tmp_path):
    """The reader is not blind: kinds, first lines and the skip marker of a planted page."""
    page = tmp_path / "p.md"
    page.write_text("x\n```python\nprint(1)\n```\n" + SKIP_MARKER + "\n```\nsmahc x\n```\n")
    got = [(b.line, b.info, b.text, b.skipped) for b in blocks(page)]
    assert got == [(2, "python", "print(1)\n", False), (6, "", "smahc x\n", True)]


# ---------------------------------------------------------------------------- python
@pytest.mark.parametrize("block", _of(PYTHON))
def test_python_block_runs(block, cache, tmp_path):
    """The block runs as written, exit status 0."""
    r = subprocess.run([sys.executable, "-c", block.text], cwd=tmp_path, env=_env(cache),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"{block.id} exited {r.returncode}:\n{r.stdout}\n{r.stderr}"


# ------------------------------------------------------------------------------ toml
@pytest.mark.parametrize("block", _of(TOML))
def test_toml_block_is_a_valid_configuration(block, tmp_path):
    """The block is a panel configuration that loads (every key validated)."""
    from solver.config import load_config

    path = tmp_path / "panel.toml"
    path.write_text(block.text, encoding="utf-8")
    cfg = load_config(path)
    assert cfg.config_hash()


# ----------------------------------------------------------------------------- shell
@dataclass(frozen=True)
class Line:
    block: Block
    command: str  # without "$ " and without the comment
    comment: str
    output: tuple[str, ...]  # documented output lines of a "$ " command


def shell_lines() -> list[Line]:
    """Every command line of the shell blocks, with its comment and documented output."""
    out = []
    for b in ALL:
        if b.info not in SHELL or b.skipped:
            continue
        rows = [r for r in b.text.splitlines() if r.strip()]
        prompt = any(r.startswith("$ ") for r in rows)
        i = 0
        while i < len(rows):
            row = rows[i]
            i += 1
            if prompt and not row.startswith("$ "):
                continue
            body = row[2:] if prompt else row
            cmd, _, comment = body.partition("  #")
            if body.lstrip().startswith("#"):
                continue
            output = []
            while prompt and i < len(rows) and not rows[i].startswith("$ "):
                output.append(rows[i])
                i += 1
            out.append(Line(b, cmd.strip(), comment.strip(), tuple(output)))
    return out


LINES = shell_lines()


def test_every_shell_line_is_a_known_command():
    """Each shell line is a ``smahc``, ``python scripts/...`` or ``make`` command."""
    bad = [f"{ln.block.id}: {ln.command}" for ln in LINES
           if not re.match(r"(smahc |python scripts/\w+\.py|make \w+)", ln.command)]
    assert not bad, bad
    assert any(ln.output for ln in LINES), "the pages' error examples were not found"


def _argv(line: Line) -> list[str]:
    return shlex.split(line.command)[1:]


@pytest.mark.parametrize("line", [pytest.param(ln, id=f"{ln.block.id}:{ln.command[:40]}")
                                  for ln in LINES if ln.command.startswith("smahc ")
                                  and not ln.output])
def test_smahc_line_parses(line, tmp_path, monkeypatch):
    """The command's parser accepts the line and its preflight passes (not run: a long
    run)."""
    from smahc.cli import build_parser
    from smahc.commands import preflight

    monkeypatch.chdir(tmp_path)
    try:
        args = build_parser().parse_args(_argv(line))
    except SystemExit as exc:  # pragma: no cover - the failure message
        pytest.fail(f"{line.block.id}: `{line.command}` does not parse ({exc})")
    preflight(args)


@pytest.mark.parametrize("line", [pytest.param(ln, id=f"{ln.block.id}:{ln.command[:40]}")
                                  for ln in LINES if ln.output])
def test_smahc_error_example_says_what_the_page_says(line, tmp_path, monkeypatch):
    """The example ends with the documented exit status and first stderr line, and nothing
    on stdout."""
    from smahc.cli import main

    for name, text in FIXTURES.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    if "no rerun" in line.comment:
        monkeypatch.setitem(sys.modules, "rerun", None)  # find_spec -> None, import fails
    m = re.search(r"exit (\d)", line.comment)
    assert m, f"{line.block.id}: `{line.command}` documents no exit status"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(_argv(line))
    assert rc == int(m.group(1)), (rc, err.getvalue())
    assert err.getvalue().splitlines()[0] == line.output[0], err.getvalue()
    if "stdout empty" in line.comment:
        assert out.getvalue() == ""


def _script_options(path: Path) -> set[str]:
    return set(re.findall(r"""["'](--[a-z][a-z0-9-]*)["']""", path.read_text(encoding="utf-8")))


@pytest.mark.parametrize("line", [pytest.param(ln, id=f"{ln.block.id}:{ln.command[:40]}")
                                  for ln in LINES if ln.command.startswith(("python ", "make "))])
def test_script_and_make_lines_name_what_exists(line):
    """A ``python scripts/NAME.py`` line: the script exists and defines every option the
    line uses; a ``make TARGET`` line: the target exists."""
    words = shlex.split(line.command)
    if words[0] == "make":
        make = (ROOT / "Makefile").read_text(encoding="utf-8")
        assert re.search(rf"^{re.escape(words[1])}:", make, re.M), line.command
        return
    script = ROOT / words[1]
    assert script.is_file(), f"{line.block.id}: {words[1]} does not exist"
    used = {w.split("=")[0] for w in words[2:] if w.startswith("--")}
    missing = used - _script_options(script)
    assert not missing, f"{line.block.id}: {words[1]} has no option {sorted(missing)}"
