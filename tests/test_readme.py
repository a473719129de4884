"""The README's newcomer path works as written: its code blocks run and say what it claims.

A fresh clone's path, copied from ``README.md``: the quick-start commands
(``smahc flutter ...``, ``smahc simulate ...``, run through the CLI in a subprocess), the three
Python examples (a flutter boundary, a simulation, the environment with a controller; each
block executed as written in a fresh interpreter); the code blocks of ``docs/*.md`` are
``tests/test_docs.py``'s. The subprocesses share one ROM/flutter-table cache
(``SMAHC_CACHE_DIR``), empty at the start of the module, so they build what a newcomer's
first runs build (the second simulation of the same panel loads the first one's ROM, as it
would for the newcomer);
numba's kernel cache is the checkout's own (``make test`` warms it first).

What is checked beyond "it runs":

* the numbers the README quotes for the quick-start commands are the ones they print
  (a README that drifts from the code fails here);
* physics consistency of those outputs against an independent computation: the simulation
  the README runs at ``lambda = 600`` must flutter (``flutter_lco``, positive growth rate)
  because 600 is above the FE damped boundary ``lambda_cr_damped`` that the flutter
  command computes in the frequency domain, a different solver;
* every registered ``smahc`` command has a row in the README's CLI table and every row is
  a registered command; every relative link and the picture exist; the README stays
  under 10,000 characters (issue 23).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEXT = README.read_text(encoding="utf-8")

CLI = [sys.executable, "-c", "import sys; from smahc.cli import main; sys.exit(main())"]


def _blocks(text: str, lang: str) -> list[str]:
    """The fenced code blocks whose info string is ``lang`` (``""``: plain blocks)."""
    blocks, current, info = [], None, None
    for line in text.splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, info = [], line[3:].strip()
            else:
                if info == lang:
                    blocks.append("".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


_CACHE: list[Path] = []


@pytest.fixture(scope="module", autouse=True)
def _shared_cache(tmp_path_factory):
    _CACHE[:] = [tmp_path_factory.mktemp("readme_cache")]
    yield
    _CACHE.clear()


def _env(tmp_path: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["SMAHC_CACHE_DIR"] = str(_CACHE[0] if _CACHE else tmp_path / "cache")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env["MPLBACKEND"] = "Agg"
    return env


def _run(args, tmp_path, timeout=300) -> subprocess.CompletedProcess:
    r = subprocess.run(args, cwd=tmp_path, env=_env(tmp_path), capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, f"{args} exited {r.returncode}:\n{r.stdout}\n{r.stderr}"
    return r


def _quick_start_commands() -> list[str]:
    """The ``smahc ...`` lines of the README's plain (shell) code blocks."""
    cmds = []
    for block in _blocks(TEXT, ""):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if line.startswith("smahc "):
                cmds.append(line)
    return cmds


def _cli(command: str) -> list[str]:
    return CLI + command.split()[1:]


# ------------------------------------------------------------------------------ text checks
def test_readme_is_short():
    """Issue 23: a README a newcomer reads in five minutes (under 10,000 characters)."""
    assert len(TEXT) < 10_000, len(TEXT)


def test_readme_links_exist():
    links = re.findall(r"\]\(([^)#\s]+)\)", TEXT)
    assert links, "no links found"
    missing = [x for x in links if "://" not in x and not (ROOT / x).exists()]
    assert not missing, missing


def test_cli_table_lists_every_command():
    """One row per registered command, no row for a command that does not exist."""
    from smahc.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    registered = set(sub.choices)
    rows = set(re.findall(r"^\| `smahc ([a-z-]+)[^`]*` \|", TEXT, re.M))
    assert rows == registered, (sorted(registered - rows), sorted(rows - registered))


def test_make_targets_exist():
    """``make demo`` and ``make test`` (the quick start) are Makefile targets."""
    make = (ROOT / "Makefile").read_text(encoding="utf-8")
    for target in ("demo", "test", "lint"):
        assert re.search(rf"^{target}:", make, re.M), target


