"""Full-order time integration of the FE equations (issue 32, solver.transient).

References are independent of the integrator: the strain energy ``U`` of
:func:`solver.model.strain_energy` (a separate quadrature of ``1/2 e'Ce - e's0``, not the
internal force the integrator uses), the exact trapezoidal-rule error of a quartic
potential, the amplification matrix of the HHT scheme on a single oscillator, and the FE
eigen boundary of :func:`solver.flutter.flutter_boundary` (damped criterion).
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.config import load_config
from solver.errors import SmahcInputError
from solver.model import build_model, internal_force
from solver.rom.family import FamilyCase, family_config
from solver.static import lowest_stiffness_mode
from solver.transient.newmark import FullOrderIntegrator, algorithmic_damping
from solver.transient.simulate import full_order_onset, simulate_full


def _model(boundary="clamped", aspect=1.0, mu=0.0, n=4):
    return build_model(load_config(family_config(
        FamilyCase(boundary, aspect, "aluminium", 0.0, mu), n, n)))


@pytest.fixture(scope="module")
def clamped():
    """Clamped aluminium square, 4 x 4: model, first mode (max |w| = 1 m) and its period."""
    m = _model()
    k, phi = lowest_stiffness_mode(m, m.zeros(), 0.0)
    return m, phi, 2 * np.pi / np.sqrt(k)


@pytest.mark.slow
def test_energy_conserved_small_amplitude_1000_periods(clamped):
    """No aerodynamics, no damping (lambda = 0), w = 1e-5 h of mode 1, 16 steps a period,
    1000 periods: ``E = KE + U`` (U from strain_energy, independent of the force) drifts by
    less than 1e-6 relative (targets.md: "Newmark, no aero, no damping: energy drift over
    1,000 periods < 1e-6"; the average-acceleration rule conserves a linear system's energy
    exactly, and the quartic terms are (1e-5)^2 of it here)."""
    m, phi, T = clamped
    spp = 16
    run = FullOrderIntegrator(m, 0.0, 0.0, T / spp, rtol=1e-10).run(
        1e-5 * m.h * phi, None, 1000 * spp, record_every=4)
    assert run.status == "ok" and run.steps == 1000 * spp
    E = run.energy
    assert E[0] > 0
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    assert run.factorizations == 1  # linear regime: the first factorisation serves throughout


@pytest.mark.slow
def test_energy_bounded_large_amplitude_1000_periods(clamped):
    """w = 1 h of mode 1 (strongly nonlinear: membrane stretching stiffens the plate), 16
    steps a period of the linear mode, 1000 periods. For the quartic ``U`` the energy
    error of the average-acceleration rule is the trapezoidal error of the work integral
    (next two tests: exactly that term, and second order in dt), without secular growth
    (the trapezoidal rule is conjugate to the symplectic midpoint rule). Asserted: the
    relative error stays below ``(omega dt)^2 / 4`` (0.039; measured 0.026) and its
    largest value over the last 10 periods is within 5 % of that over the first 10."""
    m, phi, T = clamped
    spp = 16
    run = FullOrderIntegrator(m, 0.0, 0.0, T / spp).run(m.h * phi, None, 1000 * spp,
                                                        record_every=2)
    assert run.status == "ok"
    E = run.energy
    rel = np.abs(E - E[0]) / E[0]
    per = spp // 2
    assert np.max(rel) < (2 * np.pi / spp) ** 2 / 4
    assert np.max(rel[-10 * per:]) <= 1.05 * np.max(rel[: 10 * per])
    assert np.max(rel) > 1e-4  # the nonlinear term is really there (else the test is void)


def test_energy_error_is_second_order(clamped):
    """w = 1 h, 5 periods at 32 and at 64 steps a period: the largest energy error falls
    by 4 (within 3.5-4.5): the O(dt^2) quadrature term, not Newton's residual (at 16
    steps a period the ratio to 32 is 2.7: not yet asymptotic at this amplitude)."""
    m, phi, T = clamped
    err = []
    for spp in (32, 64):
        run = FullOrderIntegrator(m, 0.0, 0.0, T / spp).run(m.h * phi, None, 5 * spp)
        E = run.energy
        err.append(np.max(np.abs(E - E[0])) / E[0])
    assert 3.5 < err[0] / err[1] < 4.5


def test_energy_error_is_exactly_the_quadrature_term(clamped):
    """w = 1 h, 2 periods, every step recorded: ``E_n - E_0`` equals
    ``-sum_k dW_k'(K(W_{k+1}) - K(W_k)) dW_k / 12`` (the trapezoidal-rule error of the work
    integral of a quartic energy, exact) to 1e-6 of the error itself and 1e-9 of E: the
    integrator's internal force is the gradient of the FE strain energy, its membrane rows
    are at equilibrium, and Newton's residual (rtol 1e-11) does no measurable work."""
    m, phi, T = clamped
    run = FullOrderIntegrator(m, 0.0, 0.0, T / 16, rtol=1e-11).run(
        m.h * phi, None, 32, record_state=True)
    W = run.W
    Ks = [internal_force(m, w, 0.0)[1] for w in W]
    corr = [0.0]
    for k in range(len(W) - 1):
        d = W[k + 1] - W[k]
        corr.append(corr[-1] - float(d @ ((Ks[k + 1] - Ks[k]) @ d)) / 12.0)
    dE = run.energy - run.energy[0]
    assert np.max(np.abs(dE)) > 1e-4 * run.energy[0]
    assert np.max(np.abs(dE - np.array(corr))) < max(1e-6 * np.max(np.abs(dE)),
                                                      1e-9 * run.energy[0])


