"""Tests of ``smahc flutter``: the JSON contract, the plot/CSV/sweep-plot files, bad input.

A coarse (4 x 4) simply supported isotropic plate written as a TOML file keeps every call
fast; the numbers are checked against the library call they wrap (the library's accuracy
is verified in tests/test_flutter.py).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fe_fixtures import ss_aluminium_toml

from smahc.cli import main
from solver.config import load_config
from solver.flutter import boundary_over_temperature
from solver.model import build_model

TOML = ss_aluminium_toml("cli-flutter-plate")

CONTRACT = {"dT", "lambda_cr", "lambda_cr_damped", "omega_cr", "status"}


@pytest.fixture(scope="module")
def plate_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("cli_flutter") / "plate.toml"
    p.write_text(TOML)
    return p


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_contract(capsys, plate_toml):
    """``--json``: one object with at least the documented keys, one entry per temperature,
    equal to boundary_over_temperature on the same model (deterministic), NaN as null."""
    rc, out, err = run(capsys, "flutter", plate_toml, "--dT", "0,10", "--json")
    assert rc == 0, err
    obj = json.loads(out)
    assert CONTRACT <= set(obj)
    assert obj["dT"] == [0.0, 10.0]
    assert all(len(obj[k]) == 2 for k in CONTRACT)
    res = boundary_over_temperature(build_model(load_config(str(plate_toml))), [0.0, 10.0])
    for i, r in enumerate(res):
        assert obj["status"][i] == r.status
        for key in ("lambda_cr", "lambda_cr_damped", "omega_cr"):
            v = getattr(r, key)
            assert (obj[key][i] is None) if not np.isfinite(v) else obj[key][i] == v
    assert obj["status"][0] == "flutter" and obj["lambda_cr_damped"][0] > obj["lambda_cr"][0]


def test_plot_csv_and_sweep_plots_are_written(capsys, plate_toml, tmp_path):
    """``--plot``, ``--csv`` and ``--sweep-plot PREFIX`` write their files: a PNG, a CSV with
    a header and one row per temperature, and the two sweep PNGs named in the output."""
    png, csv, prefix = tmp_path / "b.png", tmp_path / "b.csv", tmp_path / "sw"
    rc, out, err = run(capsys, "flutter", plate_toml, "--dT", "0,5", "--plot", png,
                       "--csv", csv, "--sweep-plot", prefix, "--json")
    assert rc == 0, err
    obj = json.loads(out)
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = csv.read_text().strip().splitlines()
    assert lines[0] == ("dT,criterion,lambda_cr,lambda_cr_coalescence,lambda_cr_damped,"
                        "omega_cr,status") and len(lines) == 3
    assert lines[1].split(",")[-1] == obj["status"][0]
    assert float(lines[1].split(",")[2]) == pytest.approx(obj["lambda_cr"][0], rel=1e-5)
    for p in obj["sweep_plots"]:
        assert p.startswith(str(prefix)) and (tmp_path / p.split("/")[-1]).stat().st_size > 1000


def test_human_output(capsys, plate_toml):
    """Without ``--json``: a header and one line per temperature ending with the status."""
    rc, out, _ = run(capsys, "flutter", plate_toml, "--dT", "0")
    assert rc == 0
    lines = out.strip().splitlines()
    assert lines[-1].split()[-1] == "flutter"


@pytest.mark.parametrize("argv", [
    ("--criterion", "energy"),
    ("--tol", "-1"),
    ("--modes", "1"),
    ("--dT", "abc"),
])
def test_bad_arguments_exit_2(capsys, plate_toml, argv):
    """Bad arguments: exit status 2, one message on stderr naming the option, no traceback."""
    rc, out, err = run(capsys, "flutter", plate_toml, *argv)
    assert rc == 2 and out == ""
    assert argv[0] in err and "Traceback" not in err
