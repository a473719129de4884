"""Fuzz: damaged files (issue 24): ROM caches, agent models, ``.rrd`` targets, sweep
journals.

Properties: a truncated or corrupted ROM cache file is never trusted (``load_rom``
raises :class:`~solver.rom.cache.RomCacheError` or returns the original arrays bit for
bit; ``load_or_build`` rebuilds and leaves a valid file); a damaged agent (its JSON,
normalisation statistics or model zip) is refused by ``smahc evaluate`` in one line,
exit status 2; an ``.rrd`` target in a missing or read-only directory is refused before
any work, nothing written; a sweep journal whose parts are cut in the middle or garbled
resumes to the same results as a clean run, recomputing only the damaged tasks, no
temporary file left behind.

Examples per test: the number below times ``$SMAHC_FUZZ_SCALE``.
"""

from __future__ import annotations

import json
import os
import shutil
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from fuzz_support import COUNTS, check_outcome, fuzz_settings, run_cli, write_counts_if_asked
from hypothesis import given
from hypothesis import strategies as st

pytestmark = pytest.mark.fuzz

TINY = """name = "tiny-files"
[panel]
a = 0.3
b = 0.25
h = 0.001
[laminate]
layup = [0, 90, 90, 0]
[mesh]
nx = 4
ny = 4
membrane = "bilinear"
gauss = 3
"""


def _count(target, outcome):
    COUNTS.setdefault(target, Counter())[outcome] += 1


@st.composite
def damage(draw, size: int):
    """A function bytes -> damaged bytes: truncation, byte flips, a garbled run,
    appended junk, an empty file or unrelated bytes."""
    kind = draw(st.sampled_from(["truncate", "flip", "garble", "append", "empty", "junk"]))
    if kind == "truncate":
        n = draw(st.integers(0, max(0, size - 1)))
        return kind, lambda b: b[:n]
    if kind == "flip":
        pos = draw(st.lists(st.integers(0, size - 1), min_size=1, max_size=8))
        bit = draw(st.integers(0, 7))

        def flip(b):
            a = bytearray(b)
            for p in pos:
                a[p] ^= 1 << bit
            return bytes(a)
        return kind, flip
    if kind == "garble":
        start = draw(st.integers(0, size - 1))
        junk = draw(st.binary(min_size=1, max_size=64))
        return kind, lambda b: b[:start] + junk + b[start + len(junk):]
    if kind == "append":
        junk = draw(st.binary(min_size=1, max_size=64))
        return kind, lambda b: b + junk
    if kind == "empty":
        return kind, lambda b: b""
    junk = draw(st.binary(max_size=256))
    return kind, lambda b: junk


# ---------------------------------------------------------------------- ROM caches
@pytest.fixture(scope="module")
def rom_file(tmp_path_factory):
    from solver.config import load_config
    from solver.rom.reduce import reduce_model

    d = tmp_path_factory.mktemp("romcache")
    cfg_path = d / "tiny.toml"
    cfg_path.write_text(TINY)
    cfg = load_config(str(cfg_path))
    rom = reduce_model(cfg, n_modes=3, cache=str(d))
    files = sorted(d.glob("rom-*.npz"))
    assert len(files) == 1
    return cfg, rom, files[0], files[0].read_bytes()


def _same_rom(a, b) -> bool:
    from solver.rom.model import ARRAY_FIELDS

    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ARRAY_FIELDS)


@fuzz_settings(150)
@given(data=st.data())
def test_fuzz_rom_cache_never_trusted_when_corrupt(rom_file, data, tmp_path_factory):
    from solver.rom.cache import RomCacheError, load_rom

    cfg, rom, path, raw = rom_file
    kind, fn = data.draw(damage(len(raw)))
    bad = fn(raw)
    target = tmp_path_factory.mktemp("bad") / path.name
    target.write_bytes(bad)
    try:
        got = load_rom(target, expected_key=rom.key)
    except RomCacheError as exc:
        assert str(exc)
        _count("files: corrupt ROM cache (load_rom)", "refused")
        return
    # accepted: only if the content is exactly the original (e.g. a flip in zip padding)
    assert _same_rom(got, rom), f"corrupt cache ({kind}) trusted"
    _count("files: corrupt ROM cache (load_rom)", "identical content")


