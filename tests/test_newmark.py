"""Tests of the Newmark average-acceleration integrator of the cubic ROM.

Modules under test: ``solver.rom.newmark`` (numba kernels) and ``solver.rom.integrator``
(wrappers). Expected values come from closed-form solutions of the discrete scheme
(average acceleration == trapezoidal rule on (q, q'): Hughes, *The Finite Element Method*,
sec. 9.1), the exact Duffing period (complete elliptic integral), complex-step derivatives,
dense ``einsum`` evaluations of the same polynomial, or converged references computed with a
much smaller step; each test says which and with what tolerance.
"""

from __future__ import annotations

import itertools

import numba
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as hst
from scipy.special import ellipk

from solver.rom.codes import REMEASURE_EVERY
from solver.rom.integrator import (
    NewmarkStepper,
    consistent_acceleration,
    integrate,
    integrate_batch,
    potential_energy,
    total_energy,
)
from solver.rom.system import CubicSystem


# --------------------------------------------------------------------------- helpers
def _sym(K):
    """Average of K over all permutations of its axes (fully symmetric part)."""
    perms = list(itertools.permutations(range(K.ndim)))
    return sum(np.transpose(K, p) for p in perms) / len(perms)


def _sdof(omega, *, k3=0.0, T_grid=(0.0,)):
    """M q'' + c q' + omega^2 q + k3 q^3 = 0 with M = 1."""
    nT = len(T_grid)
    K1 = np.full((nT, 1, 1), omega**2)
    K3 = np.full((nT, 1, 1, 1, 1), k3)
    return CubicSystem(np.eye(1), None, None, np.asarray(T_grid, float), K1, None, K3, None)


