"""Each regime the time-domain classifier claims to detect (:func:`solver.rom.simulate.simulate`,
``REGIMES``), on a case built from known physics, with the neighbouring regime as its control.

Panel: a simply supported square aluminium plate (0.3 m, 1 mm, immovable edges, 4 x 4 mesh,
``mu/M = 0.01`` so that the flow damps, ``g_a = sqrt(lambda mu/M)``), 8 in-vacuo modes,
``dT`` grid 0, 2, 4, 8 C. Its classical thermal buckling rise is
``dT_cr = pi^2 h^2 / (6 (1 + nu) a^2 alpha)`` = 0.625 C (uniform biaxial compression
``N = E alpha dT h / (1 - nu)`` against ``N_cr = 2 pi^2 D / a^2``, mode (1, 1)).

* ``stable``: below ``dT_cr`` and below the flutter boundary a perturbation decays.
* ``buckled_static``: at 3.2 ``dT_cr`` the flat state is unstable; the damped motion
  settles on a buckled equilibrium.
* ``chaotic``: the buckled plate at intermediate ``lambda`` (Dowell 1982, *Flutter of a
  buckled plate as an example of chaotic motion of a deterministic autonomous system*,
  J. Sound Vib. 85): sensitive dependence on the initial state, checked independently of
  the classifier by two runs started 1e-9 apart.
* ``flutter_lco``: above the boundary the von Karman stiffening bounds the motion on a
  limit cycle (neighbouring runs stay together).
* ``diverged``: the same ROM without its quadratic and cubic terms (a linear panel) above
  the boundary grows exponentially, without bound.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from solver.config import load_config
from solver.model import build_model
from solver.rom.certificate import rom_linear_eigs
from solver.rom.reduce import reduce_model
from solver.rom.simulate import simulate, time_domain_onset

A, H, NU, ALPHA = 0.3, 0.001, 0.3, 22.5e-6
CFG = {"name": "alu-sq", "panel": {"a": A, "b": A, "h": H, "boundary": "simply_supported",
                                   "inplane": "immovable"},
       "laminate": {"layup": [0.0], "material": "al"},
       "materials": {"al": {"E1": 71e9, "nu12": NU, "rho": 2700.0, "alpha1": ALPHA}},
       "mesh": {"nx": 4, "ny": 4, "membrane": "bilinear"}, "aero": {"mu_over_M": 0.01}}
DT_CR = np.pi**2 * H**2 / (6.0 * (1.0 + NU) * A**2 * ALPHA)  # 0.625 C


@pytest.fixture(scope="module")
def rom():
    model = build_model(load_config(CFG))
    return reduce_model(model, n_modes=8, dT_grid=[0.0, 2.0, 4.0, 8.0], cache=False)


def _kmin(rom, dT):
    return float(np.linalg.eigvals(np.linalg.solve(rom.Mq, rom.coefficients(dT).K1)).real.min())


def _separation(rom, dT, lam, t_end=2.0):
    """Two runs from the flat state plus the same 1e-2 perturbation, one also moved by
    1e-9: their largest separation over the last 30 %."""
    qs = np.zeros(rom.N)  # the flat state (an equilibrium of the flat plate at any dT, lambda)
    d = np.random.default_rng(0).standard_normal(rom.N)
    e = np.random.default_rng(1).standard_normal(rom.N)
    q0 = qs + 1e-2 * d / np.linalg.norm(d)
    a = simulate(rom, dT, lam, t_end=t_end, q0=q0)
    b = simulate(rom, dT, lam, t_end=t_end, q0=q0 + 1e-9 * e / np.linalg.norm(e))
    tail = slice(int(0.7 * len(a.t)), len(a.t))
    return a, b, float(np.max(np.linalg.norm(a.q[tail] - b.q[tail], axis=1)))


def test_the_flat_plate_loses_stability_at_the_classical_buckling_rise(rom):
    """The lowest eigenvalue of ``Mq^-1 K1(dT)`` crosses zero at the classical ``dT_cr``
    (0.625 C, module docstring) within 1 % (bisection on the ROM's own K1): the rises used
    below are on the stated sides of it."""
    lo, hi = 0.0, 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _kmin(rom, mid) > 0 else (lo, mid)
    assert 0.5 * (lo + hi) == pytest.approx(DT_CR, rel=0.01)
    assert _kmin(rom, 0.3) > 0 > _kmin(rom, 2.0)


def test_stable_below_buckling_and_below_flutter(rom):
    """dT = 0.3 C (< dT_cr), lambda = 100 (a fifth of the flutter boundary): the
    perturbation decays (negative growth rate) and the panel stays flat."""
    r = simulate(rom, 0.3, 100.0, t_end=1.0)
    assert r.regime == "stable" and r.growth_rate < 0
    assert np.max(np.abs(r.q[-1])) < 1e-3


def test_buckled_static_when_the_flat_state_is_unstable(rom):
    """dT = 2 C = 3.2 dT_cr, lambda = 50: the flat state (given as the static state) is
    unstable (an eigenvalue of the linearised problem with ``Re Omega > 0``, here a real
    negative ``kbar``), so the perturbation leaves it and, damped by the flow, comes to rest
    on a buckled equilibrium: ``buckled_static``. Checked independently of the classifier:
    the final state is at rest, balances the ROM's forces (residual < 1e-4 of its elastic
    force: what is left of the decaying motion after 2 s), is deflected (``|w|/h > 0.1``)
    and is stable (every ``Re kbar > 0``, no complex pair: the flow is below flutter). The
    control, dT = 0.3 C, is ``stable`` (above)."""
    dT, lam = 2.0, 50.0
    flat = np.zeros(rom.N)
    assert np.max(np.abs(rom.force(flat, dT, lam))) < 1e-12  # an equilibrium at any dT
    r = simulate(rom, dT, lam, t_end=2.0, q_static=flat)
    assert r.regime == "buckled_static"
    k0 = rom_linear_eigs(rom, dT, lam, flat)
    assert np.min(k0.real) < 0
    q = r.q[-1]
    assert np.max(np.abs(r.q[-1] - r.q[-2])) < 1e-6
    force = rom.force(q, dT, lam)
    elastic = rom.coefficients(dT).K1 @ q
    assert np.linalg.norm(force) < 1e-4 * np.linalg.norm(elastic)
    assert abs(rom.wmax_over_h(q)) > 0.1
    k = rom_linear_eigs(rom, dT, lam, q)
    assert np.all(k.real > 0) and np.max(np.abs(k.imag) / np.abs(k)) < 1e-6


def test_chaotic_buckled_plate_against_a_limit_cycle(rom):
    """Dowell's chaotic buckled plate: dT = 2 C, lambda = 300 is ``chaotic``, and two runs
    1e-9 apart end an O(1) distance apart (> 0.1, the attractor's ``|q|`` is about 1.5: a
    positive Lyapunov exponent). The control, lambda = 450 (past the buckled-flutter
    range), is ``flutter_lco`` and the same two runs stay within 1e-6 (an attracting
    cycle). The separation is computed here, not by the classifier."""
    a, b, sep = _separation(rom, 2.0, 300.0)
    assert a.regime == b.regime == "chaotic" and sep > 0.1
    a, b, sep = _separation(rom, 2.0, 450.0)
    assert a.regime == b.regime == "flutter_lco" and sep < 1e-6


def test_diverged_linear_panel_above_flutter(rom):
    """lambda = 600 at dT = 0 is above the boundary (linear growth rate from the ROM's
    eigenvalues, ``max Re Omega omega0`` = 71 1/s > 0). Without the quadratic and cubic
    stiffness (``K2 = K3 = 0``) nothing bounds the growth: from 1e-2 it passes the
    classifier's 50 h within ``ln(5000) / 71`` = 0.12 s, so a 0.5 s run is ``diverged``.
    The full (von Karman) ROM at the same point is a bounded ``flutter_lco`` (A/h < 3)."""
    k = rom_linear_eigs(rom, 0.0, 600.0).astype(complex)
    g = np.sqrt(600.0 * rom.mu_over_M)
    root = np.sqrt(g * g - 4.0 * k)
    rate = max(np.max((-g + root).real), np.max((-g - root).real)) / 2.0 * rom.omega0
    assert rate > 0 and np.log(5000.0) / rate < 0.25
    linear = dataclasses.replace(rom, K2=0.0 * rom.K2, K3=0.0 * rom.K3, certificate={})
    r = simulate(linear, 0.0, 600.0, t_end=0.5)
    assert r.regime == "diverged"
    assert np.isnan(r.lco_amplitude_over_h)
    r = simulate(rom, 0.0, 600.0, t_end=0.5)
    assert r.regime == "flutter_lco" and 0.05 < r.lco_amplitude_over_h < 3.0


def test_time_domain_onset_needs_a_sign_change(rom):
    """The onset detector (:func:`solver.rom.simulate.time_domain_onset`, bisection on the
    sign of a small perturbation's growth) finds the ROM's damped boundary, computed
    independently from its eigenvalues (:func:`solver.rom.certificate.rom_linear_boundary`:
    537.3 for this uncertified 8-mode basis; the FE's is 510.8), within its 0.1 % bracket
    (formulation sec. 7: the growth changes sign there); and it returns NaN, not a number,
    for a bracket stable at both ends (300, 400) or unstable at both (600, 700)."""
    from solver.rom.certificate import rom_linear_boundary

    ref = rom_linear_boundary(rom, 0.0, "damped", tol=0.01).lambda_cr
    on = time_domain_onset(rom, 0.0, 400.0, 700.0, rtol=1e-3)
    assert on.growth[0] < 0 < on.growth[1]
    assert on.lambda_cr_time == pytest.approx(ref, rel=1e-3)
    for lo, hi in ((300.0, 400.0), (600.0, 700.0)):
        off = time_domain_onset(rom, 0.0, lo, hi)
        assert np.isnan(off.lambda_cr_time) and off.simulations == 2