def test_hht_damping_matches_single_oscillator():
    """HHT-alpha's spectral radius at omega dt -> inf is (1 + alpha)/(1 - alpha) (Hilber et
    al. 1977), alpha = 0 has none; a linear SDOF decay measured by integrating
    ``x'' + x = 0`` with the scheme's own updates equals algorithmic_damping's ratio."""
    assert algorithmic_damping(-0.1, 1e4)["spectral_radius"] == pytest.approx(0.9 / 1.1, rel=1e-3)
    d0 = algorithmic_damping(0.0, 0.3)
    assert abs(d0["damping_ratio"]) < 1e-12 and d0["spectral_radius"] == pytest.approx(1.0)
    alpha, h = -0.1, 2 * np.pi / 10
    beta, gamma = (1 - alpha) ** 2 / 4, 0.5 - alpha
    x, v, a = 1.0, 0.0, -1.0
    xs = []
    for _ in range(2000):
        # a1 + (1 + alpha) x1 - alpha x0 = 0 with the Newmark updates
        xp = x + h * v + h * h * (0.5 - beta) * a
        a1 = -((1 + alpha) * xp - alpha * x) / (1 + (1 + alpha) * beta * h * h)
        x1 = xp + beta * h * h * a1
        v = v + h * ((1 - gamma) * a + gamma * a1)
        x, a = x1, a1
        xs.append(x)
    xs = np.array(xs)
    pk = np.flatnonzero((xs[1:-1] > xs[:-2]) & (xs[1:-1] >= xs[2:])) + 1
    pk = pk[pk > 200]
    rate = np.polyfit(pk * h, np.log(xs[pk]), 1)[0]  # per unit time (omega = 1)
    d = algorithmic_damping(alpha, h)
    assert d["damping_ratio"] > 1e-3
    assert -rate == pytest.approx(d["damping_ratio"] / (1 + d["period_error"]), rel=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("boundary,aspect", [("simply_supported", 1.0), ("clamped", 1.0),
                                             ("simply_supported", 2.0), ("clamped", 2.0)])
def test_time_domain_onset_equals_fe_eigen_boundary(boundary, aspect):
    """Classical isotropic plates (issue 21's family: aluminium, immovable edges, 4 x 4),
    mu/M = 0.01: the full-order time-domain onset lies within 0.5 % of the FE damped eigen
    boundary of the same mesh (flutter_boundary, tol 0.1 in lambda): stable at
    0.995 lambda_fe, unstable at 1.005 lambda_fe, one bisection step between."""
    from solver.rom.basis import fe_boundary

    m = _model(boundary, aspect, mu=0.01)
    lam_fe = fe_boundary(m, 0.0).lambda_cr_damped
    assert np.isfinite(lam_fe)
    on = full_order_onset(m, 0.0, 0.995 * lam_fe, 1.005 * lam_fe, rtol=6e-3,
                          sigma_at=1.005 * lam_fe, steps_per_period=8)
    assert on.statuses and all(s == "ok" for s in on.statuses), on
    assert np.isfinite(on.lambda_cr), on
    assert abs(on.lambda_cr - lam_fe) / lam_fe <= 5e-3
    assert on.growth[0] <= on.growth_tol < on.growth[1]


def test_simulate_full_contract_and_bad_input():
    """simulate_full returns the ROM result's fields; a decaying perturbation below the
    boundary is 'stable' with a negative growth rate; bad input names its field."""
    m = _model("clamped", 1.0, mu=0.01)
    r = simulate_full(m, 0.0, 400.0, t_end=0.2, dt=2e-4, perturbation=1e-2)
    assert r.status == "ok" and r.regime == "stable" and r.growth_rate < 0
    assert r.static_converged and r.steps == 1000 and len(r.t) == 1001
    assert r.diagnostics["newton_iterations_max"] >= 1
    for kw, field in ((dict(dt=-1.0), "dt"), (dict(t_end=float("nan")), "t_end")):
        with pytest.raises(SmahcInputError, match=field):
            simulate_full(m, 0.0, 400.0, **kw)
    with pytest.raises(SmahcInputError, match="alpha"):
        FullOrderIntegrator(m, 0.0, 0.0, 1e-4, alpha=-0.5)
    with pytest.raises(SmahcInputError, match="solver"):
        FullOrderIntegrator(m, 0.0, 0.0, 1e-4, solver="dense")


def test_banded_and_superlu_agree():
    """The two factorisations give the same trajectory (1e-9 of its largest scaled DOF) at
    large amplitude with aerodynamics (an unsymmetric Jacobian)."""
    m = _model("simply_supported", 1.0, mu=0.01)
    k, phi = lowest_stiffness_mode(m, m.zeros(), 0.0)
    runs = [FullOrderIntegrator(m, 0.0, 300.0, 1e-4, solver=s, rtol=1e-12).run(
        0.5 * m.h * phi, None, 200, record_state=True) for s in ("banded", "splu")]
    assert all(r.status == "ok" for r in runs)
    a, b = (r.W / m.dof_scale for r in runs)  # DOFs in units of their typical size
    assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(a))


