"""Verification of the frequency-domain flutter solver (solver.flutter, solver.flutter_kernels).

Classical targets from ``shared/reference/targets.md`` (isotropic plates, mu/M = 0, an
aluminium-like user material without temperature coefficients), the paper's trends (Figs. 9-11),
the physics of the aerostatic branches of a buckled plate, and the solver's own contracts
(criteria, mode tracking, determinism, bad input). Every expected value is a published or
closed-form number, a converged reference computed in the test, or a physical property; none
is copied from the code's output. Meshes are as coarse as each claim allows.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from solver.buckling import prebuckling_state
from solver.config import panel_config
from solver.errors import SmahcInputError
from solver.flutter import (
    ProjectedEigs,
    aeroelastic_eigs,
    boundary_over_temperature,
    flutter_boundary,
    flutter_sweep,
    growth_rates,
    indicators,
    initial_static_state,
)
from solver.flutter_kernels import blas_threads, openblas_libraries
from solver.model import build_model, internal_force
from solver.static import static_path

ALU = {"al": dict(E1=70e9, nu12=0.3, rho=2700.0, alpha1=2e-5)}


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    """Static solves outside the flutter functions also run with one BLAS thread."""
    with blas_threads(1):
        yield


def iso_config(a=0.3, b=0.3, boundary="simply_supported", nx=8, ny=8, mu=0.0, h=1e-3,
               membrane="bilinear"):
    """Homogeneous isotropic plate (one ply, D110 = D), immovable edges, mu/M = ``mu``."""
    return panel_config(panel=dict(a=a, b=b, h=h, boundary=boundary, inplane="immovable"),
                        laminate=dict(layup=[0], material="al"), materials=ALU,
                        aero=dict(mu_over_M=mu), mesh=dict(nx=nx, ny=ny, membrane=membrane))


@functools.cache
def iso_model(**kw):
    return build_model(iso_config(**kw))


@functools.cache
def preset_model(name, **kw):
    return build_model(name, **kw)


@functools.cache
def iso_boundary(tol=0.1, n_modes=6, **kw):
    return flutter_boundary(iso_model(**kw), 0.0, tol=tol, n_modes=n_modes)


@functools.cache
def preset_boundary(name, dT, criterion="coalescence"):
    m = preset_model(name)
    W0, _ = initial_static_state(m, dT, [])
    return flutter_boundary(m, dT, criterion=criterion, W0=W0)


def stability_limit(r, criterion="coalescence"):
    """Lowest lambda at which the aerostatic state is lost or flutters (first interval of any
    kind under ``criterion``, or where the branch ended)."""
    lam = r.boundary(criterion)
    return lam if np.isfinite(lam) else r.lambda_static_limit


# ----------------------------------------------------------------------------- classical
def test_simply_supported_square_plate_dowell():
    """SS square isotropic plate, mu/M = 0: lambda_cr = 512.6 (Dowell, Galerkin converged),
    tolerance 1 % at 8 x 8 (targets.md). The modes that merge are the two lowest (0, 1), the
    result is bracketed by the full problem within tol, and the reported value lies in it."""
    r = iso_boundary()
    assert r.status == "flutter" and r.converged
    assert r.pair == (0, 1)
    assert abs(r.lambda_cr - 512.6) / 512.6 < 0.01
    lo, hi = r.bracket
    assert 0 < hi - lo <= r.tol and lo <= r.lambda_cr <= hi


def test_clamped_square_plate():
    """Clamped square isotropic plate, mu/M = 0: lambda_cr about 850 (Mei-group FE, Ritz),
    tolerance 1.5 % (targets.md), 8 x 8."""
    r = iso_boundary(boundary="clamped")
    assert r.status == "flutter" and r.pair == (0, 1)
    assert abs(r.lambda_cr - 850.0) / 850.0 < 0.015


def test_two_dimensional_limit():
    """Long SS panel (b >> a): lambda_cr -> 343.3 (Hedgepeth, Dowell), tolerance 1 %.

    ``b/a = 10`` and ``20`` with ``ny = 2`` (the spanwise half-wave sin(pi y / b) is resolved
    by two cubic elements). The spanwise wavenumber enters the stiffness as ``(a/b)^2``, so
    ``lambda(a/b) = lambda_2D + c (a/b)^2 + ...``: the values must decrease toward 343.3 as
    b/a grows, and the Richardson extrapolation in ``(a/b)^2`` must land within 0.3 % of
    343.3 (the 8-element streamwise discretisation error of the SS square is -0.05 %). The
    window holds 8 modes because several spanwise modes (1, n) lie below mode (2, 1)."""
    lam = {}
    for ratio in (10, 20):
        r = iso_boundary(b=0.3 * ratio, nx=8, ny=2, n_modes=8, tol=0.01)
        assert r.status == "flutter"
        lam[ratio] = r.lambda_cr
    assert lam[10] > lam[20] > 343.3 * (1 - 0.003)
    assert abs(lam[20] - 343.3) / 343.3 < 0.01
    r10, r20 = (1 / 10) ** 2, (1 / 20) ** 2
    extrap = lam[20] - (lam[10] - lam[20]) * r20 / (r10 - r20)
    assert abs(extrap - 343.3) / 343.3 < 0.003


@pytest.mark.slow
def test_mesh_convergence_of_lambda_cr():
    """SS isotropic square: lambda_cr converges monotonically from below, at the BFS
    element's order. Eigenvalue errors of the bicubic Hermite (BFS) plate element are
    O(h^4) (k = 3, m = 2: h^(2(k+1-m))); the coalescence boundary inherits it. Reference:
    Richardson extrapolation of the 12 x 12 and 16 x 16 values with order 4; fitted log-log
    slope of the error on meshes 4, 6, 8 must be in [3.5, 4.5] (measured 3.85), and with the
    raw 16 x 16 value as reference in [3.3, 4.5] (measured 3.93). The reference itself is
    within 0.1 % of Dowell's 512.6 (measured 512.65)."""
    meshes = (4, 6, 8, 12, 16)
    lam = {n: iso_boundary(nx=n, ny=n, tol=0.01).lambda_cr for n in meshes}
    vals = [lam[n] for n in meshes]
    assert all(np.diff(vals) > 0), vals
    ref = lam[16] + (lam[16] - lam[12]) / ((16 / 12) ** 4 - 1)
    assert abs(ref - 512.6) / 512.6 < 0.001  # Dowell's converged value
    coarse = np.array((4, 6, 8))
    for reference, (lo, hi) in ((ref, (3.5, 4.5)), (lam[16], (3.3, 4.5))):
        err = np.array([reference - lam[n] for n in coarse])
        slope = np.polyfit(np.log(1.0 / coarse), np.log(err), 1)[0]
        assert lo <= slope <= hi, (slope, err)


