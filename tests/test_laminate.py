"""Tests of solver.laminate: A, B, D, thermal and recovery resultants, D110, omega_0."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import quad

from solver.config import from_dict, load_config, with_overrides
from solver.errors import SmahcInputError
from solver.laminate import (
    d110,
    laminate_state,
    reduced_stiffness,
    reference_frequency,
    transformed_stiffness,
)
from solver.materials import hybrid_ply_properties, ply_properties, recovery_stress

H = 0.001


def cfg_with(layup, material=None, sma=None, T_ref=21.0, h=H):
    d = {
        "panel": {"a": 0.3, "b": 0.25, "h": h},
        "laminate": {"layup": list(layup)},
        "temperature": {"T_ref": T_ref},
    }
    if material is not None:
        d["materials"] = {"m": material}
        d["laminate"]["material"] = "m"
    if sma is not None:
        d["sma"] = sma
    return from_dict(d)


# --------------------------------------------------------------------------------------
# Stiffness
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("layup", [[0], [0, 30, 60], [45, -45, 90, 10, 0]])
def test_isotropic_closed_forms(layup, isotropic_material):
    """Isotropic plate (any ply angles): A11 = A22 = E h/(1-nu^2), A12 = nu E h/(1-nu^2),
    A66 = G h, A16 = A26 = 0, B = 0, D = A h^2/12 (D11 = E h^3/(12(1-nu^2))). Tolerance 1e-12
    relative to A11 (resp. D11)."""
    E, nu = 71e9, 0.3
    G = E / (2 * (1 + nu))
    st_ = laminate_state(cfg_with(layup, isotropic_material), 21.0)
    A_exp = np.array([[E * H / (1 - nu**2), nu * E * H / (1 - nu**2), 0],
                      [nu * E * H / (1 - nu**2), E * H / (1 - nu**2), 0],
                      [0, 0, G * H]])  # fmt: skip
    np.testing.assert_allclose(st_.A, A_exp, rtol=1e-12, atol=1e-12 * A_exp[0, 0])
    D_exp = A_exp * H**2 / 12
    np.testing.assert_allclose(st_.D, D_exp, rtol=1e-12, atol=1e-12 * D_exp[0, 0])
    np.testing.assert_allclose(st_.B, 0.0, atol=1e-12 * A_exp[0, 0] * H)
    assert st_.D[0, 0] == pytest.approx(E * H**3 / (12 * (1 - nu**2)), rel=1e-12)


def test_cross_ply_by_hand():
    """[0/90]s graphite-epoxy at T_ref, written out by hand.

    Q11 = E1/(1 - nu12^2 E2/E1), Q22 = E2/(...), Q12 = nu12 Q22, Q66 = G12 (Table 1 values);
    plies t = h/4 at z = [-h/2, -h/4, 0, h/4, h/2]:
    A11 = A22 = 2t (Q11 + Q22), A12 = 4t Q12, A66 = 4t Q66;
    D11 = Q11 (2/3)((h/2)^3 - (h/4)^3) + Q22 (2/3)(h/4)^3, D22 with Q11 <-> Q22,
    D12 = Q12 h^3/12, D66 = Q66 h^3/12; B = 0; no 16/26 terms. Tolerance 1e-13 relative."""
    E1, E2, G12, nu12 = 155e9, 8.07e9, 4.55e9, 0.22
    den = 1 - nu12**2 * E2 / E1
    Q11, Q22, Q12, Q66 = E1 / den, E2 / den, nu12 * E2 / den, G12
    h = 0.002
    t = h / 4
    st_ = laminate_state(cfg_with([0, 90, 90, 0], h=h), 21.0)
    A = st_.A
    assert A[0, 0] == pytest.approx(2 * t * (Q11 + Q22), rel=1e-13)
    assert A[1, 1] == pytest.approx(2 * t * (Q11 + Q22), rel=1e-13)
    assert A[0, 1] == pytest.approx(4 * t * Q12, rel=1e-13)
    assert A[2, 2] == pytest.approx(4 * t * Q66, rel=1e-13)
    D = st_.D
    outer = 2 / 3 * ((h / 2) ** 3 - (h / 4) ** 3)
    inner = 2 / 3 * (h / 4) ** 3
    assert D[0, 0] == pytest.approx(Q11 * outer + Q22 * inner, rel=1e-13)
    assert D[1, 1] == pytest.approx(Q22 * outer + Q11 * inner, rel=1e-13)
    assert D[0, 1] == pytest.approx(Q12 * h**3 / 12, rel=1e-13)
    assert D[2, 2] == pytest.approx(Q66 * h**3 / 12, rel=1e-13)
    scale_A, scale_D = A[0, 0], D[0, 0]
    for i, j in [(0, 2), (1, 2)]:
        assert abs(A[i, j]) < 1e-13 * scale_A and abs(D[i, j]) < 1e-13 * scale_D
    assert np.abs(st_.B).max() < 1e-13 * scale_A * h


def test_unsymmetric_coupling_by_hand():
    """[0/90] (unsymmetric): B11 = sum Qbar11 (z_{k+1}^2 - z_k^2)/2 = (Q22 - Q11) h^2/8,
    B22 = -B11, B12 = B66 = 0 (Jones, antisymmetric cross-ply). Tolerance 1e-12."""
    E1, E2, nu12 = 155e9, 8.07e9, 0.22
    den = 1 - nu12**2 * E2 / E1
    Q11, Q22 = E1 / den, E2 / den
    B = laminate_state(cfg_with([0, 90]), 21.0).B
    assert B[0, 0] == pytest.approx((Q22 - Q11) * H**2 / 8, rel=1e-12)
    assert B[1, 1] == pytest.approx(-(Q22 - Q11) * H**2 / 8, rel=1e-12)
    assert abs(B[0, 1]) < 1e-12 * abs(B[0, 0]) and abs(B[2, 2]) < 1e-12 * abs(B[0, 0])


@given(half=st.lists(st.floats(-90.0, 90.0, allow_nan=False), min_size=1, max_size=5),
       T=st.floats(0.0, 150.0))  # fmt: skip
def test_symmetric_layups_have_no_coupling(half, T):
    """Any symmetric layup (half + reversed half): B = 0 to round-off (1e-12 |A| h), at any T,
    with and without SMA."""
    layup = half + half[::-1]
    for sma in (None, {"volume_fraction": 0.1, "A_s": 40.0}):
        s = laminate_state(cfg_with(layup, sma=sma), T)
        assert np.abs(s.B).max() <= 1e-12 * np.abs(s.A).max() * H
        assert np.abs(s.M_T).max() <= 1e-12 * max(np.abs(s.N_T).max(), 1.0) * H
        assert np.abs(s.M_r).max() <= 1e-12 * max(np.abs(s.N_r).max(), 1.0) * H


@given(theta=st.floats(-180.0, 180.0, allow_nan=False))
def test_qbar_invariants(theta):
    """Tsai-Pagano invariants of Qbar under rotation: Qbar11 + Qbar22 + 2 Qbar12 and
    Qbar66 - Qbar12 do not depend on theta; Qbar is symmetric; Qbar(theta + 180) = Qbar(theta);
    Qbar(90) swaps Q11 and Q22. Tolerance 1e-12 relative to Q11."""
    Q = reduced_stiffness(ply_properties(load_config("paper-plate").host_material, 21.0))
    Qb = transformed_stiffness(Q, math.radians(theta))
    tol = 1e-12 * Q[0, 0]
    assert abs((Qb[0, 0] + Qb[1, 1] + 2 * Qb[0, 1]) - (Q[0, 0] + Q[1, 1] + 2 * Q[0, 1])) < tol
    assert abs((Qb[2, 2] - Qb[0, 1]) - (Q[2, 2] - Q[0, 1])) < tol
    np.testing.assert_allclose(Qb, Qb.T, atol=tol)
    np.testing.assert_allclose(transformed_stiffness(Q, math.radians(theta + 180)), Qb, atol=tol)
    Q90 = transformed_stiffness(Q, math.pi / 2)
    assert Q90[0, 0] == pytest.approx(Q[1, 1], rel=1e-12)
    assert Q90[1, 1] == pytest.approx(Q[0, 0], rel=1e-12)


@given(theta=st.floats(-180.0, 180.0, allow_nan=False))
def test_qbar_equals_matrix_rotation(theta):
    """Qbar = T^-1 Q R T R^-1 with the stress rotation T = [[c^2, s^2, 2sc], [s^2, c^2, -2sc],
    [-sc, sc, c^2 - s^2]] and Reuter's R = diag(1, 1, 2) (Jones, sec. 2.6), computed here
    independently of the closed-form expressions. Also Qbar16(45 deg) = (Q11 - Q22)/4.
    Tolerance 1e-12 relative to Q11."""
    Q = reduced_stiffness(ply_properties(load_config("paper-plate").host_material, 21.0))
    t = math.radians(theta)
    c, s = math.cos(t), math.sin(t)
    T = np.array([[c * c, s * s, 2 * s * c], [s * s, c * c, -2 * s * c],
                  [-s * c, s * c, c * c - s * s]])  # fmt: skip
    R = np.diag([1.0, 1.0, 2.0])
    ref = np.linalg.inv(T) @ Q @ R @ T @ np.linalg.inv(R)
    np.testing.assert_allclose(transformed_stiffness(Q, t), ref, atol=1e-12 * Q[0, 0])
    Q45 = transformed_stiffness(Q, math.pi / 4)
    assert Q45[0, 2] == pytest.approx((Q[0, 0] - Q[1, 1]) / 4, rel=1e-12)


def test_A_D_symmetric_positive_definite():
    """A and D of the paper laminates are symmetric positive definite at 0-150 C."""
    for name in ("paper-plate", "paper-smahc-plate"):
        cfg = load_config(name)
        for T in (0.0, 21.0, 80.0, 150.0):
            s = laminate_state(cfg, T)
            for M in (s.A, s.D):
                np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
                assert np.linalg.eigvalsh(M).min() > 0


# --------------------------------------------------------------------------------------
# Thermal resultants
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("T", [-30.0, 21.0, 60.0, 171.0])
def test_thermal_force_linear_properties_closed_form(T):
    """Isotropic material with E(T) = E0 (1 + e s), alpha(T) = alpha0 (1 + a s), s = T - T_ref,
    nu constant: Qbar alpha = E alpha/(1 - nu) {1, 1, 0} per ply, so
    N_T = h E0 alpha0/(1 - nu) [dT + (e + a) dT^2/2 + e a dT^3/3] {1, 1, 0} and M_T = 0
    (derived in this docstring). Tolerance 1e-12 relative."""
    E0, a0, nu, e, a, T_ref = 70e9, 20e-6, 0.3, -5e-4, 1e-3, 21.0
    mat = {"E1": E0, "nu12": nu, "rho": 2700, "alpha1": a0, "E1_tc": e, "alpha1_tc": a}
    s = laminate_state(cfg_with([0, 45, -45, 0], mat, T_ref=T_ref), T)
    dT = T - T_ref
    NT = H * E0 * a0 / (1 - nu) * (dT + (e + a) * dT**2 / 2 + e * a * dT**3 / 3)
    np.testing.assert_allclose(s.N_T, [NT, NT, 0.0], rtol=1e-12, atol=1e-12 * abs(NT) + 1e-30)
    np.testing.assert_allclose(s.M_T, 0.0, atol=1e-12 * abs(NT) * H + 1e-30)


def test_thermal_force_table1_against_quad():
    """Single 0-deg graphite-epoxy ply: N_T,x = h int (Q11 alpha1 + Q12 alpha2) dtau and
    N_T,y = h int (Q12 alpha1 + Q22 alpha2) dtau with Table 1 written out here, reference by
    scipy.integrate.quad (epsrel 1e-13). Tolerance 1e-11 relative."""

    def props(tau):
        dT = tau - 21.0
        E1 = 155e9 * (1 - 6.35e-4 * dT)
        E2 = 8.07e9 * (1 - 7.69e-4 * dT)
        a1 = -0.07e-6 * (1 - 0.69e-3 * dT)
        a2 = 30.6e-6 * (1 + 0.28e-4 * dT)
        den = 1 - 0.22**2 * E2 / E1
        return E1 / den, E2 / den, 0.22 * E2 / den, a1, a2

    def fx(tau):
        Q11, _, Q12, a1, a2 = props(tau)
        return Q11 * a1 + Q12 * a2

    def fy(tau):
        _, Q22, Q12, a1, a2 = props(tau)
        return Q12 * a1 + Q22 * a2

    for T in (0.0, 66.0, 180.0):
        s = laminate_state(cfg_with([0]), T)
        ref_x = H * quad(fx, 21.0, T, epsrel=1e-13, epsabs=0)[0]
        ref_y = H * quad(fy, 21.0, T, epsrel=1e-13, epsabs=0)[0]
        assert s.N_T[0] == pytest.approx(ref_x, rel=1e-11)
        assert s.N_T[1] == pytest.approx(ref_y, rel=1e-11)
        # [0/90]: 0-deg ply on z in [-h/2, 0], 90-deg ply (x transverse) on [0, h/2]:
        # M_T,x = (h^2/8) (I_y - I_x), M_T,y = (h^2/8) (I_x - I_y), I = int f dtau.
        u = laminate_state(cfg_with([0, 90]), T)
        Ix, Iy = ref_x / H, ref_y / H
        assert u.M_T[0] == pytest.approx(H**2 / 8 * (Iy - Ix), rel=1e-11)
        assert u.M_T[1] == pytest.approx(H**2 / 8 * (Ix - Iy), rel=1e-11)
        assert u.N_T[0] == pytest.approx(H / 2 * (Ix + Iy), rel=1e-11)


def test_thermal_force_hybrid_martensite_against_quad():
    """Hybrid 0-deg ply below A_s (A_s = 200 C): N_T,x = h int (Q11 alpha1 + Q12 alpha2) dtau of
    the hybrid lamina (PCHIP E_s), reference by quad with breakpoints at the table knots
    (epsrel 1e-13). Checks the segmented Gauss-Legendre in tau. Tolerance 1e-10 relative."""
    cfg = cfg_with([0], sma={"volume_fraction": 0.2, "A_s": 200.0})

    def f(tau, comp):
        p = hybrid_ply_properties(cfg.host_material, cfg.sma, tau)
        Q = reduced_stiffness(p)
        return Q[comp, 0] * p.alpha1 + Q[comp, 1] * p.alpha2

    knots = list(cfg.sma.modulus.T)
    for T in (10.0, 55.0, 150.0):
        s = laminate_state(cfg, T)
        assert s.regime == "martensite"
        lo, hi = sorted((21.0, T))
        pts = [k for k in knots if lo < k < hi]
        for comp in (0, 1):
            ref = H * quad(f, 21.0, T, args=(comp,), points=pts or None, epsrel=1e-13,
                           epsabs=0, limit=200)[0]  # fmt: skip
            assert s.N_T[comp] == pytest.approx(ref, rel=1e-10)


def test_zero_at_reference_and_sign():
    """At T = T_ref every thermal resultant vanishes; the paper plate is in compression-driving
    expansion above T_ref (N_T > 0 along x and y) and contraction below."""
    cfg = load_config("paper-plate")
    s0 = laminate_state(cfg, 21.0)
    assert np.all(s0.N_T == 0) and np.all(s0.M_T == 0)
    assert np.all(laminate_state(cfg, 70.0).N_T[:2] > 0)
    assert np.all(laminate_state(cfg, 0.0).N_T[:2] < 0)


# --------------------------------------------------------------------------------------
# SMA regimes and recovery resultants
# --------------------------------------------------------------------------------------
def test_recovery_regimes_and_jump():
    """User A_s = 40 C > T_ref (formulation sec. 2, paper Eq. 5):
    - T < A_s: regime martensite, N_r = M_r = 0, N_T = the hybrid lamina's integral;
    - T >= A_s: regime austenite, N_T = V_m x (N_T of the host-only laminate),
      N_r = V_s sigma_r(T) sum_k {c^2, s^2, s c} t = V_s sigma_r(T) (h/2) {1, 1, 0} for
      [0/-45/45/90]s (sum c^2 t = 4 t = h/2, sum s c t = 0), M_r = 0 (symmetric);
    - both N_T and N_r jump at A_s (kept, as the paper's model).
    sigma_r(40 C, 3 %) = 150 MPa, sigma_r(50 C) = 198 MPa (table nodes). Tolerance 1e-12."""
    sma = {"volume_fraction": 0.1, "prestrain": 0.03, "A_s": 40.0}
    cfg = with_overrides("paper-smahc-plate", {"sma.A_s": 40.0})
    plain = load_config("paper-plate")
    h = cfg.panel.h

    below = laminate_state(cfg, 39.999)
    assert below.regime == "martensite"
    assert np.all(below.N_r == 0) and np.all(below.M_r == 0)
    assert below.N_T[0] > 0

    for T, sig in ((40.0, 150e6), (50.0, 198e6)):
        s = laminate_state(cfg, T)
        assert s.regime == "austenite"
        np.testing.assert_allclose(s.N_r, [0.1 * sig * h / 2] * 2 + [0.0], rtol=1e-12,
                                   atol=1e-12 * sig * h)  # fmt: skip
        np.testing.assert_allclose(s.M_r, 0.0, atol=1e-12 * sig * h * h)
        np.testing.assert_allclose(s.N_T, 0.9 * laminate_state(plain, T).N_T, rtol=1e-12,
                                   atol=1e-9)  # fmt: skip
    at = laminate_state(cfg, 40.0)
    assert at.N_r[0] - below.N_r[0] == pytest.approx(0.1 * 150e6 * h / 2, rel=1e-12)
    assert abs(at.N_T[0] - below.N_T[0]) > 1e-3 * abs(below.N_T[0])  # a real jump
    assert sma["A_s"] == cfg.sma.A_s


def test_recovery_moment_unsymmetric_by_hand():
    """[0/90] hybrid above A_s: M_r,x = V_s sigma_r sum c^2 (z_{k+1}^2 - z_k^2)/2 = -V_s sigma_r
    h^2/8, M_r,y = +V_s sigma_r h^2/8, N_r = V_s sigma_r h/2 {1, 1, 0}. Tolerance 1e-12."""
    cfg = cfg_with([0, 90], sma={"volume_fraction": 0.1})
    s = laminate_state(cfg, 60.0)
    sig = recovery_stress(60.0, 0.03)
    assert sig == pytest.approx(222e6, rel=1e-14)
    np.testing.assert_allclose(s.M_r, [-0.1 * sig * H**2 / 8, 0.1 * sig * H**2 / 8, 0.0],
                               rtol=1e-12, atol=1e-12 * sig * H**2)  # fmt: skip
    np.testing.assert_allclose(s.N_r, [0.1 * sig * H / 2, 0.1 * sig * H / 2, 0.0], rtol=1e-12,
                               atol=1e-12 * sig * H)  # fmt: skip


def test_calibrated_force_balance():
    """shared/data/README.md: the 3 % curve was calibrated so that the SMA tension N_r balances
    the host's thermal force N_T of the paper's clamped V_s = 0.1 panel near dT ~ 103 C. Check
    the crossover of N_r,x - N_T,x within 103 +/- 5 C (5 % tolerance of targets.md)."""
    cfg = load_config("paper-smahc-plate")
    g = [laminate_state(cfg, 21.0 + dT) for dT in np.arange(60.0, 150.0, 1.0)]
    diff = np.array([s.N_r[0] - s.N_T[0] for s in g])
    i = int(np.argmax(diff < 0))
    assert diff[0] > 0 and diff[i] < 0
    assert 98.0 <= 60.0 + i <= 108.0


def test_regime_labels():
    """composite without SMA; with the paper's A_s = 21 C = T_ref: martensite below 21 C,
    austenite from 21 C on."""
    assert laminate_state(load_config("paper-plate"), 50.0).regime == "composite"
    cfg = load_config("paper-smahc-plate")
    assert laminate_state(cfg, 20.0).regime == "martensite"
    assert laminate_state(cfg, 21.0).regime == "austenite"


# --------------------------------------------------------------------------------------
# D110, mass, omega_0
# --------------------------------------------------------------------------------------
def test_paper_plate_reference_values():
    """spec/environment.md: paper-plate D110 about 28.4 N m, rho h about 2.0 kg/m^2, omega_0
    about 26 rad/s. Exact by hand: D110 = Q11 h^3/12 with Q11 = 155e9/(1 - 0.22^2 8.07/155),
    rho h = 1550 * 0.0013. Tolerances 1e-12 (by hand), 1 % (D110 vs 28.4), 2 % (omega_0)."""
    cfg = load_config("paper-plate")
    Q11 = 155e9 / (1 - 0.22**2 * 8.07 / 155)
    assert d110(cfg) == pytest.approx(Q11 * 0.0013**3 / 12, rel=1e-12)
    assert d110(cfg) == pytest.approx(28.4, rel=0.01)
    assert laminate_state(cfg, 21.0).rho_h == pytest.approx(1550 * 0.0013, rel=1e-12)
    w0 = reference_frequency(cfg)
    assert w0 == pytest.approx(math.sqrt(d110(cfg) / (1550 * 0.0013 * 0.381**4)), rel=1e-12)
    assert w0 == pytest.approx(26.0, rel=0.02)


def test_smahc_plate_reference_values():
    """spec/environment.md: SMAHC V_s = 0.1: rho about 2040 kg/m^3, omega_0 about 22 rad/s.
    D110 uses the hybrid lamina at T_ref: E1 = 142.13 GPa, E2 = 8.07*26.3/(0.807+23.67) GPa,
    nu12 = 0.228, Q11 = E1/(1 - nu12^2 E2/E1), D110 = Q11 h^3/12 (by hand, 1e-12);
    omega_0 within 3 % of 22."""
    cfg = load_config("paper-smahc-plate")
    E1, E2, nu = 142.13e9, 8.07 * 26.3 / (0.807 + 23.67) * 1e9, 0.228
    Q11 = E1 / (1 - nu**2 * E2 / E1)
    assert d110(cfg) == pytest.approx(Q11 * 0.0013**3 / 12, rel=1e-12)
    assert laminate_state(cfg, 21.0).rho_h / 0.0013 == pytest.approx(2040.0, rel=1e-12)
    assert reference_frequency(cfg) == pytest.approx(22.0, rel=0.03)


def test_d110_ignores_ply_angles_and_override():
    """D110 turns every ply to 0 deg: identical for [0/-45/45/90]s and [90]_8; a positive
    aero.D110 overrides it (and omega_0 follows)."""
    a = load_config("paper-plate")
    b = with_overrides(a, {"laminate.layup": [90] * 8})
    assert d110(a) == d110(b)
    c = with_overrides(a, {"aero.D110": 10.0})
    assert d110(c) == 10.0
    assert laminate_state(c, 50.0).D110 == 10.0
    assert reference_frequency(c) == pytest.approx(
        reference_frequency(a) * math.sqrt(10.0 / d110(a)), rel=1e-12
    )


# --------------------------------------------------------------------------------------
# API behaviour
# --------------------------------------------------------------------------------------
def test_state_is_cached_readonly_and_deterministic():
    """Same (config, T) -> the same cached object; arrays are read-only; an equal config built
    afresh gives identical numbers."""
    cfg = load_config("paper-smahc-shell-1")
    s1 = laminate_state(cfg, 88.0)
    assert laminate_state(cfg, 88) is s1
    with pytest.raises(ValueError):
        s1.A[0, 0] = 0.0
    s2 = laminate_state(from_dict(cfg.to_dict()), 88.0)
    for k in ("A", "B", "D", "N_T", "M_T", "N_r", "M_r"):
        assert np.array_equal(getattr(s1, k), getattr(s2, k))
    assert s1.dT == 88.0 - 21.0 and s1.h == 0.0013
    assert s1.Qbar.shape == (8, 3, 3) and s1.z.shape == (9,)


def test_bad_temperature():
    """Non-finite or non-numeric T: SmahcInputError naming 'T'."""
    cfg = load_config("paper-plate")
    for T in (float("nan"), float("inf"), "50", None, True):
        with pytest.raises(SmahcInputError) as ei:
            laminate_state(cfg, T)
        assert ei.value.field == "T"
