"""Tests of solver.config and solver.presets: presets, defaults, round trips, hashes, errors."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
import tomllib

import pytest

from solver.config import (
    PanelConfig,
    config_hash,
    from_dict,
    load_config,
    panel_config,
    with_overrides,
)
from solver.errors import ConfigError
from solver.io import dumps_toml
from solver.presets import list_presets

PAPER_LAYUP = (0.0, -45.0, 45.0, 90.0, 90.0, 45.0, -45.0, 0.0)
EXPECTED_PRESETS = {
    "paper-plate",
    "paper-shell-1",
    "paper-shell-3",
    "paper-smahc-plate",
    "paper-smahc-shell-1",
    "paper-smahc-shell-3",
    "fig4-shell",
}


def minimal() -> dict:
    return {
        "panel": {"a": 0.3, "b": 0.2, "h": 0.001},
        "laminate": {"layup": [0, 90, 90, 0]},
    }


def full_user(tmp_path) -> dict:
    mod = tmp_path / "Es.csv"
    mod.write_text("# user modulus\nT_C,E_GPa\n0,30\n50,45\n100,70\n")
    rec = tmp_path / "sr.csv"
    rec.write_text("T_C,prestrain_2pct_MPa,prestrain_4pct_MPa\n20,0,0\n60,100,150\n120,200,260\n")
    return {
        "name": "user",
        "description": "a user panel",
        "panel": {"a": 0.4, "b": 0.3, "h": 0.002, "H_over_h": 2, "boundary": "simply_supported",
                  "inplane": "movable"},
        "laminate": {"layup": [0, 30, -30, 90], "material": "alu"},
        "sma": {"volume_fraction": 0.15, "prestrain": 0.03, "A_s": 35,
                "modulus_table": str(mod), "recovery_table": str(rec)},
        "materials": {"alu": {"E1": 71e9, "nu12": 0.3, "rho": 2700, "alpha1": 22.5e-6,
                              "E1_tc": -1e-4}},
        "mesh": {"nx": 6, "ny": 4, "membrane": "bilinear", "gauss": 5},
        "aero": {"mu_over_M": 0.02, "mach": 3.0, "D110": 0},
        "temperature": {"T_ref": 20.0},
    }  # fmt: skip


# --------------------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------------------
def test_preset_list_and_descriptions():
    """All seven presets of the brief exist, each with a non-empty one-line description."""
    names = [n for n, _ in list_presets()]
    assert set(names) == EXPECTED_PRESETS
    for _, desc in list_presets():
        assert desc and "\n" not in desc


@pytest.mark.parametrize("name", sorted(EXPECTED_PRESETS))
def test_presets_load_and_round_trip(name):
    """Every preset validates, and from_dict(to_dict()) reproduces it exactly."""
    cfg = load_config(name)
    assert isinstance(cfg, PanelConfig)
    assert cfg.name == name
    assert cfg.laminate.layup == PAPER_LAYUP
    assert cfg.laminate.material == "graphite_epoxy"
    assert cfg.mesh.membrane == "bilinear" and (cfg.mesh.nx, cfg.mesh.ny) == (8, 8)
    assert cfg.panel.inplane == "immovable"
    assert cfg.T_ref == 21.0
    assert from_dict(cfg.to_dict()) == cfg


def test_paper_presets_geometry():
    """Paper panels (Sec. IV): 0.381 x 0.305 x 0.0013 m, clamped, H/h = 0, 1, 3; SMAHC V_s = 0.1
    and 3 % prestrain. Values from the paper text, exact."""
    for name, hh, sma in [
        ("paper-plate", 0.0, False),
        ("paper-shell-1", 1.0, False),
        ("paper-shell-3", 3.0, False),
        ("paper-smahc-plate", 0.0, True),
        ("paper-smahc-shell-1", 1.0, True),
        ("paper-smahc-shell-3", 3.0, True),
    ]:
        c = load_config(name)
        assert (c.panel.a, c.panel.b, c.panel.h) == (0.381, 0.305, 0.0013)
        assert c.panel.boundary == "clamped"
        assert c.panel.H_over_h == hh
        assert c.panel.H == pytest.approx(hh * 0.0013, rel=1e-15, abs=0)
        if sma:
            assert c.sma.volume_fraction == 0.1 and c.sma.prestrain == 0.03
        else:
            assert c.sma is None


def test_fig4_shell_rise_from_radius():
    """Fig. 4 shell: R_x/a = 40, a = 0.356 m, h = 1 mm -> H = a^2/(8 R_x) = a/320 = 1.1125 mm,
    H/h = 1.1125 (formulation sec. 1 quotes 1.11). Tolerance 1e-12 relative."""
    c = load_config("fig4-shell")
    assert (c.panel.a, c.panel.b, c.panel.h) == (0.356, 0.254, 0.001)
    assert c.panel.boundary == "simply_supported"
    assert c.panel.Rx_over_a == 40.0
    assert c.panel.H == pytest.approx(0.356**2 / (8 * 40 * 0.356), rel=1e-12)
    assert c.panel.H_over_h == pytest.approx(1.1125, rel=1e-12)


# --------------------------------------------------------------------------------------
# Defaults, TOML, round trips
# --------------------------------------------------------------------------------------
def test_defaults_of_a_user_config():
    """Documented defaults: clamped, immovable, flat, graphite_epoxy, 8 x 8 bicubic, 4 Gauss
    points, mu/M = 0.01, Mach 0, D110 computed, T_ref = 21 C, no SMA."""
    c = panel_config(**minimal())
    assert c.panel.boundary == "clamped" and c.panel.inplane == "immovable"
    assert c.panel.H == 0.0 and c.panel.Rx_over_a is None
    assert c.laminate.material == "graphite_epoxy"
    assert (c.mesh.nx, c.mesh.ny, c.mesh.membrane, c.mesh.gauss) == (8, 8, "bicubic", 4)
    assert (c.aero.mu_over_M, c.aero.mach, c.aero.D110) == (0.01, 0.0, 0.0)
    assert c.T_ref == 21.0 and c.sma is None and c.materials == ()
    assert c.laminate.layup == (0.0, 90.0, 90.0, 0.0)


def test_sma_defaults():
    """[sma] with only volume_fraction: prestrain 0.03 and A_s = 21 C by default."""
    d = minimal() | {"sma": {"volume_fraction": 0.2}}
    c = from_dict(d)
    assert (c.sma.prestrain, c.sma.A_s) == (0.03, 21.0)
    assert c.sma.modulus_table_path is None and c.sma.recovery_table_path is None


def test_isotropic_material_defaults(isotropic_material):
    """E2 = E1, G12 = E1/(2(1+nu12)), alpha2 = alpha1 when omitted; T_ref from [temperature]."""
    d = minimal() | {"materials": {"alu": isotropic_material}, "temperature": {"T_ref": 15}}
    d["laminate"]["material"] = "alu"
    c = from_dict(d)
    m = c.host_material
    assert m.E2 == 71e9 and m.alpha2 == 22.5e-6
    assert m.G12 == pytest.approx(71e9 / 2.6, rel=1e-15)
    assert m.T_ref == 15.0


def test_toml_file_and_relative_tables(tmp_path):
    """A TOML file loads; relative table paths resolve against the file's directory; name
    defaults to the file stem; the result round-trips through to_dict / from_dict."""
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "Es.csv").write_text("T_C,E_GPa\n0,30\n100,70\n")
    f = tmp_path / "mypanel.toml"
    f.write_text(
        """