def test_nondimensional_invariance():
    """lambda = 2 q a^3 / (beta D110) and the frequencies are scaled by omega0: doubling the
    thickness, or scaling a and b together, leaves lambda_cr unchanged (mu/M = 0); each value
    is within tol/2 of the discrete truth, so they agree within tol."""
    base = iso_boundary(nx=6, ny=6)
    for kw in (dict(h=2e-3), dict(a=0.6, b=0.6)):
        r = iso_boundary(nx=6, ny=6, **kw)
        assert abs(r.lambda_cr - base.lambda_cr) <= base.tol


# ----------------------------------------------------------------------------- criteria
def test_criteria_agree_without_aerodynamic_damping():
    """With mu/M = 0, g_a = 0 and Re(Omega) > 0 exactly when kbar is complex: the damped and
    coalescence boundaries coincide within the bracket tolerance (each is within tol/2)."""
    r = iso_boundary()
    assert abs(r.lambda_cr_damped - r.lambda_cr) <= r.tol


def test_damped_boundary_above_coalescence_with_damping():
    """With mu/M = 0.01 (paper-plate) the merged pair needs Im(kbar)^2 > g_a^2 Re(kbar) > 0,
    so the damped boundary lies above the coalescence one; its bracket ends straddle the
    damped criterion's definition, Re(Omega) <= 0 at the lower end and > 0 at the upper one
    (the least stable of the lowest 6 roots, checked on the full problem)."""
    r = preset_boundary("paper-plate", 0.0)
    assert r.lambda_cr_damped > r.lambda_cr + r.tol
    m = preset_model("paper-plate")
    W = prebuckling_state(m, 0.0)
    lo, hi = r.bracket_damped
    assert 0 < hi - lo <= r.tol and lo <= r.lambda_cr_damped <= hi
    growth = []
    for lam in (lo, hi):
        g = np.sqrt(lam * m.config.aero.C_a)
        growth.append(growth_rates(aeroelastic_eigs(m, W, 0.0, lam)[:6], g)[0].max())
    assert growth[0] <= 0 < growth[1]