@fuzz_settings(6)
@given(data=st.data())
def test_fuzz_rom_cache_rebuilt(rom_file, data):
    """``load_or_build`` through ``reduce_model(cache=...)``: a damaged file is rejected
    with a RomCacheWarning, rebuilt, and the file left valid and equal to the original."""
    from solver.rom.cache import RomCacheWarning, load_rom
    from solver.rom.reduce import reduce_model

    cfg, rom, path, raw = rom_file
    kind, fn = data.draw(damage(len(raw)))
    bad = fn(raw)
    if bad == raw:
        return
    path.write_bytes(bad)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        again = reduce_model(cfg, n_modes=3, cache=str(path.parent))
    assert _same_rom(again, rom)
    assert _same_rom(load_rom(path, expected_key=rom.key), rom)
    rebuilt = any(issubclass(x.category, RomCacheWarning) for x in w)
    _count("files: corrupt ROM cache (rebuild)", "rebuilt" if rebuilt else "identical")
    assert not list(path.parent.glob("*.tmp"))
    path.write_bytes(raw)


# ---------------------------------------------------------------------- flutter tables
@pytest.fixture(scope="module")
def table_file(tmp_path_factory):
    from smahc_env import flutter_table as ft
    from solver.config import load_config

    d = tmp_path_factory.mktemp("tables")
    (d / "tiny.toml").write_text(TINY)
    cfg = load_config(str(d / "tiny.toml"))
    table = ft.flutter_table(cfg, [0.0], cache=str(d))
    (path,) = d.glob("flutter-table-*.json")
    return cfg, table, path, path.read_bytes()


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_flutter_table_cache_never_trusted_when_corrupt(table_file, data,
                                                             tmp_path_factory):
    """The environment's ``lambda_cr(T)`` table cache: a damaged file is refused by the
    loader with the errors ``flutter_table`` turns into a rebuild (ValueError, KeyError,
    TypeError), or holds the original numbers exactly."""
    from smahc_env import flutter_table as ft

    cfg, table, path, raw = table_file
    kind, fn = data.draw(damage(len(raw)))
    target = tmp_path_factory.mktemp("badtable") / path.name
    target.write_bytes(fn(raw))
    key = path.name[len("flutter-table-"):-len(".json")]
    try:
        got = ft._load(target, key)
    except (ValueError, KeyError, TypeError) as exc:
        assert str(exc)
        _count("files: corrupt flutter table cache", "refused")
        return
    for name in ("dT", "lambda_cr", "lambda_cr_damped", "omega_cr"):
        assert np.array_equal(getattr(got, name), getattr(table, name), equal_nan=True), kind
    _count("files: corrupt flutter table cache", "identical content")


# ---------------------------------------------------------------------- agent models
@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    src = Path(__file__).resolve().parents[1] / "agents" / "models"
    d = tmp_path_factory.mktemp("agent")
    meta = json.loads((src / "ppo-default.json").read_text())
    files = {"agent.json": None, "model.zip": src / meta["model"],
             "obs_norm.json": src / meta["obs_norm"]}
    meta["model"], meta["obs_norm"] = "model.zip", "obs_norm.json"
    raw = {"agent.json": json.dumps(meta).encode(),
           "model.zip": files["model.zip"].read_bytes(),
           "obs_norm.json": files["obs_norm.json"].read_bytes()}
    return d, raw


