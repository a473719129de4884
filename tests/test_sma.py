"""The restrained-recovery model with the martensite fraction as state (solver/sma.py).

References: the recovery table itself (heating branch), Brinson's (1993) closed-form
cooling kinetics (cooling branch, onset of the cooling transformation), and properties the
model is built to have (return-point memory, monotone branches, determinism), each checked
by an independent computation of the same state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.errors import ConfigError, SmahcInputError
from solver.materials import (
    RecoveryTable,
    builtin_modulus_table,
    builtin_recovery_table,
    recovery_stress,
)
from solver.sma import (
    builtin_brinson_parameters,
    calibrate,
    initial_state,
    recovery_model,
    recovery_path,
    step,
)


def _run(model, *segments):
    """States along a path given as (start, stop, step) segments; the list of states."""
    T = [segments[0][0]]
    for a, b, d in segments:
        n = int(round((b - a) / d))
        T.extend(a + d * np.arange(1, n + 1))
    return recovery_path(model, np.asarray(T, dtype=float))


@pytest.mark.parametrize("prestrain", [0.03, 0.04, 0.05])
def test_heating_branch_equals_the_table(prestrain):
    """Monotonic heating from 21 C reproduces ``sigma_r(T, prestrain)`` of the table.

    Reference: :func:`solver.materials.recovery_stress` (the table, PCHIP in T). At the
    table's knots the model is exact to the root tolerance (1e-6 MPa asserted); between
    knots the model interpolates the same data in ``u = T - sigma/C_A`` instead of ``T``,
    so it may differ by the table's interpolation error: asserted below 1 % of the spread
    between two interpolants of the table (PCHIP and linear, 1.7-1.8 MPa for these
    columns; measured model error 0.9-1.3e-3 MPa).
    """
    tab = builtin_recovery_table()
    model = recovery_model(prestrain=prestrain)
    T = np.union1d(np.linspace(21.0, 250.0, 459), tab.T)
    path = recovery_path(model, T)
    assert path.converged, path.status
    ref = recovery_stress(T, prestrain)
    knots = np.isin(T, tab.T)
    assert np.max(np.abs(path.sigma_r[knots] - ref[knots])) < 1.0  # Pa
    w = (prestrain - 0.03) / 0.02
    lin = np.interp(T, tab.T, (1 - w) * np.asarray(tab.stress[0]) + w * np.asarray(tab.stress[1]))
    spread = np.max(np.abs(lin - ref))
    assert spread > 1e6
    assert np.max(np.abs(path.sigma_r - ref)) < 0.01 * spread


def test_initial_state_is_on_the_heating_branch():
    """``initial_state(T)`` equals heating step by step from 21 C (same branch, 1e-6 MPa)."""
    model = recovery_model()
    direct = initial_state(model, 77.0)
    path = _run(model, (21.0, 77.0, 0.5))
    assert direct.sigma == pytest.approx(path.sigma_r[-1], abs=1.0)
    assert direct.xi == pytest.approx(path.xi[-1], abs=1e-9)


def test_cooling_holds_the_stress_until_the_martensite_line():
    """Cooling from the heating branch: no transformation until ``T - sigma/C_M = M_s``.

    Reference: Brinson's (1993) condition for the onset of the forward transformation,
    ``T = M_s + sigma / C_M``; with ``Theta = 0`` the stress is exactly constant before it.
    With the built-in parameters the onset from 120 C (sigma_r = 260 MPa) is 37.4 C: the
    stress stays up over 80 C of cooling, as the issue describes restrained Nitinol.
    """
    model = recovery_model()
    p = model.params
    assert p.Theta == 0.0
    top = initial_state(model, 120.0)
    T_on = p.M_s + top.sigma / p.C_M
    assert 30.0 < T_on < 45.0
    before = step(model, top, T_on + 1e-6)
    assert before.sigma == top.sigma and before.xi == top.xi
    after = step(model, top, T_on - 0.5)
    assert after.sigma < top.sigma - 1e6
    assert after.xi > top.xi


@pytest.mark.parametrize("T_top", [60.0, 120.0, 200.0])
def test_cooling_branch_matches_brinson_closed_form(T_top):
    """The cooling branch equals Brinson's cosine kinetics, solved in closed form.

    Reference: Brinson (1993), conversion to martensite from ``xi_0`` (here the state at
    ``T_top``): ``xi = xi_0 + (1 - xi_0) (1 + cos(pi (v - M_f)/(M_s - M_f)))/2`` with
    ``v = T - sigma/C_M``. For a chosen ``xi`` this gives ``v`` by ``arccos``, the stress
    ``sigma = E(xi) eps_r (1 - xi)`` and ``T = v + sigma / C_M`` explicitly. The model
    (root finding, reversal bookkeeping) cooled to that ``T`` must return that ``xi`` and
    ``sigma``: 1e-9 in xi, 1e-3 MPa in stress (root tolerance 1e-13 in xi).
    """
    model = recovery_model()
    p = model.params
    top = initial_state(model, T_top)
    for xi in (top.xi + 0.25 * (1 - top.xi), top.xi + 0.6 * (1 - top.xi), 0.999):
        c = 1.0 - (1.0 - xi) / (1.0 - top.xi)
        v = p.M_f + (p.M_s - p.M_f) * math.acos(2.0 * c - 1.0) / math.pi
        sig = (model.E_A + xi * (model.E_M - model.E_A)) * model.prestrain * (1.0 - xi)
        T = v + sig / p.C_M
        if T < model.T0:
            continue
        st = step(model, step(model, top, 0.5 * (T_top + T)), T)
        assert st.xi == pytest.approx(xi, abs=1e-9)
        assert st.sigma == pytest.approx(sig, abs=1e3)


def test_hysteresis_cooling_lags_heating():
    """At equal stress the cooling branch is colder than the heating branch.

    Reference: Brinson's transformation lines: the reverse transformation at stress
    ``sigma`` needs ``T >= A_s + sigma/C_A`` and the forward one ``T <= M_s + sigma/C_M``, so
    the cooling branch lags the heating one by at least
    ``A_s - M_s - sigma (1/C_M - 1/C_A)`` (16.1 C at zero stress for these parameters).
    Checked on the major loop 21 -> 120 -> 21 C, comparing temperatures at equal stress.
    """
    model = recovery_model()
    p = model.params
    up = _run(model, (21.0, 120.0, 0.25))
    down = recovery_path(model, np.arange(120.0, 21.0 - 1e-9, -0.25), state=up.final)
    mask = (down.sigma_r < up.sigma_r[-1] - 1e6)
    assert mask.sum() > 10
    for s, Tc in zip(down.sigma_r[mask], down.T[mask], strict=True):
        Th = np.interp(s, up.sigma_r, up.T)
        bound = (model.T0 - p.M_s) - s * (1 / p.C_M - 1 / p.C_A)
        assert Th - Tc >= bound - 0.3  # 0.3 C: the 0.25 C sampling of the heating branch
    # and the stress at the bottom of the loop stays well above the heating branch's zero
    assert down.sigma_r[-1] > 100e6


def test_return_point_memory_and_wiping_out():
    """Partial cycles close: re-heating to a reversal temperature returns to its state,
    and the history of the closed loop is forgotten (wiping-out).

    Reference: the same states reached by another path. (a) 21 -> 100 -> 30 -> 100 C
    returns to the state at 100 C of the first heating (1e-9 in xi), then heating on to
    150 C equals monotonic heating 21 -> 150 C. (b) A loop nested inside a loop:
    21 -> 120 -> 28 -> 80 -> 33 -> 80 returns to the state of the first visit to 80 C, and
    cooling on to 28 C returns to the state at 28 C. No open reversal remains after the
    outer loop is closed.
    """
    model = recovery_model()
    a = _run(model, (21.0, 100.0, 1.0), (100.0, 30.0, -1.0), (30.0, 100.0, 1.0))
    first = np.flatnonzero(a.T == 100.0)[0]
    assert a.xi[-1] == pytest.approx(a.xi[first], abs=1e-9)
    assert a.sigma_r[-1] == pytest.approx(a.sigma_r[first], abs=1.0)
    assert a.final.maxima == () and a.final.minima == ()
    on = recovery_path(model, np.arange(101.0, 151.0), state=a.final)
    direct = initial_state(model, 150.0)
    assert on.xi[-1] == pytest.approx(direct.xi, abs=1e-9)
    # the inner loop really transformed (otherwise the test could not fail)
    assert a.xi.max() > a.xi[first] + 0.05

    b = _run(model, (21.0, 120.0, 1.0), (120.0, 28.0, -1.0), (28.0, 80.0, 1.0),
             (80.0, 33.0, -1.0), (33.0, 80.0, 1.0))
    i80 = np.flatnonzero(b.T == 80.0)[2]  # the reversal (0: heating, 1: the cooling past it)
    assert b.xi[-1] == pytest.approx(b.xi[i80], abs=1e-9)
    c = recovery_path(model, np.arange(79.0, 27.5, -1.0), state=b.final)
    i28 = np.flatnonzero(b.T == 28.0)[1]
    assert c.xi[-1] == pytest.approx(b.xi[i28], abs=1e-9)
    assert c.final.minima == () and len(c.final.maxima) == 1  # back on the 120 C branch


def test_branches_are_monotone_and_modulus_follows_the_phase_mix():
    """On each monotone segment sigma_r and xi move one way; E_s = E_A + xi (E_M - E_A).

    Reference: Brinson's kinetics (heating lowers xi, cooling raises it) and his modulus
    rule; the moduli's ends are the modulus table's (26.3 and 66.6 GPa).
    """
    model = recovery_model(prestrain=0.05)
    assert model.E_M == builtin_modulus_table().E[0]
    assert model.E_A == builtin_modulus_table().E[-1]
    segs = [(21.0, 120.0, 1.0), (120.0, 25.0, -1.0), (25.0, 70.0, 1.0), (70.0, 30.0, -1.0)]
    path = _run(model, *segs)
    i = 0
    for a, b, d in segs:
        n = int(round((b - a) / d))
        s, x = path.sigma_r[i:i + n + 1], path.xi[i:i + n + 1]
        if d > 0:
            assert np.all(np.diff(s) >= -1e-6) and np.all(np.diff(x) <= 1e-15)
        else:
            assert np.all(np.diff(s) <= 1e-6) and np.all(np.diff(x) >= -1e-15)
        i += n
    np.testing.assert_allclose(path.E_s, model.E_A + path.xi * (model.E_M - model.E_A),
                               rtol=1e-15)
    assert np.all((path.xi >= 0) & (path.xi <= 1))


def test_deterministic_and_independent_of_the_sampling():
    """Same path, same numbers (bit for bit); a monotone stretch sampled 10x finer gives
    the same state at the shared temperatures (1e-9 in xi: the model is algebraic along a
    branch, not integrated)."""
    model = recovery_model()
    segs = [(21.0, 110.0, 1.0), (110.0, 26.0, -1.0), (26.0, 90.0, 1.0)]
    a, b = _run(model, *segs), _run(model, *segs)
    assert np.array_equal(a.sigma_r, b.sigma_r) and np.array_equal(a.xi, b.xi)
    fine = _run(model, (21.0, 110.0, 0.1), (110.0, 26.0, -0.1), (26.0, 90.0, 0.1))
    np.testing.assert_allclose(fine.T[::10], a.T, atol=1e-9)
    np.testing.assert_allclose(fine.xi[::10], a.xi, atol=1e-9)
    assert np.ptp(a.xi) > 0.1


def test_bad_input():
    """Temperatures outside the table, prestrains outside the model, tables the model
    cannot follow: each refused, naming the field."""
    model = recovery_model()
    with pytest.raises(SmahcInputError, match="outside the recovery table"):
        initial_state(model, 20.0)
    with pytest.raises(SmahcInputError, match="T_path"):
        recovery_path(model, [30.0, 251.0])
    with pytest.raises(ConfigError, match="sma.prestrain"):
        recovery_model(prestrain=0.06)  # not covered by the 3 % / 5 % columns
    wide = RecoveryTable(T=(21.0, 100.0), prestrains=(0.03, 0.08),
                         stress=((0.0, 200e6), (0.0, 300e6)))
    with pytest.raises(ConfigError, match="eps_L"):
        calibrate(wide, builtin_modulus_table(), 0.07)
    steep = RecoveryTable(T=(21.0, 22.0, 100.0), prestrains=(0.03,),
                          stress=((0.0, 20e6, 200e6),))
    with pytest.raises(ConfigError, match="faster than C_A"):
        calibrate(steep, builtin_modulus_table(), 0.03)
    p = builtin_brinson_parameters()
    assert p.C_M == 8e6 and p.C_A == 13.8e6 and p.eps_L == 0.067


def test_random_histories_are_wiped_out_by_heating_past_them():
    """Any history below 110 C, then heating to 130 C: the state is the major heating
    branch's at 130 C (every inner loop closes on the way, 1e-9 in xi), and on the way
    ``xi`` stays in [0, 1], ``sigma_r`` non-negative, every step converged.

    Reference: :func:`initial_state` (monotonic heating), an independent path to the same
    state. Twelve seeded random histories of 2-7 reversals between 21 and 110 C.
    """
    model = recovery_model(prestrain=0.04)
    rng = np.random.default_rng(34)
    for _ in range(12):
        turns = np.r_[rng.uniform(60, 110), rng.uniform(21, 110, rng.integers(1, 7))]
        T = [21.0]
        for t in turns:
            t = float(np.round(t, 1))
            n = max(1, int(abs(t - T[-1]) / 1.5))
            T.extend(np.linspace(T[-1], t, n + 1)[1:].tolist())
        T.extend(np.linspace(T[-1], 130.0, 40)[1:].tolist())
        path = recovery_path(model, T)
        assert path.converged
        assert np.all((path.xi >= 0) & (path.xi <= 1)) and np.all(path.sigma_r >= 0)
        assert path.xi[-1] == pytest.approx(initial_state(model, 130.0).xi, abs=1e-9)
        assert path.final.minima == () and path.final.maxima == ()
