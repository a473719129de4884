"""Time-domain simulation of the ROM against the frequency-domain flutter boundary.

Issue "Exact cubic ROM and Newmark time integration", must-show rows:

* the time-domain onset (bisection on the sign of the growth rate of a small
  perturbation) agrees with the damped eigen boundary of the FE model within 0.5 %
  on a simply supported isotropic plate, ``paper-plate`` and ``paper-shell-1``;
* near onset the limit-cycle amplitude grows like ``sqrt(lambda - lambda_cr)``
  (supercritical Hopf bifurcation: amplitude^2 linear in the distance to onset);
* without aerodynamics and damping the energy of the real ROM is conserved;
* the CLI contracts of ``smahc simulate``, ``validate`` and ``lco``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from smahc.cli import main
from smahc.commands.rom import load_rom
from solver.config import load_config, panel_config
from solver.flutter import aeroelastic_eigs, flutter_boundary
from solver.laminate import reference_frequency
from solver.model import build_model
from solver.rom.simulate import lco_diagram, simulate, time_domain_onset


def _iso_ss():
    return panel_config(
        name="iso-ss", panel=dict(a=0.5, b=0.5, h=0.002, boundary="simply_supported"),
        laminate=dict(layup=[0], material="al"),
        materials={"al": dict(E1=70e9, nu12=0.3, rho=2700, alpha1=2e-5)},
        mesh=dict(membrane="bilinear"), aero=dict(mu_over_M=0.01))


@pytest.fixture(scope="module")
def plate_rom(tmp_path_factory):
    import os

    os.environ["SMAHC_CACHE_DIR"] = str(tmp_path_factory.mktemp("rom-cache"))
    return load_rom(load_config("paper-plate"), 8, 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("source", ["iso-ss", "paper-plate", "paper-shell-1"])
def test_time_domain_onset_matches_damped_eigen_boundary(source, tmp_path, monkeypatch):
    """Time-domain onset vs the FE damped boundary (``Im(k)^2 > g_a^2 Re(k)``), 0.5 %.

    Source of the expected value: the frequency-domain solution of the same equations
    (formulation sec. 6-7: the growth rate of a small perturbation changes sign at the
    damped boundary). ROM: 8 in-vacuo modes plus the two FE flutter shapes at dT = 0;
    step 1e-4 s (about 45 steps a flutter period)."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path))
    cfg = _iso_ss() if source == "iso-ss" else load_config(source)
    fe = flutter_boundary(build_model(cfg), 0.0, criterion="damped")
    assert fe.status == "flutter"
    rom = load_rom(cfg, 8, 0.0)
    lam = fe.lambda_cr_damped
    on = time_domain_onset(rom, 0.0, 0.85 * lam, 1.15 * lam, rtol=1e-3)
    assert np.isfinite(on.lambda_cr_time)
    assert on.growth[0] < 0 < on.growth[1]
    assert abs(on.lambda_cr_time - lam) / lam < 5e-3


@pytest.mark.slow
def test_lco_amplitude_grows_like_square_root_near_onset(plate_rom):
    """Supercritical Hopf bifurcation of panel flutter (Dowell 1966; Mei et al. 1999): the
    limit-cycle amplitude at (0.75a, 0.5b) scales as ``(lambda - lambda_cr)^(1/2)`` near
    onset. Fitted log-log exponent over lambda = (1.005 .. 1.04) lambda_cr in [0.4, 0.6];
    the amplitude increases monotonically with lambda."""
    on = time_domain_onset(plate_rom, 0.0, 500.0, 580.0, rtol=1e-4)
    lc = on.lambda_cr_time
    lams = lc * np.array([1.005, 1.01, 1.02, 1.04])
    d = lco_diagram(plate_rom, 0.0, lams, t_end=2.0)
    assert d.regime == ("flutter_lco",) * 4
    assert np.all(np.diff(d.amplitude_075) > 0)
    slope = np.polyfit(np.log(lams - lc), np.log(d.amplitude_075), 1)[0]
    assert 0.4 < slope < 0.6


def test_regimes_below_and_above_the_boundary(plate_rom):
    """Below the damped boundary (paper-plate 539.7 at dT = 0) a perturbation decays
    ("stable", negative growth rate); 15 % above it grows into a limit cycle with a
    bounded amplitude ("flutter_lco", 0.1 < A/h < 3: the von Karman membrane stiffening
    bounds the motion)."""
    lo = simulate(plate_rom, 0.0, 450.0, t_end=0.5)
    assert lo.regime == "stable" and lo.growth_rate < 0
    hi = simulate(plate_rom, 0.0, 620.0, t_end=1.0)
    assert hi.regime == "flutter_lco" and hi.growth_rate > 0
    assert 0.1 < hi.lco_amplitude_over_h < 3.0
    assert hi.lco_location[0] == pytest.approx(0.75 * plate_rom.a, abs=0.13 * plate_rom.a)


