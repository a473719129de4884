"""Tests of ``smahc stability-map`` and of the intervals in ``smahc flutter --json`` (issue 20).

The preset ``paper-plate`` on a 4 x 4 mesh (a TOML override file) keeps every call fast; the
numbers are checked against the library calls the commands wrap (the driver's accuracy is
verified in tests/test_stability.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smahc.cli import main
from solver.config import load_config
from solver.flutter import stability_map
from solver.model import build_model


@pytest.fixture(scope="module")
def plate_toml(tmp_path_factory):
    from solver.io import dumps_toml
    from solver.presets import preset_dict

    d = preset_dict("paper-plate")
    d["mesh"] = dict(d.get("mesh", {}), nx=4, ny=4)
    p = tmp_path_factory.mktemp("stab_cli") / "plate.toml"
    p.write_text(dumps_toml(d))
    return p


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_stability_map_json_csv_plot(capsys, plate_toml, tmp_path):
    """One JSON object: per dT the intervals ({"kind", "criterion", "start", "end", "pair"},
    end null when open), equal to stability_map on the same model; the CSV has one row per
    interval and the PNG is written. dT 0 (flutter, open at 700) and 40 (a fold: the flat
    plate's buckled branch ends)."""
    csv, png = tmp_path / "m.csv", tmp_path / "m.png"
    rc, out, err = run(capsys, "stability-map", plate_toml, "--dT", "0,40", "--lam-max", "700",
                       "--csv", csv, "--plot", png, "--json")
    assert rc == 0, err
    r = json.loads(out)
    ref = stability_map(build_model(load_config(str(plate_toml))), [0.0, 40.0], lam_max=700.0)
    assert r["dT"] == [0.0, 40.0]
    for got, scan in zip(r["intervals"], ref.scans, strict=True):
        assert [(i["kind"], i["criterion"]) for i in got] == [(i.kind, i.criterion)
                                                              for i in scan.intervals]
        for i, j in zip(got, scan.intervals, strict=True):
            assert {"kind", "criterion", "start", "end", "pair"} <= set(i)
            assert np.isclose(i["start"], j.start)
            assert (i["end"] is None) == (j.end is None)
    kinds = [{i["kind"] for i in row} for row in r["intervals"]]
    assert "flutter" in kinds[0] and "fold" in kinds[1]
    assert r["lambda_cr"] == r["lambda_cr_coalescence"]
    lines = csv.read_text().strip().splitlines()
    assert lines[0].startswith("dT,kind,criterion,start,end")
    assert len(lines) - 1 == sum(len(row) for row in r["intervals"])
    assert png.stat().st_size > 1000


def test_stability_map_jobs_gives_the_serial_result(capsys, plate_toml):
    """``--jobs 2`` (the scans in two forked workers) gives the serial JSON, every interval
    to the last digit and in the same order."""
    argv = ("stability-map", plate_toml, "--dT", "0,20,40", "--lam-max", "700", "--json")
    rc1, out1, err1 = run(capsys, *argv)
    rc2, out2, err2 = run(capsys, *argv, "--jobs", "2")
    assert rc1 == 0 and rc2 == 0, (err1, err2)
    r1, r2 = json.loads(out1), json.loads(out2)
    assert r1["intervals"] == r2["intervals"] and r1["status"] == r2["status"]
    assert r1["lambda_cr"] == r2["lambda_cr"] and len(r1["intervals"]) == 3


@pytest.mark.parametrize("argv,field", [
    (["--lam-max", "-5"], "--lam-max"), (["--lam-max", "nan"], "--lam-max"),
    (["--dT", ""], "--dT"), (["--dT", "0:10:0"], "--dT"), (["--tol", "0"], "--tol"),
    (["--jobs", "0"], "--jobs"),
])
def test_stability_map_bad_input(capsys, plate_toml, tmp_path, argv, field):
    """Bad input: exit 2, one line on stderr naming the field, nothing on stdout, no file."""
    csv = tmp_path / "x.csv"
    rc, out, err = run(capsys, "stability-map", plate_toml, *argv, "--csv", csv, "--json")
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and field in err
    assert not csv.exists()


def test_flutter_json_gains_intervals_and_lambda_fold(capsys, plate_toml):
    """``smahc flutter --json``: ``intervals`` (per dT a list of {"kind", "criterion",
    "start", "end", "pair"}) and ``lambda_fold``; at dT = 40 the first instability is the
    fold (status 'fold', lambda_cr = lambda_fold), at 0 a flutter interval starts at
    lambda_cr."""
    rc, out, err = run(capsys, "flutter", plate_toml, "--dT", "0,40", "--lam-max", "700",
                       "--json")
    assert rc == 0, err
    r = json.loads(out)
    assert len(r["intervals"]) == 2 and len(r["lambda_fold"]) == 2
    first = r["intervals"][0]
    assert any(i["kind"] == "flutter" and i["criterion"] == "coalescence"
               and np.isclose(i["start"], r["lambda_cr"][0]) for i in first)
    assert r["status"][1] == "fold"
    assert np.isclose(r["lambda_cr"][1], r["lambda_fold"][1])
    assert r["lambda_fold"][0] is None