# ------------------------------------------------------------------------- the quick start
def test_quick_start_flutter_command(tmp_path):
    """``smahc flutter paper-plate --dT 0,10,20`` prints the boundaries the README quotes."""
    cmds = [c for c in _quick_start_commands() if c.startswith("smahc flutter")]
    assert len(cmds) == 1, cmds
    out = _run(_cli(cmds[0]), tmp_path).stdout
    m = re.search(r"prints `lambda_cr` = ([\d.]+), ([\d.]+) and ([\d.]+) at", TEXT)
    assert m, "the README no longer quotes the flutter command's output"
    rows = [line.split() for line in out.splitlines() if re.match(r"\s+\d", line)]
    printed = [row[1] for row in rows]
    assert printed == list(m.groups()), (printed, m.groups())
    assert all(row[-1] == "flutter" for row in rows), out


@pytest.mark.slow
def test_quick_start_simulate_command(tmp_path):
    """``smahc simulate paper-plate --dT 0 --lam 600 --t-end 0.2``: the README's claim (a limit
    cycle of the stated amplitude) and its physics: 600 is above the FE damped boundary at
    dT = 0 (frequency domain, an independent solver), so the perturbation must grow."""
    cmds = [c for c in _quick_start_commands() if c.startswith("smahc simulate")]
    assert len(cmds) == 1, cmds
    sim = json.loads(_run(_cli(cmds[0]) + ["--json"], tmp_path).stdout)
    fe = json.loads(_run(_cli("smahc flutter paper-plate --dT 0 --criterion damped --json"),
                         tmp_path).stdout)
    lam = float(cmds[0].split("--lam")[1].split()[0])
    assert fe["lambda_cr_damped"][0] < lam
    assert sim["status"] == "ok" and sim["growth_rate"] > 0
    assert sim["regime"] == "flutter_lco"
    assert "`regime: flutter_lco`" in TEXT
    m = re.search(r"amplitude ([\d.]+) h\)", TEXT)
    assert m and f"{sim['lco_amplitude_over_h']:.2f}" == m.group(1), (sim, m)


# ------------------------------------------------------------------- the Python examples
def _python_blocks() -> list[str]:
    blocks = _blocks(TEXT, "python")
    assert len(blocks) == 3, "the README has three Python examples"
    return blocks


@pytest.mark.slow
def test_python_example_flutter_boundary(tmp_path):
    """The first block prints ``status converged lambda_cr lambda_cr_damped``: a converged
    coalescence boundary, below the damped one (aerodynamic damping delays flutter)."""
    block = _python_blocks()[0]
    assert "flutter_boundary" in block
    out = _run([sys.executable, "-c", block], tmp_path).stdout.split()
    assert out[:2] == ["flutter", "True"], out
    lam, lam_damped = float(out[2]), float(out[3])
    assert 0 < lam < lam_damped


@pytest.mark.slow
def test_python_example_simulation(tmp_path):
    """The second block: the ROM at lambda = 600, dT = 0 flutters into a limit cycle (above
    the FE damped boundary, checked in the quick-start test), with a positive growth rate and
    a finite amplitude of order h."""
    block = _python_blocks()[1]
    assert "simulate(" in block
    out = _run([sys.executable, "-c", block], tmp_path).stdout.split()
    assert out[0] == "flutter_lco", out
    assert float(out[1]) > 0 and 0.05 < float(out[2]) < 3.0, out


@pytest.mark.slow
def test_python_example_env_with_controller(tmp_path):
    """The third block: a full episode (0.5 s) under the scheduled controller, which holds the
    panel below its flutter boundary, so the episode is truncated, not terminated, and the
    flutter amplitude stays far below the 3 h structural limit."""
    block = _python_blocks()[2]
    assert "gym.make" in block and "make_baseline" in block
    out = _run([sys.executable, "-c", block], tmp_path).stdout.split()
    t, T, lam, lam_cr, peak = map(float, out)
    assert t == pytest.approx(0.5)
    assert lam < lam_cr, "the scheduled controller keeps lambda below lambda_cr(T)"
    assert peak < 1e-2
