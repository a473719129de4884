"""The ROM's nonlinear certificate against full order (issue 32, solver.transient.certificate).

Panel: clamped aluminium square 0.3 x 0.3 x 0.001 m, 4 x 4, mu/M = 0.01 (the CLI tests'
``ALU``), at 1.5 x its FE damped boundary, where the default ROM (8 in-vacuo modes + the
FE flutter shapes, N = 10) misses the full order's limit-cycle amplitude by 5.4 %
(docs/validation.md's family table) and more in-vacuo modes bring it within 3 %.

The reference is computed in the test itself, independently of the certificate: the full
FE model integrated in time (:func:`solver.transient.simulate.simulate_full` with the
SuperLU solver, where the certificate uses the band LU) at ``1.5 lambda_fe``,
``lambda_fe`` from :func:`solver.flutter.flutter_boundary` (the FE eigenproblem, not the
ROM's certificate). One certificate run (through ``smahc rom --nonlinear``, 0.3 s
records) is shared by the tests (module fixture); the later calls read its cache.
"""

from __future__ import annotations

import json

import pytest

from smahc.cli import main

ALU = ('name = "alu-cl"\n[panel]\na = 0.3\nb = 0.3\nh = 0.001\nboundary = "clamped"\n'
       'inplane = "immovable"\n[laminate]\nlayup = [0]\nmaterial = "al"\n[materials.al]\n'
       'E1 = 71e9\nnu12 = 0.3\nrho = 2700\nalpha1 = 22.5e-6\n[mesh]\nnx = {n}\nny = {n}\n'
       'membrane = "{mem}"\n[aero]\nmu_over_M = 0.01\n')
