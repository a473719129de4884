"""Tests of ``smahc sma``: the JSON contract against the library call it wraps, the plot and
CSV files, and bad input (one line on stderr, exit status 2).

The command's numbers are those of :func:`solver.sma.recovery_path` (whose physics is
checked in tests/test_sma.py); here the wiring is checked: the path parsing, the units
(MPa, GPa), the files.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from smahc.cli import main
from smahc.commands.sma import parse_temperature_path
from solver.sma import recovery_model, recovery_path


def _json(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc == 0
    return json.loads(out)


def test_json_contract_matches_the_library(capsys, tmp_path):
    """``T``, ``sigma_r`` (MPa) and ``xi`` equal the library's path (exactly)."""
    png, csv = tmp_path / "loop.png", tmp_path / "loop.csv"
    r = _json(capsys, ["sma", "paper-smahc-plate", "--T-path", "21:120:1,120:21:-1",
                       "--plot", str(png), "--csv", str(csv), "--json"])
    assert {"T", "sigma_r", "xi", "E_s", "converged", "status"} <= set(r)
    T = np.r_[np.arange(21.0, 121.0), np.arange(119.0, 20.0, -1.0)]
    assert r["T"] == T.tolist()
    lib = recovery_path(recovery_model(prestrain=0.03), T)
    assert r["sigma_r"] == (lib.sigma_r / 1e6).tolist()
    assert r["xi"] == lib.xi.tolist()
    assert r["converged"] is True
    # the loop is open at the bottom: cooling keeps stress that heating did not have
    assert r["sigma_r"][-1] > 100.0 and r["sigma_r"][0] == 0.0
    assert png.stat().st_size > 1000
    rows = csv.read_text().splitlines()
    assert rows[0] == "T_C,sigma_r_MPa,xi,E_s_GPa" and len(rows) == T.size + 1


def test_prestrain_option(capsys):
    """``--prestrain 0.05`` uses the 5 % column (heating value at 70 C: 235 MPa)."""
    r = _json(capsys, ["sma", "paper-smahc-plate", "--T-path", "21:70:7", "--prestrain",
                       "0.05", "--json"])
    assert r["sigma_r"][-1] == pytest.approx(235.0, abs=1e-6)


def test_path_parsing():
    """Segments join without repeating their shared end; single temperatures allowed."""
    assert parse_temperature_path("21:23:1,23:21:-1,30") == (21.0, 22.0, 23.0, 22.0, 21.0,
                                                              30.0)


@pytest.mark.parametrize("argv, field", [
    (["--T-path", "21:120:1,120:21:1"], "--T-path"),     # step of the wrong sign
    (["--T-path", "21:120:0"], "--T-path"),              # zero step
    (["--T-path", "10:120:1"], "--T-path"),              # below the table
    (["--T-path", "21:260:1"], "--T-path"),              # above the table
    (["--T-path", "21:60:1,,60"], "--T-path"),           # empty segment
    (["--prestrain", "0.08"], "sma.prestrain"),          # outside the columns / eps_L
    (["--prestrain", "-0.01"], "sma.prestrain"),
])
def test_bad_input_one_line_exit_2(capsys, argv, field):
    rc = main(["sma", "paper-smahc-plate", *argv, "--json"])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and field in err


def test_plain_composite_refused(capsys):
    rc = main(["sma", "paper-plate", "--json"])
    assert rc == 2 and "no [sma] section" in capsys.readouterr().err
