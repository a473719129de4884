"""``smahc simulate --order full`` and ``smahc validate --order full`` (issue 32).

The CLI runs in-process (``smahc.cli.main``) on a clamped aluminium square, 4 x 4,
mu/M = 0.01. References: the ROM run's own JSON keys (the contract), the FE damped eigen
boundary (frequency domain, an independent solver) for the physics of the regime, and
the one-line / exit-2 rule for bad input (CONTRIBUTING.md).
"""

from __future__ import annotations

import json

import pytest

from smahc.cli import main

ALU = ('name = "alu-cl"\n[panel]\na = 0.3\nb = 0.3\nh = 0.001\nboundary = "clamped"\n'
       'inplane = "immovable"\n[laminate]\nlayup = [0]\nmaterial = "al"\n[materials.al]\n'
       'E1 = 71e9\nnu12 = 0.3\nrho = 2700\nalpha1 = 22.5e-6\n[mesh]\nnx = {n}\nny = {n}\n'
       'membrane = "{mem}"\n[aero]\nmu_over_M = 0.01\n')


@pytest.fixture()
def cfg(tmp_path, monkeypatch):
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path / "cache"))
    p = tmp_path / "alu.toml"
    p.write_text(ALU.format(n=4, mem="bilinear"))
    return p


def _run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_simulate_full_has_the_rom_keys_and_flutters_above_the_boundary(cfg, capsys, tmp_path):
    """lambda = 1000 is above this plate's FE damped boundary (849.5 on this mesh,
    test_full_order.py): the full order gives a limit cycle with a positive growth rate,
    and its JSON has every key of the ROM run (plus order, n_dofs, diagnostics)."""
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    lam_fe = flutter_boundary(build_model(str(cfg)), 0.0, criterion="damped").lambda_cr_damped
    assert lam_fe < 1000.0
    common = [str(cfg), "--dT", "0", "--lam", "1000", "--t-end", "0.3", "--json"]
    code, out, err = _run(capsys, ["simulate", *common, "--order", "full",
                                   "--plot", str(tmp_path / "w.png")])
    assert code == 0, err
    full = json.loads(out)
    assert full["order"] == "full" and full["status"] == "ok"
    assert full["regime"] == "flutter_lco" and full["growth_rate"] > 0
    assert 0.1 < full["lco_amplitude_over_h"] < 5 and full["frequency_hz"] > 0
    assert (tmp_path / "w.png").stat().st_size > 0
    code, out, err = _run(capsys, ["simulate", *common, "--modes", "6"])
    assert code == 0, err
    rom = json.loads(out)
    assert set(rom) <= set(full), set(rom) - set(full)


@pytest.mark.parametrize("argv_tail,field", [(["--order", "fe"], "--order"),
                                             (["--order", "full"], "mesh")])
def test_bad_order_and_oversized_mesh_one_line_exit_2(tmp_path, capsys, monkeypatch,
                                                      argv_tail, field):
    """An unknown --order and a mesh past the full-order limit (40 x 40 bicubic: > 18 000
    free DOFs, limit 10 000, refused before assembly) each give one line on stderr and
    exit status 2."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path / "cache"))
    p = tmp_path / "big.toml"
    p.write_text(ALU.format(n=40, mem="bicubic"))
    for cmd in ("simulate", "validate"):
        argv = [cmd, str(p), "--dT", "0"] + (["--lam", "600"] if cmd == "simulate" else [])
        code, out, err = _run(capsys, argv + argv_tail)
        assert code == 2, (cmd, err)
        assert len(err.strip().splitlines()) == 1 and field in err, err
        assert "Traceback" not in err and out == ""


@pytest.mark.slow
def test_validate_order_full_adds_the_full_order_onset(cfg, capsys):
    """`smahc validate --order full`: the full-order time-domain onset is within 0.5 % of
    the FE damped boundary of the same mesh (the issue's criterion), beside the FE and ROM
    numbers, and the check says so."""
    code, out, err = _run(capsys, ["validate", str(cfg), "--dT", "0", "--modes", "6",
                                   "--rtol", "1e-3", "--order", "full", "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert r["fe"]["lambda_cr"] is not None and r["rom"]["lambda_cr"] is not None
    assert r["full"]["lambda_cr"] is not None, r["full"]
    assert abs(r["rel_full_fe"]) <= 5e-3
    assert r["checks"]["full order (|full - fe| <= 0.5 %)"]
    assert all(s == "ok" for s in r["full"]["statuses"])
