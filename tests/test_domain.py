"""The domain of validity of a configuration (issue 30, item 6; ``solver.limits.check_domain``,
``docs/configuration.md``).

Limits and their sources (docs/configuration.md, "The domain of validity"):

- shallow shell (Marguerre): rise ``H / min(a, b)`` refused above 1/5 (Vlasov's bound for
  shallow shells), warned above 1/8;
- thin plate (Kirchhoff, classical laminate theory): ``min(a, b) / h`` refused below 10,
  warned below 20 (Reddy, *Mechanics of Laminated Composite Plates and Shells*: shear
  deformation matters below side-to-thickness ~20);
- magnitudes: sides in [1 mm, 100 m], ``h >= 1 um``, user material constants in ranges
  that cannot under- or overflow;
- documents: at most 1 MiB, nested at most 32 deep.

Each limit is tested just inside and just outside (the boundary values computed here from
``H = (H/h) h`` and the ratios, not copied from the code's output). Before the fix the
issue's cases ended in tracebacks (``RecursionError``, ``ZeroDivisionError`` in
``reference_frequency``) or were accepted silently (``H_over_h = 300``).
"""

from __future__ import annotations

import json
import warnings

import pytest
from fuzz_support import run_cli

from solver import limits
from solver.config import load_config, with_overrides
from solver.errors import ConfigError
from solver.presets import PRESETS

PLATE = "paper-shell-1"  # a = 0.381, b = 0.305, h = 0.0013 m


def _toml(tmp_path, body: str, name: str = "c.toml"):
    p = tmp_path / name
    p.write_text(body)
    return p


def _panel_toml(a=0.381, b=0.305, h=0.0013, extra="H_over_h = 1.0", material=""):
    return f"""name = "dom"
[panel]
a = {a!r}
b = {b!r}
h = {h!r}
{extra}
[laminate]
layup = [0, 90, 90, 0]
{material}
[mesh]
nx = 4
ny = 4
membrane = "bilinear"
gauss = 3
"""


def _one_error(rc, out, err, key):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and out == "", (rc, err)
    assert len(lines) == 1 and "Traceback" not in err, lines
    assert f"'{key}'" in lines[0], lines[0]
    return lines[0]