@fuzz_settings(10)
@given(data=st.data())
def test_fuzz_damaged_agent(agent_dir, data, tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    base, raw = agent_dir
    d = tmp_path_factory.mktemp("a")
    which = data.draw(st.sampled_from(sorted(raw)))
    kind, fn = data.draw(damage(len(raw[which])))
    for name, b in raw.items():
        (d / name).write_bytes(fn(b) if name == which else b)
    argv = ["evaluate", "--controller", str(d), "--episodes", "1", "--env",
            '{"episode_time": 0.05}', "--json"]
    rc, out, err = run_cli(argv)
    check_outcome(f"files: damaged agent ({which})", argv, rc, out, err, workdir=d)


@pytest.mark.parametrize("field, value", [
    ("action_repeat", "x"), ("action_repeat", None), ("observation", 3),
    ("observation", ["bogus"]), ("algo", "dqn"), ("model", "missing.zip"),
    ("obs_norm", 7), (None, [1, 2]),
])
def test_agent_json_fields(agent_dir, tmp_path, field, value):
    """Wrong types in an otherwise valid agent.json: one line, exit 2."""
    pytest.importorskip("stable_baselines3")
    _, raw = agent_dir
    meta = json.loads(raw["agent.json"])
    if field is None:
        meta = value
    else:
        meta[field] = value
    (tmp_path / "agent.json").write_text(json.dumps(meta))
    (tmp_path / "model.zip").write_bytes(raw["model.zip"])
    (tmp_path / "obs_norm.json").write_bytes(raw["obs_norm.json"])
    argv = ["evaluate", "--controller", str(tmp_path), "--episodes", "1", "--env",
            '{"episode_time": 0.05}', "--json"]
    rc, out, err = run_cli(argv)
    check_outcome("files: agent.json fields", argv, rc, out, err, workdir=tmp_path)
    assert rc == 2


# ---------------------------------------------------------------------- .rrd targets
def test_rrd_targets_missing_and_read_only(tmp_path, monkeypatch):
    """Missing directory: refused before any work. Read-only directory: refused (as
    root, who may write anyway, a chmod 555 directory is writable: the run then works
    and writes the file atomically). A read-only file system (``/proc``): refused."""
    pytest.importorskip("rerun")
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path / "cache"))
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for target in (tmp_path / "missing" / "F.rrd", ro / "F.rrd", Path("/proc/F.rrd"),
                       tmp_path):
            argv = ["simulate", str(cfg), "--lam", "300", "--modes", "3", "--t-end", "0.01",
                    "--rrd", str(target), "--json"]
            rc, out, err = run_cli(argv)
            check_outcome("files: .rrd targets", argv, rc, out, err, workdir=tmp_path)
            if target.parent == ro and os.geteuid() == 0:
                assert rc == 0 and target.is_file()
            else:
                assert rc == 2 and "--rrd" in err, err
                assert not target.is_file()
            assert not list(ro.iterdir()) or os.geteuid() == 0
    finally:
        ro.chmod(0o755)


# ---------------------------------------------------------------------- sweep journals
@pytest.fixture(scope="module")
def sweep_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "tiny.toml").write_text(TINY)
    out = d / "ref.csv"
    argv = ["sweep", str(d / "tiny.toml"), "--param", "sma.volume_fraction=0,0.1",
            "--dT", "0,20", "--out", str(out), "--serial", "--json"]
    rc, o, err = run_cli(argv)
    assert rc == 0, err
    parts = sorted((d / "ref.csv.parts").glob("*.json"))
    assert len(parts) == 2
    return d, argv, out.read_text(), {p.name: p.read_bytes() for p in parts}


@fuzz_settings(12)
@given(data=st.data())
def test_fuzz_sweep_journal_cut(sweep_reference, data, tmp_path_factory):
    d, argv, ref_text, parts = sweep_reference
    w = tmp_path_factory.mktemp("sw")
    shutil.copy(d / "tiny.toml", w / "tiny.toml")
    jd = w / "s.csv.parts"
    jd.mkdir()
    damaged = 0
    for name, b in parts.items():
        if data.draw(st.booleans()):
            kind, fn = data.draw(damage(len(b)))
            nb = fn(b)
            damaged += nb != b
            (jd / name).write_bytes(nb)
        else:
            (jd / name).write_bytes(b)
    if data.draw(st.booleans()):  # an interrupted writer's temporary file
        (jd / f".{next(iter(parts))}.abc.tmp").write_bytes(b"{\"format\"")
    run = [a if a != str(d / "tiny.toml") else str(w / "tiny.toml") for a in argv]
    run[run.index("--out") + 1] = str(w / "s.csv")
    rc, out, err = run_cli(run)
    check_outcome("files: sweep journal cut", run, rc, out, err)
    assert rc == 0
    res = json.loads(out)
    assert (w / "s.csv").read_text() == ref_text
    assert res["computed"] + res["resumed"] == 2 and res["computed"] <= damaged + 0
    for p in jd.glob("*.json"):
        json.loads(p.read_text())  # every part valid again


def teardown_module(module):
    write_counts_if_asked()
