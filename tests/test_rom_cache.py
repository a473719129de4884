"""On-disk cache of reduced models (solver.rom.cache).

Each test builds a tiny ROM (2 x 2 clamped mesh: n_b = 4, N = 2, two temperatures) in a
pytest tmp_path; nothing touches the user's cache directory.
"""

from __future__ import annotations

import io
import json
import os

import numpy as np
import pytest

from solver.model import build_model
from solver.rom import cache as rc
from solver.rom import reduce as rr
from solver.rom.reduce import reduce_model

GRID = (0.0, 50.0)


@pytest.fixture(scope="module")
def model():
    return build_model("paper-shell-1", nx=2, ny=2)


def build(model, directory, **kw):
    args = {"n_modes": 2, "dT_grid": GRID, "cache": directory}
    args.update(kw)
    return reduce_model(model, **args)


def only_file(directory):
    files = sorted(os.listdir(directory))
    assert len(files) == 1, files
    return directory / files[0]


def test_round_trip_bit_identical(model, tmp_path, monkeypatch):
    """A ROM read back from the cache equals the built one bit for bit (all fields)."""
    fresh = build(model, tmp_path)
    path = only_file(tmp_path)
    assert path.name == f"rom-{fresh.key}.npz"

    def no_build(*a, **k):
        raise AssertionError("cache hit expected, but the ROM was rebuilt")

    monkeypatch.setattr(rr, "build_reduced_model", no_build)
    again = build(model, tmp_path)
    assert again.same_as(fresh)
    assert again.basis_info == fresh.basis_info
    assert rc.load_rom(path, fresh.key).same_as(fresh)


