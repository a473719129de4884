"""The exact cubic reduced-order model (solver.rom.reduce, solver.rom.static).

References used below
---------------------
* FE: the project's FE model (solver.model.internal_force, solver.static), an independent
  assembly path (element loops over the tangent, not the ROM's point-wise products).
  The ROM is exact algebra on the same discretisation, so "to round-off" means a relative
  difference of 1e-10 (measured: <= 1e-14).
* Ritz: the ROM is the Rayleigh-Ritz (Galerkin) restriction of the FE potential to
  span(Phi): its static states minimise the same energy over a subspace, so the minimum
  energy cannot go below the FE one and cannot increase when the basis grows (nested
  modal bases); with the full basis (N = n_b) the ROM *is* the FE model.
Small meshes (4 x 4, n_b = 36) keep the file fast.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from solver.buckling import natural_modes
from solver.errors import SmahcInputError
from solver.model import build_model, internal_force, residual, strain_energy
from solver.rom.coefficients import coefficients_at, reduction_operators
from solver.rom.reduce import default_dT_grid, interpolation_error, reduce_model
from solver.rom.static import rom_static_path, rom_static_state, rom_static_state_at
from solver.static import condensed_tangent, static_path

PRESETS = ("paper-plate", "paper-shell-1", "paper-smahc-shell-1")
GRID = (0.0, 25.0, 50.0, 85.0, 120.0)
N_MODES = 6


@pytest.fixture(scope="module")
def models():
    return {p: build_model(p, nx=4, ny=4) for p in PRESETS + ("paper-smahc-plate",)}


@pytest.fixture(scope="module")
def roms(models):
    return {p: reduce_model(models[p], n_modes=N_MODES, dT_grid=GRID, cache=False)
            for p in PRESETS}


def fe_condensed(model, Wb, dT):
    """FE state ``[W_b, W_m]`` with ``f_m(W_b, W_m) = 0`` solved exactly (one linear solve)."""
    W = np.concatenate([Wb, np.zeros(model.n_m)])
    f, K = internal_force(model, W, dT)
    nb = model.n_b
    W[nb:] = -np.linalg.solve(K[nb:, nb:].toarray(), f[nb:])  # f_m is linear in W_m
    f, K = internal_force(model, W, dT)
    return W, f, K


def random_q(rng, n, norm):
    q = rng.standard_normal(n)
    return q * (norm / np.linalg.norm(q))


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b))


# ----------------------------------------------------------------------------- force
@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("dT", [0.0, 50.0, 120.0])
def test_force_equals_projected_fe_force(models, roms, preset, dT):
    """r(q) == Phi' f_b(Phi q, W_m) / (m_ref omega0^2), W_m solving f_m = 0 (FE).

    Source: FE internal force (independent assembly). Tolerance: relative 1e-10 (round-off;
    the membrane equation is checked to 1e-9 of the bending force). dT on the grid, so no
    interpolation enters. Flat, curved and SMAHC panels, heated; |q| = 0.1, 1, 2.
    """
    m, rom = models[preset], roms[preset]
    rng = np.random.default_rng(7)
    for norm in (0.1, 1.0, 2.0):
        q = random_q(rng, rom.N, norm)
        W, f, _ = fe_condensed(m, rom.basis @ q, dT)
        assert np.max(np.abs(f[m.n_b:])) <= 1e-9 * np.max(np.abs(f[: m.n_b]))
        r_fe = rom.basis.T @ f[: m.n_b] / rom.force_scale
        assert rel(rom.force(q, dT), r_fe) < 1e-10


@pytest.mark.parametrize("preset", ["paper-shell-1", "paper-smahc-shell-1"])
def test_condensed_membrane_equals_fe_solution(models, roms, preset):
    """W_m(q) = u0 + U1 q + U2(q, q) equals the FE membrane solution of f_m = 0.

    Source: FE linear solve of f_m(Phi q, W_m) = 0. Tolerance: relative 1e-10 (round-off).
    """
    m, rom = models[preset], roms[preset]
    ops = reduction_operators(m, rom.basis)
    co = coefficients_at(ops, m, 50.0)
    q = random_q(np.random.default_rng(3), rom.N, 1.5)
    W, _, _ = fe_condensed(m, rom.basis @ q, 50.0)
    qq = (q[ops.pair_i] * q[ops.pair_j]) * np.where(ops.pair_i == ops.pair_j, 1.0, 2.0)
    Wm = co.u0 + co.U1 @ q + co.U2 @ qq
    assert rel(Wm, W[m.n_b:]) < 1e-10


def test_aerodynamic_terms_equal_projected_fe_residual(models, roms):
    """force(q, dT, lam) == Phi' Psi_b / (m_ref omega0^2) with Psi = f + lam (A_a W_b + P_sal).

    Source: FE residual (solver.model.residual). Tolerance: relative 1e-10 (round-off).
    """
    m, rom = models["paper-shell-1"], roms["paper-shell-1"]
    q = random_q(np.random.default_rng(11), rom.N, 1.0)
    W, _, _ = fe_condensed(m, rom.basis @ q, 25.0)
    Psi, _ = residual(m, W, 25.0, lam=300.0, tangent=False)
    assert rel(rom.force(q, 25.0, lam=300.0), rom.basis.T @ Psi[: m.n_b] / rom.force_scale) < 1e-10


@pytest.mark.parametrize("preset", PRESETS)
def test_force_between_grid_points_is_linear_interpolation(models, roms, preset):
    """Between grid points r(q; dT) is exactly the linear interpolation of the FE forces.

    Source: FE projected forces at the neighbouring grid temperatures 25 and 50 C, combined
    with weights 1 - t, t at dT = 37.5 C (t = 0.5) and 31.25 C (t = 0.25). Tolerance:
    relative 1e-10 (round-off): the coefficients interpolate linearly, so does r(q).
    """
    m, rom = models[preset], roms[preset]
    q = random_q(np.random.default_rng(5), rom.N, 1.0)
    r_lo = rom.basis.T @ fe_condensed(m, rom.basis @ q, 25.0)[1][: m.n_b]
    r_hi = rom.basis.T @ fe_condensed(m, rom.basis @ q, 50.0)[1][: m.n_b]
    for dT, t in ((37.5, 0.5), (31.25, 0.25)):
        expected = ((1 - t) * r_lo + t * r_hi) / rom.force_scale
        assert rel(rom.force(q, dT), expected) < 1e-10


@pytest.mark.parametrize("preset, bound", [("paper-plate", 1e-4), ("paper-smahc-shell-1", 1e-3)])
def test_interpolation_error_default_grid(models, preset, bound):
    """Interpolation error of r(q) on the default dT grid, against the FE force.

    Source: FE projected force at temperatures between grid points (1.25 C is the SMAHC
    worst case, just above A_s = T_ref; 36.25 and 118.75 C), |q| = 1.
    Tolerance (stated bound): 1e-4 composite, 1e-3 SMAHC on this 4 x 4, N = 6 ROM
    (measured 3.6e-5 and 5.3e-4 over all mid-points; the 8 x 8, N = 12 values are in the
    solver.rom.reduce docstring). Also checks interpolation_error() reports <= bound.
    """
    m = models[preset]
    rom = reduce_model(m, n_modes=N_MODES, cache=False)
    rng = np.random.default_rng(2)
    for dT in (1.25, 36.25, 118.75):
        assert not np.any(rom.dT_grid == dT)
        q = random_q(rng, rom.N, 1.0)
        r_fe = rom.basis.T @ fe_condensed(m, rom.basis @ q, dT)[1][: m.n_b] / rom.force_scale
        assert rel(rom.force(q, dT), r_fe) < bound
    ie = interpolation_error(rom, m, n_q=2)
    assert ie["max_rel_error"] < bound
    assert ie["max_rel_error"] > 1e-12  # it is an interpolation, not exact: the check can fail


# ----------------------------------------------------------------------------- tangent
@pytest.mark.parametrize("preset", PRESETS)
def test_tangent_equals_condensed_fe_tangent(models, roms, preset):
    """dr/dq == Phi' Kbar_tan(W(q)) Phi / (m_ref omega0^2), and == a finite difference of r.

    Source: FE tangent condensed by solver.static.condensed_tangent. Tolerance: 1e-10 of
    max|J| (round-off). Finite difference: central, step 1e-5, tolerance 1e-7 of max|J|
    (truncation ~ step^2 |r'''|).
    """
    m, rom = models[preset], roms[preset]
    rng = np.random.default_rng(13)
    dT = 50.0
    q = random_q(rng, rom.N, 1.0)
    _, _, K = fe_condensed(m, rom.basis @ q, dT)
    J_fe = rom.basis.T @ condensed_tangent(m, K) @ rom.basis / rom.force_scale
    J = rom.tangent(q, dT)
    scale = np.max(np.abs(J_fe))
    assert np.max(np.abs(J - J_fe)) < 1e-10 * scale
    eps = 1e-5
    J_fd = np.column_stack([(rom.force(q + eps * e, dT) - rom.force(q - eps * e, dT)) / (2 * eps)
                            for e in np.eye(rom.N)])
    assert np.max(np.abs(J - J_fd)) < 1e-7 * scale


def test_tangent_batch_matches_single(roms):
    """tangent/force on a batch (B, N) equal the per-state calls (invariant).

    Tolerance: 1e-12 of the largest entry (different summation orders, round-off).
    """
    rom = roms["paper-shell-1"]
    qs = np.random.default_rng(0).standard_normal((3, rom.N))
    Jb, rb = rom.tangent(qs, 50.0, 100.0), rom.force(qs, 50.0, 100.0)
    for k in range(3):
        J1, r1 = rom.tangent(qs[k], 50.0, 100.0), rom.force(qs[k], 50.0, 100.0)
        assert np.max(np.abs(Jb[k] - J1)) <= 1e-12 * np.max(np.abs(J1))
        assert np.max(np.abs(rb[k] - r1)) <= 1e-12 * np.max(np.abs(r1))


# ----------------------------------------------------------------------------- symmetry
@pytest.mark.parametrize("preset", PRESETS)
def test_coefficients_fully_symmetric(roms, preset):
    """K1 symmetric, K2 and K3 fully symmetric, bitwise (the Newmark packing relies on it).

    Source: V(q) is a quartic potential (formulation sec. 7), so its Hessian tensors are
    symmetric; the implementation evaluates every entry at its sorted index tuple, so the
    check is exact equality over all index permutations (tolerance 0). Also Mq symmetric.
    """
    rom = roms[preset]
    assert np.array_equal(rom.Mq, rom.Mq.T)
    assert np.array_equal(rom.K1, rom.K1.transpose(0, 2, 1))
    for perm in itertools.permutations((1, 2, 3)):
        assert np.array_equal(rom.K2, rom.K2.transpose((0,) + perm))
    for perm in itertools.permutations((1, 2, 3, 4)):
        assert np.array_equal(rom.K3, rom.K3.transpose((0,) + perm))
    assert np.all(np.einsum("tiijj->t", rom.K3) > 0)  # membrane stretching stiffens


def test_flat_symmetric_plate_has_no_even_terms(roms):
    """Flat symmetric laminate (w_o = 0, B = 0): r(-q) = -r(q), so K2 = 0 and r0 = 0.

    Source: formulation sec. 1 (with w_o = 0 and B = 0 the membrane strain is even in w and
    the curvature odd, so V is even in q). Tolerance: 1e-12 of max|K3| (round-off). The
    curved shell is the control: its K2 and r0 are O(max|K3|) / O(max|K1|) (can fail).
    """
    flat, shell = roms["paper-plate"], roms["paper-shell-1"]
    assert np.max(np.abs(flat.K2)) <= 1e-12 * np.max(np.abs(flat.K3))
    assert np.max(np.abs(flat.r0)) <= 1e-12 * np.max(np.abs(flat.K1))
    assert np.max(np.abs(shell.K2)) > 1e-2 * np.max(np.abs(shell.K3))
    assert np.max(np.abs(shell.r0[1:])) > 1e-3 * np.max(np.abs(shell.K1))


def test_force_is_gradient_of_potential(roms):
    """r(q) == grad V(q) (central finite difference of ``potential``).

    Source: formulation sec. 7 (r is the gradient of the condensed potential). Tolerance:
    1e-7 of |r| (step 1e-5; truncation error ~ step^2 |V''''|).
    """
    for preset in PRESETS:
        rom = roms[preset]
        q = random_q(np.random.default_rng(21), rom.N, 1.2)
        eps = 1e-5
        g = np.array([(rom.potential(q + eps * e, 85.0) - rom.potential(q - eps * e, 85.0))
                      / (2 * eps) for e in np.eye(rom.N)])
        r = rom.force(q, 85.0)
        assert np.max(np.abs(g - r)) < 1e-7 * np.max(np.abs(r))


def test_potential_equals_fe_energy_difference(models, roms):
    """V(q) - V(0) (times m_ref omega0^2) == U(W(q)) - U(W(0)) of the FE model.

    Source: FE strain energy (solver.model.strain_energy) at the condensed states.
    Tolerance: relative 1e-9 (round-off in a difference of energies).
    """
    m, rom = models["paper-smahc-shell-1"], roms["paper-smahc-shell-1"]
    q = random_q(np.random.default_rng(4), rom.N, 1.0)
    W, _, _ = fe_condensed(m, rom.basis @ q, 120.0)
    W0, _, _ = fe_condensed(m, np.zeros(m.n_b), 120.0)
    dU = strain_energy(m, W, 120.0) - strain_energy(m, W0, 120.0)
    assert abs(rom.potential(q, 120.0) * rom.force_scale - dU) < 1e-9 * abs(dU)


# ----------------------------------------------------------------------------- frequencies
def _rom_freqs(rom, dT):
    import scipy.linalg as sla

    K1 = rom.coefficients(dT).K1
    return np.sqrt(sla.eigh(K1, rom.Mq, eigvals_only=True))


@pytest.mark.parametrize("preset", PRESETS)
def test_linear_frequencies_equal_fe_modes(models, roms, preset):
    """sqrt(eig(K1(0), Mq)) == FE natural_modes(model, 0).omega_nondim (the basis modes).

    Source: FE modal analysis (solver.buckling.natural_modes). Tolerance: relative 1e-10:
    the basis holds exactly these eigenvectors, so Rayleigh-Ritz reproduces their
    eigenvalues.
    """
    m, rom = models[preset], roms[preset]
    fe = natural_modes(m, 0.0, n=rom.N).omega_nondim
    assert np.allclose(_rom_freqs(rom, 0.0), fe, rtol=1e-10, atol=0)
    assert rom.basis_info["omega_nondim"] == pytest.approx(list(fe), rel=1e-12)


def test_linear_frequencies_heated_basis_and_static_shapes(models):
    """Basis at dT = 50 C with a static shape appended: lowest N_modes Ritz values exact.

    Source: FE natural_modes at 50 C of the SMAHC plate (prestressed by N_T, N_r). With an
    extra vector the subspace still contains the N_modes exact eigenvectors, so by the
    min-max principle the lowest N_modes Ritz values are the exact ones (relative 1e-10);
    the extra one is higher. The static shape is M_b-orthogonal to the modes (1e-12).
    """
    m = models["paper-smahc-plate"]
    rom = reduce_model(m, n_modes=4, dT_grid=[0.0, 50.0], basis_dT=50.0,
                       static_shapes=[(140.0, 0.0)], cache=False)
    assert rom.N == 5 and rom.basis_info["kind"] == "modes+static"
    fe = natural_modes(m, 50.0, n=5).omega_nondim
    w = _rom_freqs(rom, 50.0)
    assert np.allclose(w[:4], fe[:4], rtol=1e-10, atol=0)
    assert w[4] >= fe[4] * (1 - 1e-12)
    Mq = rom.Mq
    assert np.max(np.abs(Mq[4, :4])) < 1e-12 * Mq[4, 4]


def test_static_shape_in_span_is_dropped(models):
    """A static shape already in span(Phi) (a basis mode) is dropped, not kept (invariant)."""
    m = models["paper-plate"]
    base = reduce_model(m, n_modes=3, dT_grid=[0.0], cache=False)
    rom = reduce_model(m, n_modes=3, dT_grid=[0.0], static_shapes=[2.0 * base.basis[:, 1]],
                       cache=False)
    assert rom.N == 3 and len(rom.basis_info["dropped"]) == 1
    assert rom.same_as(base) is False  # key differs (basis options), arrays equal
    assert np.array_equal(rom.K3, base.K3)


# ----------------------------------------------------------------------------- determinism
def test_determinism_bit_identical(models):
    """The same inputs give bit-identical coefficients and basis (invariant, tolerance 0)."""
    m = models["paper-smahc-shell-1"]
    a = reduce_model(m, n_modes=4, dT_grid=GRID, cache=False)
    b = reduce_model(build_model("paper-smahc-shell-1", nx=4, ny=4), n_modes=4, dT_grid=GRID,
                     cache=False)
    assert a.same_as(b)
    assert a.key == b.key


def test_arrays_read_only(roms):
    """ReducedModel arrays cannot be written (frozen data passed between modules)."""
    rom = roms["paper-plate"]
    with pytest.raises(ValueError):
        rom.K1[0, 0, 0] = 1.0
    with pytest.raises(AttributeError):
        rom.omega0 = 1.0


# ----------------------------------------------------------------------------- static / convergence
def _fe_state(model, dT):
    path = static_path(model, np.linspace(0.0, dT, int(round(dT / 5)) + 1), "dT")
    st = path.states[-1]
    assert st.converged
    return st


@pytest.mark.slow
@pytest.mark.parametrize("preset, dT", [("paper-plate", 40.0), ("paper-shell-1", 60.0)])
def test_full_basis_rom_static_state_equals_fe(models, preset, dT):
    """With the full basis (N = n_b = 36) the ROM static state is the FE static state.

    Source: FE static path (solver.static.static_path, postbuckled seed for the plate).
    Tolerance: 1e-7 relative on w_max/h (both Newton solves converge to 1e-8..1e-10).
    """
    m = models[preset]
    grid = np.linspace(0.0, dT, 3)  # path steps between grid points interpolate; dT is on it
    rom = reduce_model(m, n_modes=m.n_b, dT_grid=grid, cache=False)
    st, _ = rom_static_state_at(rom, dT)
    fe = _fe_state(m, dT)
    assert st.converged
    assert st.wmax_over_h == pytest.approx(fe.wmax_over_h, rel=1e-7)
    assert st.w_center_over_h == pytest.approx(fe.w_center_over_h, rel=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize("preset, dT", [("paper-plate", 40.0), ("paper-shell-1", 60.0)])
def test_convergence_in_N_energy_monotone(models, preset, dT):
    """ROM static energy decreases with N toward the FE energy (Ritz); w_max/h converges.

    Source: Ritz property of the Galerkin ROM (nested modal bases N = 4 < 8 < 12 < 24 <
    36 = n_b) and the FE static state. Checks: E_FE <= E_36 <= E_24 <= ... <= E_4
    (tolerance 1e-9 relative), E_36 == E_FE (1e-8 relative), and the w_max/h error at
    N = 24 within 0.5 % on this 4 x 4 mesh (measured 0.04 % plate, 0.06 % shell; at N = 12
    it is 1.1 % and 2.4 %: the coarse mesh's modes are poorer; 8 x 8 numbers are printed by
    scripts/rom_convergence.py).
    """
    m = models[preset]
    grid = np.linspace(0.0, dT, 3)  # path steps between grid points interpolate; dT is on it
    fe = _fe_state(m, dT)
    W0, _, _ = fe_condensed(m, np.zeros(m.n_b), dT)
    E_fe = strain_energy(m, fe.W, dT) - strain_energy(m, W0, dT)
    energies, wmax = {}, {}
    for N in (4, 8, 12, 24, m.n_b):
        rom = reduce_model(m, n_modes=N, dT_grid=grid, cache=False)
        st, _ = rom_static_state_at(rom, dT)
        assert st.converged
        energies[N] = rom.potential(st.q, dT) * rom.force_scale
        wmax[N] = st.wmax_over_h
    Ns = sorted(energies)
    tol = 1e-9 * abs(E_fe)
    for n1, n2 in itertools.pairwise(Ns):
        assert energies[n2] <= energies[n1] + tol
    assert energies[m.n_b] == pytest.approx(E_fe, rel=1e-8)
    assert energies[4] > E_fe + tol  # a truncated basis is measurably stiffer: can fail
    assert abs(wmax[24] / fe.wmax_over_h - 1) < 0.005


def test_static_shape_reproduces_fe_state(models):
    """A basis holding the FE static W_b at (40 C, 0) reproduces that FE state.

    Source: FE static path; the FE state is stationary for the Galerkin ROM when it lies in
    span(Phi). Tolerance: 1e-7 relative on w_max/h.
    """
    m = models["paper-plate"]
    rom = reduce_model(m, n_modes=2, dT_grid=np.arange(0.0, 41.0, 5.0),
                       static_shapes=[(40.0, 0.0)], cache=False)
    st, log = rom_static_state_at(rom, 40.0)
    fe = _fe_state(m, 40.0)
    assert st.converged and any("seeded" in s for s in log)
    assert st.wmax_over_h == pytest.approx(fe.wmax_over_h, rel=1e-7)


def test_rom_static_flat_plate_bifurcates(roms):
    """Flat plate: trivial state below buckling, seeded postbuckled branch above (invariant).

    Source: FE buckling of this 4 x 4 ROM's panel lies between 0 and 50 C (paper: 22.5 C at
    8 x 8). Checks: w = 0 at 0 C; w_max/h > 0.1 and positive (seed sign) at 50 C; the
    postbuckled state is stable (lowest tangent eigenvalue > 0) while the trivial one
    at 50 C is not.
    """
    from solver.rom.static import lowest_mode

    rom = roms["paper-plate"]
    path = rom_static_path(rom, np.arange(0.0, 51.0, 5.0), "dT")
    assert path.converged.all()
    assert abs(path.wmax_over_h[0]) < 1e-12
    assert path.wmax_over_h[-1] > 0.1
    assert lowest_mode(rom, path.states[-1].q, 50.0)[0] > 0
    assert lowest_mode(rom, np.zeros(rom.N), 50.0)[0] < 0
    trivial = rom_static_state(rom, 50.0)
    assert trivial.converged and np.max(np.abs(trivial.q)) < 1e-12


def test_rom_static_reports_non_convergence(roms):
    """A Newton failure is reported (NaN q, status), never returned as a number."""
    rom = roms["paper-shell-1"]
    st = rom_static_state(rom, 50.0, q0=np.full(rom.N, 50.0), max_iter=2)
    assert not st.converged and st.status == "max_iterations"
    assert np.all(np.isnan(st.q)) and np.isnan(st.wmax_over_h)


# ----------------------------------------------------------------------------- deflections / inputs
def test_deflection_and_sensor_matrix(models, roms):
    """w/h at the nodes equals the FE nodal deflection of Phi q; sensor rows pick nodes.

    Source: FE nodal_deflection and deflection_at. Tolerance: 1e-12 relative (round-off).
    """
    m, rom = models["paper-shell-1"], roms["paper-shell-1"]
    q = random_q(np.random.default_rng(9), rom.N, 1.0)
    W = np.concatenate([rom.basis @ q, np.zeros(m.n_m)])
    w_fe = m.nodal_deflection(W) / m.h
    assert np.allclose(rom.deflection_over_h(q), w_fe, rtol=0, atol=1e-12 * np.abs(w_fe).max())
    pts = np.array([[0.75 * m.a, 0.5 * m.b], [0.5 * m.a, 0.25 * m.b]])
    S = rom.sensor_matrix(pts)
    expect = m.deflection_at(W, pts[:, 0], pts[:, 1]) / m.h
    assert np.allclose(S @ q, expect, rtol=0, atol=1e-12 * np.abs(w_fe).max())
    assert rom.w_center_over_h(q) == pytest.approx(
        float(m.deflection_at(W, m.a / 2, m.b / 2)[0] / m.h), rel=1e-12)
    assert np.max(np.abs(rom.w_nodes), axis=(0, 1)) == pytest.approx(np.ones(rom.N), rel=1e-14)
    with pytest.raises(SmahcInputError, match="not an FE node"):
        rom.sensor_matrix([[0.1 * m.a, 0.5 * m.b]])
    with pytest.raises(SmahcInputError, match="points"):
        rom.sensor_matrix(np.zeros((2, 3)))


def test_bad_inputs_raise_clear_errors(models, roms):
    """Each bad input raises one SmahcInputError naming the field."""
    rom, m = roms["paper-plate"], models["paper-plate"]
    with pytest.raises(SmahcInputError, match="'dT'.*outside"):
        rom.force(np.zeros(rom.N), 130.0)
    with pytest.raises(SmahcInputError, match="'q'"):
        rom.force(np.zeros(rom.N + 1), 0.0)
    with pytest.raises(SmahcInputError, match="'n_modes'"):
        reduce_model(m, n_modes=m.n_b + 1, dT_grid=[0.0], cache=False)
    with pytest.raises(SmahcInputError, match="'dT_grid'.*increasing"):
        reduce_model(m, n_modes=2, dT_grid=[0.0, 10.0, 5.0], cache=False)
    with pytest.raises(SmahcInputError, match="static_shapes"):
        reduce_model(m, n_modes=2, dT_grid=[0.0], static_shapes=[np.ones(5)], cache=False)


def test_default_grid_has_knots_and_jump_pair():
    """Default grid: strictly increasing, holds 0, the Nitinol knots and the A_s jump pair.

    Source: solver.laminate (T >= A_s is austenite). With A_s = 50 C > T_ref the grid must
    hold d_hi with T_ref + d_hi >= A_s and d_lo = d_hi - 1e-3 (martensite side), so that
    r0 (SMAHC shell: N_T enters through the curvature) jumps inside that interval only.
    """
    from solver.config import load_config, with_overrides
    from solver.laminate import laminate_state

    cfg = with_overrides(load_config("paper-smahc-shell-1"), {"sma.A_s": 50.0})
    g = default_dT_grid(cfg)
    assert np.all(np.diff(g) > 0) and 0.0 in g
    for T in cfg.sma.recovery.T:
        if -20 < T - cfg.T_ref < 200 and abs(T - 50.0) > 0.01:
            assert np.min(np.abs(g - (T - cfg.T_ref))) < 1e-9
    k = int(np.flatnonzero(g >= 29.0)[0])
    d_lo, d_hi = g[k - 1], g[k]
    assert d_hi - d_lo == pytest.approx(1e-3, rel=1e-6)
    assert laminate_state(cfg, cfg.T_ref + d_hi).regime == "austenite"
    assert laminate_state(cfg, cfg.T_ref + d_lo).regime == "martensite"


def test_cubic_system_interop(roms):
    """rom.cubic_system() (the Newmark integrator's packed form) gives the same force,
    tangent and potential as the ROM, on and between grid points.

    Source: the ROM's dense-tensor evaluation (force, tangent, potential). Tolerance:
    1e-12 of the largest entry (packed vs dense summation order, round-off).
    """
    pytest.importorskip("numba")
    rom = roms["paper-smahc-shell-1"]
    cs = rom.cubic_system()
    q = random_q(np.random.default_rng(8), rom.N, 1.0)
    for dT in (50.0, 37.5):
        r, J = cs.residual_jacobian(q, dT, 200.0)
        r_ref, J_ref = rom.force(q, dT, 200.0), rom.tangent(q, dT, 200.0)
        assert np.max(np.abs(r - r_ref)) <= 1e-12 * np.max(np.abs(r_ref))
        assert np.max(np.abs(J - J_ref)) <= 1e-12 * np.max(np.abs(J_ref))
        assert cs.potential_energy(q, dT) == pytest.approx(rom.potential(q, dT), rel=1e-12)


# ----------------------------------------------------------------------------- canonical basis
def test_basis_normalisation_ignores_round_off_ties():
    """The basis vectors are scaled so that a canonical nodal deflection is +h. An
    antisymmetric mode has two extremes of equal magnitude and opposite sign; the plain
    argmax lets round-off (1e-15 here, BLAS threads in practice) pick either and flips the
    column's sign. The canonical index is the first entry within 1e-6 of the largest, so
    both perturbed copies normalise to the same sign (and argmax would not)."""
    from solver.rom.basis import _canonical_index

    w = np.array([0.2, 1.0, -0.5, -1.0, 0.3])
    up, down = w.copy(), w.copy()
    up[1] += 1e-15
    down[3] -= 1e-15
    assert np.argmax(np.abs(up)) != np.argmax(np.abs(down))
    assert _canonical_index(up) == _canonical_index(down) == 1
    assert np.sign(up[_canonical_index(up)]) == np.sign(down[_canonical_index(down)])
    z = np.array([0.1 + 0.1j, -1j, 1.0, 0.5])  # complex: the first near-maximal entry
    assert _canonical_index(z) == 1


def test_rom_does_not_depend_on_blas_threads():
    """Building the environment's ROM (SMAHC plate, 8 x 8, 8 modes + the flutter shapes at
    dT = 0 and 30 C) with 1 and 2 BLAS threads gives the same model to round-off (1e-9
    relative on every array but r0, which is round-off about zero on the flat panel): no
    column's sign depends on the thread count (with the plain argmax, columns flipped sign)."""
    from threadpoolctl import threadpool_limits

    from solver.rom.reduce import reduce_model

    roms = []
    for t in (1, 2):
        with threadpool_limits(t, user_api="blas"):
            roms.append(reduce_model("paper-smahc-plate", n_modes=8, cache=False,
                                     static_shapes=[("flutter", 0.0), ("flutter", 30.0)]))
    a, b = (r.arrays() for r in roms)
    for name in a:
        if name == "r0":
            continue
        scale = max(float(np.max(np.abs(a[name]))), 1e-300)
        assert np.max(np.abs(a[name] - b[name])) <= 1e-9 * scale, name


