"""Ctrl-C stops the parallel commands promptly (issue 30).

The issue measured ``smahc reproduce --quick`` exiting 21 s after SIGINT (the process
pool finished its running jobs first; with SIGINT sent to the whole process group, as a
terminal's Ctrl-C does, the workers even went on with the queue: more than 120 s here),
and a dask sweep after 4.5 s (5.9 s here). Now the pool's workers ignore SIGINT, and the
parent stops them (SIGTERM, then SIGKILL after 1 s; dask's workers are killed and the
cluster closed). Measured on a shared 2-core machine: 0.7-1.0 s (reproduce) and
0.9-1.4 s (sweep) from SIGINT to exit.

Each test starts the real command in its own session, waits until it is busy (its worker
processes have existed for 2 s; for the sweep, its first task is journaled), sends
SIGINT, and checks: exit status 130
within 5 s (a generous bound for a loaded machine: the target is 1-2 s), one stderr line
``... interrupted``, no traceback, no process of the session left, no temporary file, no
partial result (the sweep's journal holds only complete, valid parts).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fe_fixtures import tiny_panel_toml

REPO = Path(__file__).resolve().parents[1]
BOUND_S = 5.0

TINY = tiny_panel_toml("tiny-interrupt")

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="reads the process table from /proc (Linux)")


def _session(sid: int) -> list[int]:
    """Live (non-zombie) processes of session/process group `sid` (``/proc/*/stat``)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        state, pgrp = fields[0], int(fields[2])
        if pgrp == sid and state != "Z":
            out.append(int(d.name))
    return out


def _start(argv, tmp_path):
    """The command in a new session, with SIGINT at its default disposition as in a
    terminal (a test run started in the background of a shell without job control ignores
    SIGINT, and an ignored signal stays ignored across ``exec``: the command would then
    never see the Ctrl-C)."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               SMAHC_CACHE_DIR=str(tmp_path / "cache"), OPENBLAS_NUM_THREADS="1")
    old = signal.signal(signal.SIGINT, signal.default_int_handler)  # SIG_DFL at exec
    try:
        return subprocess.Popen([sys.executable, "-m", "smahc.cli", *map(str, argv)], env=env,
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, old)


def _interrupt_when(proc, ready, *, group: bool, timeout: float = 120.0):
    """Wait until ``ready()``, then SIGINT (to the process group, as a terminal's Ctrl-C,
    or to the parent only); return (seconds from SIGINT to exit, stdout, stderr)."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() < deadline, "the work never started"
        time.sleep(0.05)
    assert proc.poll() is None, "finished before the interrupt: make the work longer"
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return time.monotonic() - t0, out, err


def _workers_busy(proc, n: int, settle: float = 2.0):
    """A ``ready`` test: `n` worker processes in the session for `settle` seconds."""
    since = []

    def ready():
        if len(_session(proc.pid)) < 1 + n:
            return False
        since.append(time.monotonic())
        return since[-1] - since[0] >= settle
    return ready


def _check_stopped(proc, seconds, err, prog):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    assert lines and lines[-1] == f"smahc {prog}: interrupted", lines[-5:]
    assert seconds < BOUND_S, f"exit {seconds:.2f} s after SIGINT"
    time.sleep(0.5)
    assert _session(proc.pid) == [], "processes of the command left running"


def _temporaries(d: Path) -> list[str]:
    return [p.name for p in d.rglob("*") if p.name.endswith((".tmp", ".partial"))]


@pytest.mark.slow
def test_reproduce_quick_stops_on_ctrl_c(tmp_path):
    """``smahc reproduce --quick --jobs 2``: the spawn pool is stopped, exit 130 within
    5 s, no report written, no temporary file in the output or the cache."""
    out = tmp_path / "rq"
    proc = _start(["reproduce", "--quick", "--jobs", "2", "--out", out], tmp_path)
    seconds, _, err = _interrupt_when(proc, _workers_busy(proc, 2), group=True)
    _check_stopped(proc, seconds, err, "reproduce")
    assert not (out / "results.json").exists() and not (out / "report.md").exists()
    assert _temporaries(tmp_path) == []


@pytest.mark.slow
def test_dask_sweep_stops_on_ctrl_c(tmp_path):
    """``smahc sweep`` on a 2-worker LocalCluster (six tasks of 13 temperatures on the
    4 x 4 panel, a few seconds each), interrupted as soon as the first task is journaled
    (the cluster is then surely running), SIGINT to the process group (Ctrl-C; SIGINT to
    the parent alone was measured by hand: 1.2-1.4 s): exit 130 within 5 s; the journal
    holds only complete, valid parts (fewer than six), no temporary file, no output
    file."""
    pytest.importorskip("distributed")
    from smahc.sweep import part_checksum, parts_dir

    (tmp_path / "tiny.toml").write_text(TINY)
    out = tmp_path / "s.csv"
    proc = _start(["sweep", "tiny.toml", "--param",
                   "sma.volume_fraction=0,0.05,0.1,0.15,0.2,0.25", "--dT", "0:60:5",
                   "--out", out, "--workers", "2"], tmp_path)
    parts = parts_dir(out)
    seconds, _, err = _interrupt_when(proc, lambda: any(parts.glob("*.json")), group=True)
    _check_stopped(proc, seconds, err, "sweep")
    assert not out.exists()
    assert _temporaries(tmp_path) == []
    done = sorted(parts.glob("*.json"))
    assert 1 <= len(done) < 6
    for p in done:
        doc = json.loads(p.read_text())
        assert doc["checksum"] == part_checksum(doc)