def test_truncated_file_is_rebuilt(model, tmp_path):
    """A truncated file is rejected with a warning and rebuilt (never trusted)."""
    fresh = build(model, tmp_path)
    path = only_file(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(rc.RomCacheError, match="unreadable|missing"):
        rc.load_rom(path, fresh.key)
    with pytest.warns(rc.RomCacheWarning, match="rebuilding"):
        rebuilt = build(model, tmp_path)
    assert rebuilt.same_as(fresh)
    assert rc.load_rom(path, fresh.key).same_as(fresh)  # the file was rewritten


def _rewrite(path, mutate):
    """Rewrite an npz, applying ``mutate(dict_of_arrays)`` but keeping the stored checksum."""
    with np.load(path) as z:
        d = {k: np.array(z[k]) for k in z.files}
    mutate(d)
    buf = io.BytesIO()
    np.savez(buf, **d)
    path.write_bytes(buf.getvalue())


def test_corrupted_array_fails_checksum_and_is_rebuilt(model, tmp_path):
    """A valid zip whose array changed by one ulp fails the checksum and is rebuilt."""
    fresh = build(model, tmp_path)
    path = only_file(tmp_path)

    def bump(d):
        d["K3_packed"] = d["K3_packed"].copy()
        d["K3_packed"].flat[0] = np.nextafter(d["K3_packed"].flat[0], np.inf)

    _rewrite(path, bump)
    with pytest.raises(rc.RomCacheError, match="checksum"):
        rc.load_rom(path, fresh.key)
    with pytest.warns(rc.RomCacheWarning):
        assert build(model, tmp_path).same_as(fresh)


def test_nonfinite_and_misshapen_files_rejected(model, tmp_path):
    """Non-finite values and inconsistent shapes are rejected (each with its reason)."""
    fresh = build(model, tmp_path)
    path = only_file(tmp_path)
    good = path.read_bytes()

    def nan(d):
        d["r0"] = d["r0"].copy()
        d["r0"][0, 0] = np.nan

    _rewrite(path, nan)
    with pytest.raises(rc.RomCacheError, match="non-finite"):
        rc.load_rom(path, fresh.key)

    path.write_bytes(good)

    def reshaper(name, fn):
        def mutate(d):
            d[name] = fn(d[name])
            stored = {k: v for k, v in d.items() if not k.startswith("__")}
            d["__checksum__"] = np.array(rc._checksum(stored, str(d["__meta__"][()])))
        return mutate  # the checksum is made consistent: the shape checks must catch it

    for name, fn, reason in [("w_center", lambda a: a[:1], "inconsistent"),
                             ("K3_shape", lambda a: a + 1, "packed K3 has shape"),
                             ("K2_shape", lambda a: a[:2], "invalid shape record")]:
        path.write_bytes(good)
        _rewrite(path, reshaper(name, fn))
        with pytest.raises(rc.RomCacheError, match=reason):
            rc.load_rom(path, fresh.key)


def test_stale_version_and_wrong_key_rejected(model, tmp_path, monkeypatch):
    """A file of another format version, or carrying another key, is stale."""
    fresh = build(model, tmp_path)
    path = only_file(tmp_path)
    with pytest.raises(rc.RomCacheError, match="does not match"):
        rc.load_rom(path, "0" * 64)
    monkeypatch.setattr(rc, "FORMAT_VERSION", rc.FORMAT_VERSION + 1)
    with pytest.raises(rc.RomCacheError, match="format version"):
        rc.load_rom(path, fresh.key)


def test_key_depends_on_every_input(model):
    """Different config / n_modes / grid / basis options give different keys; same give same."""
    from solver.config import config_hash

    h = config_hash(model.config)
    base = rc.cache_key(h, 2, np.array(GRID), {"basis_dT": 0.0, "static_shapes": []})
    assert base == rc.cache_key(h, 2, list(GRID), {"static_shapes": [], "basis_dT": 0.0})
    h3 = config_hash(build_model("paper-shell-3", nx=2, ny=2).config)
    h_mesh = config_hash(build_model("paper-shell-1", nx=2, ny=3).config)
    others = [
        rc.cache_key(h3, 2, GRID, {"basis_dT": 0.0, "static_shapes": []}),
        rc.cache_key(h_mesh, 2, GRID, {"basis_dT": 0.0, "static_shapes": []}),
        rc.cache_key(h, 3, GRID, {"basis_dT": 0.0, "static_shapes": []}),
        rc.cache_key(h, 2, (0.0, np.nextafter(50.0, 0.0)), {"basis_dT": 0.0, "static_shapes": []}),
        rc.cache_key(h, 2, GRID, {"basis_dT": 10.0, "static_shapes": []}),
        rc.cache_key(h, 2, GRID, {"basis_dT": 0.0, "static_shapes": [{"dT": 1.0, "lam": 0.0}]}),
    ]
    assert len(set(others + [base])) == len(others) + 1


def test_fe_code_fingerprint_sees_fe_code_and_data_only(tmp_path, monkeypatch):
    """The FE code fingerprint (part of the ROM and flutter-table keys) changes when an FE
    source file, the reduction or a material table changes, and not when the ROM time
    integration or the report code does (on a copy of the package)."""
    import shutil
    from pathlib import Path

    import solver

    src = Path(solver.__file__).parent
    root = tmp_path / "solver"
    shutil.copytree(src, root, ignore=shutil.ignore_patterns("__pycache__"))
    base = rc.fe_code_fingerprint(str(root))
    assert base == rc.fe_code_fingerprint(str(src))  # content, not location

    def touched(rel):
        p = root / rel
        old = p.read_bytes()
        p.write_bytes(old + b"\n")
        try:
            rc.fe_code_fingerprint.cache_clear()
            return rc.fe_code_fingerprint(str(root))
        finally:
            p.write_bytes(old)
            rc.fe_code_fingerprint.cache_clear()

    flutter = tuple(f"flutter/{p.name}" for p in sorted((src / "flutter").glob("*.py")))
    assert len(flutter) > 1
    for rel in ("element.py", "assembly.py", *flutter, "rom/reduce.py", "rom/model.py",
                "rom/basis.py", "rom/coefficients.py", "rom/certificate.py",
                "data/nitinol_recovery_stress.csv"):
        assert touched(rel) != base, rel
    for rel in ("rom/newmark.py", "rom/integrator.py"):
        assert touched(rel) == base, rel


def test_files_from_other_fe_code_are_rebuilt_not_reused(model, tmp_path, monkeypatch):
    """The cache key names the physics (unchanged by a code edit, so trained agents keep
    matching it); the file records the FE code fingerprint, and a ROM or flutter table
    written by other FE code is rejected with a warning and rebuilt (same key, new file)."""
    from smahc_env import flutter_table as ft

    rom1 = build(model, tmp_path)
    path = only_file(tmp_path)
    monkeypatch.setattr(rc, "fe_code_fingerprint", lambda root=None: "0" * 64)
    with pytest.warns(rc.RomCacheWarning, match="other FE code"):
        rom2 = build(model, tmp_path)
    assert rom2.key == rom1.key and only_file(tmp_path) == path
    assert json.loads(str(np.load(path)["__meta__"][()]))["fe_code"] == "0" * 64
    monkeypatch.undo()

    kw = dict(dT=(0.0,), n_modes=2, lam_step=200.0, tol=5.0, cache=str(tmp_path / "tab"))
    cfg = model.config
    t1 = ft.flutter_table(cfg, **kw)
    ft._MEMO.clear()
    monkeypatch.setattr(rc, "fe_code_fingerprint", lambda root=None: "0" * 64)
    with pytest.warns(ft.FlutterTableWarning, match="other FE code"):
        t2 = ft.flutter_table(cfg, **kw)
    ft._MEMO.clear()
    assert t2.key == t1.key and t2.lambda_cr[0] == t1.lambda_cr[0]


def test_different_config_builds_its_own_file(model, tmp_path):
    """Two configurations in one directory get two files, neither read for the other."""
    a = build(model, tmp_path)
    b = build(build_model("paper-shell-3", nx=2, ny=2), tmp_path)
    assert a.key != b.key and a.config_hash != b.config_hash
    assert len(os.listdir(tmp_path)) == 2
    assert not np.array_equal(a.r0, b.r0)


class _Interrupt(BaseException):
    """Stands in for a kill / KeyboardInterrupt in the middle of a write."""


def test_interrupted_writer_leaves_no_partial_file(model, tmp_path, monkeypatch):
    """An exception during the write leaves neither a partial nor a temporary file.

    Simulated by making ``os.fsync`` (called after the bytes are written, before the
    rename) raise; a previously valid file stays valid.
    """
    fresh = rr.build_reduced_model(model, 2, GRID, key="k" * 64)

    def boom(fd):
        raise _Interrupt()

    target = tmp_path / "rom.npz"
    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(_Interrupt):
        rc.save_rom(fresh, target)
    assert os.listdir(tmp_path) == []
    monkeypatch.undo()

    rc.save_rom(fresh, target)
    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(_Interrupt):
        rc.save_rom(fresh, target)
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ["rom.npz"]
    assert rc.load_rom(target, "k" * 64).same_as(fresh)


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    """$SMAHC_CACHE_DIR sets the default directory; an explicit directory wins."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path / "env"))
    assert rc.cache_dir() == tmp_path / "env"
    assert rc.cache_dir(tmp_path / "x") == tmp_path / "x"
    monkeypatch.delenv("SMAHC_CACHE_DIR")
    assert rc.cache_dir().parts[-3:] == (".cache", "smahc", "rom")


def test_cache_false_writes_nothing(model, tmp_path, monkeypatch):
    """cache=False neither reads nor writes (default directory redirected to tmp_path)."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path))
    build(model, False)
    assert os.listdir(tmp_path) == []


def test_symmetric_tensors_stored_packed(model, tmp_path):
    """K2, K3 are stored at sorted index tuples only: C(N+2, 3) and C(N+3, 4) per temperature.

    Source: combinatorics of fully symmetric tensors; the round trip test above shows the
    expansion is exact.
    """
    from math import comb

    fresh = build(model, tmp_path, n_modes=3)
    with np.load(only_file(tmp_path)) as z:
        assert "K3" not in z.files and "K2" not in z.files
        assert z["K3_packed"].shape == (len(GRID), comb(3 + 3, 4))
        assert z["K2_packed"].shape == (len(GRID), comb(3 + 2, 3))
    assert rc.load_rom(only_file(tmp_path), fresh.key).same_as(fresh)


def test_metadata_is_json(model, tmp_path):
    """Stored metadata is strict JSON with the format version and key (inspectable)."""
    fresh = build(model, tmp_path)
    with np.load(only_file(tmp_path)) as z:
        meta = json.loads(str(z["__meta__"][()]))
    assert meta["format_version"] == rc.FORMAT_VERSION and meta["key"] == fresh.key


def test_certificate_stored_and_loaded(tmp_path):
    """A certified ROM's certificate is written into its file and read back equal; the
    certification options enter the key (a certified and an uncertified build differ)."""
    model = build_model("paper-plate", nx=2, ny=2)
    plain = reduce_model(model, n_modes=2, dT_grid=GRID, cache=tmp_path)
    cert = reduce_model(model, n_modes=2, dT_grid=GRID, cache=tmp_path, certify_dT=[0.0],
                        max_basis=2)
    assert plain.key != cert.key and plain.certificate == {}
    assert cert.certificate["entries"][0]["dT"] == 0.0
    again = rc.load_rom(rc.cache_path(cert.key, tmp_path), cert.key)
    assert again.certificate == cert.certificate and again.same_as(cert)
    assert rc.FORMAT_VERSION >= 3