def _random_system(n, *, seed, nT=1, k2=0.1, k3=0.5, aero=0.0, omegas=None, mu_over_M=None,
                   loads=True):
    """Random SPD M, SPD K1 (generalized frequencies `omegas`), fully symmetric K2 and a
    positive semidefinite quartic K3 (K3(q,q,q,q) = sum_s (q S_s q)^2 >= 0); K1, K2, K3
    vary with T on a grid 20, 40, 60, ... deg C; Aq random nonsymmetric scaled by `aero`;
    random loads r0, pq unless `loads` is False (then q = 0 is an equilibrium)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) * 0.3
    M = np.eye(n) + A @ A.T
    L = np.linalg.cholesky(M)
    om = np.linspace(1.0, 2.5, n) if omegas is None else np.asarray(omegas, float)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    K1 = L @ Q @ np.diag(om**2) @ Q.T @ L.T
    K1 = 0.5 * (K1 + K1.T)
    T_grid = 20.0 + 20.0 * np.arange(nT)
    K1g, K2g, K3g, r0g = [], [], [], []
    for t in range(nT):
        K1g.append(K1 * (1.0 - 0.1 * t))
        K2g.append(_sym(rng.standard_normal((n, n, n))) * k2)
        S = rng.standard_normal((3, n, n))
        S = 0.5 * (S + S.transpose(0, 2, 1))
        K3g.append(_sym(np.einsum("sij,skl->ijkl", S, S)) * k3 * (1.0 + 0.2 * t))
        r0g.append(rng.standard_normal(n) * 0.01 * (t + 1))
    Aq = rng.standard_normal((n, n)) * aero
    pq = rng.standard_normal(n) * aero * 0.01
    r0g = np.array(r0g) if loads else np.zeros((nT, n))
    return CubicSystem(M, Aq, pq if loads else np.zeros(n), T_grid, np.array(K1g),
                       np.array(K2g), np.array(K3g), r0g, mu_over_M=mu_over_M)


def _dense_residual(system, q, T, lam):
    """Reference r(q) + lam (Aq q + pq) from the interpolated dense tensors (einsum)."""
    co = system.coefficients(T, lam)
    return (co.f0 + co.Kl @ q + np.einsum("ijk,j,k->i", co.K2, q, q)
            + np.einsum("ijkl,j,k,l->i", co.K3, q, q, q))


@pytest.fixture
def restore_threads():
    n = numba.get_num_threads()
    yield
    numba.set_num_threads(n)


# --------------------------------------------------------------------------- linear SDOF
def test_linear_sdof_is_the_exact_discrete_rotation():
    """q'' + w^2 q = 0, q0 = 1, v0 = 0: the average-acceleration rule is the trapezoidal rule
    on y = (q, v), i.e. the Cayley transform of [[0, 1], [-w^2, 0]], a rotation of (q, v/w)
    by phi = 2 atan(w h / 2) per step (Hughes, FEM, sec. 9.1). Hence q_n = cos(n phi),
    v_n = -w sin(n phi) and the energy (v^2 + w^2 q^2)/2 is conserved exactly (unconditional
    stability). Tolerances: 1e-10 on q, v over 5000 steps (round-off and Newton tol 1e-13);
    energy to 1e-11 (round-off accumulating over n steps: 20 n eps). The linearised
    predictor (default) solves a linear step exactly: with the predicted stop the a-priori
    bound on the nonlinear force (zero here) accepts it without any Newton iteration (0);
    with the contraction stop the first correction is round-off: exactly 1 iteration; from
    the extrapolated predictor, one Newton step plus one confirming iteration: exactly 2."""
    w, h, n = 2.0, 0.1, 5000
    st = NewmarkStepper(_sdof(w), h, tol=1e-13, jacobian="full")
    res = st.integrate([1.0], [0.0], 0.0, 0.0, 0.0, n, record_every=1)
    assert res.converged and res.status == "ok"
    phi = 2.0 * np.arctan(w * h / 2.0)
    k = np.arange(n + 1)
    np.testing.assert_allclose(res.q_recorded[:, 0], np.cos(k * phi), rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.v_recorded[:, 0], -w * np.sin(k * phi), rtol=0, atol=1e-10)
    E = 0.5 * res.v_recorded[:, 0] ** 2 + 0.5 * w**2 * res.q_recorded[:, 0] ** 2
    assert np.max(np.abs(E / E[0] - 1.0)) < 1e-11
    assert res.newton_iterations_max == 0 and res.jacobian_refreshes == 0
    for opts, iters in ((dict(stop="contraction"), 1), (dict(predictor="extrapolated"), 2)):
        other = NewmarkStepper(_sdof(w), h, tol=1e-13, jacobian="full", **opts).integrate(
            [1.0], [0.0], 0.0, 0.0, 0.0, n, record_every=1)
        assert other.newton_iterations_max == iters
        np.testing.assert_allclose(other.q_recorded, res.q_recorded, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.t_recorded, h * k, rtol=1e-15)
    assert res.t == pytest.approx(n * h, rel=1e-15)


def test_linear_sdof_unconditionally_stable_for_huge_steps():
    """With w h = 100 the rule stays bounded (|z| = 1 for the Cayley transform of a skew
    generator): energy conserved to 1e-11 over 1000 steps (Hughes, FEM, sec. 9.1)."""
    w, h = 10.0, 10.0
    res = NewmarkStepper(_sdof(w), h, tol=1e-13).integrate([1.0], [0.0], 0.0, 0.0, 0.0, 1000,
                                                          record_every=1)
    E = 0.5 * res.v_recorded[:, 0] ** 2 + 0.5 * w**2 * res.q_recorded[:, 0] ** 2
    assert res.converged
    assert np.max(np.abs(E / E[0] - 1.0)) < 1e-11


@pytest.mark.parametrize("wh", [0.05, 0.1, 0.2, 0.4])
def test_period_elongation(wh):
    """Discrete phase per step from the simulated sequence (q_{n+1} + q_{n-1} = 2 cos(phi)
    q_n holds exactly for the rotation): phi must equal 2 atan(w h / 2) (exact discrete
    phase, tan(w_d h / 2) = w h / 2) to 1e-11, and the period elongation T_d / T - 1 =
    (w h / 2) / atan(w h / 2) - 1 = (w h)^2 / 12 - (w h)^4 / 180 + ... matches the leading-
    order formula (w h)^2 / 12 with relative error (w h)^2 / 15 (series of x / atan(x)),
    checked to 2 (w h)^4 / 100."""
    w = 1.5
    h = wh / w
    res = NewmarkStepper(_sdof(w), h, tol=1e-14, jacobian="full").integrate(
        [1.0], [0.3], 0.0, 0.0, 0.0, 2000, record_every=1)
    q = res.q_recorded[:, 0]
    cos_phi = np.dot(q[1:-1], q[2:] + q[:-2]) / (2.0 * np.dot(q[1:-1], q[1:-1]))
    phi = np.arccos(cos_phi)
    assert phi == pytest.approx(2.0 * np.arctan(wh / 2.0), rel=1e-11)
    elongation = wh / phi - 1.0
    ratio = elongation / (wh**2 / 12.0)
    assert abs(ratio - (1.0 - wh**2 / 15.0)) < 2.0 * wh**4 / 100.0
    assert abs(ratio - 1.0) < wh**2 / 15.0 * 1.1 + 1e-9


def test_damped_oscillator_matches_trapezoidal_map_and_decay_rate():
    """q'' + c q' + w^2 q = 0 (M = 1, c = 0.3, w = 2, h = 0.05). Reference 1 (exact for the
    scheme): y_{n+1} = (I - hA/2)^{-1} (I + hA/2) y_n, A = [[0, 1], [-w^2, -c]], to 1e-10.
    Reference 2 (exact ODE): decay rate -c/2. The trapezoidal rule maps an eigenvalue lambda
    to lambda_d = (2/h) atanh(h lambda / 2) = lambda + h^2 lambda^3 / 12 + O(h^4), so the
    decay rate measured from the simulation (least-squares fit of q_{n+1} = al q_n + be
    q_{n-1}, |z|^2 = -be) must be -c/2 + h^2 Re(lambda^3) / 12 to 5 % of that correction."""
    w, c, h, n = 2.0, 0.3, 0.05, 600
    res = NewmarkStepper(_sdof(w), h, tol=1e-14, jacobian="full").integrate(
        [1.0], [0.0], 0.0, 0.0, c, n, record_every=1)
    A = np.array([[0.0, 1.0], [-(w**2), -c]])
    Z = np.linalg.solve(np.eye(2) - 0.5 * h * A, np.eye(2) + 0.5 * h * A)
    y = np.array([1.0, 0.0])
    ref = [y]
    for _ in range(n):
        y = Z @ y
        ref.append(y)
    ref = np.array(ref)
    np.testing.assert_allclose(res.q_recorded[:, 0], ref[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.v_recorded[:, 0], ref[:, 1], rtol=0, atol=1e-10)
    q = res.q_recorded[:, 0]
    X = np.column_stack([q[1:-1], q[:-2]])
    al, be = np.linalg.lstsq(X, q[2:], rcond=None)[0]
    sigma_num = np.log(-be) / (2.0 * h)
    lam = -c / 2.0 + 1j * np.sqrt(w**2 - c**2 / 4.0)
    correction = h**2 * np.real(lam**3) / 12.0
    assert abs(sigma_num - (-c / 2.0 + correction)) < 0.05 * abs(correction)
    sigma_d = np.real(2.0 / h * np.arctanh(h * lam / 2.0))
    assert sigma_num == pytest.approx(sigma_d, rel=1e-9)


# --------------------------------------------------------------------------- nonlinear
def test_linear_mdof_energy_conserved_to_roundoff():
    """Random SPD M, K1 (frequencies 1..2.5), no K2, K3, c = lam = 0: the trapezoidal rule
    conserves the quadratic energy exactly, so |E/E0 - 1| < 1e-10 over 1000 periods of the
    lowest mode (round-off and Newton tol 1e-13 only)."""
    s = _random_system(4, seed=3, k2=0.0, k3=0.0)
    h = 2 * np.pi / 100
    res = NewmarkStepper(s, h, tol=1e-13).integrate(
        [0.5, -0.3, 0.2, 0.1], np.zeros(4), 20.0, 0.0, 0.0, 100_000, record_every=50)
    E = s.total_energy(res.q_recorded, res.v_recorded, 20.0)
    E0 = E[0]
    assert res.converged
    # r0 is nonzero: the energy includes r0.q (still a quadratic invariant)
    assert np.max(np.abs(E / E0 - 1.0)) < 1e-10


def _energy_run(h, n_periods=1000):
    s = _random_system(4, seed=42, k2=0.1, k3=0.5)
    q0 = np.array([0.5, -0.3, 0.2, 0.1])
    T1 = 2 * np.pi  # lowest generalized frequency 1
    n = int(round(n_periods * T1 / h))
    res = NewmarkStepper(s, h, tol=1e-13, jacobian="predictor").integrate(
        q0, np.zeros(4), 20.0, 0.0, 0.0, n, record_every=1)
    assert res.converged
    E = total_energy(s, res.q_recorded, res.v_recorded, 20.0)
    return E, int(round(T1 / h)), s, q0


def test_energy_conservation_nonlinear_conservative_system():
    """Random SPD M, K1, fully symmetric K2, PSD quartic K3, c = lam = 0, Newton tol 1e-13,
    1000 periods of the lowest mode at 314 steps a period. The average-acceleration rule is
    the trapezoidal rule, conjugate to the symplectic implicit midpoint rule, so the energy
    error is a bounded O(h^2) oscillation with no secular drift (Hairer, Lubich & Wanner,
    *Geometric Numerical Integration*, VI.8 and IX). Checked: (1) relative drift of the mean
    energy between the first and last 50 periods < 1e-6 (targets.md); (2) no growth: the
    largest deviation in the last 100 periods is < 1.3 x that in the first 100; (3) the
    deviation is discretization error: halving h divides it by 4 (within [3.5, 4.5])."""
    h = 0.02
    E, spp, s, q0 = _energy_run(h)
    E0 = E[0]
    nonlinear = 1.0 - 0.5 * q0 @ s.K1_grid[0] @ q0 / (E0 - s.r0_grid[0] @ q0)
    assert nonlinear > 5e-4  # the quartic and cubic terms are not negligible
    win = 50 * spp
    drift = abs(E[-win:].mean() - E[:win].mean()) / abs(E0)
    assert drift < 1e-6
    dev = np.abs(E / E0 - 1.0)
    assert dev[-100 * spp:].max() < 1.3 * dev[: 100 * spp].max()
    E2, spp2, _, _ = _energy_run(h / 2.0, n_periods=100)
    dev2 = np.abs(E2 / E2[0] - 1.0)
    assert 3.5 < dev[: 100 * spp].max() / dev2.max() < 4.5


def test_second_order_convergence():
    """Damped, aerodynamically loaded nonlinear 3-DOF system (c = 0.2, lam = 0.5, T between
    grid nodes). Error of q at tau = 2 for h = 0.04 / 2^k, k = 0..3, against a reference
    with h = 0.04 / 256 (error of the reference < 1 % of the smallest error). Newmark
    average acceleration is second order: the log-log slope must lie in [1.9, 2.1]."""
    s = _random_system(3, seed=7, nT=2, aero=0.3, k2=0.3, k3=1.0)
    q0, v0 = np.array([0.6, -0.4, 0.3]), np.array([0.2, 0.5, -0.3])
    t_end, h0 = 2.0, 0.04

    def run(h):
        n = int(round(t_end / h))
        r = NewmarkStepper(s, h, tol=1e-14, jacobian="full").integrate(
            q0, v0, 30.0, 0.5, 0.2, n)
        assert r.converged
        return r.q

    ref = run(h0 / 256)
    hs = h0 / 2.0 ** np.arange(4)
    err = np.array([np.max(np.abs(run(h) - ref)) for h in hs])
    slope = np.polyfit(np.log(hs), np.log(err), 1)[0]
    assert 1.9 <= slope <= 2.1, (slope, err)


def _duffing_period(h, n_periods=40):
    s = _sdof(1.0, k3=1.0)
    T_exact = 4.0 * ellipk(0.25) / np.sqrt(2.0)
    n = int(n_periods * T_exact / h) + 2
    r = NewmarkStepper(s, h, tol=1e-14, jacobian="full").integrate(
        [1.0], [0.0], 0.0, 0.0, 0.0, n, record_every=1)
    assert r.converged
    q, t = r.q_recorded[:, 0], r.t_recorded
    k = np.flatnonzero((q[:-1] > 0.0) & (q[1:] <= 0.0))  # downward zero crossings
    tz = t[k] - q[k] * (t[k + 1] - t[k]) / (q[k + 1] - q[k])
    return (tz[-1] - tz[0]) / (len(tz) - 1), T_exact


def test_duffing_period_against_elliptic_integral():
    """q'' + q + q^3 = 0, q(0) = 1, q'(0) = 0: q = cn(w t, m) with w^2 = 1 + A^2 = 2,
    m = A^2 / (2 w^2) = 1/4, period T = 4 K(m) / w (scipy.special.ellipk, parameter m).
    The numerical period (mean over ~40 periods of linearly interpolated zero crossings,
    O(h^3) at an inflection point) converges to T at second order: errors for h = 0.04,
    0.02, 0.01 fall by 4 (ratios in [3.6, 4.4]), and at h = 0.01 the relative error is
    below 2e-5 (about (w h)^2 / 12 = 1.7e-5 for a harmonic oscillator of the same w)."""
    errs = []
    for h in (0.04, 0.02, 0.01):
        Tn, Te = _duffing_period(h)
        errs.append(abs(Tn / Te - 1.0))
    assert 3.6 < errs[0] / errs[1] < 4.4
    assert 3.6 < errs[1] / errs[2] < 4.4
    assert errs[2] < 2e-5


# --------------------------------------------------------------------------- coefficients
def test_packed_residual_and_jacobian_match_dense_and_complex_step():
    """Random N = 5 system with T between grid nodes and lam = 0.7. The packed kernel
    arithmetic must give r(q) equal to the dense einsum polynomial to 1e-13 relative, and
    the Jacobian K_l + 2 K2(q,.) + 3 K3(q,q,.) equal to the complex-step derivative of the
    dense residual (exact to round-off for a polynomial; Squire & Trapp 1998) to 1e-12."""
    s = _random_system(5, seed=11, nT=3, aero=0.5)
    rng = np.random.default_rng(0)
    T, lam = 33.0, 0.7
    for _ in range(5):
        q = rng.standard_normal(5)
        r, J = s.residual_jacobian(q, T, lam)
        r_ref = _dense_residual(s, q, T, lam)
        assert np.max(np.abs(r - r_ref)) <= 1e-13 * np.max(np.abs(r_ref))
        np.testing.assert_allclose(s.residual_dense(q, T, lam), r_ref, rtol=1e-14, atol=0)
        eps = 1e-30
        J_cs = np.column_stack([
            np.imag(_dense_residual(s, q + 1j * eps * e, T, lam)) / eps for e in np.eye(5)])
        assert np.max(np.abs(J - J_cs)) <= 1e-12 * np.max(np.abs(J_cs))


def test_potential_gradient_is_the_restoring_force():
    """r(q) = grad V(q) with V = r0 q + q K1 q / 2 + K2(q,q,q) / 3 + K3(q,q,q,q) / 4
    (formulation sec. 7): central differences (step 1e-5, error O(1e-10)) of
    potential_energy must equal the packed residual at lam = 0 to 1e-8 relative."""
    s = _random_system(4, seed=5, nT=2)
    q = np.array([0.3, -0.2, 0.5, 0.1])
    eps = 1e-5
    g = np.array([(potential_energy(s, q + eps * e, 31.0)
                   - potential_energy(s, q - eps * e, 31.0)) / (2 * eps) for e in np.eye(4)])
    r = s.residual(q, 31.0)
    assert np.max(np.abs(g - r)) < 1e-8 * np.max(np.abs(r))


def test_temperature_interpolation_nodes_midpoints_and_clamping():
    """Linear interpolation in T: at a grid node the coefficients are the node's exactly; at
    the midpoint 30 C of [20, 40] they are the average (to 1 ulp: 0.5 a + 0.5 b vs
    (a + b) / 2); outside the grid they clamp to the end node and say so. The kernel path
    (packed residual) is linear in the coefficients, so at the midpoint it equals the mean
    of the dense node residuals to 1e-13 relative."""
    s = _random_system(3, seed=2, nT=3)
    node = s.coefficients(40.0)
    assert np.array_equal(node.K1, s.K1_grid[1]) and np.array_equal(node.K3, s.K3_grid[1])
    assert np.array_equal(node.K2, s.K2_grid[1]) and np.array_equal(node.r0, s.r0_grid[1])
    assert not node.clamped
    mid = s.coefficients(30.0)
    for name, grid in (("K1", s.K1_grid), ("K2", s.K2_grid), ("K3", s.K3_grid),
                       ("r0", s.r0_grid)):
        np.testing.assert_allclose(getattr(mid, name), 0.5 * (grid[0] + grid[1]),
                                   rtol=1e-15, atol=1e-300)
    lo, hi = s.coefficients(-5.0), s.coefficients(75.0)
    assert lo.clamped and hi.clamped
    assert np.array_equal(lo.K3, s.K3_grid[0]) and np.array_equal(hi.K3, s.K3_grid[2])
    q = np.array([0.4, -0.7, 0.2])
    r_mid = s.residual(q, 30.0, 0.0)
    r_ref = 0.5 * (_dense_residual(s, q, 20.0, 0.0) + _dense_residual(s, q, 40.0, 0.0))
    assert np.max(np.abs(r_mid - r_ref)) < 1e-13 * np.max(np.abs(r_ref))
    np.testing.assert_allclose(s.residual(q, 75.0), _dense_residual(s, q, 60.0, 0.0),
                               rtol=1e-13)
    st = NewmarkStepper(s, 0.01)
    assert st.integrate(q, np.zeros(3), 75.0, 0.0, 0.0, 3).T_clamped
    assert not st.integrate(q, np.zeros(3), 30.0, 0.0, 0.0, 3).T_clamped


def test_consistent_acceleration_satisfies_equation_of_motion():
    """M a + c M v + r(q) + lam (Aq q + pq) = 0 at the returned a (dense einsum residual as
    the reference), to 1e-12 relative, for a single state and a batch with per-row T."""
    s = _random_system(4, seed=9, nT=2, aero=0.4, mu_over_M=0.01)
    rng = np.random.default_rng(1)
    q, v = rng.standard_normal((3, 4)), rng.standard_normal((3, 4))
    T, lam = np.array([21.0, 30.0, 39.0]), np.array([0.0, 2.0, 5.0])
    a = consistent_acceleration(s, q, v, T, lam)  # c = g_a = sqrt(lam mu/M)
    for b in range(3):
        c = np.sqrt(lam[b] * 0.01)
        res = s.M @ a[b] + c * s.M @ v[b] + _dense_residual(s, q[b], T[b], lam[b])
        assert np.max(np.abs(res)) < 1e-12 * np.max(np.abs(s.M @ a[b]))
    a0 = s.consistent_acceleration(q[0], v[0], 21.0, 0.0, 0.0)
    np.testing.assert_allclose(a0, a[0], rtol=1e-14)


def test_each_step_satisfies_newmark_relations_and_equation_of_motion():
    """One step at a time (a passed on): q1 = q0 + h v0 + h^2/4 (a0 + a1), v1 = v0 + h/2
    (a0 + a1) hold to round-off (1e-12 relative), and the equation of motion M a1 + c M v1
    + r(q1) + lam(Aq q1 + pq) = 0 holds to the Newton tolerance: the residual is below
    1e-7 of |M a1| (tol 1e-11 on q, times the iteration-matrix norm ~ 4 M / h^2)."""
    s = _random_system(4, seed=13, nT=2, aero=0.3)
    st = NewmarkStepper(s, 0.05, tol=1e-11)
    T, lam, c, h = 25.0, 0.8, 0.1, 0.05
    q, v = np.array([0.7, -0.5, 0.4, 0.2]), np.zeros(4)
    a = s.consistent_acceleration(q, v, T, lam, c)
    for _ in range(20):
        r = st.integrate(q, v, T, lam, c, 1, a0=a)
        assert r.converged
        np.testing.assert_allclose(r.q, q + h * v + h * h / 4 * (a + r.a), rtol=1e-12,
                                   atol=1e-14)
        np.testing.assert_allclose(r.v, v + h / 2 * (a + r.a), rtol=1e-12, atol=1e-12)
        eom = s.M @ r.a + c * s.M @ r.v + _dense_residual(s, r.q, T, lam)
        assert np.max(np.abs(eom)) < 1e-7 * max(np.max(np.abs(s.M @ r.a)), 1.0)
        q, v, a = r.q, r.v, r.a


def test_jacobian_policies_agree_to_tolerance():
    """"full", "predictor" and "reuse" Newton policies stop on the same test, so over 300
    steps of a nonlinear damped system (tol 1e-12) their states agree to 1.5e-8, with the
    "contraction" and the default "predicted" stop: per-step errors up to about tol (the
    contraction estimates of "reuse" and the one-iteration test of "predicted" are
    estimates, not bounds), accumulated over 300 steps and amplified by the nonlinear flow.
    Observed against a round-off solution: "full" and "predictor" 1e-14 (contraction) and
    3.5e-10 (predicted), "reuse" 3.1e-9."""
    s = _random_system(5, seed=17, nT=2, aero=0.2, k3=2.0)
    q0, v0 = np.linspace(0.6, -0.4, 5), np.linspace(-0.3, 0.5, 5)
    for stop, atol in (("contraction", 1.5e-8), ("predicted", 1.5e-8)):
        out = {}
        for mode in ("full", "predictor", "reuse"):
            r = NewmarkStepper(s, 0.03, tol=1e-12, jacobian=mode, stop=stop).integrate(
                q0, v0, 35.0, 0.4, 0.1, 300)
            assert r.converged
            out[mode] = r
        for mode in ("predictor", "reuse"):
            np.testing.assert_allclose(out[mode].q, out["full"].q, rtol=0, atol=atol)
            np.testing.assert_allclose(out[mode].v, out["full"].v, rtol=0, atol=10 * atol)
        assert out["full"].jacobian_refreshes >= 300
        assert out["reuse"].jacobian_refreshes < out["predictor"].jacobian_refreshes


@pytest.mark.parametrize("mode", ["full", "predictor"])
def test_accepted_step_error_is_within_the_tolerance(mode):
    """Per-step Newton error: from 150 states along a strongly nonlinear damped trajectory
    (K3 x 20, h = 0.1: 3-5 iterations a step), one step with tol = 1e-10 against the same
    step solved with tol = 1e-15 (converged to round-off). The stopping test accepts on the
    bound tol (1 + ||q||_inf) or on a contraction estimate of the remaining error, which
    is an estimate, not a bound (Hairer & Wanner, sec. IV.8): the error must stay below
    5 x the bound (observed: 0.1 x for Newton, 1 x for modified Newton)."""
    s = _random_system(6, seed=43, nT=2, aero=0.3, k3=20.0)
    T, lam, c = 30.0, 0.5, 0.05
    tight = NewmarkStepper(s, 0.1, tol=1e-15, jacobian="full", max_iter=50)
    st = NewmarkStepper(s, 0.1, tol=1e-10, jacobian=mode)
    q, v = np.linspace(0.8, -0.5, 6), np.linspace(0.2, -0.4, 6)
    a = s.consistent_acceleration(q, v, T, lam, c)
    worst = 0.0
    for _ in range(150):
        rt = tight.integrate(q, v, T, lam, c, 1, a0=a)
        r = st.integrate(q, v, T, lam, c, 1, a0=a)
        assert rt.converged and r.converged
        worst = max(worst, np.max(np.abs(r.q - rt.q)) / (1e-10 * (1.0 + np.max(np.abs(rt.q)))))
        q, v, a = rt.q, rt.v, rt.a
    assert worst < 5.0


def test_linear_steps_are_within_the_tolerance():
    """Zero-iteration (linear) steps: with the linearised predictor and the predicted stop,
    a step is taken as u = -A0^-1 d, without a Newton iteration, when the a-priori bound
    on its error ||A0^-1|| (c2 ||q||^2 + c3 ||q||^3) / (1 - ||A0^-1|| L) is below
    tol ||q|| / 2 (relative to the motion). On a damped aeroelastic system without loads
    (q = 0 an equilibrium): with cubic terms only (a flat plate: K2 = 0) the steps at
    |q| ~ 1e-6 are linear (observed: no iteration in 300 steps), at |q| ~ 1e-3 not (the cubic
    force is 1e-6 of the linear one there, more than tol); with K2 != 0, not even at 1e-6
    (the quadratic force is 1e-6 of the linear one). Every step, re-solved from the
    recorded state to round-off (tol 1e-15), differs from the accepted one by less than
    tol (1 + ||q||) and, for linear steps, by less than tol ||q|| (relative); the
    trajectory matches the round-off one to 20 tol ||q||."""
    T, lam, c, h, tol = 30.0, 0.5, 0.05, 0.02, 1e-10
    for k2, amp, linear in ((0.0, 1e-6, True), (0.0, 1e-3, False), (0.1, 1e-6, False)):
        s = _random_system(6, seed=5, nT=2, aero=0.3, k2=k2, k3=2.0, loads=False)
        tight = NewmarkStepper(s, h, tol=1e-15, jacobian="full", stop="plain", max_iter=50)
        q0, v0 = amp * np.linspace(1.0, -0.6, 6), amp * np.linspace(-0.4, 0.7, 6)
        r = NewmarkStepper(s, h, tol=tol).integrate(q0, v0, T, lam, c, 300, record_every=1)
        assert r.converged
        assert (r.newton_iterations_mean < 0.5) == linear, (k2, amp, r.newton_iterations_mean)
        ref = tight.integrate(q0, v0, T, lam, c, 300, record_every=1)
        scale = np.max(np.abs(ref.q_recorded), axis=1)
        glob = np.max(np.abs(r.q_recorded - ref.q_recorded), axis=1)
        assert np.all(glob <= 20 * tol * scale), (k2, amp, np.max(glob / scale))
        a = s.consistent_acceleration(q0, v0, T, lam, c)
        worst = 0.0
        for n in range(300):
            qn, vn = r.q_recorded[n], r.v_recorded[n]
            rt = tight.integrate(qn, vn, T, lam, c, 1, a0=a)
            bound = tol * (np.max(np.abs(rt.q)) if linear else 1.0 + np.max(np.abs(rt.q)))
            worst = max(worst, np.max(np.abs(rt.q - r.q_recorded[n + 1])) / bound)
            a = 2.0 * (r.v_recorded[n + 1] - vn) / h - a
        assert worst < 1.0, (k2, amp, worst)


def test_auto_policy_and_newton_step_counts():
    """jacobian="auto" is "adaptive" (AUTO_JACOBIAN) for any N. With full
    Newton, the extrapolated predictor and the quadratic estimate ("contraction") a mildly
    nonlinear step needs exactly 2 iterations (one Newton step from the predictor, one
    more whose theta^2 ||du|| estimate passes) and one LU per iteration; the predicted stop
    (the defaults) takes one Newton step, except at one measuring step in every
    REMEASURE_EVERY = 8 (and the first of the call), so it factorises steps + steps // 8
    times with full Newton and once a step with modified Newton ("predictor"); "adaptive"
    keeps its matrix across steps only while they are accepted at once."""
    from solver.rom.integrator import AUTO_JACOBIAN

    assert AUTO_JACOBIAN == "adaptive"
    small = _random_system(4, seed=47)
    big = _random_system(10, seed=47, omegas=np.linspace(1.0, 3.0, 10))
    assert NewmarkStepper(small, 0.05).jacobian == "adaptive"
    assert NewmarkStepper(big, 0.05).jacobian == "adaptive"
    args = (np.full(10, 0.05), np.zeros(10), 20.0, 0.0, 0.0, 200)
    r = NewmarkStepper(big, 0.02, jacobian="full", predictor="extrapolated",
                       stop="contraction").integrate(*args)
    assert r.converged and r.newton_iterations_max == 2
    assert r.jacobian_refreshes == 2 * r.steps_done
    assert REMEASURE_EVERY == 8
    for pred in ("extrapolated", "linearised"):
        r = NewmarkStepper(big, 0.02, jacobian="full", predictor=pred).integrate(*args)
        assert r.converged and r.newton_iterations_max == 2
        assert r.jacobian_refreshes == r.steps_done + r.steps_done // REMEASURE_EVERY
    r = NewmarkStepper(big, 0.02, jacobian="predictor").integrate(*args)
    assert r.converged and r.newton_iterations_max == 2
    assert r.jacobian_refreshes == r.steps_done
    assert r.newton_iterations_mean == 1.0 + (r.steps_done // REMEASURE_EVERY) / r.steps_done
    # "adaptive": here the same as "predictor" (no step is accepted on a negligible first
    # correction); near-linear (|q| ~ 1e-5: the linearised predictor leaves a first
    # correction below the bound) it keeps the first matrix: one factorisation in all
    r2 = NewmarkStepper(big, 0.02).integrate(*args)
    assert r2.jacobian_refreshes == r.jacobian_refreshes
    assert r2.newton_iterations_mean == r.newton_iterations_mean
    small_amp = (np.full(10, 1e-5), np.zeros(10), 20.0, 0.0, 0.0, 200)
    r3 = NewmarkStepper(big, 0.02).integrate(*small_amp)
    assert r3.converged and r3.newton_iterations_max == 1 and r3.jacobian_refreshes == 1
    r4 = NewmarkStepper(big, 0.02, jacobian="predictor").integrate(*small_amp)
    np.testing.assert_allclose(r3.q, r4.q, rtol=0, atol=1e-14)


@given(seed=hst.integers(0, 10_000), amp=hst.floats(0.01, 0.8), h=hst.floats(0.005, 0.08))
@settings(max_examples=25, deadline=None)
def test_every_newton_variant_converges_to_the_same_trajectory(seed, amp, h):
    """Predictor (linearised, extrapolated, constant, adaptive), Jacobian policy (adaptive,
    predictor, full, reuse) and stopping test (predicted, contraction, plain) change the
    iterations, not the answer: on random nonlinear damped aeroelastic systems (N = 4,
    |q| up to 0.8, h up to 0.08), 100 steps of every combination agree with a round-off
    solution (tol 1e-15) to 1e-7 (tol 1e-11: per-step errors below tol (1 + ||q||),
    accumulated and amplified by the nonlinear flow)."""
    s = _random_system(4, seed=seed, nT=2, aero=0.3, k3=2.0)
    rng = np.random.default_rng(seed)
    q0, v0 = amp * rng.uniform(-1, 1, 4), amp * rng.uniform(-1, 1, 4)
    T, lam, c = 30.0, 0.5, 0.05
    ref = NewmarkStepper(s, h, tol=1e-15, jacobian="full", stop="plain",
                         max_iter=60).integrate(q0, v0, T, lam, c, 100)
    assume(ref.converged)
    for pred, jac, stop in itertools.product(("linearised", "extrapolated", "constant",
                                              "adaptive"),
                                             ("adaptive", "predictor", "full", "reuse"),
                                             ("predicted", "contraction", "plain")):
        r = NewmarkStepper(s, h, tol=1e-11, jacobian=jac, predictor=pred, stop=stop,
                           max_iter=60).integrate(q0, v0, T, lam, c, 100)
        assert r.converged, (pred, jac, stop)
        err = np.max(np.abs(r.q - ref.q)) / (1.0 + np.max(np.abs(ref.q)))
        assert err < 1e-7, (pred, jac, stop, err)


def test_predicted_stop_keeps_each_step_within_the_tolerance():
    """The one-iteration test (stop="predicted": accept after one Newton step when
    4 C ||du_1||^2 is below the bound, C the Newton constant measured at a recent step;
    the first-iteration test of Hairer & Wanner, sec. IV.8). A nonlinear damped aeroelastic
    system, mildly (|q| ~ 0.1) and strongly (|q| ~ 0.8) nonlinear, 400 steps in one call:
    every step, re-solved from the recorded state to round-off (tol 1e-15, plain test),
    differs from the accepted one by less than the bound tol (1 + ||q||) (observed: 1e-7
    and 0.01 of it), and the whole trajectory from the round-off one by less than 100 tol
    (observed 17 tol at |q| ~ 0.8: per-step errors accumulate). It takes 1 + 1/8 iterations
    a step (one measuring step in REMEASURE_EVERY = 8) against 2 for "contraction"."""
    s = _random_system(6, seed=5, nT=2, aero=0.3, k3=2.0)
    T, lam, c, h, tol = 30.0, 0.5, 0.05, 0.02, 1e-10
    tight = NewmarkStepper(s, h, tol=1e-15, jacobian="full", stop="plain", max_iter=50)
    for amp in (0.1, 0.8):
        q0, v0 = amp * np.linspace(1.0, -0.6, 6), amp * np.linspace(-0.4, 0.7, 6)
        ref = tight.integrate(q0, v0, T, lam, c, 400, record_every=1)
        for mode in ("full", "predictor"):
            r = NewmarkStepper(s, h, tol=tol, jacobian=mode).integrate(
                q0, v0, T, lam, c, 400, record_every=1)
            assert r.converged and r.newton_iterations_mean <= 1.13, (amp, mode)
            contr = NewmarkStepper(s, h, tol=tol, jacobian=mode, stop="contraction").integrate(
                q0, v0, T, lam, c, 400)
            assert contr.newton_iterations_mean == 2.0
            scale = 1.0 + np.max(np.abs(ref.q_recorded), axis=1)
            glob = np.max(np.abs(r.q_recorded - ref.q_recorded), axis=1) / scale
            assert glob.max() <= 100 * tol, (amp, mode, glob.max())
            # local errors: Newmark acceleration from v_{n+1} - v_n = h (a_n + a_{n+1}) / 2
            a = s.consistent_acceleration(q0, v0, T, lam, c)
            worst = 0.0
            for n in range(400):
                qn, vn = r.q_recorded[n], r.v_recorded[n]
                rt = tight.integrate(qn, vn, T, lam, c, 1, a0=a)
                bound = tol * (1.0 + np.max(np.abs(rt.q)))
                worst = max(worst, np.max(np.abs(rt.q - r.q_recorded[n + 1])) / bound)
                a = 2.0 * (r.v_recorded[n + 1] - vn) / h - a
            assert worst < 1.0, (amp, mode, worst)


# --------------------------------------------------------------------------- batch
def _batch_case():
    s = _random_system(5, seed=23, nT=3, aero=0.5, k3=1.0, mu_over_M=0.02)
    B = 7
    rng = np.random.default_rng(4)
    q0 = rng.standard_normal((B, 5)) * 0.5
    v0 = rng.standard_normal((B, 5)) * 0.3
    T = np.array([20.0, 30.0, 40.0, 47.3, 10.0, 75.0, 59.9])  # nodes, inside, clamped
    lam = np.array([0.0, 0.5, 1.0, 2.0, 0.3, 0.0, 1.5])
    c = np.array([0.0, 0.1, 0.0, 0.3, 0.05, 0.2, 0.0])
    a0 = s.consistent_acceleration(q0, v0, T, lam, c)
    return s, q0, v0, a0, T, lam, c


@pytest.mark.parametrize("mode", ["adaptive", "reuse", "predictor", "full"])
def test_batch_equals_single_bit_for_bit(mode, restore_threads):
    """Each panel of a batch (its own T, lam, c, state) runs the same serial kernel as the
    single-panel path, so batched and single results must be bit-identical (np.array_equal,
    no tolerance), with identical diagnostics; also for 1 and 2 threads and on a repeat."""
    s, q0, v0, a0, T, lam, c = _batch_case()
    st = NewmarkStepper(s, 0.02, jacobian=mode)
    n = 150
    singles = [st.integrate(q0[b], v0[b], T[b], lam[b], c[b], n, a0=a0[b])
               for b in range(len(T))]
    runs = []
    for threads in (2, 1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        Q, V, A = q0.copy(), v0.copy(), a0.copy()
        res = st.advance(Q, V, A, T, lam, c, n)
        runs.append((Q, V, A, res))
    for Q, V, A, res in runs:
        assert res.all_ok
        for b, r in enumerate(singles):
            assert r.converged
            assert np.array_equal(Q[b], r.q) and np.array_equal(V[b], r.v)
            assert np.array_equal(A[b], r.a)
            assert res.newton_iterations_max[b] == r.newton_iterations_max
            assert res.jacobian_refreshes[b] == r.jacobian_refreshes
            assert bool(res.T_clamped[b]) == r.T_clamped
    assert list(runs[0][3].T_clamped) == [False, False, False, False, True, True, False]


def test_integrate_batch_function_and_default_damping():
    """integrate_batch with c=None uses g_a = sqrt(lam mu/M) per panel: bit-identical to
    passing c explicitly (same kernel, same inputs); a reused stepper gives the same."""
    s, q0, v0, a0, T, lam, _ = _batch_case()
    g_a = np.sqrt(lam * 0.02)
    Q1, V1, A1 = q0.copy(), v0.copy(), a0.copy()
    r1 = integrate_batch(s, Q1, V1, A1, T=T, lam=lam, dt=0.02, n_steps=40)
    Q2, V2, A2 = q0.copy(), v0.copy(), a0.copy()
    st = NewmarkStepper(s, 0.02)
    r2 = integrate_batch(s, Q2, V2, A2, T=T, lam=lam, c=g_a, dt=0.02, n_steps=40, stepper=st)
    assert r1.all_ok and r2.all_ok
    assert np.array_equal(Q1, Q2) and np.array_equal(V1, V2) and np.array_equal(A1, A2)
    assert r1.status == ("ok",) * len(T)
    assert np.all(r1.steps_done == 40)
    assert np.all(r1.newton_iterations_mean >= 1.0)


def test_single_run_is_deterministic_and_split_consistent():
    """Same inputs -> bit-identical outputs on a repeat. Splitting 200 steps into 2 x 100
    calls (the "reuse" Jacobian is refreshed at a call start) changes the result only
    within the Newton tolerance: < 1e-9 for tol 1e-12."""
    s = _random_system(4, seed=29, nT=2, aero=0.2)
    q0, v0 = np.array([0.5, 0.1, -0.3, 0.2]), np.zeros(4)
    st = NewmarkStepper(s, 0.03, tol=1e-12)
    r1 = st.integrate(q0, v0, 25.0, 0.3, 0.1, 200)
    r2 = integrate(s, q0, v0, T=25.0, lam=0.3, c=0.1, dt=0.03, n_steps=200, tol=1e-12)
    assert np.array_equal(r1.q, r2.q) and np.array_equal(r1.v, r2.v)
    h1 = st.integrate(q0, v0, 25.0, 0.3, 0.1, 100)
    h2 = st.integrate(h1.q, h1.v, 25.0, 0.3, 0.1, 100, a0=h1.a)
    np.testing.assert_allclose(h2.q, r1.q, rtol=0, atol=1e-9)


def test_recording_layout():
    """record_every = 7 over 50 steps: rows at steps 0, 7, ..., 49 (8 rows), row 0 the
    initial state, and the row at step 49 equals a 49-step run's final state bit for bit."""
    s = _random_system(3, seed=31)
    st = NewmarkStepper(s, 0.05)
    q0, v0 = np.array([0.2, -0.1, 0.3]), np.array([0.0, 0.1, 0.0])
    r = st.integrate(q0, v0, 20.0, 0.0, 0.0, 50, record_every=7, t0=1.5)
    assert r.q_recorded.shape == (8, 3) and r.v_recorded.shape == (8, 3)
    assert np.array_equal(r.q_recorded[0], q0) and np.array_equal(r.v_recorded[0], v0)
    np.testing.assert_allclose(r.t_recorded, 1.5 + 0.05 * 7 * np.arange(8), rtol=1e-15)
    r49 = st.integrate(q0, v0, 20.0, 0.0, 0.0, 49)
    assert np.array_equal(r.q_recorded[-1], r49.q) and np.array_equal(r.v_recorded[-1], r49.v)
    assert r.t == pytest.approx(1.5 + 50 * 0.05)
    none = st.integrate(q0, v0, 20.0, 0.0, 0.0, 5)
    assert none.q_recorded.shape == (0, 3) and none.t_recorded.shape == (0,)