def test_energy_conserved_without_aerodynamics(plate_rom):
    """Average-acceleration Newmark is the trapezoidal rule, conjugate to the symplectic
    midpoint rule: for lambda = 0 and no damping the energy ``1/2 v'Mv + V(q)`` of the real
    paper-plate ROM (nonlinear free vibration, q_1 = 0.3 h) has no secular drift (Hairer,
    Lubich & Wanner, *Geometric Numerical Integration*, VI.8): the relative change of the
    mean energy between the first and the last 50 of 1,000 periods of mode 1 is below 1e-6
    (targets.md), and the oscillating error does not grow."""
    sysm = plate_rom.cubic_system()
    from solver.rom.integrator import NewmarkStepper

    spp, periods = 80, 1000
    omega1 = float(np.sqrt(np.min(np.linalg.eigvals(
        np.linalg.solve(plate_rom.Mq, plate_rom.coefficients(0.0).K1)).real)))
    st = NewmarkStepper(sysm, 2 * np.pi / omega1 / spp, tol=1e-13, n_slots=1)
    q0 = np.zeros(plate_rom.N)
    q0[int(np.argmin(np.abs(np.asarray(plate_rom.basis_info["omega_nondim"]) - omega1)))] = 0.3
    v0 = np.zeros(plate_rom.N)
    r = st.integrate(q0, v0, 0.0, 0.0, c=0.0, n_steps=spp * periods, record_every=1)
    assert r.status == "ok"
    E = np.array([sysm.total_energy(q, v, 0.0) for q, v in zip(r.q_recorded, r.v_recorded,
                                                               strict=True)])
    win = 50 * spp
    assert abs(E[-win:].mean() - E[:win].mean()) / abs(E[0]) < 1e-6
    dev = np.abs(E / E[0] - 1.0)
    assert dev[-100 * spp:].max() < 1.3 * dev[: 100 * spp].max()


def _run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_simulate_and_lco_contract(capsys, tmp_path, monkeypatch):
    """``smahc simulate --json`` prints one object with the contract's keys; ``lco`` gives
    one amplitude per lambda; a bad lambda spec exits 2 with one stderr line.

    The regime at ``lambda = 600`` is the one physics gives: above the FE damped boundary
    (539.7) a perturbation grows (at the linear rate of the full FE eigenproblem at the
    flat state, ``max Re Omega omega0`` = 126 1/s, within 15 %: the fit runs over the
    peaks of a multi-mode transient) into a bounded limit cycle (``flutter_lco``)."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path))
    png = tmp_path / "sim.png"
    code, out, _ = _run(capsys, ["simulate", "paper-plate", "--dT", "0", "--lam", "600",
                                 "--t-end", "0.4", "--plot", str(png), "--json"])
    assert code == 0
    r = json.loads(out)
    for key in ("wmax_over_h", "growth_rate", "lco_amplitude_over_h", "regime"):
        assert key in r
    assert r["regime"] == "flutter_lco"
    fe = build_model(load_config("paper-plate"))  # flat at dT = 0: the static state is 0
    k = aeroelastic_eigs(fe, np.zeros(fe.n_b + fe.n_m), 0.0, 600.0).astype(complex)
    g = np.sqrt(600.0 * fe.config.aero.mu_over_M)
    root = np.sqrt(g * g - 4.0 * k)
    rate = max(np.max((-g + root).real), np.max((-g - root).real)) / 2.0
    rate_fe = rate * reference_frequency(fe.config)
    assert rate_fe > 0 and r["growth_rate"] == pytest.approx(rate_fe, rel=0.15)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, out, _ = _run(capsys, ["lco", "paper-plate", "--lam", "450,650", "--t-end", "0.6",
                                 "--json"])
    assert code == 0
    r = json.loads(out)
    assert len(r["lco_amplitude_over_h"]) == 2 and r["regime"][0] == "stable"
    assert r["lco_amplitude_over_h"][0] == 0.0 and r["lco_amplitude_over_h"][1] > 0.05
    code, out, err = _run(capsys, ["lco", "paper-plate", "--lam", "400:300:50", "--json"])
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1


def test_cli_simulate_writes_a_rerun_recording(capsys, tmp_path, monkeypatch):
    """``smahc simulate --rrd FILE`` writes a recording with the panel mesh, the static
    shape, the sensor series and the phase portrait (entity paths read back with rerun's
    own ``RrdReader``)."""
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path))
    rrd = tmp_path / "sim.rrd"
    code, out, _ = _run(capsys, ["simulate", "paper-plate", "--dT", "0", "--lam", "600",
                                 "--t-end", "0.2", "--rrd", str(rrd), "--json"])
    assert code == 0 and json.loads(out)["rrd"] == str(rrd)
    paths = {c.entity_path.lstrip("/") for c in RrdReader(str(rrd)).store().stream()}
    assert any(p.startswith("panel") for p in paths)
    assert "series/w_075" in paths
    assert any("phase" in p for p in paths)
