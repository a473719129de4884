"""Tests of the smahc CLI framework and the info commands (presets, show, laminate), and of the
helpers it relies on (solver.io, temperature specs)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from smahc.cli import COMMAND_MODULES, build_parser, main
from smahc.commands import parse_temperature_spec
from solver import __version__
from solver.config import from_dict, load_config
from solver.errors import SmahcInputError
from solver.io import dumps_json, to_jsonable, write_atomic
from solver.laminate import laminate_state, reference_frequency
from solver.presets import list_presets


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def one_json(out: str) -> dict:
    """stdout holds exactly one JSON object (json.loads refuses trailing data)."""
    obj = json.loads(out)
    assert isinstance(obj, dict)
    return obj


# --------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------
def test_presets_json(capsys):
    """`smahc presets --json`: one JSON object listing every preset with its description."""
    rc, out, err = run(capsys, "presets", "--json")
    assert rc == 0 and err == ""
    obj = one_json(out)
    assert [(p["name"], p["description"]) for p in obj["presets"]] == list(list_presets())


def test_presets_human(capsys):
    """Human form: one line per preset, starting with its name."""
    rc, out, _ = run(capsys, "presets")
    assert rc == 0
    lines = out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == [n for n, _ in list_presets()]


def test_show_json(capsys):
    """`smahc show paper-shell-1 --json`: the resolved config dict (round-trips to the same
    PanelConfig), derived H = 1 * h and its hash."""
    rc, out, _ = run(capsys, "show", "paper-shell-1", "--json")
    assert rc == 0
    obj = one_json(out)
    cfg = load_config("paper-shell-1")
    assert from_dict(obj["config"]) == cfg
    assert obj["config_hash"] == cfg.config_hash()
    assert obj["derived"]["H"] == pytest.approx(0.0013, rel=1e-15)
    assert obj["derived"]["omega_0"] == pytest.approx(reference_frequency(cfg), rel=1e-15)


def test_show_human_is_toml(capsys, tmp_path):
    """The human form of `show` is valid TOML that loads back to the same configuration, so it
    can be saved and edited as a config file."""
    rc, out, _ = run(capsys, "show", "fig4-shell")
    assert rc == 0
    assert from_dict(tomllib.loads(out)) == load_config("fig4-shell")
    f = tmp_path / "copy.toml"
    f.write_text(out)
    rc, out2, _ = run(capsys, "show", str(f), "--json")
    assert rc == 0 and one_json(out2)["config_hash"] == load_config("fig4-shell").config_hash()


def test_laminate_json(capsys):
    """`smahc laminate paper-smahc-plate --dT 50 --json` returns the laminate state at 71 C (same
    numbers as the library) with units; --T gives the same state."""
    rc, out, _ = run(capsys, "laminate", "paper-smahc-plate", "--dT", "50", "--json")
    assert rc == 0
    obj = one_json(out)
    cfg = load_config("paper-smahc-plate")
    s = laminate_state(cfg, 71.0)
    assert obj["T"] == 71.0 and obj["dT"] == 50.0 and obj["regime"] == "austenite"
    for k in ("A", "B", "D", "N_T", "M_T", "N_r", "M_r"):
        np.testing.assert_array_equal(np.array(obj[k]), getattr(s, k))
    assert obj["D110"] == s.D110 and obj["rho_h"] == s.rho_h
    assert obj["omega_0"] == pytest.approx(reference_frequency(cfg), rel=1e-15)
    assert obj["units"]["D"] == "N m"
    rc, out2, _ = run(capsys, "laminate", "paper-smahc-plate", "--T", "71", "--json")
    assert rc == 0 and one_json(out2)["A"] == obj["A"]


def test_laminate_human(capsys):
    """Human form names the regime and prints D110 and omega_0."""
    rc, out, _ = run(capsys, "laminate", "paper-plate", "--dT", "10")
    assert rc == 0
    assert "regime composite" in out and "D110 =" in out and "omega_0 =" in out


def test_version(capsys):
    """`smahc --version` prints the package version and exits 0."""
    rc, out, _ = run(capsys, "--version")
    assert rc == 0 and out.strip() == f"smahc {__version__}"


# --------------------------------------------------------------------------------------
# Errors: exit 2, one stderr line, no traceback, nothing on stdout
# --------------------------------------------------------------------------------------
def _bad_toml(tmp_path: Path) -> str:
    p = tmp_path / "bad.toml"
    p.write_text("[panel]\na = 0.3\nb = 0.2\nh = -1.0\n[laminate]\nlayup = [0]\n")
    return str(p)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["laminate", "nope", "--dT", "5"], "unknown preset 'nope'"),
        (["laminate", "paper-plate", "--dT", "abc"], "--dT"),
        (["laminate", "paper-plate", "--dT", "nan"], "finite"),
        (["laminate", "paper-plate"], "required"),
        (["laminate", "paper-plate", "--dT", "1", "--T", "2"], "not allowed"),
        (["show", "/nonexistent/x.toml"], "no such configuration file"),
        (["show", "BAD_TOML"], "panel.h"),
        (["frobnicate"], "invalid choice"),
        ([], "required"),
        (["laminate", "paper-plate", "--dT", "1000"], "not positive"),
    ],
)
def test_bad_input_exit_2(capsys, tmp_path, argv, fragment):
    """Bad input: exit status 2, exactly one line on stderr that says why, empty stdout (also
    with --json)."""
    argv = [_bad_toml(tmp_path) if a == "BAD_TOML" else a for a in argv]
    for extra in ([], ["--json"]) if argv else ([],):
        rc, out, err = run(capsys, *argv, *extra)
        assert rc == 2
        assert out == ""
        lines = err.strip("\n").split("\n")
        assert len(lines) == 1 and fragment in lines[0], err
        assert "Traceback" not in err


def test_every_subcommand_has_json():
    """Every registered subcommand accepts --json (the framework adds it when missing)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert {"presets", "show", "laminate"} <= set(sub.choices)
    for p in sub.choices.values():
        assert "--json" in p._option_string_actions
    assert COMMAND_MODULES[0] == "smahc.commands.info"