FACTOR, T_END = 1.5, 0.3
ARGS = ["--dT", "0", "--modes", "8", "--nonlinear", "--factors", "1.5", "--t-end", "0.3",
        "--json"]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The certificate through the CLI, the independent full-order reference, the model."""
    from solver.config import load_config
    from solver.flutter import flutter_boundary
    from solver.model import build_model
    from solver.transient.simulate import simulate_full

    d = tmp_path_factory.mktemp("nonlinear")
    cfg = d / "alu.toml"
    cfg.write_text(ALU.format(n=4, mem="bilinear"))
    mp = pytest.MonkeyPatch()
    mp.setenv("SMAHC_CACHE_DIR", str(d / "cache"))
    try:
        code = main(["rom", str(cfg), *ARGS])
        config = load_config(str(cfg))
        model = build_model(config)
        lam_fe = flutter_boundary(model, 0.0, criterion="damped").lambda_cr_damped
        ref = simulate_full(model, 0.0, FACTOR * lam_fe, t_end=T_END, dt=1e-4,
                            perturbation=1e-2, solver="splu")
        yield {"code": code, "cfg": cfg, "config": config, "model": model, "lam_fe": lam_fe,
               "ref": ref, "cache": d / "cache", "mp": mp}
    finally:
        mp.undo()


def _rom_amplitude(config, n_modes, lam):
    from smahc.commands.rom import load_rom
    from solver.rom.simulate import simulate

    rom = load_rom(config, n_modes, 0.0)  # from the cache the certificate filled
    r = simulate(rom, 0.0, lam, t_end=T_END, dt=1e-4, perturbation=1e-2)
    assert r.regime == "flutter_lco", r.regime
    return rom.N, r.lco_amplitude_over_h


@pytest.mark.slow
def test_default_rom_fails_at_1p5_and_the_enrichment_fixes_it(setup, capsys):
    """Against the independent full order (amplitude tolerance 3 %, the issue's): the
    N = 10 ROM misses by more than 3 %; the certificate reports that, adds in-vacuo modes
    and stops at a ROM that is within 3 %, which the test re-simulates itself (the
    delivered ROM, on the whole temperature grid, from the ROM cache). The
    certificate's full-order amplitude equals the test's (band LU against SuperLU: the
    Newton tolerance, 1e-8, bounds the difference; 1e-4 allowed)."""
    s = setup
    assert s["code"] == 0
    ref = s["ref"]
    assert ref.status == "ok" and ref.regime == "flutter_lco"
    amp_full = ref.lco_amplitude_over_h
    lam = FACTOR * s["lam_fe"]
    code = main(["rom", str(s["cfg"]), *ARGS])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    nl = out["nonlinear_certificate"]
    first = nl["trials"][0]
    assert first["N"] == 10 and abs(first["amp_rom"][0] / amp_full - 1) > 0.03, first
    assert nl["cached"] and nl["status"] == "enriched" and nl["passed"]
    assert nl["N_before"] == 10 and nl["N_after"] > 10 and out["N"] == nl["N_after"]
    assert not nl["trials"][0]["passed"] and nl["trials"][-1]["passed"]
    (p,) = nl["points"]
    assert p["lam"] == pytest.approx(lam, rel=1e-9)
    assert p["amp_full"] == pytest.approx(amp_full, rel=1e-4)
    n1, a1 = _rom_amplitude(s["config"], nl["n_modes_after"], lam)
    assert n1 == nl["N_after"] and abs(a1 / amp_full - 1) <= 0.03, (a1, amp_full)
    assert abs(p["rel_freq"]) <= 0.02


@pytest.mark.slow
def test_a_rom_that_cannot_be_enriched_enough_is_flagged(setup, capsys):
    """With at most 10 in-vacuo modes (N = 10, 12: both more than 3 % off the full order,
    docs/validation.md) the certificate flags the ROM: status ``flagged``, one line on
    stderr, the exit status still 0 (a warning, the linear certificate's rule). The
    full-order reference comes from the cache (same point and run options)."""
    code = main(["rom", str(setup["cfg"]), *ARGS, "--max-modes", "10"])
    cap = capsys.readouterr()
    assert code == 0
    nl = json.loads(cap.out)["nonlinear_certificate"]
    assert nl["status"] == "flagged" and not nl["passed"] and nl["N_after"] == 12
    assert nl["seconds_full"] == 0.0  # the reference was read from its cache file
    assert all(abs(e) > 0.03 for t in nl["trials"] for e in t["rel_amp"])
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "nonlinear certificate flagged" in lines[0], cap.err


@pytest.mark.parametrize("tail,field", [(["--factors", "0.9"], "--factors"),
                                        (["--factors", "x"], "--factors"),
                                        (["--max-modes", "0"], "--max-modes"),
                                        (["--t-end", "0.05"], "--t-end"),
                                        (["--t-end", "5"], "--t-end"),
                                        (["--dT", "500"], "--dT")])
def test_bad_nonlinear_options_one_line_exit_2(tmp_path, capsys, tail, field):
    """A factor not above the boundary, a non-number, no modes, a record outside
    [0.1, 1] s, a temperature outside the ROM's grid [-20, 200] C (checked before the
    trials' grid of the certified temperatures): one line, exit 2."""
    p = tmp_path / "alu.toml"
    p.write_text(ALU.format(n=4, mem="bilinear"))
    code = main(["rom", str(p), "--dT", "0", "--nonlinear", *tail])  # the last --dT counts
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and field in err, err


def test_nonlinear_on_a_mesh_past_the_full_order_limit_one_line_exit_2(tmp_path, capsys,
                                                                         monkeypatch):
    """``smahc rom --nonlinear`` on a 40 x 40 bicubic mesh (> 18 000 free DOFs, limit
    10 000): refused before any ROM is built, one line naming ``mesh``, exit 2."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path / "cache"))
    p = tmp_path / "big.toml"
    p.write_text(ALU.format(n=40, mem="bicubic"))
    code = main(["rom", str(p), "--dT", "0", "--nonlinear", "--json"])
    cap = capsys.readouterr()
    assert code == 2 and cap.out == ""
    assert len(cap.err.strip().splitlines()) == 1 and "mesh" in cap.err, cap.err
    assert not (tmp_path / "cache").exists()


@pytest.mark.slow
def test_snap_through_lambda_from_a_slow_sweep_rom_and_full():
    """paper-plate on 4 x 4 at dT = 30 C (postbuckled), lambda swept at 50 /s from 0.95 to
    1.06 x the fold. Reference: the static fold of the stability driver
    (:func:`solver.flutter.stability.stability_along_lambda`, its arc-length limit point).
    The full order stays on the branch below the fold and snaps past it, within
    [0, +2 %] of it (the sweep delays the jump: 1.2 % measured at this rate); the ROM
    (8 in-vacuo modes) snaps within 1 % of the full order (0.85 % measured), and both
    reach the far side after the snap (``w`` of the monitored node changes sign)."""
    from solver.flutter.stability import stability_along_lambda
    from solver.model import build_model
    from solver.transient.compare import default_rom, snap_through_row

    m = build_model("paper-plate", nx=4, ny=4)
    fold = stability_along_lambda(m, 30.0, lam_max=300.0).lambda_fold
    assert 140 < fold < 150
    rom = default_rom(m, 8, 30.0, dT_grid=[30.0, 31.0], cache=False)
    row = snap_through_row(m, 30.0, lambda_fold=fold, rom=rom)
    assert row["full"]["status"] == "ok" and row["rom"]["status"] == "ok"
    assert 0.0 < row["rel_full_fold"] <= 0.02, row
    assert abs(row["rel_rom_full"]) <= 0.01, row
    for k in ("full", "rom"):
        assert row[k]["w_start"] > 0 and row[k]["w_range_after_snap"][0] < 0, row[k]
    assert row["passed"]


@pytest.mark.slow
def test_reproduce_fullorder_stage_quick(tmp_path):
    """`smahc reproduce`'s ``fullorder`` stage at level quick: its one case (the clamped
    square, 4 x 4, 1.5 x the boundary) runs, the certificate enriches the default ROM, and
    the report has the section with the row's tolerance and outcome. The full level plans
    the family (flat plates, SMAHC plate, converged mesh, snap-through, shell window)."""
    import smahc.reproduce as R
    from smahc.reproduce.fullorder import CASES, job_specs

    res = R.run_reproduction(R.ReproduceSettings.quick(jobs=1), ["fullorder"])
    assert not res.errors, res.errors
    (out,) = [v for k, v in res.data.items() if k.startswith("fullorder_")]
    c = out["certificate"]
    assert c["status"] == "enriched" and c["N_before"] == 10 and c["N_after"] > 10
    text = R.report_markdown(res)
    assert "## The ROM against full order in the nonlinear range" in text
    assert "| cl-alu-4x4-quick | 4 x 4 bilinear | 0 | 1.50 x lambda_fe" in text
    assert "3 % / 2 % | **pass** (enriched)" in text
    full = {n for n, _, _ in job_specs("full")}
    assert len(full) == len(CASES) - 1 and "fullorder_paper-plate-snap-30C" in full
