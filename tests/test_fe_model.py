"""Verification of the FE panel model: classical plate solutions, convergence order,
consistency of ``f``, ``K_tan`` and the strain energy, invariants, and the paper's buckling
temperatures (``../shared/reference/targets.md``).

Isotropic cases use :func:`fe_fixtures.isotropic_config` (aluminium-like, no temperature
dependence), for which ``D110 = D = E h^3 / (12 (1 - nu^2))`` and the immovable thermal
load is ``N = E alpha h dT / (1 - nu)`` in each direction.
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_fixtures import (
    ALPHA_ALU,
    E_ALU,
    NU_ALU,
    RHO_ALU,
    cached_model,
    fd_gradient,
    fd_jacobian,
    isotropic_config,
    loglog_slope,
    plate_rigidity,
)

from solver.buckling import buckling_temperature, natural_modes
from solver.errors import ConfigError
from solver.model import build_model, internal_force, strain_energy

H_ISO = 1e-3


def ss_rect_dT_cr(a: float, b: float, h: float = H_ISO) -> float:
    """Closed form ``pi^2 h^2 (1 + (a/b)^2) / (12 (1 + nu) alpha a^2)`` (targets.md)."""
    return np.pi**2 * h**2 * (1 + (a / b) ** 2) / (12 * (1 + NU_ALU) * ALPHA_ALU * a**2)


# ----------------------------------------------------------------------------- classical
def test_isotropic_reference_quantities():
    """For a one-ply isotropic panel, ``D110 = D = E h^3/(12(1-nu^2))``,
    ``rho h = rho * h`` and ``omega0 = sqrt(D / (rho h a^4))`` (formulation sec. 3),
    relative 1e-12."""
    m = cached_model(isotropic_config(nx=2, ny=2))
    D = plate_rigidity()
    assert m.D110 == pytest.approx(D, rel=1e-12)
    assert m.rho_h == pytest.approx(RHO_ALU * H_ISO, rel=1e-12)
    assert m.omega0 == pytest.approx(np.sqrt(D / (RHO_ALU * H_ISO * 0.3**4)), rel=1e-12)


def test_simply_supported_square_plate_frequencies():
    """SS isotropic square plate, 8 x 8: frequency parameters ``omega a^2 sqrt(rho h / D)``
    of modes 1-3 equal the exact ``pi^2 (m^2 + n^2)`` = 19.739, 49.348, 49.348 within 0.5 %
    (targets.md, classical row 1); modes 2 and 3 are degenerate (square symmetry, 1e-9)."""
    m = cached_model(isotropic_config())
    mr = natural_modes(m, 0.0, n=3)
    exact = np.pi**2 * np.array([2.0, 5.0, 5.0])
    np.testing.assert_allclose(mr.omega_nondim, exact, rtol=5e-3)
    assert mr.omega_nondim[1] == pytest.approx(mr.omega_nondim[2], rel=1e-9)
    np.testing.assert_allclose(mr.omega_nondim, mr.omega / m.omega0, rtol=1e-14)
    np.testing.assert_allclose(mr.omega_hz, mr.omega / (2 * np.pi), rtol=1e-14)


def test_clamped_square_plate_frequencies():
    """Clamped isotropic square plate, 8 x 8: modes 1-2 = 35.99, 73.39 (Leissa, NASA SP-160,
    as quoted in targets.md) within 0.5 % (targets.md)."""
    m = cached_model(isotropic_config(boundary="clamped"))
    mr = natural_modes(m, 0.0, n=2)
    np.testing.assert_allclose(mr.omega_nondim, [35.99, 73.39], rtol=5e-3)


def test_modes_are_mass_normalised_and_orthogonal():
    """``Phi' M_b Phi = I`` (ModalResult contract) to 1e-10, for a laminated panel too."""
    m = cached_model("paper-plate", nx=4, ny=4)
    mr = natural_modes(m, 10.0, n=4)
    G = mr.shapes.T @ (m.M_b @ mr.shapes)
    np.testing.assert_allclose(G, np.eye(4), atol=1e-10)


