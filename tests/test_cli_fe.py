"""The FE commands of the ``smahc`` CLI: ``modes``, ``buckle``, ``static`` (in-process)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fe_fixtures import E_ALU, NU_ALU, RHO_ALU

from smahc.cli import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

ISO_TOML = f"""
name = "iso-ss"
[panel]
a = 0.3
b = 0.3
h = 0.001
boundary = "simply_supported"
inplane = "immovable"
[laminate]
layup = [0.0]
material = "alu"
[materials.alu]
E1 = {E_ALU!r}
nu12 = {NU_ALU!r}
rho = {RHO_ALU!r}
alpha1 = 22.5e-6
[mesh]
nx = 8
ny = 8
membrane = "bilinear"
"""


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def one_json(out: str) -> dict:
    """stdout holds exactly one JSON object (json.loads refuses trailing data)."""
    obj = json.loads(out)
    assert isinstance(obj, dict)
    return obj


def test_modes_json_isotropic_plate(capsys, tmp_path):
    """``smahc modes FILE.toml --n 3 --json`` on a simply supported isotropic square plate:
    ``omega_nondim`` = exact ``pi^2 (m^2 + n^2)`` = 19.739, 49.348, 49.348 within 0.5 %
    (targets.md), and ``omega_hz = omega_nondim omega0 / (2 pi)`` with
    ``omega0 = sqrt(D / (rho h a^4))``, ``D = E h^3 / (12 (1 - nu^2))``, relative 1e-10."""
    cfg = tmp_path / "iso.toml"
    cfg.write_text(ISO_TOML)
    rc, out, err = run(capsys, "modes", str(cfg), "--n", "3", "--json")
    assert rc == 0 and err == ""
    r = one_json(out)
    assert r["static_converged"] is True
    om = np.array(r["omega_nondim"])
    np.testing.assert_allclose(om, np.pi**2 * np.array([2.0, 5.0, 5.0]), rtol=5e-3)
    D = E_ALU * 1e-9 / (12 * (1 - NU_ALU**2))
    omega0 = np.sqrt(D / (RHO_ALU * 1e-3 * 0.3**4))
    np.testing.assert_allclose(r["omega_hz"], om * omega0 / (2 * np.pi), rtol=1e-10)


def test_modes_heated_plate_softens(capsys):
    """Compressive thermal prestress lowers the fundamental frequency of the clamped
    paper-plate below its buckling temperature (22.5 C): ``omega_1(10 C) < omega_1(0)``,
    and the JSON carries the state it linearised about."""
    rc0, out0, _ = run(capsys, "modes", "paper-plate", "--n", "2", "--json")
    rc1, out1, _ = run(capsys, "modes", "paper-plate", "--dT", "10", "--n", "2", "--json")
    assert rc0 == rc1 == 0
    r0, r1 = one_json(out0), one_json(out1)
    assert len(r0["omega_nondim"]) == 2
    assert 0 < r1["omega_nondim"][0] < r0["omega_nondim"][0]
    assert r1["dT"] == 10.0 and r1["static_converged"] is True


def test_buckle_json(capsys):
    """``smahc buckle paper-plate --json``: ``dT_cr`` within 3 % of the paper's 22.5 C."""
    rc, out, err = run(capsys, "buckle", "paper-plate", "--json")
    assert rc == 0 and err == ""
    r = one_json(out)
    assert r["converged"] is True
    assert r["dT_cr"] == pytest.approx(22.5, rel=3e-2)


def test_buckle_curved_panel_is_an_input_error(capsys):
    """``smahc buckle paper-shell-1``: a curved panel has no buckling temperature: exit 2,
    nothing on stdout, exactly one stderr line saying why."""
    rc, out, err = run(capsys, "buckle", "paper-shell-1")
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "curved" in lines[0]


def test_static_json_path(capsys):
    """``smahc static paper-plate --dT 0:60:10 --json``: 7 converged states; the plate is
    flat below its buckling temperature (22.5 C, ``|w/h| < 1e-12``) and postbuckled above
    (``w_max/h > 0.3``, growing with dT)."""
    rc, out, err = run(capsys, "static", "paper-plate", "--dT", "0:60:10", "--json")
    assert rc == 0 and err == ""
    r = one_json(out)
    assert {"dT", "wmax_over_h", "w_center_over_h", "converged"} <= set(r)
    np.testing.assert_array_equal(r["dT"], [0, 10, 20, 30, 40, 50, 60])
    assert r["converged"] == [True] * 7
    w = np.array(r["wmax_over_h"])
    assert np.all(np.abs(w[:3]) < 1e-12)
    assert np.all(np.abs(w[3:]) > 0.3) and np.all(np.diff(np.abs(w[3:])) > 0)
    assert np.all(np.abs(r["w_center_over_h"]) <= np.abs(w) + 1e-12)


def test_static_human_output(capsys):
    """Without ``--json``: a header and one line per temperature."""
    rc, out, _ = run(capsys, "static", "paper-shell-1", "--dT", "0,20")
    assert rc == 0
    lines = out.strip().splitlines()
    assert "w_max/h" in lines[0] and len(lines) == 3
    assert lines[2].split()[0] == "20.0"


@pytest.mark.slow
def test_static_plot_writes_png(capsys, tmp_path):
    """``--plot out.png`` writes a PNG file (signature ``89 50 4E 47 0D 0A 1A 0A``); slow
    only by the first matplotlib import (2-5 s here)."""
    png = tmp_path / "out.png"
    rc, out, err = run(capsys, "static", "paper-shell-1", "--dT", "0:20:10", "--plot",
                       str(png), "--json")
    assert rc == 0, err
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert one_json(out)["plot"] == str(png)


@pytest.mark.parametrize("spec", ["0:x:10", "10:0:5", "nan", ""])
def test_static_bad_temperature_spec(capsys, spec):
    """A bad ``--dT`` spec is a usage error: exit 2, one stderr line naming ``--dT``."""
    rc, out, err = run(capsys, "static", "paper-plate", "--dT", spec)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--dT" in lines[0]


def test_modes_bad_mode_count(capsys):
    """``--n 0`` is refused: exit 2, one stderr line naming ``--n``."""
    rc, out, err = run(capsys, "modes", "paper-plate", "--n", "0")
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "--n" in err
