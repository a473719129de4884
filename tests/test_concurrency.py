"""Concurrency (issue 24): two processes building the same ROM cache, or running the same
sweep with its ``--resume`` journal, at the same moment.

Both processes are started, then released together (each waits for a ``go`` file), so
that their builds and writes overlap. Property: both succeed, exactly one valid file is
left (no temporary file), and its content equals what one process alone computes.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

TINY = """name = "tiny-conc"
[panel]
a = 0.3
b = 0.25
h = 0.001
[laminate]
layup = [0, 90, 90, 0]
[sma]
volume_fraction = 0.1
[mesh]
nx = 4
ny = 4
membrane = "bilinear"
gauss = 3
"""

WAIT = """
import os, sys, time
go = sys.argv[1]
while not os.path.exists(go):
    time.sleep(0.005)
"""

ROM_JOB = WAIT + """
import hashlib, json
from solver.rom.model import ARRAY_FIELDS
from solver.rom.reduce import reduce_model
rom = reduce_model(sys.argv[2], n_modes=3, cache=sys.argv[3])
h = {f: hashlib.sha256(getattr(rom, f).tobytes()).hexdigest() for f in ARRAY_FIELDS}
print(json.dumps({"key": rom.key, "hash": h}))
"""

SWEEP_JOB = WAIT + """
from smahc.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def _together(code: str, args_list: list[list[str]], go: Path, timeout: float = 300):
    procs = [subprocess.Popen([sys.executable, "-c", code, str(go), *map(str, a)],
                              env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for a in args_list]
    time.sleep(1.5)  # both interpreters started and waiting (imports after the release)
    go.write_text("go")
    out = []
    for p in procs:
        o, e = p.communicate(timeout=timeout)
        out.append((p.returncode, o, e))
    return out


def _rom_hashes(rom) -> dict:
    from solver.rom.model import ARRAY_FIELDS

    return {f: hashlib.sha256(getattr(rom, f).tobytes()).hexdigest() for f in ARRAY_FIELDS}


@pytest.mark.slow
def test_two_processes_build_the_same_rom_cache(tmp_path):
    from solver.rom.cache import load_rom
    from solver.rom.reduce import reduce_model

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    shared = tmp_path / "cache"
    res = _together(ROM_JOB, [[cfg, shared], [cfg, shared]], tmp_path / "go")
    for rc, _o, e in res:
        assert rc == 0, e
        assert "Traceback" not in e
    docs = [json.loads(o.strip().splitlines()[-1]) for _, o, _ in res]
    assert docs[0] == docs[1]
    files = sorted(shared.iterdir())
    assert [f.suffix for f in files] == [".npz"], files  # one file, no temporary left
    alone = reduce_model(str(cfg), n_modes=3, cache=str(tmp_path / "alone"))
    assert docs[0]["key"] == alone.key
    assert docs[0]["hash"] == _rom_hashes(alone)  # bit for bit what one process builds
    assert _rom_hashes(load_rom(files[0], expected_key=alone.key)) == _rom_hashes(alone)


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_two_processes_run_the_same_sweep_with_resume(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "s.csv"
    argv = ["sweep", cfg, "--param", "sma.volume_fraction=0,0.05,0.1", "--dT", "0,20",
            "--out", out, "--serial", "--json"]
    res = _together(SWEEP_JOB, [argv, argv], tmp_path / "go")
    for rc, o, e in res:
        assert rc == 0, e
        assert "Traceback" not in e
        doc = json.loads(o)
        assert doc["computed"] + doc["resumed"] == 3
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["go", "s.csv", "s.csv.parts", "tiny.toml"], names
    parts = sorted((tmp_path / "s.csv.parts").iterdir())
    assert len(parts) == 3 and all(p.suffix == ".json" for p in parts)
    for p in parts:
        json.loads(p.read_text())
    # one process alone, in a fresh directory
    ref_dir = tmp_path / "alone"
    ref_dir.mkdir()
    ref = ref_dir / "s.csv"
    p = subprocess.run([sys.executable, "-c", SWEEP_JOB, str(tmp_path / "go"),
                        *map(str, [a if a != out else ref for a in argv])],
                       env=_env(), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert out.read_text() == ref.read_text()
    rows = _rows(out)
    assert len(rows) == 6
    vals = [float(r["lambda_cr_damped"]) for r in rows if r["lambda_cr_damped"]]
    assert vals and np.all(np.isfinite(vals))