def test_simply_supported_rectangle_buckling_temperature():
    """SS isotropic plate, a/b = 1.5, immovable edges, 8 x 8: ``dT_cr`` equals the closed
    form ``pi^2 h^2 (1 + (a/b)^2) / (12 (1 + nu) alpha a^2)`` within 1 % (targets.md), and
    the buckling mode is the (1, 1) half-wave (no sign change of the nodal ``w``)."""
    m = cached_model(isotropic_config(a=0.45, b=0.3))
    r = buckling_temperature(m)
    assert r.converged
    assert r.dT_cr == pytest.approx(ss_rect_dT_cr(0.45, 0.3), rel=1e-2)
    w = m.nodal_deflection(np.concatenate([r.mode, np.zeros(m.n_m)]))[1:-1, 1:-1]
    assert np.all(w > 0) or np.all(w < 0)


def test_clamped_square_biaxial_buckling():
    """Clamped isotropic square plate, immovable (uniform biaxial ``N = E alpha h dT /
    (1 - nu)``), 8 x 8: ``N_cr a^2 / (pi^2 D)`` = 5.30 (Timoshenko & Gere, Theory of Elastic
    Stability, as quoted in targets.md) within 1 % (measured 5.305)."""
    m = cached_model(isotropic_config(boundary="clamped"))
    r = buckling_temperature(m)
    assert r.converged
    N_cr = E_ALU * ALPHA_ALU * H_ISO * r.dT_cr / (1 - NU_ALU)
    assert N_cr * 0.3**2 / (np.pi**2 * plate_rigidity()) == pytest.approx(5.30, rel=1e-2)


def test_frequency_converges_at_fourth_order():
    """SS square plate, mode 1, nx = ny in {2, 4, 8}: the relative error against the exact
    ``2 pi^2`` is positive (conforming C1 element: Rayleigh-Ritz upper bound) and its
    log-log slope against the element size is in [3.7, 4.3] (BFS: eigenvalue error
    O(h^4); measured 4.01)."""
    sizes, errs = [], []
    for n in (2, 4, 8):
        m = cached_model(isotropic_config(nx=n, ny=n))
        errs.append(natural_modes(m, 0.0, n=1).omega_nondim[0] / (2 * np.pi**2) - 1)
        sizes.append(1.0 / n)
    assert all(e > 0 for e in errs)
    assert 3.7 <= loglog_slope(sizes, errs) <= 4.3


def test_buckling_temperature_converges_at_fourth_order():
    """SS rectangle a/b = 1.5, nx = ny in {2, 4, 8}: the error of ``dT_cr`` against the
    closed form is positive (upper bound) and converges with log-log slope in [3.5, 4.5]
    (BFS order; measured 3.97). ``xtol`` 1e-12 C keeps the root-finding error below the
    discretisation error."""
    exact = ss_rect_dT_cr(0.45, 0.3)
    sizes, errs = [], []
    for n in (2, 4, 8):
        r = buckling_temperature(cached_model(isotropic_config(a=0.45, b=0.3, nx=n, ny=n)),
                                 xtol=1e-12)
        errs.append(r.dT_cr / exact - 1)
        sizes.append(1.0 / n)
    assert all(e > 0 for e in errs)
    assert 3.5 <= loglog_slope(sizes, errs) <= 4.5


# ----------------------------------------------------------------------------- paper rows
def test_paper_plate_buckling_temperature():
    """paper-plate (clamped [0/-45/45/90]s graphite-epoxy, 8 x 8): dT_cr within 3 % of the
    paper's 22.5 C (Sec. IV; targets.md)."""
    r = buckling_temperature(cached_model("paper-plate"))
    assert r.converged
    assert r.dT_cr == pytest.approx(22.5, rel=3e-2)


def test_paper_smahc_plate_buckling_temperature():
    """paper-smahc-plate (V_s = 0.1, 3 % prestrain): dT_cr near the paper's 137 C within 5 %
    (Fig. 6 discussion; targets.md, calibrated tables of ../data)."""
    r = buckling_temperature(cached_model("paper-smahc-plate"))
    assert r.converged
    assert r.dT_cr == pytest.approx(137.0, rel=5e-2)


def test_curved_panel_has_no_buckling_temperature():
    """A curved panel has no bifurcation (formulation sec. 5): one ValueError saying so."""
    with pytest.raises(ValueError, match="curved"):
        buckling_temperature(cached_model("paper-shell-1", nx=2, ny=2))


# ----------------------------------------------------------------------------- consistency
#: (configuration, dT): flat and curved SMAHC panels in the austenite regime (dT = 50,
#: recovery stress active) and in the martensite regime (dT = -10 < A_s - T_ref = 0),
#: plus a simply supported, movable, curved isotropic shell.
FD_CASES = [
    ("paper-smahc-shell-1", 50.0), ("paper-smahc-shell-1", -10.0),
    ("paper-smahc-plate", 50.0), ("paper-smahc-plate", -10.0),
    ("iso-ss-movable-shell", 30.0),
]