[panel]
a = 0.3
b = 0.2
h = 0.001
Rx_over_a = 50
[laminate]
layup = [0, 90, 90, 0]
[sma]
volume_fraction = 0.1
modulus_table = "tables/Es.csv"
"""
    )
    c = load_config(f)
    assert c.name == "mypanel"
    assert c.sma.modulus.E == (30e9, 70e9)
    assert c.sma.modulus_table_path == str((tmp_path / "tables" / "Es.csv").resolve())
    assert load_config(str(f)) == c
    assert from_dict(c.to_dict()) == c


def test_full_user_config_round_trip_and_toml_text(tmp_path):
    """All sections: dict -> config -> dict -> config is the identity, and the TOML text of
    to_dict() parses back to the same dict (solver.io.dumps_toml)."""
    c = from_dict(full_user(tmp_path))
    assert from_dict(c.to_dict()) == c
    text = dumps_toml(c.to_dict())
    assert tomllib.loads(text) == c.to_dict()
    assert from_dict(tomllib.loads(text)) == c


def test_aero_C_a_full_expression():
    """C_a = (M^2-2)^2/(M^2-1)^2 * mu/beta, mu = (mu/M) M (formulation sec. 3), at M = 3:
    (7^2/8^2) * 0.03 / sqrt(8). Tends to mu/M for large M (within 1 % at M = 100)."""
    c = with_overrides("paper-plate", {"aero.mach": 3.0})
    assert c.aero.C_a == pytest.approx(49 / 64 * 0.03 / math.sqrt(8), rel=1e-14)
    c = with_overrides("paper-plate", {"aero.mach": 100.0})
    assert c.aero.C_a == pytest.approx(0.01, rel=0.01)
    assert load_config("paper-plate").aero.C_a == 0.01


# --------------------------------------------------------------------------------------
# Hash and overrides
# --------------------------------------------------------------------------------------
def test_config_hash_properties(tmp_path):
    """The hash is a 64-hex sha256, equal for equal physics (labels excluded), different for
    any physical change, sensitive to user-table contents and not to their location."""
    c = load_config("paper-smahc-plate")
    h = c.config_hash()
    assert len(h) == 64 and int(h, 16) >= 0
    assert config_hash(from_dict(c.to_dict())) == h
    assert with_overrides(c, {"name": "other", "description": "x"}).config_hash() == h
    changed = [
        {"panel.h": 0.0014},
        {"sma.volume_fraction": 0.11},
        {"sma.A_s": 22.0},
        {"mesh.nx": 9},
        {"laminate.layup": [0, 45, -45, 90, 90, -45, 45, 0]},
        {"temperature.T_ref": 20.0},
    ]
    hashes = {with_overrides(c, o).config_hash() for o in changed}
    assert len(hashes) == len(changed) and h not in hashes

    d = full_user(tmp_path)
    h1 = from_dict(d).config_hash()
    moved = tmp_path / "moved"
    moved.mkdir()
    (moved / "Es.csv").write_text((tmp_path / "Es.csv").read_text())
    d2 = copy.deepcopy(d)
    d2["sma"]["modulus_table"] = str(moved / "Es.csv")
    assert from_dict(d2).config_hash() == h1
    (moved / "Es.csv").write_text("T_C,E_GPa\n0,30\n50,46\n100,70\n")
    assert from_dict(d2).config_hash() != h1


def test_config_hash_stable_across_processes():
    """Determinism: a fresh interpreter computes the same hash (no salted hashing, no ids)."""
    code = (
        "from solver.config import load_config; print(load_config('paper-shell-3').config_hash())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == load_config("paper-shell-3").config_hash()


def test_with_overrides():
    """Dotted overrides are applied and re-validated; the base is unchanged; H_over_h replaces
    Rx_over_a; a missing [sma] is created; None removes a section."""
    base = load_config("paper-plate")
    c = with_overrides(base, {"sma.volume_fraction": 0.2, "panel.H_over_h": 3})
    assert c.sma.volume_fraction == 0.2 and c.panel.H_over_h == 3.0
    assert base.sma is None and base.panel.H_over_h == 0.0
    assert c.name == "paper-plate"
    f = with_overrides("fig4-shell", {"panel.H_over_h": 2})
    assert f.panel.Rx_over_a is None and f.panel.H_over_h == 2.0
    back = with_overrides(f, {"panel.Rx_over_a": 40.0})
    assert back == load_config("fig4-shell")
    plain = with_overrides("paper-smahc-plate", {"sma": None})
    assert plain.sma is None
    assert plain.config_hash() == load_config("paper-plate").config_hash()


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"sma.volume_fraction": 1.5}, "sma.volume_fraction"),
        ({"panel.c": 1.0}, "panel.c"),
        ({"panel.h.x": 1.0}, "panel.h"),
        ({"mesh.nx": 0}, "mesh.nx"),
        ({"": 1}, ""),
    ],
)
def test_with_overrides_errors(overrides, key):
    """Invalid overrides raise ConfigError naming the dotted key."""
    with pytest.raises(ConfigError) as ei:
        with_overrides("paper-plate", overrides)
    assert ei.value.key == key


# --------------------------------------------------------------------------------------
# Bad input: one ConfigError naming the key and the reason
# --------------------------------------------------------------------------------------
def _set(d: dict, dotted: str, value) -> dict:
    d = copy.deepcopy(d)
    parts = dotted.split(".")
    node = d
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return d


def _sma(**kw) -> dict:
    return minimal() | {"sma": {"volume_fraction": 0.1} | kw}


BAD = [
    # (id, config dict, expected key, fragment of the reason)
    ("unknown section", minimal() | {"foo": {}}, "foo", "unknown section"),
    ("unknown key", _set(minimal(), "panel.c", 1.0), "panel.c", "unknown key"),
    ("unknown key mesh", _set(minimal(), "mesh.nz", 1), "mesh.nz", "unknown key"),
    ("string for number", _set(minimal(), "panel.a", "0.3"), "panel.a", "must be a number"),
    ("bool for number", _set(minimal(), "panel.b", True), "panel.b", "must be a number"),
    ("bool for int", _set(minimal(), "mesh.nx", True), "mesh.nx", "must be an integer"),
    ("float for int", _set(minimal(), "mesh.ny", 8.0), "mesh.ny", "must be an integer"),
    ("zero size", _set(minimal(), "panel.a", 0.0), "panel.a", "positive"),
    ("negative size", _set(minimal(), "panel.h", -0.001), "panel.h", "positive"),
    ("negative rise", _set(minimal(), "panel.H_over_h", -1), "panel.H_over_h", "non-negative"),
    ("zero radius", _set(minimal(), "panel.Rx_over_a", 0), "panel.Rx_over_a", "positive"),
    ("both rise and radius", _set(_set(minimal(), "panel.H_over_h", 1), "panel.Rx_over_a", 40),
     "panel.Rx_over_a", "mutually exclusive"),
    ("missing size", {"panel": {"a": 0.3, "b": 0.2}, "laminate": {"layup": [0]}}, "panel.h",
     "required"),
    ("missing section", {"panel": {"a": 0.3, "b": 0.2, "h": 0.001}}, "laminate", "required"),
    ("empty layup", _set(minimal(), "laminate.layup", []), "laminate.layup", "empty"),
    ("layup not list", _set(minimal(), "laminate.layup", "0,90"), "laminate.layup", "list"),
    ("nan ply", _set(minimal(), "laminate.layup", [0, float("nan")]), "laminate.layup[1]",
     "finite"),
    ("V_s = 1", _sma(volume_fraction=1.0), "sma.volume_fraction", "[0, 1)"),
    ("V_s < 0", _sma(volume_fraction=-0.1), "sma.volume_fraction", "[0, 1)"),
    ("prestrain above", _sma(prestrain=0.06), "sma.prestrain", "no recovery-stress table"),
    ("prestrain below", _sma(prestrain=0.01), "sma.prestrain", "no recovery-stress table"),
    ("unknown material", _set(minimal(), "laminate.material", "steel"), "laminate.material",
     "unknown material"),
    ("builtin clash", minimal() | {"materials": {"graphite_epoxy": {"E1": 1e9}}},
     "materials.graphite_epoxy", "built-in"),
    ("material bad E", minimal() | {"materials": {"x": {"E1": -1e9, "nu12": 0.3, "rho": 1,
     "alpha1": 0}}}, "materials.x.E1", "positive"),
    ("material missing", minimal() | {"materials": {"x": {"E1": 1e9}}}, "materials.x.nu12",
     "required"),
    ("material unknown key", minimal() | {"materials": {"x": {"E": 1e9}}}, "materials.x.E",
     "unknown key"),
    ("nan anywhere", _set(minimal(), "panel.b", float("nan")), "panel.b", "finite"),
    ("inf anywhere", _set(minimal(), "aero.mu_over_M", float("inf")), "aero.mu_over_M", "finite"),
    ("inf T_ref", _set(minimal(), "temperature.T_ref", float("-inf")), "temperature.T_ref",
     "finite"),
    ("bad boundary", _set(minimal(), "panel.boundary", "free"), "panel.boundary", "one of"),
    ("bad inplane", _set(minimal(), "panel.inplane", "fixed"), "panel.inplane", "one of"),
    ("bad membrane", _set(minimal(), "mesh.membrane", "cubic"), "mesh.membrane", "one of"),
    ("gauss range", _set(minimal(), "mesh.gauss", 11), "mesh.gauss", "[2, 10]"),
    ("subsonic mach", _set(minimal(), "aero.mach", 1.2), "aero.mach", "sqrt(2)"),
    ("missing table", _sma(modulus_table="/nonexistent/Es.csv"), "sma.modulus_table",
     "no such file"),
    ("missing rec table", _sma(recovery_table="/nonexistent/sr.csv"), "sma.recovery_table",
     "no such file"),
    ("section not table", minimal() | {"mesh": 8}, "mesh", "table"),
    ("name not string", minimal() | {"name": 3}, "name", "string"),
]  # fmt: skip


@pytest.mark.parametrize("d, key, fragment", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_names_key(d, key, fragment):
    """Each invalid value raises one ConfigError (a ValueError) whose key is the dotted key and
    whose message names it and says why."""
    with pytest.raises(ConfigError) as ei:
        from_dict(d)
    err = ei.value
    assert isinstance(err, ValueError)
    assert err.key == key
    assert fragment in err.reason
    assert f"config key '{key}'" in str(err)


def test_error_message_format():
    """The message format of the brief, verbatim."""
    with pytest.raises(ConfigError) as ei:
        from_dict(_set(minimal(), "panel.h", -0.001))
    assert str(ei.value) == "config key 'panel.h': must be a positive finite number (got -0.001)"


def test_interpolated_prestrain_is_accepted():
    """A prestrain between table columns (4 %, between 3 % and 5 %) is valid."""
    assert from_dict(_sma(prestrain=0.04)).sma.prestrain == 0.04


def test_unknown_preset_lists_known():
    """An unknown preset name: ConfigError listing every known preset."""
    with pytest.raises(ConfigError) as ei:
        load_config("paper-plait")
    msg = str(ei.value)
    assert "paper-plait" in msg
    for name in EXPECTED_PRESETS:
        assert name in msg


def test_missing_config_file(tmp_path):
    """A missing TOML path: ConfigError naming the path."""
    p = tmp_path / "nope.toml"
    with pytest.raises(ConfigError) as ei:
        load_config(str(p))
    assert str(p) in str(ei.value) and "no such" in str(ei.value)


def test_toml_syntax_error_names_file(tmp_path):
    """A TOML syntax error: ConfigError naming the file and the TOML parser's reason."""
    p = tmp_path / "broken.toml"
    p.write_text("[panel]\na = = 0.3\n")
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert ei.value.source == str(p)
    assert str(p) in str(ei.value) and "TOML syntax error" in str(ei.value)


def test_error_in_file_names_file_and_key(tmp_path):
    """A bad value inside a TOML file: the message names both the file and the dotted key."""
    p = tmp_path / "bad.toml"
    p.write_text('[panel]\na = 0.3\nb = 0.2\nh = 0.001\nboundary = "pinned"\n'
                 "[laminate]\nlayup = [0]\n")  # fmt: skip
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert ei.value.key == "panel.boundary"
    assert str(p) in str(ei.value) and "'panel.boundary'" in str(ei.value)


def test_bad_source_type():
    """A source that is neither a preset, a path, a mapping nor a PanelConfig is refused."""
    with pytest.raises(ConfigError):
        load_config(42)


def test_configs_are_frozen_and_hashable():
    """Frozen dataclasses: attributes cannot be reassigned; configs hash (usable as cache keys)."""
    c = load_config("paper-plate")
    with pytest.raises(AttributeError):
        c.panel.a = 1.0  # type: ignore[misc]
    assert hash(c) == hash(load_config("paper-plate"))
    json.dumps(c.to_dict())  # plain JSON types only
