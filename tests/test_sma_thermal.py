"""The lumped thermal model of the SMA fibres (solver/sma_thermal.py).

References: an independent numerical integration (scipy's RK45 at rtol 1e-10), the
closed-form steady state, the closed-form single-node limit, and the definition of the
electrical energy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from solver.config import load_config, with_overrides
from solver.errors import SmahcInputError
from solver.sma_thermal import (
    builtin_thermal_parameters,
    lumped_thermal,
    power_for_target,
    run_activation,
    steady_power,
    thermal_step,
)


@pytest.fixture(scope="module")
def model():
    return lumped_thermal(load_config("paper-smahc-plate"))


def test_exact_step_matches_an_independent_integration(model):
    """Constant power from cold: the exact step equals RK45 (rtol 1e-10) to 1e-6 K, for one
    large step and for many small ones (the step is exact, so its size does not matter)."""
    m, P, Ta = model, 3000.0, 21.0

    def rhs(t, y):
        return [(P - m.G * (y[0] - y[1])) / m.C_f,
                (m.G * (y[0] - y[1]) - m.H * (y[1] - Ta)) / m.C_h]

    ref = solve_ivp(rhs, (0.0, 10.0), [Ta, Ta], rtol=1e-10, atol=1e-10, method="RK45").y[:, -1]
    one = thermal_step(m, Ta, Ta, P, Ta, 10.0)
    many = (Ta, Ta)
    for _ in range(400):
        many = thermal_step(m, *many, P, Ta, 0.025)
    assert np.allclose(one, ref, atol=1e-6) and np.allclose(many, ref, atol=1e-6)
    assert one[0] > one[1] > Ta


def test_steady_state_and_single_node_limit(model):
    """Steady state ``T_h = T_amb + P/H``, ``T_f = T_h + P/G`` (closed form); with a huge
    conductance the two nodes move together with the single time constant
    ``(C_f + C_h) / H`` (closed-form exponential, 1e-4 relative)."""
    m, P, Ta = model, 2000.0, 21.0
    Tf, Th = thermal_step(m, Ta, Ta, P, Ta, 1e5)
    assert Th == pytest.approx(Ta + P / m.H, rel=1e-12)
    assert Tf == pytest.approx(Ta + P / m.H + P / m.G, rel=1e-12)
    assert steady_power(m, Tf, Ta) == pytest.approx(P, rel=1e-12)
    from dataclasses import replace

    stiff = replace(m, G=1e9)
    tau = (m.C_f + m.C_h) / m.H
    Tf, Th = thermal_step(stiff, Ta, Ta, P, Ta, 20.0)
    expect = Ta + P / m.H * (1.0 - math.exp(-20.0 / tau))
    assert Tf == pytest.approx(expect, rel=1e-4) and Th == pytest.approx(expect, rel=1e-4)


def test_time_constants_and_parameters(model):
    """The built-in values give a fast fibre-host constant (below 1 s) and a host-air one
    of about 5 s (environment.md: a thermal lag of 1-5 s is realistic); the conductance is
    ``4 V_s h k_m / (r^2 ln(1/V_s))``."""
    p = builtin_thermal_parameters()
    assert p.c_s == 837.0 and p.rho_e == 8.0e-7
    fast, slow = model.time_constants
    assert 0.05 < fast < 1.0 and 3.0 < slow < 7.0
    r = 0.5 * p.d_s
    assert model.G == pytest.approx(4 * 0.1 * 0.0013 * p.k_m / (r * r * math.log(10.0)))
    with pytest.raises(SmahcInputError, match="sma"):
        lumped_thermal(load_config("paper-plate"))
    with pytest.raises(SmahcInputError, match="sma"):
        lumped_thermal(with_overrides(load_config("paper-smahc-plate"),
                                      {"sma.volume_fraction": 0.0}))


def test_activation_follows_targets_and_energy_is_the_power_integral(model):
    """The deadbeat power reaches a reachable target at the end of the step exactly
    (1e-9 K), saturates at ``P_max``, is zero when the target is below the free cooling
    (no active cooling); the energy is ``area sum P dt``."""
    m, Ta, dt = model, 21.0, 0.1
    P = power_for_target(m, Ta, Ta, 25.0, Ta, dt, 1e9)
    assert thermal_step(m, Ta, Ta, P, Ta, dt)[0] == pytest.approx(25.0, abs=1e-9)
    assert power_for_target(m, Ta, Ta, 200.0, Ta, dt, 5e3) == 5e3
    assert power_for_target(m, 80.0, 60.0, 30.0, Ta, dt, 5e3) == 0.0
    run = run_activation(m, np.r_[np.full(100, 60.0), np.full(100, 30.0)], dt, Ta, 1e5)
    assert run.energy_J == pytest.approx(m.area * dt * run.P.sum(), rel=1e-15)
    assert run.T_f[50] == pytest.approx(60.0, abs=1e-6)  # tracked once the target is reached
    k0 = int(np.argmax(np.abs(run.T_f - 60.0) < 1e-6))  # first step end on the target
    assert 0 < k0 < 20
    held = run.P[k0:100]
    # holding 60 C: P = G (60 - T_h) falls as the host warms, to the steady power
    ss = steady_power(m, 60.0, Ta)
    assert held[0] > 1.1 * ss and held[-1] == pytest.approx(ss, rel=1e-6)
    assert np.all(np.diff(held) < 1e-6 * ss) and np.all(held > ss * (1 - 1e-9))
    assert run.P[100] == 0.0  # the target drops to 30 C: the supply switches off
