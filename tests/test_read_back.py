"""Files read back are validated before they are trusted (issue 30, item 4;
``docs/reliability.md``, "Files read back").

Each test damages one kind of file in a way that keeps it parseable (a digit changed, a
flag flipped, wrong types) and checks that it is refused, not used; each has a negative
control (the undamaged file is accepted). The journal parts of sweeps are in
``tests/test_journal_integrity.py``.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from solver.errors import SmahcInputError

# ---------------------------------------------------------------- observation statistics
GOOD_NORM = {"mean": [0.0, 1.0], "var": [1.0, 4.0], "count": 10.0, "clip_obs": 10.0,
             "epsilon": 1e-8, "enabled": True}


@pytest.mark.parametrize("field, value", [
    ("mean", [0.0, "1"]), ("mean", [[0.0, 1.0]]), ("mean", []), ("var", [1.0, -4.0]),
    ("var", [1.0]), ("count", "10"), ("clip_obs", 0.0), ("epsilon", None),
    ("enabled", "false"), (None, [1, 2]),
])
def test_norm_stats_refused(tmp_path, field, value):
    """``obs_norm.json`` with a wrong type or an impossible value (a nested list that
    ``ravel`` used to flatten silently, a negative variance, ``"false"`` read as True) is
    one :class:`SmahcInputError` naming ``obs_norm`` and the field."""
    from agents.saved import NormStats

    d = dict(GOOD_NORM) if field is not None else value
    if field is not None:
        d[field] = value
    p = tmp_path / "n.json"
    p.write_text(json.dumps(d))
    with pytest.raises(SmahcInputError) as ei:
        NormStats.load(p)
    assert ei.value.field == "obs_norm"
    if field is not None:
        assert field in str(ei.value)


def test_norm_stats_nonfinite_and_bytes(tmp_path):
    """NaN (Python's json reads the token) and non-UTF-8 bytes are refused too; the good
    file loads (control)."""
    from agents.saved import NormStats

    p = tmp_path / "n.json"
    p.write_text(json.dumps(GOOD_NORM).replace("4.0", "NaN"))
    with pytest.raises(SmahcInputError, match="var"):
        NormStats.load(p)
    p.write_bytes(b"\xff\xfe{}")
    with pytest.raises(SmahcInputError, match="cannot read"):
        NormStats.load(p)
    p.write_text(json.dumps(GOOD_NORM))
    ns = NormStats.load(p)
    np.testing.assert_array_equal(ns.var, [1.0, 4.0])


# ------------------------------------------------------------------------ agent files
@pytest.fixture
def agent_copy(tmp_path):
    """The shipped ppo agent copied into a run directory (agent.json, model, statistics)."""
    from agents.saved import MODELS_DIR

    meta = json.loads((MODELS_DIR / "ppo-default.json").read_text())
    shutil.copyfile(MODELS_DIR / meta["model"], tmp_path / "model.zip")
    shutil.copyfile(MODELS_DIR / meta["obs_norm"], tmp_path / "obs_norm.json")
    meta["model"], meta["obs_norm"] = "model.zip", "obs_norm.json"
    (tmp_path / "agent.json").write_text(json.dumps(meta))
    return tmp_path


def test_shipped_agents_record_digests():
    """Every shipped agent records the sha256 of its model and statistics, and they match
    the files (control for the tests below)."""
    from agents.saved import AgentSpec, shipped_agents

    assert shipped_agents()
    for name in shipped_agents():
        spec = AgentSpec.locate(name)
        assert set(spec.meta["sha256"]) == {"model", "obs_norm"}
        spec.verify_files()


@pytest.mark.parametrize("which", ["model.zip", "obs_norm.json"])
def test_agent_file_changed_is_refused(agent_copy, which):
    """One byte changed in the model zip or a digit in the statistics (still a valid zip
    entry / valid JSON): refused by the recorded sha256 before anything is loaded."""
    from agents.saved import AgentSpec

    f = agent_copy / which
    b = bytearray(f.read_bytes())
    i = b.index(b"1") if which == "obs_norm.json" else len(b) // 2
    b[i] = ord("2") if which == "obs_norm.json" else b[i] ^ 0x01
    f.write_bytes(bytes(b))
    spec = AgentSpec.load(agent_copy / "agent.json")
    with pytest.raises(SmahcInputError, match="does not match the sha256"):
        spec.verify_files()


def test_agent_digest_field_types(agent_copy):
    """A malformed ``sha256`` field is refused when the agent file is read."""
    from agents.saved import AgentSpec

    meta = json.loads((agent_copy / "agent.json").read_text())
    meta["sha256"] = {"model": 3}
    (agent_copy / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(SmahcInputError, match="sha256"):
        AgentSpec.load(agent_copy / "agent.json")


# ----------------------------------------------------------------- stability-map caches
def test_stability_scan_cache_refuses_damage(tmp_path):
    """``stability-scan-<key>.json`` (reproduce's map cache): a digit changed in the map
    fails the checksum; a JSON list (not an object: an AttributeError before the fix) and
    deep nesting (RecursionError) are refused; a valid file is read (control)."""
    from smahc.reproduce import maps as M

    key = "k" * 64
    body = {"lambda_cr": [583.25], "status": ["flutter"]}
    good = {"format": M.FORMAT_VERSION, "key": key, "map": body,
            "checksum": M._checksum(body)}
    p = tmp_path / "s.json"
    p.write_text(json.dumps(good))
    assert M._load(p, key) == body
    p.write_text(json.dumps(good).replace("583.25", "483.25"))
    assert M._load(p, key) is None
    for text in ("[1, 2]", "[" * 100_000 + "]" * 100_000, "\"x\""):
        p.write_text(text)
        assert M._load(p, key) is None
    p.write_text(json.dumps(good))
    assert M._load(p, "other") is None


# --------------------------------------------------------- env ROM certificate cache
def test_env_rom_certificate_cache_edit_refused(tmp_path):
    """``rom-certificate-<key>.json``: a failed certificate edited to ``passed: true``
    (its other fields untouched, still valid JSON) is refused by the checksum and
    recomputed, so the ROM is still refused; before the fix the edit was trusted."""
    from smahc_env.flutter_table import RomCertificateError, check_env_rom
    from solver.config import load_config
    from solver.flutter import flutter_boundary
    from solver.model import build_model
    from solver.rom.family import family_cases, family_config
    from solver.rom.reduce import reduce_model

    model = build_model(load_config(family_config(family_cases()[0], 4, 4)))
    rom = reduce_model(model, n_modes=2, dT_grid=[0.0, 1.0], cache=False)
    fe = flutter_boundary(model, 0.0, criterion="damped")

    class Table:  # the FE damped boundary: the 2-mode ROM misses it by more than 0.1 %
        dT = np.array([0.0])
        lambda_cr = np.array([fe.lambda_cr_damped])

    cert = check_env_rom(rom, Table(), tolerance=1e-3, allow_uncertified=True, cache=tmp_path)
    assert not cert["passed"]
    (f,) = tmp_path.glob("rom-certificate-*.json")
    d = json.loads(f.read_text())
    assert "checksum" in d
    d["passed"] = True
    f.write_text(json.dumps(d))
    with pytest.raises(RomCertificateError):
        check_env_rom(rom, Table(), tolerance=1e-3, cache=tmp_path)
    assert "checksum" in json.loads(f.read_text())  # rewritten


# ------------------------------------------------------------------------ ROM cache
def test_rom_cache_metadata_not_an_object(tmp_path):
    """A ROM file whose metadata entry is valid JSON but not an object (``[1]``): a
    RomCacheError (the cache then rebuilds), not an AttributeError from ``meta.get``; the
    untouched file loads (control)."""
    import io
    import zipfile

    from solver.config import load_config
    from solver.model import build_model
    from solver.rom.cache import RomCacheError, load_rom, save_rom
    from solver.rom.family import family_cases, family_config
    from solver.rom.reduce import reduce_model

    model = build_model(load_config(family_config(family_cases()[0], 4, 4)))
    rom = reduce_model(model, n_modes=2, dT_grid=[0.0, 1.0], cache=False)
    good = save_rom(rom, tmp_path / "r.npz")
    np.testing.assert_array_equal(load_rom(good).K1, rom.K1)
    buf = io.BytesIO()
    np.save(buf, np.array("[1]"))
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = buf.getvalue() if item.filename == "__meta__.npy" else zin.read(item)
            zout.writestr(item, data)
    with pytest.raises(RomCacheError, match="not a JSON object"):
        load_rom(bad)