# --------------------------------------------------------------------------- failures
def test_diverging_softening_system_reports_failure_not_a_number():
    """q'' + q - q^3 = 0 (negative cubic stiffness: V = q^2/2 - q^4/4 unbounded below)
    started beyond the barrier (q0 = 2) escapes to infinity in finite time (q'' ~ q^3).
    The integrator must report "nonfinite" or "newton_not_converged", stop early and keep
    the last accepted (finite) state; in a batch the other panel (inside the well, q0 = 0.5)
    is unaffected and bit-identical to its single run."""
    s = _sdof(1.0, k3=-1.0)
    st = NewmarkStepper(s, 0.01)
    r = st.integrate([2.0], [0.0], 0.0, 0.0, 0.0, 100_000)
    assert r.status in ("nonfinite", "newton_not_converged")
    assert not r.converged and r.steps_done < 100_000
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.v)) and np.all(np.isfinite(r.a))
    assert r.t == pytest.approx(r.steps_done * 0.01)
    Q = np.array([[0.5], [2.0]])
    V = np.zeros((2, 1))
    A = s.consistent_acceleration(Q, V, 0.0, 0.0, 0.0)
    res = st.advance(Q, V, A, 0.0, 0.0, 0.0, 1000)
    good = st.integrate([0.5], [0.0], 0.0, 0.0, 0.0, 1000)
    assert res.status[0] == "ok" and res.status[1] in ("nonfinite", "newton_not_converged")
    assert res.steps_done[1] == r.steps_done and res.steps_done[0] == 1000
    assert np.array_equal(Q[0], good.q) and np.array_equal(Q[1], r.q)
    assert not res.all_ok