def _fd_model(name, membrane):
    if name == "iso-ss-movable-shell":
        return cached_model(isotropic_config(inplane="movable", H_over_h=2.0, nx=3, ny=2,
                                             membrane=membrane))
    return cached_model(name, nx=3, ny=2, membrane=membrane)


def _random_state(model, seed, amplitude=0.5):
    return amplitude * np.random.default_rng(seed).standard_normal(model.n) * model.dof_scale


@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
@pytest.mark.parametrize("name, dT", FD_CASES)
def test_tangent_equals_finite_difference_jacobian(name, dT, membrane):
    """``K_tan(W)`` equals the central finite-difference Jacobian of ``f`` at a random
    ``W`` (amplitude ~h): relative 1e-6 in the DOF-scaled norm ``max|S (K - K_fd) S| /
    max|S K S|`` (``S = diag(dof_scale)``); ``f`` is cubic in ``W``, so the FD error is
    O(step^2) ~ 1e-10 (measured 3e-11)."""
    m = _fd_model(name, membrane)
    W = _random_state(m, 10)
    _, K = internal_force(m, W, dT)
    S = m.dof_scale
    A = K.toarray() * S[:, None] * S[None, :]
    B = fd_jacobian(m, W, dT) * S[:, None] * S[None, :]
    assert np.max(np.abs(A - B)) <= 1e-6 * np.max(np.abs(A))


@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
@pytest.mark.parametrize("name, dT", FD_CASES)
def test_force_equals_energy_gradient(name, dT, membrane):
    """``f(W) = dU/dW``: central differences of ``strain_energy`` agree with
    ``internal_force`` at a random ``W``, relative 1e-6 in the scaled norm
    ``max|(g - f) s| / max|f s|`` (formulation sec. 4; measured 1e-10)."""
    m = _fd_model(name, membrane)
    W = _random_state(m, 11)
    f, _ = internal_force(m, W, dT, tangent=False)
    g = fd_gradient(m, W, dT)
    s = m.dof_scale
    assert np.max(np.abs((g - f) * s)) <= 1e-6 * np.max(np.abs(f * s))


@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
def test_tangent_and_mass_symmetric_mass_positive_definite(membrane):
    """``K_tan`` (second derivative of a potential) is symmetric at any ``W`` to round-off
    (1e-13 of its largest entry); ``M_b`` is symmetric and positive definite (Cholesky)."""
    m = cached_model("paper-smahc-shell-3", nx=4, ny=3, membrane=membrane)
    _, K = internal_force(m, _random_state(m, 12, 1.0), 80.0)
    Kd = K.toarray()
    assert np.max(np.abs(Kd - Kd.T)) <= 1e-13 * np.max(np.abs(Kd))
    M = m.M_b.toarray()
    assert np.max(np.abs(M - M.T)) <= 1e-15 * np.max(np.abs(M))
    np.linalg.cholesky(M)


@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
@pytest.mark.parametrize("inplane", ["immovable", "movable"])
@pytest.mark.parametrize("boundary", ["clamped", "simply_supported"])
@pytest.mark.parametrize("H_over_h", [0.0, 3.0])
def test_unloaded_tangent_positive_definite(boundary, inplane, membrane, H_over_h):
    """At ``dT = 0`` and ``W = 0`` (no load) ``K_tan`` is the linear stiffness: positive
    definite for every boundary x inplane x membrane combination, flat and curved, i.e. the
    constraints remove every rigid-body motion (smallest eigenvalue of the DOF-scaled
    matrix > 1e-10 of the largest); ``f(0) = 0`` and ``U(0) = 0`` (unloaded reference)."""
    from solver.presets import preset_dict

    d = preset_dict("paper-shell-1")
    d["panel"].update(boundary=boundary, inplane=inplane, H_over_h=H_over_h)
    d["mesh"].update(nx=3, ny=3, membrane=membrane)
    m = cached_model(d)
    f, K = internal_force(m, m.zeros(), 0.0)
    assert np.all(f == 0.0)
    assert strain_energy(m, m.zeros(), 0.0) == 0.0
    S = m.dof_scale
    ev = np.linalg.eigvalsh(K.toarray() * S[:, None] * S[None, :])
    assert ev[0] > 1e-10 * ev[-1]