def _console_script() -> Path:
    exe = Path(sys.executable).parent / ("smahc.exe" if os.name == "nt" else "smahc")
    assert exe.exists(), f"console script {exe} missing: run `{sys.executable} -m pip install -e .`"
    return exe


def test_console_script_subprocess(tmp_path):
    """A real `smahc` process (console script of `pip install -e .`): a success prints one JSON
    object; a bad preset exits 2 with one stderr line and nothing on stdout."""
    exe = _console_script()
    ok = subprocess.run([str(exe), "laminate", "paper-plate", "--dT", "5", "--json"],
                        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert one_json(ok.stdout)["regime"] == "composite"
    bad = subprocess.run([str(exe), "show", "no-such-preset", "--json"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and bad.stdout == ""
    assert len(bad.stderr.strip().splitlines()) == 1 and "no-such-preset" in bad.stderr
    assert "Traceback" not in bad.stderr


# --------------------------------------------------------------------------------------
# Helpers: temperature specs, JSON, atomic writes
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, expected",
    [
        ("0:150:5", tuple(float(5 * i) for i in range(31))),
        ("0:10:3", (0.0, 3.0, 6.0, 9.0)),
        ("0.1:0.3:0.1", (0.1, 0.2, 0.3)),
        ("10:0:-5", (10.0, 5.0, 0.0)),
        ("0,10,20", (0.0, 10.0, 20.0)),
        (" 40 ", (40.0,)),
        ("-5", (-5.0,)),
        ("5:5:1", (5.0,)),
    ],
)
def test_temperature_spec(text, expected):
    """start:stop:step includes stop when it lands on the grid (within 1e-9 step, then exactly
    stop); lists and single values."""
    got = parse_temperature_spec(text, "--T")
    assert len(got) == len(expected)
    np.testing.assert_allclose(got, expected, rtol=1e-15, atol=1e-15)
    if ":" in text:
        start, stop, step = (float(x) for x in text.split(":"))
        if math.isclose((stop - start) / step, round((stop - start) / step)):
            assert got[-1] == stop


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "empty"),
        ("a:b:c", "not a number"),
        ("0:10", "start:stop:step"),
        ("0:10:0", "non-zero"),
        ("10:0:5", "does not lead"),
        ("1,,2", "empty item"),
        ("nan", "not finite"),
        ("0:1e9:1e-3", "at most"),
    ],
)
def test_temperature_spec_errors(text, fragment):
    """Invalid specs raise SmahcInputError naming the field and the reason."""
    with pytest.raises(SmahcInputError) as ei:
        parse_temperature_spec(text, "--T")
    assert ei.value.field == "--T" and fragment in ei.value.reason
    assert str(ei.value).startswith("input '--T': ")


def test_to_jsonable():
    """numpy scalars / arrays -> Python, NaN and inf -> null, dataclasses -> dicts, complex ->
    {real, imag}; the output is strict JSON."""
    s = laminate_state(load_config("paper-plate"), 30.0)
    obj = {"a": np.float64(np.nan), "b": np.array([1.0, np.inf, -np.inf]), "c": np.int64(3),
           "d": (1, 2), "e": np.bool_(True), "f": 1 + 2j, "g": Path("/x"), "s": s}  # fmt: skip
    j = to_jsonable(obj)
    assert j["a"] is None and j["b"] == [1.0, None, None] and j["c"] == 3 and j["d"] == [1, 2]
    assert j["e"] is True and j["f"] == {"real": 1.0, "imag": 2.0} and j["g"] == "/x"
    assert j["s"]["regime"] == "composite" and len(j["s"]["A"]) == 3
    assert json.loads(dumps_json(obj)) == j
    with pytest.raises(TypeError):
        to_jsonable(object())


def test_write_atomic(tmp_path):
    """write_atomic writes str and bytes, replaces existing files keeping their mode, and leaves
    no temporary file behind."""
    p = tmp_path / "out.json"
    write_atomic(p, '{"x": 1}')
    assert p.read_text() == '{"x": 1}'
    os.chmod(p, 0o600)
    write_atomic(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    assert (p.stat().st_mode & 0o777) == 0o600
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.json"]