def two_mode_kbar(lam, k1=1.0, k2=3.0):
    """Eigenvalues of the classical two-mode model [[k1, lam], [-lam, k2]] (sorted by Re)."""
    kb = np.linalg.eigvals(np.array([[k1, lam], [-lam, k2]], dtype=float)).astype(complex)
    return kb[np.lexsort((kb.imag, kb.real))]


def test_indicators_on_two_mode_model():
    """Analytic two-mode model: eigenvalues (k1+k2)/2 +- sqrt(((k2-k1)/2)^2 - lam^2) merge
    at lam_c = (k2-k1)/2 = 1; with g_a^2 = lam C_a the damped boundary is where
    lam^2 - 1 = g_a^2 (k1+k2)/2, i.e. lam_d = (2 C_a + sqrt(4 C_a^2 + 4)) / 2. Flags switch
    within 1e-3 relative of both; the merged pair is (0, 1); margins are positive exactly
    when the flags are set and the pair-following damped margin equals the eigenvalue one
    past the merge."""
    C = 0.2
    lam_d = (2 * C + np.sqrt(4 * C**2 + 4)) / 2
    for lam, coal, damp in ((0.999, False, False), (1.001, True, False),
                            (lam_d * 0.999, True, False), (lam_d * 1.001, True, True)):
        ind = indicators(two_mode_kbar(lam), lam, np.sqrt(lam * C), n_modes=2)
        assert ind.coalesced is coal and ind.damped_unstable is damp
        assert (ind.coalescence_margin > 0) is coal and (ind.damped_margin > 0) is damp
        if coal:
            assert ind.pair == (0, 1)
            assert np.isclose(ind.pair_damped_margins[0], ind.damped_margins.max(), rtol=1e-9)
    # the pair-following margins are continuous through the merge
    a = indicators(two_mode_kbar(1 - 1e-7), 1 - 1e-7, np.sqrt(C), 2)
    b = indicators(two_mode_kbar(1 + 1e-7), 1 + 1e-7, np.sqrt(C), 2)
    assert abs(a.pair_damped_margins[0] - b.pair_damped_margins[0]) < 1e-5


def test_indicators_leave_out_a_split_pair():
    """A conjugate pair split by the window (its partner is the (n_modes+1)-th eigenvalue)
    is not counted: formulation sec. 6's trap of weak higher-mode coalescences."""
    k = np.array([1.0, 2.0, 5.0 - 0.01j, 5.0 + 0.01j])
    assert not indicators(k, 10.0, 0.0, n_modes=3).coalesced
    ind = indicators(k, 10.0, 0.0, n_modes=4)
    assert ind.coalesced and ind.pair == (2, 3)