def test_unloaded_energy_is_nonnegative_and_even_for_flat_symmetric_plate():
    """At ``dT = 0``, ``U = int 1/2 e' C e dA >= 0`` (C positive definite); for a flat
    symmetric laminate (B = 0) ``U(w, u) = U(-w, u)`` (the von Karman strains are even in
    ``w``), to round-off (1e-13); a curved panel breaks the symmetry (``w_o`` terms)."""
    m = cached_model("paper-plate", nx=3, ny=3)
    c = cached_model("paper-shell-1", nx=3, ny=3)
    for seed in range(5):
        W = _random_state(m, 20 + seed, 1.0)
        Wm = W.copy()
        Wm[: m.n_b] *= -1
        U = strain_energy(m, W, 0.0)
        assert U >= 0.0
        assert strain_energy(m, Wm, 0.0) == pytest.approx(U, rel=1e-13)
        Wc = _random_state(c, 30 + seed, 1.0)
        Wcm = Wc.copy()
        Wcm[: c.n_b] *= -1
        assert abs(strain_energy(c, Wcm, 0.0) - strain_energy(c, Wc, 0.0)) > 1e-6 * abs(
            strain_energy(c, Wc, 0.0))


def test_determinism():
    """The same input gives bit-identical ``f`` and ``K`` (same model twice, and a freshly
    built model): no hidden state, no nondeterministic reductions."""
    cfg = isotropic_config(H_over_h=1.5, nx=4, ny=3, membrane="bicubic")
    m1 = build_model(cfg)
    m2 = build_model(cfg)
    W = _random_state(m1, 40)
    f1, K1 = internal_force(m1, W, 25.0)
    f1b, K1b = internal_force(m1, W, 25.0)
    f2, K2 = internal_force(m2, W, 25.0)
    for f, K in ((f1b, K1b), (f2, K2)):
        assert np.array_equal(f, f1)
        assert np.array_equal(K.indptr, K1.indptr) and np.array_equal(K.indices, K1.indices)
        assert np.array_equal(K.data, K1.data)
    assert strain_energy(m1, W, 25.0) == strain_energy(m2, W, 25.0)


def test_bad_mesh_is_a_config_error():
    """``nx = 0`` is rejected with one ConfigError naming ``mesh.nx``."""
    with pytest.raises(ConfigError, match=r"mesh\.nx"):
        build_model("paper-plate", nx=0)


def test_natural_modes_rejects_nonfinite_state():
    """A NaN state (a failed static solve) is refused, not linearised about."""
    m = cached_model("paper-plate", nx=2, ny=2)
    with pytest.raises(ValueError, match="not finite"):
        natural_modes(m, 0.0, W=np.full(m.n, np.nan))


def test_movable_edges_do_not_restrain_thermal_expansion():
    """solver.bc documents ``movable`` edges as "no restraint of thermal expansion". Then a
    uniformly heated flat isotropic plate expands freely (free thermal expansion of an
    unrestrained plate, Boley & Weiner sec. 9: zero membrane force), so it cannot buckle:
    ``buckling_temperature`` must find no root below 1000 C."""
    m = cached_model(isotropic_config(inplane="movable", nx=4, ny=4))
    r = buckling_temperature(m, dT_max=1000.0)
    assert not r.converged, f"movable plate buckles at dT = {r.dT_cr:.4g} C"


@pytest.mark.slow
def test_membrane_locking_bicubic_converges_faster():
    """Membrane locking of the paper's bilinear in-plane interpolation on the curved
    paper-shell-3 (H/h = 3), modes 1-2 at dT = 0. Reference: the same model with the bicubic
    membrane at 16 x 16 (converged: its 12 x 12 values differ by < 2e-4 relative).
    Claims: at 8 x 8 the bicubic error is below a tenth of the bilinear one, and both
    converge (errors decrease monotonically 4 -> 8 -> 12 for bilinear, 4 -> 8 for bicubic)."""
    ref = natural_modes(build_model("paper-shell-3", membrane="bicubic", nx=16, ny=16), 0.0,
                        n=2).omega_nondim

    def err(membrane, n):
        om = natural_modes(cached_model("paper-shell-3", membrane=membrane, nx=n, ny=n), 0.0,
                           n=2).omega_nondim
        return np.max(np.abs(om / ref - 1))

    lin = [err("bilinear", n) for n in (4, 8, 12)]
    cub = [err("bicubic", n) for n in (4, 8)]
    assert cub[1] < 0.1 * lin[1]
    assert lin[0] > lin[1] > lin[2]
    assert cub[0] > cub[1]