def test_mode_vanishing_at_every_node_is_rms_scaled():
    """On a 4 x 4 mesh of a 0.6 x 0.3 m simply supported plate a mode can vanish at every
    node; scaling its (round-off) nodal maximum to h gave Mq a condition number of 1e26 and
    K1 a negative eigenvalue (a spurious divergence). With the rms fallback Mq is well
    conditioned and K1 positive definite (its eigenvalues against Mq are the FE modes')."""
    import scipy.linalg as sla

    from solver.config import load_config

    cfg = load_config({
        "panel": {"a": 0.6, "b": 0.3, "h": 0.001, "boundary": "simply_supported"},
        "laminate": {"layup": [0.0], "material": "al"},
        "materials": {"al": {"E1": 71e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 22.5e-6}},
        "mesh": {"nx": 4, "ny": 4, "membrane": "bilinear"}})
    model = build_model(cfg)
    rom = reduce_model(model, n_modes=6, dT_grid=[0.0, 1.0], cache=False)
    assert np.linalg.cond(rom.Mq) < 1e3
    om = np.sqrt(np.sort(sla.eigh(rom.K1[0], rom.Mq, eigvals_only=True)))
    ref = natural_modes(model, 0.0, None, 6).omega_nondim
    assert np.allclose(om, ref, rtol=1e-8)


def test_aerostatic_shape_is_the_fe_static_state(models):
    """('aerostatic', dT) appends the FE static W_b at (dT, lambda_cr(dT)) (M_b-orthogonalised
    against the modes): the ROM's static state there reproduces the FE deflection at the
    nodes to 1e-6 of its maximum (the state is in the span and the ROM force is the
    projected FE force, so the FE state solves the ROM's equations)."""
    from solver.rom.basis import _fe_critical_state
    from solver.rom.static import rom_static_state_at

    model = models["paper-shell-1"]
    rom = reduce_model(model, n_modes=4, dT_grid=[0.0, 10.0],
                       static_shapes=[("aerostatic", 10.0)], cache=False)
    assert rom.basis_info["static_shapes"][0]["aerostatic_dT"] == 10.0
    lam, W = _fe_critical_state(model, 10.0, "test")
    st, _ = rom_static_state_at(rom, 10.0, lam)
    assert st.converged
    w_fe = model.nodal_deflection(W)
    w_rom = rom.deflection_over_h(st.q) * rom.h
    assert np.max(np.abs(w_rom - w_fe)) <= 1e-6 * np.max(np.abs(w_fe))