def test_growth_rates_analytic():
    """Omega/omega0 = (-g +- sqrt(g^2 - 4 kbar))/2: for kbar = 1, g = 0: Omega = +-i; for
    g = 1: Re Omega = -1/2, |Im| = sqrt(3)/2; for kbar = -1 (divergence): Re Omega = 1."""
    re, im = growth_rates(np.array([1.0, 1.0, -1.0]), 0.0)
    assert np.allclose(re[:2], 0.0) and np.allclose(im[:2], 1.0) and np.isclose(re[2], 1.0)
    re, im = growth_rates(np.array([1.0]), 1.0)
    assert np.isclose(re[0], -0.5) and np.isclose(im[0], np.sqrt(3) / 2)


def test_weak_higher_pair_is_not_flutter():
    """paper-plate at dT = 10: modes 6 and 7 (kbar ~ 10490) merge weakly at lambda ~ 39
    (|Im|/|kbar| < 2e-3 at lambda = 50; formulation sec. 6). With n_modes = 6 the split pair
    is left out and the boundary is the modes 1-2 coalescence (above 400, pair (0, 1)); with
    7 modes the weak pair is seen as a coalescence that the damped criterion rejects."""
    m = preset_model("paper-plate")
    W = prebuckling_state(m, 10.0)
    k = aeroelastic_eigs(m, W, 10.0, 50.0, k=10, method="dense")
    g = np.sqrt(50.0 * m.config.aero.C_a)
    i6 = indicators(k, 50.0, g, 6)
    i7 = indicators(k, 50.0, g, 7)
    assert not i6.coalesced
    assert i7.coalesced and i7.pair == (5, 6) and not i7.damped_unstable
    assert abs(k[5].imag) / abs(k[5]) < 2e-3
    r = preset_boundary("paper-plate", 10.0)
    assert r.pair == (0, 1) and r.lambda_cr > 400


# ----------------------------------------------------------------------------- internals
@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
def test_membrane_block_does_not_depend_on_state(membrane):
    """K_mm = int B_m' A B_m dA (formulation sec. 4) does not depend on W: the solver
    factorises it once per temperature. Checked at a random state, relative 1e-12."""
    m = preset_model("paper-shell-1", membrane=membrane, nx=4, ny=4)
    W = np.random.default_rng(0).normal(size=m.n) * m.dof_scale
    nb = m.n_b
    _, K0 = internal_force(m, m.zeros(), 10.0)
    _, K1 = internal_force(m, W, 10.0)
    d = abs(K1[nb:, nb:] - K0[nb:, nb:]).max()
    assert d <= 1e-12 * abs(K0[nb:, nb:]).max()
    assert abs(K1[:nb, :nb] - K0[:nb, :nb]).max() > 0  # the bending block does depend on W


def test_arnoldi_matches_dense():
    """Shift-invert Arnoldi on the sparse K_tan + lambda A_a and dense eig of the condensed
    problem give the same lowest eigenvalues (relative 1e-9), here at a deflected state of
    paper-shell-1 where kbar has a complex pair."""
    m = preset_model("paper-shell-1")
    st = static_path(m, np.linspace(0, 540, 12), "lam", seed=False).states[-1]
    assert st.converged
    kd = aeroelastic_eigs(m, st.W, 0.0, 540.0, k=8, method="dense")
    ka = aeroelastic_eigs(m, st.W, 0.0, 540.0, k=8, method="arnoldi")
    assert np.abs(kd.imag).max() > 1.0
    assert np.allclose(ka, kd, rtol=1e-9, atol=0)