def test_newton_iteration_limit_is_reported():
    """With max_iter = 1 no step can pass the test (the predictor correction is far above
    tol): status "newton_not_converged" at the first step, steps_done = 0, and the state is
    the initial one (the last accepted)."""
    s = _random_system(3, seed=37, k3=1.0)
    q0, v0 = np.array([0.5, -0.2, 0.1]), np.array([0.3, 0.0, 0.0])
    r = NewmarkStepper(s, 0.05, max_iter=1).integrate(q0, v0, 20.0, 0.0, 0.0, 10)
    assert r.status == "newton_not_converged" and r.steps_done == 0
    assert np.array_equal(r.q, q0) and np.array_equal(r.v, v0)
    assert np.isnan(r.newton_iterations_mean)


# --------------------------------------------------------------------------- bad input
def _err(match):
    return pytest.raises(ValueError, match=match)


def test_system_rejects_bad_input():
    """CubicSystem refuses wrong shapes, NaN, non-SPD M, asymmetric tensors and a
    non-increasing T grid, with a ValueError naming the argument."""
    n = 2
    M, K1 = np.eye(n), np.eye(n)[None]
    K3 = np.zeros((1, n, n, n, n))
    with _err("M"):
        CubicSystem(np.diag([1.0, -1.0]), None, None, [0.0], K1, None, None, None)
    with _err("K1_grid"):
        CubicSystem(M, None, None, [0.0], np.eye(3)[None], None, None, None)
    with _err("T_grid"):
        CubicSystem(M, None, None, [20.0, 10.0], np.stack([K1[0]] * 2), None, None, None)
    bad = K3.copy()
    bad[0, 0, 1, 1, 1] = 1.0
    with _err("K3_grid"):
        CubicSystem(M, None, None, [0.0], K1, None, bad, None)
    K2 = np.zeros((1, n, n, n))
    K2[0, 0, 0, 1] = 1.0
    with _err("K2_grid"):
        CubicSystem(M, None, None, [0.0], K1, K2, None, None)
    with _err("Aq"):
        CubicSystem(M, np.full((n, n), np.nan), None, [0.0], K1, None, None, None)
    with _err("pq"):
        CubicSystem(M, None, np.zeros(3), [0.0], K1, None, None, None)


