"""The CLI's report of numba compilations (``smahc.commands.kernel_compile_notice``).

A command that runs numba kernels (time integration, environments) compiles them on its
first run after an install or a source change, for tens of seconds; the CLI says so on
stderr, kernel by kernel, and stays silent when they load from numba's cache.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from numba import njit

from smahc.cli import build_parser
from smahc.commands import kernel_compile_notice

REPO = Path(__file__).resolve().parents[1]

HEADER = "numba is compiling kernels into its cache"


def _probe(module):
    """A fresh numba dispatcher whose function claims to live in ``module``."""

    def probe(x):
        return x + 1

    probe.__module__ = module
    return njit(probe)


def _bad(module):
    def bad(x):
        return x.no_such_attribute

    bad.__module__ = module
    return njit(bad)


def test_notice_reports_each_project_kernel_compiled_and_nothing_else():
    """One header line at the first compilation; one line per compilation of a kernel of
    ``solver``/``smahc_env`` called from Python (name, time; a failed one says so);
    nothing for a call that reuses a compiled specialisation, for other packages'
    functions, or after the block."""
    ours = _probe("solver.notice_probe")
    theirs = _probe("elsewhere.notice_probe")
    bad = _bad("smahc_env.notice_probe")
    out = io.StringIO()
    with kernel_compile_notice("smahc t", stream=out):
        theirs(1)
        assert out.getvalue() == ""  # nothing of ours compiled yet: no header either
        ours(1)
        ours(2)  # same types: no compilation
        ours(1.5)  # a float specialisation: compiled
        with pytest.raises(Exception, match="no_such_attribute"):
            bad(1)
    ours(1j)  # after the block: not reported
    lines = out.getvalue().splitlines()
    assert len(lines) == 4, lines
    assert lines[0].startswith("smahc t: ") and HEADER in lines[0]
    assert lines[1].startswith("smahc t: compiled solver.notice_probe.")
    assert lines[1].endswith(" s") and " in " in lines[1]
    assert lines[2].startswith("smahc t: compiled solver.notice_probe.") and " in " in lines[2]
    assert lines[3].startswith("smahc t: compiled smahc_env.notice_probe.")
    assert "failed after" in lines[3]


KERNEL_COMMANDS = {
    "simulate": ["simulate", "paper-plate", "--lam", "400"],
    "validate": ["validate", "paper-plate"],
    "lco": ["lco", "paper-plate", "--lam", "400:500:50"],
    "reproduce": ["reproduce"],
    "train": ["train", "--algo", "ppo", "--out", "x"],
    "evaluate": ["evaluate", "--controller", "none"],
    "benchmark": ["benchmark", "--out", "x"],
}


@pytest.mark.parametrize("argv", list(KERNEL_COMMANDS.values()), ids=list(KERNEL_COMMANDS))
def test_commands_that_run_kernels_report_compilations(argv):
    assert build_parser().parse_args(argv).kernels is True


@pytest.mark.parametrize("argv", [["presets"], ["flutter", "paper-plate"],
                                  ["modes", "paper-plate"], ["compile"]],
                         ids=["presets", "flutter", "modes", "compile"])
def test_other_commands_do_not(argv):
    """The FE and flutter commands run no numba kernel (they then do not import numba for
    the notice); ``smahc compile`` reports its own progress."""
    assert build_parser().parse_args(argv).kernels is False


@pytest.mark.slow
def test_first_simulation_from_an_empty_cache_says_what_it_compiles(tmp_path):
    """``smahc simulate --json`` with an empty ``NUMBA_CACHE_DIR`` (and ROM cache): stderr has
    the header and a line for the serial engine (``panels_run``), stdout exactly one JSON
    object; the
    same command again loads everything from the cache and writes nothing on stderr."""
    # a private ROM cache too: an entry left by other source versions would add its own
    # "rejected, rebuilding" line on stderr
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"),
               SMAHC_CACHE_DIR=str(tmp_path / "rom"),
               PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH"))
                                          if p))
    cmd = [sys.executable, "-m", "smahc.cli", "simulate", "paper-plate", "--dT", "0",
           "--lam", "400", "--t-end", "0.005", "--json"]
    runs = [subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
            for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["status"] == "ok"
    first = runs[0].stderr.splitlines()
    assert HEADER in first[0], first
    assert any(line.startswith("smahc simulate: compiled solver.rom.newmark.panels_run in ")
               for line in first), first
    assert runs[1].stderr == ""