def test_projection_exact_at_reference_and_close_elsewhere():
    """The projected problem's basis holds the lowest in-vacuo modes of the state, so at
    lambda = 0 its lowest eigenvalues are exact (relative 1e-9); at lambda = 400 the Ritz
    approximation of the two lowest is within 0.1 % (50 modes)."""
    m = preset_model("paper-plate")
    W = prebuckling_state(m, 0.0)
    P = ProjectedEigs(m, W, 0.0, 0.0, 50)
    for lam, rtol in ((0.0, 1e-9), (400.0, 1e-3)):
        kp = P(W, 0.0, lam)[:2]
        kf = aeroelastic_eigs(m, W, 0.0, lam)[:2]
        assert np.allclose(kp, kf, rtol=rtol, atol=0)


def test_projection_basis_is_the_generalized_in_vacuo_modes():
    """The basis' in-vacuo part, computed from the standard form ``L^-1 Kbar L^-T``, is the
    lowest modes of the generalized symmetric problem ``Kbar_sym phi = k M_b phi``: it is
    ``M_b``-orthonormal (1e-10), its Rayleigh quotients equal the eigenvalues of scipy's
    generalized ``eigh`` computed here independently (relative 1e-9) and its residual is at
    roundoff, on the flat state of paper-plate and on its heated (postbuckled) one."""
    import scipy.linalg as sla

    from solver.flutter.aeroelastic import Linearisation, _symmetric_modes

    m = preset_model("paper-plate")
    Mb = m.M_b.toarray()
    for dT in (0.0, 20.0):
        W, _ = initial_static_state(m, dT, [])
        lin = Linearisation(m, W, dT)
        Ks = 0.5 * (lin.kbar() + lin.kbar().T)
        V = _symmetric_modes(lin, 30)
        ref = sla.eigh(Ks, Mb, eigvals_only=True, subset_by_index=[0, 29])
        assert np.allclose(V.T @ Mb @ V, np.eye(30), rtol=0, atol=1e-10)
        rq = np.einsum("ij,ij->j", V, Ks @ V)
        assert np.allclose(rq, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        assert np.abs(Ks @ V - (Mb @ V) * rq).max() <= 1e-8 * np.abs(Ks).max()


def test_full_problem_and_arnoldi_paths_agree():
    """The boundary does not depend on the bracketing machinery: projected bracketing with
    dense verification (default), the full problem throughout (n_basis = 0), and Arnoldi
    verification agree within tol (each is within tol/2 of the discrete truth)."""
    m = iso_model(nx=6, ny=6)
    ref = flutter_boundary(m, 0.0)
    for kw in (dict(n_basis=0), dict(method="arnoldi")):
        r = flutter_boundary(m, 0.0, **kw)
        assert abs(r.lambda_cr - ref.lambda_cr) <= ref.tol
        assert abs(r.lambda_cr_damped - ref.lambda_cr_damped) <= ref.tol


def test_deterministic():
    """Two runs give bit-identical results (no randomness, same evaluation sequence)."""
    m = preset_model("paper-shell-1")
    a, b = flutter_boundary(m, 0.0), flutter_boundary(m, 0.0)
    assert (a.lambda_cr, a.lambda_cr_damped, a.bracket, a.evaluations, a.pair) == \
        (b.lambda_cr, b.lambda_cr_damped, b.bracket, b.evaluations, b.pair)


def test_blas_threads_restores_setting():
    """blas_threads(1) sets every loaded OpenBLAS to one thread and restores the previous
    count after, also when nested (run in a fresh interpreter: this module holds one thread
    for its own static solves)."""
    import subprocess
    import sys

    code = (
        "import numpy, scipy.linalg\n"
        "from solver.flutter_kernels import blas_threads, openblas_libraries\n"
        "libs = openblas_libraries()\n"
        "assert libs, 'no OpenBLAS'\n"
        "[s(2) for _, s, _ in libs]\n"
        "with blas_threads(1):\n"
        "    with blas_threads(1):\n"
        "        assert all(g() == 1 for _, _, g in libs)\n"
        "    assert all(g() == 1 for _, _, g in libs)\n"
        "assert all(g() == 2 for _, _, g in libs), [g() for _, _, g in libs]\n"
    )
    if not openblas_libraries():
        pytest.skip("no OpenBLAS found in this process")
    env = {k: v for k, v in __import__("os").environ.items()
           if k not in ("SMAHC_BLAS_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=str(__import__("pathlib").Path(__file__).parents[1]))
    assert out.returncode == 0, out.stderr


# ----------------------------------------------------------------------------- paper
def test_paper_shell_coalescence_curve_fig9():
    """paper-shell-1 at dT = 0 (Fig. 9): aerostatic modes 1 and 2 merge (pair (0, 1)); mode 1
    hardens monotonically up to lambda_cr; mode 2 hardens a little (its maximum lies strictly
    inside (0, lambda_cr)) then softens steeply into mode 1. Frequencies sqrt(Re kbar) of the
    MAC-tracked modes; the sweep's last real point and first complex point bracket the
    boundary found by flutter_boundary."""
    r = preset_boundary("paper-shell-1", 0.0)
    assert r.pair == (0, 1)
    lams = np.linspace(0.0, r.lambda_cr, 31)
    lams[-1] = r.bracket[0]  # last point just below the merge
    sw = flutter_sweep(preset_model("paper-shell-1"), 0.0,
                       np.append(lams, r.bracket[1] + 1.0), n_modes=4)
    f = np.sqrt(sw.kbar[:-1, :2].real)
    assert np.all(np.abs(sw.kbar[:-1, :2].imag) == 0)
    assert np.all(np.diff(f[:, 0]) > 0)
    i2 = int(np.argmax(f[:, 1]))
    assert 0 < i2 < len(lams) - 1
    assert f[i2, 1] > f[0, 1] * 1.02  # a visible hardening (measured +7.5 %)
    assert np.all(np.diff(f[i2:, 1]) < 0)
    assert (f[-1, 1] - f[-1, 0]) < 0.05 * f[-1, 0]  # the two meet at lambda_cr
    assert abs(sw.kbar[-1, 0].imag) > 0 and np.isclose(sw.kbar[-1, 0], np.conj(sw.kbar[-1, 1]))


@pytest.mark.slow
def test_paper_shell_membrane_convergence():
    """paper-shell-1, dT = 0: the paper's 8 x 8 bilinear membrane locks (too stiff in
    membrane bending coupling), so its lambda_cr lies above the bicubic-membrane values,
    which converge (8 -> 12 changes it by < 0.2 %; measured 500.9 -> 500.4, 16 x 16: 500.3)
    to a value well below the paper's 563 (we assert convergence, not 563)."""
    lam = {}
    for mem, n in (("bilinear", 8), ("bicubic", 8), ("bicubic", 12)):
        m = preset_model("paper-shell-1", membrane=mem, nx=n, ny=n)
        r = flutter_boundary(m, 0.0, tol=0.05)
        assert r.status == "flutter" and r.pair == (0, 1)
        lam[mem, n] = r.lambda_cr
    assert lam["bilinear", 8] > lam["bicubic", 8] > lam["bicubic", 12]
    assert (lam["bicubic", 8] - lam["bicubic", 12]) / lam["bicubic", 12] < 0.002
    assert lam["bicubic", 12] < 0.95 * 563.0


def test_plate_boundary_falls_with_temperature():
    """paper-plate (Fig. 10 trend): lambda_cr decreases with dT below buckling (22.4 C) with
    status 'flutter', and above it (dT = 25, postbuckled at lambda = 0) it is lower still,
    status 'flutter_postbuckled': the flow restabilises the flat state (the aerostatic state
    at lambda_cr is flat again, |w|/h < 1e-6)."""
    res = boundary_over_temperature(preset_model("paper-plate"), [0.0, 10.0, 20.0, 25.0])
    lam = [r.lambda_cr for r in res]
    assert [r.status for r in res] == ["flutter"] * 3 + ["flutter_postbuckled"]
    assert np.all(np.diff(lam) < 0), lam
    assert abs(res[-1].wmax_over_h) < 1e-6


def test_boundary_finite_at_buckling_temperature():
    """Just below the buckling temperature (22.41 C) the lowest frequency tends to zero but
    modes 1 and 2 still need a finite lambda to merge: the coalescence boundary meets the
    buckling boundary at a finite lambda (Dowell's stability diagram, Aeroelasticity of
    Plates and Shells, 1975). Here above 40 % of its dT = 0 value."""
    r = preset_boundary("paper-plate", 22.0)
    assert r.status == "flutter"
    assert r.lambda_cr > 0.4 * preset_boundary("paper-plate", 0.0).lambda_cr


def test_plate_fold_is_reported_as_fold():
    """paper-plate at dT = 30: the postbuckled aerostatic branch ends at a fold, lambda =
    138.51 (pseudo-arc-length limit point, arc_length_path ds = 0.05, measured in this
    work); the flat state there is an equilibrium but dynamically unstable (its two lowest
    kbar have merged), so no stable static state exists past the fold: status 'fold', the
    first interval under both criteria starts at the fold (lambda_cr = lambda_cr_damped =
    lambda_fold within 0.05 of 138.51, the arc-length path has a limit point) and
    lambda_static_limit (last converged state) lies within 0.2 below it. At the last
    converged state the lowest kbar has almost vanished (saddle-node: < 5 % of its
    lambda = 0 value). (Before issue 20 this point was 'static_not_converged'.)"""
    r = preset_boundary("paper-plate", 30.0)
    assert r.status == "fold"
    assert abs(r.lambda_fold - 138.51) < 0.05
    assert r.lambda_cr == r.lambda_fold and r.lambda_cr_damped == r.lambda_fold
    folds = [i for i in r.intervals if i.kind == "fold"]
    assert len(folds) == 1 and folds[0].verified
    assert 138.51 - 0.2 < r.lambda_static_limit <= r.lambda_fold
    assert any("not taken" in s for s in r.log)
    m = preset_model("paper-plate")
    kf = aeroelastic_eigs(m, prebuckling_state(m, 30.0), 30.0, 140.0)[:2]
    assert abs(kf[0].imag) > 0.1 * abs(kf[0]) and np.isclose(kf[0], np.conj(kf[1]))
    W0, _ = initial_static_state(m, 30.0, [])
    path = static_path(m, np.linspace(0, r.lambda_static_limit, 30), "lam", dT=30.0, W0=W0,
                       seed=False)
    assert path.states[-1].converged
    k_end = aeroelastic_eigs(m, path.states[-1].W, 30.0, r.lambda_static_limit)[0]
    k_0 = aeroelastic_eigs(m, W0, 30.0, 0.0)[0]
    assert 0 < k_end.real < 0.05 * k_0.real


def test_smahc_plate_above_composite_at_elevated_temperature():
    """Figs. 10-11: at dT = 30 and 60 the SMAHC plate (recovery tension) flutters far above
    the composite plate's stability limit (the composite's aerostatic branch ends at a fold
    near lambda = 140-170)."""
    for dT in (30.0, 60.0):
        smahc = preset_boundary("paper-smahc-plate", dT)
        comp = preset_boundary("paper-plate", dT)
        assert smahc.status == "flutter"
        assert smahc.lambda_cr > 3 * stability_limit(comp)


@pytest.mark.slow
def test_curved_panels_beat_flat_at_elevated_temperature():
    """Fig. 11: at dT = 30 and 60 the curved composite panels (H/h = 1, 3) stay stable to a
    higher lambda than the flat one under the damped criterion (what a time integration
    sees; the first interval of any kind: flutter, fold or divergence). Under the pure
    coalescence criterion this no longer holds at dT = 60 for H/h = 3: the interval scan of
    issue 20 finds a window [114.6, 129.0] where modes 3 and 4 merge (aerodynamically damped,
    so no damped interval), which the former lam_step = 50 grid walked over."""
    for dT in (30.0, 60.0):
        flat = stability_limit(preset_boundary("paper-plate", dT, "damped"), "damped")
        for name in ("paper-shell-1", "paper-shell-3"):
            r = preset_boundary(name, dT, "damped")
            assert stability_limit(r, "damped") > flat, (name, dT, r.status)


def test_smahc_boundary_against_environment_spec():
    """shared/spec/environment.md (an independent Ritz calculation; approximate): the clamped
    flat SMAHC plate's coalescence boundary rises from about 540 at dT = 0 to about 1000 near
    dT = 40 C, then falls (about 530 at dT = 100 C). Tolerances 5 % at dT = 0 and 10 % for
    the peak and dT = 100 (the spec's 'about'); the peak lies inside (20, 50) C."""
    dTs = [0.0, 20.0, 30.0, 40.0, 50.0, 100.0]
    res = boundary_over_temperature(preset_model("paper-smahc-plate"), dTs)
    lam = np.array([r.lambda_cr for r in res])
    assert all(r.status == "flutter" for r in res)
    assert abs(lam[0] - 540) / 540 < 0.05
    peak = int(np.argmax(lam))
    assert 0 < peak < 4 and abs(lam[peak] - 1000) / 1000 < 0.10
    assert abs(lam[-1] - 530) / 530 < 0.10


# ----------------------------------------------------------------------------- tracking
def test_mac_tracking_follows_mode_one():
    """SS isotropic plate, lambda = 0..500 (below the coalescence at 512): mode 1 is
    followed by eigenvector continuity: MAC with the previous step > 0.9 at every step, and
    its frequency sqrt(Re kbar) is continuous (steps below 10 %; a swap with mode 2, at
    49.3 for lambda = 0, would jump by more) and rising (mode 1 hardens toward mode 2; at
    lambda = 0 it is the exact pi^2 (1 + 1) = 19.74 within 0.5 %)."""
    m = iso_model(nx=6, ny=6)
    sw = flutter_sweep(m, 0.0, np.linspace(0.0, 500.0, 21), n_modes=4)
    assert np.all(sw.mac[1:, 0] > 0.9)
    f = np.sqrt(sw.kbar[:, 0].real)
    assert abs(f[0] - 2 * np.pi**2) / (2 * np.pi**2) < 0.005
    assert np.all(np.diff(f) > 0) and np.all(np.abs(np.diff(f)) < 0.10 * f[:-1])


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, field", [
    (dict(criterion="energy"), "criterion"),
    (dict(tol=-0.1), "tol"),
    (dict(tol=float("nan")), "tol"),
    (dict(lam_step=0.0), "lam_step"),
    (dict(n_modes=1), "n_modes"),
    (dict(n_basis=3), "n_basis"),
    (dict(method="qr"), "method"),
    (dict(im_tol=2.0), "im_tol"),
])
def test_bad_input_names_the_field(kw, field):
    """Each bad argument raises one SmahcInputError (a ValueError) naming it."""
    m = iso_model(nx=2, ny=2)
    with pytest.raises(SmahcInputError, match=field):
        flutter_boundary(m, 0.0, **kw)


def test_bad_sweep_and_temperature_input():
    """flutter_sweep refuses a non-increasing lambda grid; boundary_over_temperature an
    unknown criterion; a W0 of the wrong shape is refused by name."""
    m = iso_model(nx=2, ny=2)
    with pytest.raises(SmahcInputError, match="lams"):
        flutter_sweep(m, 0.0, [0.0, 10.0, 5.0])
    with pytest.raises(SmahcInputError, match="criterion"):
        boundary_over_temperature(m, [0.0], criterion="x")
    with pytest.raises(SmahcInputError, match="W0"):
        flutter_boundary(m, 0.0, W0=np.zeros(3))