def test_stepper_and_calls_reject_bad_input():
    """NewmarkStepper and its calls refuse bad dt, options, shapes and NaN with a ValueError
    naming the argument."""
    s = _random_system(3, seed=41)
    with _err("dt"):
        NewmarkStepper(s, -0.1)
    with _err("jacobian"):
        NewmarkStepper(s, 0.1, jacobian="exact")
    with _err("max_iter"):
        NewmarkStepper(s, 0.1, max_iter=0)
    with _err("system"):
        NewmarkStepper("rom", 0.1)
    st = NewmarkStepper(s, 0.1)
    z = np.zeros(3)
    with _err("q0"):
        st.integrate(np.zeros(4), z, 20.0, 0.0, 0.0, 5)
    with _err("v0"):
        st.integrate(z, [0.0, np.nan, 0.0], 20.0, 0.0, 0.0, 5)
    with _err("lam"):
        st.integrate(z, z, 20.0, np.nan, 0.0, 5)
    with _err("T"):
        st.integrate(z, z, np.inf, 0.0, 0.0, 5)
    with _err("c"):
        st.integrate(z, z, 20.0, 0.0, -1.0, 5)
    with _err("c"):  # no mu_over_M on this system
        st.integrate(z, z, 20.0, 1.0, None, 5)
    with _err("n_steps"):
        st.integrate(z, z, 20.0, 0.0, 0.0, -1)
    with _err("record_every"):
        st.integrate(z, z, 20.0, 0.0, 0.0, 5, record_every=1.5)
    Q = np.zeros((4, 3))
    with _err("q"):
        st.advance(np.zeros((4, 3))[:, ::-1], Q.copy(), Q.copy(), 20.0, 0.0, 0.0, 1)
    with _err("v"):
        st.advance(Q.copy(), np.zeros((5, 3)), Q.copy(), 20.0, 0.0, 0.0, 1)
    with _err("a"):
        A = Q.copy()
        A[1, 1] = np.nan
        st.advance(Q.copy(), Q.copy(), A, 20.0, 0.0, 0.0, 1)
    with _err("T"):
        st.advance(Q.copy(), Q.copy(), Q.copy(), np.zeros(3), 0.0, 0.0, 1)
    with _err("info"):
        st.advance(Q.copy(), Q.copy(), Q.copy(), 20.0, 0.0, 0.0, 1, info=np.zeros((4, 2)))
    with _err("stepper"):
        integrate_batch(s, Q.copy(), Q.copy(), Q.copy(), T=20.0, dt=0.2, n_steps=1,
                        c=0.0, stepper=st)