def test_presets_inside_the_domain_without_warnings():
    """Every preset is valid and raises no DomainWarning (they are all shallow and thin:
    H / min(a, b) <= 0.013, min(a, b) / h >= 234)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", limits.DomainWarning)
        for name in PRESETS:
            cfg = load_config(name)
            p = cfg.panel
            assert p.H / min(p.a, p.b) < limits.SHALLOW_RISE_WARN
            assert min(p.a, p.b) / p.h > limits.THIN_SPAN_WARN


def test_issue_h_over_h_300_refused(tmp_path):
    """``H_over_h = 300`` on the paper shell: H = 0.39 m, 1.28 of b = 0.305 m: refused in
    one line naming panel.H_over_h (accepted silently before)."""
    rc, out, err = run_cli(["show", _toml(tmp_path, _panel_toml(extra="H_over_h = 300")),
                            "--json"])
    line = _one_error(rc, out, err, "panel.H_over_h")
    assert "shallow" in line


@pytest.mark.parametrize("rise, outcome", [(0.12, "ok"), (0.13, "warn"), (0.195, "warn"),
                                           (0.205, "error")])
def test_shallow_shell_limits(tmp_path, rise, outcome):
    """Rise H / min(a, b) on both sides of 1/8 (warning) and 1/5 (refusal); H/h is set from
    the target rise: H/h = rise * b / h."""
    h, b = 0.0013, 0.305
    toml = _panel_toml(h=h, b=b, extra=f"H_over_h = {rise * b / h!r}")
    rc, out, err = run_cli(["show", _toml(tmp_path, toml), "--json"])
    if outcome == "error":
        _one_error(rc, out, err, "panel.H_over_h")
        return
    assert rc == 0, err
    notes = json.loads(out).get("notes") or []
    warned = [ln for ln in err.splitlines() if "warning:" in ln]
    if outcome == "warn":
        assert len(notes) == 1 and "shallow-shell" in notes[0]
        assert len(warned) == 1 and "shallow-shell" in warned[0]
    else:
        assert notes == [] and warned == []


def test_shell_by_radius_refused(tmp_path):
    """A radius R_x / a = 0.5 gives H = a / 4 = 0.095 m, 0.31 of b: refused naming the key
    the user gave (panel.Rx_over_a)."""
    rc, out, err = run_cli(["show", _toml(tmp_path, _panel_toml(extra="Rx_over_a = 0.5")),
                            "--json"])
    _one_error(rc, out, err, "panel.Rx_over_a")


@pytest.mark.parametrize("ratio, outcome", [(25.0, "ok"), (15.0, "warn"), (9.0, "error")])
def test_thin_plate_limits(tmp_path, ratio, outcome):
    """span/thickness min(a, b) / h = 25 (fine), 15 (warning), 9 (refused, naming
    panel.h); flat panels (H = 0) so only this limit acts."""
    b = 0.305
    toml = _panel_toml(b=b, h=b / ratio, extra="H_over_h = 0")
    rc, out, err = run_cli(["laminate", _toml(tmp_path, toml), "--dT", "0", "--json"])
    if outcome == "error":
        assert "Kirchhoff" in _one_error(rc, out, err, "panel.h")
        return
    assert rc == 0, err
    notes = json.loads(out).get("notes") or []
    assert len(notes) == (outcome == "warn")
    assert all("transverse shear" in n for n in notes)


def test_issue_tiny_side_refused(tmp_path):
    """``[panel] a = 1e-300`` ended in a ZeroDivisionError traceback in reference_frequency;
    now one line naming panel.a (through ``modes``, which computes that frequency)."""
    rc, out, err = run_cli(["modes", _toml(tmp_path, _panel_toml(a=1e-300)), "--json"])
    _one_error(rc, out, err, "panel.a")


@pytest.mark.parametrize("field, value", [
    ("E1", 1e-300), ("rho", 1e300), ("alpha1", 1.0), ("E1_tc", 5.0),
])
def test_user_material_magnitudes(tmp_path, field, value):
    """User material constants far outside physical ranges are refused, naming the key."""
    mat = {"E1": 70e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 23e-6}
    mat[field] = value
    body = "\n".join(f"{k} = {v!r}" for k, v in mat.items())
    toml = _panel_toml(extra="H_over_h = 0", material='material = "alu"').replace(
        "[mesh]", f"[materials.alu]\n{body}\n[mesh]")
    rc, out, err = run_cli(["show", _toml(tmp_path, toml), "--json"])
    _one_error(rc, out, err, f"materials.alu.{field}")


def test_user_material_modulus_not_positive_at_T_ref():
    """E1 (1 + E1_tc (T_ref - T_ref_material)) <= 0: with E1_tc = -0.01 and the material's
    T_ref 100 C below the panel's (21 - (-79) = 100), E1 = 70e9 (1 - 1) = 0 at T_ref:
    refused (the laminate's sqrt would fail); with T_ref = -29 (E1 = 35e9) accepted."""
    d = json.loads(json.dumps(load_config(PLATE).to_dict()))
    d["materials"] = {"m": {"E1": 70e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 23e-6,
                            "E1_tc": -0.01, "T_ref": -79.0}}
    d["laminate"]["material"] = "m"
    with pytest.raises(ConfigError, match="E1_tc"):
        load_config(d)
    d["materials"]["m"]["T_ref"] = -29.0
    load_config(d)


def test_issue_deep_toml(tmp_path):
    """A TOML value nested 5000 deep (RecursionError traceback before) and one 40 deep
    (parses, but above the limit of 32): one line each, exit 2."""
    for depth in (5000, 40):
        p = _toml(tmp_path, "x = " + "[" * depth + "]" * depth + "\n", f"d{depth}.toml")
        rc, out, err = run_cli(["show", p, "--json"])
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert rc == 2 and len(lines) == 1 and "nested" in lines[0], err


def test_large_toml(tmp_path):
    """A 2 MiB configuration (a valid panel padded by a comment) is refused before
    parsing; the same panel without the padding is accepted (control)."""
    body = _panel_toml()
    ok = _toml(tmp_path, body, "ok.toml")
    big = _toml(tmp_path, body + "#" + "x" * (2 << 20) + "\n", "big.toml")
    assert run_cli(["show", ok, "--json"])[0] == 0
    rc, out, err = run_cli(["show", big, "--json"])
    assert rc == 2 and "larger than the limit" in err and len(err.strip().splitlines()) == 1


def test_override_outside_domain_refused_before_work(tmp_path):
    """Sweeps validate every combination with with_overrides: an outside combination is
    one line naming the key, before any task runs (no journal)."""
    with pytest.raises(ConfigError) as ei:
        with_overrides(PLATE, {"panel.H_over_h": 300})
    assert ei.value.key == "panel.H_over_h"
    out_file = tmp_path / "x.csv"
    rc, out, err = run_cli(["sweep", PLATE, "--param", "panel.H_over_h=1,300", "--dT", "0",
                            "--out", out_file, "--serial", "--json"])
    _one_error(rc, out, err, "panel.H_over_h")
    assert list(tmp_path.iterdir()) == []


def test_train_config_deep_toml(tmp_path):
    """``smahc train``'s hyperparameter TOML has the same document limits: one
    SmahcInputError naming ``config``."""
    from agents.sb3 import load_train_config
    from solver.errors import SmahcInputError

    p = _toml(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n", "t.toml")
    with pytest.raises(SmahcInputError) as ei:
        load_train_config(p)
    assert ei.value.field == "config" and "nested" in str(ei.value)


def test_large_material_table(tmp_path):
    """A user recovery table above 1 MiB is refused, naming sma.recovery_table."""
    table = tmp_path / "sr.csv"
    table.write_text("T_C,prestrain_3pct_MPa\n20,0\n80,100\n" + "#" * (2 << 20) + "\n")
    toml = _panel_toml(extra="H_over_h = 0").replace(
        "[mesh]", '[sma]\nvolume_fraction = 0.1\nrecovery_table = "sr.csv"\n[mesh]')
    rc, out, err = run_cli(["show", _toml(tmp_path, toml), "--json"])
    assert "larger than the limit" in _one_error(rc, out, err, "sma.recovery_table")