@pytest.mark.slow
def test_rom_limit_cycle_against_full_order():
    """The ROM's nonlinear certificate on one panel (docs/validation.md, the family table):
    clamped aluminium square, 4 x 4, mu/M = 0.01, 1.1 x its FE damped boundary. The full
    FE model is the reference; the certified default ROM (8 modes + the flutter shapes)
    settles on the same limit cycle: amplitude within 3 % (the issue's tolerance) and
    frequency within 1 %."""
    from solver.rom.basis import fe_boundary
    from solver.rom.family import default_shapes
    from solver.rom.reduce import reduce_model
    from solver.transient.compare import lco_comparison

    m = _model("clamped", 1.0, mu=0.01)
    lam_fe = fe_boundary(m, 0.0).lambda_cr_damped
    rom = reduce_model(m, n_modes=8, dT_grid=[0.0, 1.0], cache=False,
                       static_shapes=default_shapes([0.0]), certify_dT=[0.0])
    (row,) = lco_comparison(rom, m, 0.0, lam_fe, (1.1,), t_end=0.3)
    assert row["regime_rom"] == row["regime_full"] == "flutter_lco", row
    assert abs(row["rel_amp"]) <= 0.03 and abs(row["rel_freq"]) <= 0.01, row
    assert row["passed"]


def test_hht_alpha_damps_the_full_model_as_predicted(clamped):
    """HHT-alpha (alpha = -0.1) on the full model, mode 1 at 1e-5 h (linear), 10 steps a
    period, 100 periods: the energy decays as rho^(2 n), rho the spectral radius of the
    scheme's amplification matrix at omega_1 dt (algorithmic_damping, an independent 3 x 3
    computation), within 2 % of log(rho)."""
    m, phi, T = clamped
    spp = 10
    run = FullOrderIntegrator(m, 0.0, 0.0, T / spp, alpha=-0.1, rtol=1e-10).run(
        1e-5 * m.h * phi, None, 100 * spp, record_every=spp)
    assert run.status == "ok"
    E = run.energy
    rate = np.polyfit(np.arange(len(E)) * spp, np.log(E / E[0]), 1)[0] / 2.0  # per step
    rho = algorithmic_damping(-0.1, 2 * np.pi / spp)["spectral_radius"]
    assert rate < 0 and rate == pytest.approx(np.log(rho), rel=0.02)