def test_linear_step_constants_bound_the_nonlinear_force_between_grid_nodes():
    """The linear-step test's constants (c2, c3 per grid node, interpolated linearly in T;
    newmark.linear_step_constants): for every T, ||r_nl(q)||_inf <= c2(T) ||q||^2 +
    c3(T) ||q||^3 with r_nl = K2(q,q) + K3(q,q,q) from the dense interpolated tensors
    (einsum), because |w0 K0 + w1 K1| <= w0 |K0| + w1 |K1| entrywise. Checked for 30 random
    q (scales 1e-4..10, five of them single-mode) at temperatures on, between and outside
    the nodes (clamped), to round-off (1e-12). The bound is not vacuous: the largest
    ratio reached is above 1/25 (1/N^2)."""
    s = _random_system(5, seed=11, nT=3, k2=0.3, k3=1.5)
    Kbg = s.linear_bound_grid
    assert Kbg.shape == (3, 2) and np.all(Kbg > 0.0)
    rng = np.random.default_rng(3)
    tightest = 0.0
    for T in (20.0, 27.5, 40.0, 51.0, 60.0, 75.0, 5.0):
        w = np.clip((T - 20.0) / 20.0, 0.0, 2.0)
        i0 = min(int(w), 1)
        th = w - i0
        c2 = (1 - th) * Kbg[i0, 0] + th * Kbg[i0 + 1, 0]
        c3 = (1 - th) * Kbg[i0, 1] + th * Kbg[i0 + 1, 1]
        co = s.coefficients(T, 0.0)
        for k in range(30):
            q = rng.standard_normal(5) * 10.0 ** rng.uniform(-4, 1)
            if k < 5:
                q = np.zeros(5)
                q[k] = 10.0 ** rng.uniform(-3, 1)
            rnl = (np.einsum("ijk,j,k->i", co.K2, q, q)
                   + np.einsum("ijkl,j,k,l->i", co.K3, q, q, q))
            qn = np.max(np.abs(q))
            bound = c2 * qn**2 + c3 * qn**3
            assert np.max(np.abs(rnl)) <= bound * (1 + 1e-12), (T, k)
            tightest = max(tightest, np.max(np.abs(rnl)) / bound)
    assert tightest > 1.0 / 25.0, tightest


