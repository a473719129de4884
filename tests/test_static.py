"""Verification of the static aerothermal state (formulation sec. 5; targets.md).

Classical small-deflection plate solutions, the postbuckling law of a flat plate, the
paper's Fig. 5 and Fig. 6 trends, membrane locking of the static deflection, and limit
points (pressure on a long clamped shallow shell, dynamic pressure on the postbuckled paper
plate) traced by arc-length continuation where plain Newton cannot follow.
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_fixtures import cached_model, isotropic_config, long_arch_config, plate_rigidity
from scipy.optimize import brentq

from smahc.commands.fe import static_state_at
from solver.buckling import buckling_temperature
from solver.model import internal_force, residual
from solver.static import (
    arc_length_path,
    lowest_stiffness_mode,
    solve_static,
    static_path,
)


def scaled_residual(model, W, dT=0.0, lam=0.0, pressure=0.0) -> float:
    """``max|Psi_i s_i| / (D110 h^2 / a^2)``: equilibrium check independent of the solver."""
    Psi, _ = residual(model, W, dT, lam, pressure, tangent=False)
    return float(np.max(np.abs(Psi * model.dof_scale)) / (model.D110 * model.h**2 / model.a**2))


def lowest_tangent_eigenvalue(model, W, dT=0.0) -> float:
    """Smallest eigenvalue of the DOF-scaled ``K_tan`` over its largest (sign = stability)."""
    _, K = internal_force(model, W, dT)
    S = model.dof_scale
    ev = np.linalg.eigvalsh(K.toarray() * S[:, None] * S[None, :])
    return float(ev[0] / ev[-1])


# ----------------------------------------------------------------------------- basics
def test_unloaded_state_is_zero():
    """At ``dT = 0`` with no load the undeformed shape is the solution: converged in one
    Newton iteration with ``W = 0`` exactly, for a flat and a curved panel."""
    for name in ("paper-plate", "paper-shell-1"):
        st = solve_static(cached_model(name, nx=4, ny=4), 0.0)
        assert st.converged and st.status == "converged" and st.iterations == 1
        assert np.all(st.W == 0.0) and st.wmax_over_h == 0.0


@pytest.mark.parametrize("boundary, coeff", [("simply_supported", 0.00406235),
                                             ("clamped", 0.00126532)])
def test_small_pressure_plate_deflection(boundary, coeff):
    """Isotropic square plate (nu = 0.3) under a small uniform pressure q (linear regime,
    w/h ~ 5e-3), 8 x 8: centre deflection ``w = c q a^4 / D`` with c = 0.00406235 (simply
    supported, Navier series) and 0.00126532 (clamped) (Timoshenko & Woinowsky-Krieger,
    Theory of Plates and Shells, 0.00406 and 0.00126), within 0.5 %; the response is odd in q
    (relative 1e-6) and +q deflects in +z."""
    m = cached_model(isotropic_config(boundary=boundary))
    q = 1.0
    up = solve_static(m, 0.0, pressure=q)
    down = solve_static(m, 0.0, pressure=-q)
    assert up.converged and down.converged
    w = up.w_center_over_h * m.h
    assert w > 0
    assert w * plate_rigidity() / (q * m.a**4) == pytest.approx(coeff, rel=5e-3)
    assert down.w_center_over_h == pytest.approx(-up.w_center_over_h, rel=1e-6)


def test_nonconverged_state_is_nan():
    """Solver contract: a solve that does not converge reports ``converged`` False, a status,
    ``W`` all NaN and NaN amplitudes (never a number), and keeps its last iterate."""
    m = cached_model("paper-shell-3", nx=4, ny=4)
    st = solve_static(m, 80.0, max_iter=1)
    assert not st.converged and st.status == "max_iterations"
    assert np.all(np.isnan(st.W)) and np.isnan(st.wmax_over_h) and np.isnan(st.w_center_over_h)
    assert np.all(np.isfinite(st.last_iterate))


def test_bad_arguments():
    """Bad input raises one ValueError naming the field: unknown path parameter, wrong
    ``W0`` shape."""
    m = cached_model("paper-plate", nx=2, ny=2)
    with pytest.raises(ValueError, match="parameter must be"):
        static_path(m, [0.0, 1.0], parameter="T")
    with pytest.raises(ValueError, match="W0 must have shape"):
        solve_static(m, 0.0, W0=np.zeros(m.n + 1))


def test_static_state_at_matches_path_and_is_deterministic():
    """``static_state_at(model, dT)`` (continuation from 0 in steps <= 5 C) lands on the
    same state as an explicit ``static_path`` over the same grid, bit for bit, and the state
    is an equilibrium (independent residual <= 1e-7)."""
    m = cached_model("paper-shell-1", nx=4, ny=4)
    st, log = static_state_at(m, 40.0)
    path = static_path(m, np.linspace(0.0, 40.0, 9))
    assert st.converged and not log
    assert np.array_equal(st.W, path.states[-1].W)
    assert scaled_residual(m, st.W, 40.0) <= 1e-7


# ----------------------------------------------------------------------------- postbuckling
def test_flat_plate_postbuckling_branch():
    """paper-plate, 8 x 8. Below ``dT_cr`` the path reports the trivial state (``|w| <
    1e-12 h``, stable); above it the seeded postbuckled branch (log says so once), stable,
    while the trivial state there is unstable. Near the pitchfork the amplitude grows like
    ``sqrt(dT - dT_cr)`` (Koiter's symmetric stable bifurcation): the fitted exponent of
    ``w_max`` against ``dT - dT_cr`` for offsets 0.25-2 C lies in [0.45, 0.55]
    (measured 0.500). Mirror symmetry: the seed of opposite sign gives ``-w``, 1e-8."""
    m = cached_model("paper-plate")
    dTc = buckling_temperature(m, xtol=1e-8).dT_cr
    below = np.array([0.0, 10.0, 20.0, dTc - 0.3])
    offsets = np.array([0.25, 0.5, 1.0, 2.0])
    path = static_path(m, np.concatenate([below, dTc + offsets]))
    assert path.converged.all()
    w = path.wmax_over_h
    assert np.all(np.abs(w[:4]) < 1e-12)
    assert np.all(np.abs(w[4:]) > 0.05)
    assert sum("seeded the postbuckled branch" in s for s in path.log) == 1
    slope = np.polyfit(np.log(offsets), np.log(np.abs(w[4:])), 1)[0]
    assert 0.45 <= slope <= 0.55
    # stability (lowest eigenvalue of the condensed tangent): trivial below, buckled above
    assert lowest_stiffness_mode(m, path.states[3].W, path.states[3].dT)[0] > 0
    st = path.states[-1]
    assert lowest_stiffness_mode(m, st.W, st.dT)[0] > 0
    trivial = solve_static(m, st.dT)
    assert trivial.converged and abs(trivial.wmax_over_h) < 1e-12
    assert lowest_stiffness_mode(m, trivial.W, trivial.dT)[0] < 0
    assert scaled_residual(m, st.W, st.dT) <= 1e-7
    mirror = static_path(m, [dTc - 0.3, dTc + 2.0], seed_sign=-1.0).states[-1]
    np.testing.assert_allclose(mirror.W[: m.n_b], -st.W[: m.n_b], atol=1e-8 * m.h / m.a,
                               rtol=1e-8)


# ----------------------------------------------------------------------------- Fig. 5
@pytest.mark.slow
@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
def test_fig5_curved_panels_deflect_smoothly(membrane):
    """Paper Fig. 5 trends (targets.md), composite shells H/h = 1, 3 against the flat plate,
    8 x 8, bilinear (the presets) and bicubic (near-converged) membranes:
    curved panels have no distinct buckling: they deflect outward from the first degree of
    heating (``w_c/h > 5e-3`` at dT = 1 C, where the flat plate stays flat, ``< 1e-12``),
    and the path 0-150 C is smooth: no seed, no step bisection (empty log), ``w`` strictly
    increasing, and the lowest stiffness eigenvalue stays positive (no instability). Larger
    H/h gives smaller postbuckling deflection at high dT: at 150 C,
    ``|w/h|(H/h=3) < |w/h|(H/h=1) < |w/h|(plate)``."""
    values = np.arange(0.0, 151.0, 10.0)
    at150 = {}
    for name in ("paper-shell-1", "paper-shell-3"):
        m = cached_model(name, membrane=membrane)
        assert solve_static(m, 1.0).w_center_over_h > 5e-3
        path = static_path(m, values)
        assert path.converged.all() and path.log == ()
        assert np.all(np.diff(path.w_center_over_h) > 0)
        for st in path.states[1:]:
            assert lowest_stiffness_mode(m, st.W, st.dT)[0] > 0
        at150[name] = abs(path.wmax_over_h[-1])
    plate = cached_model("paper-plate", membrane=membrane)
    assert abs(solve_static(plate, 1.0).wmax_over_h) < 1e-12
    pp = static_path(plate, values)
    assert pp.converged.all()
    at150["paper-plate"] = abs(pp.wmax_over_h[-1])
    assert at150["paper-shell-3"] < at150["paper-shell-1"] < at150["paper-plate"]


# ----------------------------------------------------------------------------- Fig. 6
def test_fig6_smahc_shells_inward_then_outward():
    """Paper Fig. 6 trends (targets.md), SMAHC shells V_s = 0.1, 3 % prestrain, presets:
    the recovery tension pulls the shells inward (``w < 0``: height decreases) below the
    crossover and the thermal compression pushes them outward above it. The crossover,
    found by bisection of ``w_c(dT)`` on the path, is within 5 % of the paper's 103 C and,
    for both H/h, equals the temperature where the laminate's net in-plane load
    ``(N_T - N_r)_x`` vanishes (there ``W = 0`` is an exact equilibrium: 1e-3 C).
    H/h = 3 deflects more than H/h = 1 for 10-90 C (the paper's curves; the two meet at the
    crossover, so points within ~5 C of it are excluded)."""
    values = np.arange(0.0, 121.0, 10.0)
    inward = {}
    for name in ("paper-smahc-shell-1", "paper-smahc-shell-3"):
        m = cached_model(name)
        path = static_path(m, values)
        assert path.converged.all()
        wc = path.w_center_over_h
        assert np.all(wc[1:11] < 0) and np.all(wc[11:] > 0)  # 10..100 inward, 110.. outward
        W100 = path.states[10].W

        def w_center(dT, m=m, W100=W100):
            return solve_static(m, dT, W0=W100).w_center_over_h

        cross = brentq(w_center, 100.0, 110.0, xtol=1e-6)
        assert cross == pytest.approx(103.0, rel=5e-2)
        s0_root = brentq(lambda dT, m=m: m.section(dT).s0[0], 50.0, 140.0, xtol=1e-9)
        assert cross == pytest.approx(s0_root, abs=1e-3)
        inward[name] = np.abs(wc[1:10])
    assert np.all(inward["paper-smahc-shell-3"] > inward["paper-smahc-shell-1"])


# ----------------------------------------------------------------------------- locking
@pytest.mark.slow
def test_membrane_locking_static_deflection():
    """Membrane locking in the static deflection of paper-shell-1 at dT = 60 C: against a
    12 x 12 bicubic-membrane reference (its 8 x 8 value differs by 3e-4 relative), the
    bicubic error at 8 x 8 is below a tenth of the bilinear one, and both converge
    (error at 4 x 4 > error at 8 x 8)."""
    grid = np.linspace(0.0, 60.0, 7)

    def w60(membrane, n):
        st = static_path(cached_model("paper-shell-1", membrane=membrane, nx=n, ny=n),
                         grid).states[-1]
        assert st.converged
        return st.wmax_over_h

    ref = w60("bicubic", 12)
    lin = [abs(w60("bilinear", n) / ref - 1) for n in (4, 8)]
    cub = [abs(w60("bicubic", n) / ref - 1) for n in (4, 8)]
    assert cub[1] < 0.1 * lin[1]
    assert lin[0] > lin[1] and cub[0] > cub[1]


# ----------------------------------------------------------------------------- limit points
def test_pressure_limit_point_of_long_clamped_shell():
    """Snap-through of a long clamped shallow shell (paper laminate, a = 0.381 m,
    b = 1.5 m, H/h = 2, 4 x 4) under inward uniform pressure: away from the short edges it
    is a clamped shallow arch, which has a symmetric limit point (Fung & Kaplan 1952).

    * ``arc_length_path`` follows the equilibrium path through it: ``dp/ds`` changes sign
      (``limit_points`` non-empty), the pressure magnitude falls after the first limit
      point, turns again at a second one and grows on the far (snapped) branch to 2 kPa,
      with every point an equilibrium (independent residual <= 1e-6).
    * The tangent is singular at the limit points: its lowest eigenvalue is positive
      before the first, negative between the two (unstable branch), positive after.
    * Plain Newton just past the limit load, started on the near branch, cannot stay on it:
      it reports non-convergence (``converged`` False, NaN ``W``) or jumps to the far branch
      (``|w_c|`` beyond the second limit point's)."""
    m = cached_model(long_arch_config(H_over_h=2.0, nx=4, ny=4))
    start = solve_static(m, 0.0)
    ap = arc_length_path(m, "pressure", start, ds=0.5, n_steps=200, direction=-1.0,
                         p_scale=100.0, p_stop=-2000.0)
    assert ap.converged and ap.p[-1] <= -2000.0
    assert len(ap.limit_points) >= 2
    i1, i2 = ap.limit_points[:2]
    p1 = ap.p[i1]
    assert -2000.0 < p1 < 0.0
    assert ap.p[i2] > p1  # the load magnitude dropped between the two limit points
    assert abs(ap.w_center_over_h[-1]) > abs(ap.w_center_over_h[i2]) > abs(ap.w_center_over_h[i1])
    for k in range(0, len(ap.p), 5):
        assert scaled_residual(m, ap.W[k], pressure=ap.p[k]) <= 1e-6
    assert lowest_tangent_eigenvalue(m, ap.W[i1 - 2]) > 0
    assert lowest_tangent_eigenvalue(m, ap.W[(i1 + i2) // 2]) < 0
    assert lowest_tangent_eigenvalue(m, ap.W[i2 + 2]) > 0
    st = solve_static(m, 0.0, pressure=1.01 * p1, W0=ap.W[i1 - 3])
    if st.converged:
        assert abs(st.w_center_over_h) > abs(ap.w_center_over_h[i2])
    else:
        assert np.all(np.isnan(st.W)) and np.isnan(st.w_center_over_h)


def test_dynamic_pressure_limit_point_of_postbuckled_plate():
    """Postbuckled paper-plate at dT = 45 C (4 x 4), loaded by the static aerodynamic
    pressure ``lambda``: the paper reports that Newton fails there (Fig. 10 discussion,
    targets.md). Plain continuation in ``lambda`` converges up to 160 and reports
    non-convergence (``converged`` False, NaN ``W``, a log line) at 170 and 200;
    ``arc_length_path`` shows why: the branch has a limit point between the last converged
    and the first failed ``lambda``, where ``J = K_tan + lambda A_a`` is singular
    (``det J`` changes sign across it), and beyond it the path returns to smaller
    ``lambda`` on a second branch: a different equilibrium (``|dw_c| > 0.1 h``) at the same
    ``lambda`` as a state Newton finds on the first."""
    m = cached_model("paper-plate", nx=4, ny=4)
    st45, _ = static_state_at(m, 45.0)
    assert st45.converged and st45.wmax_over_h > 0.5
    lams = [0.0, 80.0, 160.0, 170.0, 200.0]
    path = static_path(m, lams, "lam", dT=45.0, W0=st45.W, seed=False)
    np.testing.assert_array_equal(path.converged, [True, True, True, False, False])
    for st in path.states[3:]:
        assert np.all(np.isnan(st.W)) and np.isnan(st.wmax_over_h)
    assert any("lam=170" in s and "did not converge" in s for s in path.log)
    ap = arc_length_path(m, "lam", st45, ds=0.5, n_steps=16)
    assert len(ap.limit_points) >= 1
    iL = ap.limit_points[0]
    assert 160.0 < ap.p[iL] < 170.0

    def det_sign(k):
        _, J = residual(m, ap.W[k], 45.0, ap.p[k])
        return np.linalg.slogdet(J.toarray() * m.dof_scale[None, :])[0]

    assert det_sign(iL - 1) != det_sign(iL + 1)
    after = [k for k in range(iL + 1, len(ap.p)) if ap.p[k] < 150.0]
    assert after, "the path did not come back below lambda = 150"
    kb = after[0]
    assert scaled_residual(m, ap.W[kb], 45.0, ap.p[kb]) <= 1e-6
    up = solve_static(m, 45.0, lam=ap.p[kb], W0=ap.W[iL - 2])
    assert up.converged and scaled_residual(m, up.W, 45.0, ap.p[kb]) <= 1e-6
    assert abs(up.w_center_over_h - ap.w_center_over_h[kb]) > 0.1