def _advance_in_child(conn):
    """Forked child of test_advance_after_fork: a 2-thread advance, sent back."""
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    s, q0, v0, a0, T, lam, c = _batch_case()
    Q, V, A = q0.copy(), v0.copy(), a0.copy()
    NewmarkStepper(s, 0.02).advance(Q, V, A, T, lam, c, 40)
    conn.send(Q)
    conn.close()


def test_advance_after_fork(restore_threads):
    """advance's thread pool in a forked child (multiprocessing's default start on Linux,
    e.g. a process pool of sweeps): the child does not inherit the parent's pool threads, so
    it must start its own, not wait on dead ones; its answer equals the parent's bit for
    bit. (The pool is in use in the parent before the fork.)"""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods() or numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs fork and 2 numba threads")
    numba.set_num_threads(2)
    s, q0, v0, a0, T, lam, c = _batch_case()
    Q, V, A = q0.copy(), v0.copy(), a0.copy()
    NewmarkStepper(s, 0.02).advance(Q, V, A, T, lam, c, 40)
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    p = ctx.Process(target=_advance_in_child, args=(child,))
    p.start()
    try:
        assert parent.poll(120), "the forked child did not finish its advance"
        got = parent.recv()
        p.join(30)
    finally:
        if p.is_alive():
            p.kill()
    assert p.exitcode == 0 and np.array_equal(got, Q)
