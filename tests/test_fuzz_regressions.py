"""Regression tests of the failures the fuzz suite found (issue 24; docs/reliability.md).

Each test names the fuzz target that found it and the input, shrunk.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

pytestmark = pytest.mark.fuzz


def test_onset_bisection_stops_at_float_resolution(monkeypatch):
    """cli: validate, ``--rtol 1e-300``: the bisection of
    :func:`solver.rom.simulate.time_domain_onset` looped forever once the bracket
    reached float resolution (``mid`` equal to an end). With a stand-in ``simulate``
    whose growth rate is ``lam - 500`` it now stops after at most ~60 halvings of
    [400, 600] (the float spacing near 500 is 1.1e-13: 2^-51 of the bracket), with
    the onset within one spacing of 500."""
    from solver.rom import simulate as sim

    def fake(rom, dT, lam, **kw):
        return types.SimpleNamespace(growth_rate=lam - 500.0, regime="stable")

    class Stepper:
        def __init__(self, *a, **k):
            pass

    monkeypatch.setattr(sim, "simulate", fake)
    monkeypatch.setattr("solver.rom.integrator.NewmarkStepper", Stepper)
    rom = types.SimpleNamespace(cubic_system=lambda: None, omega0=1.0)
    r = sim.time_domain_onset(rom, 0.0, 400.0, 600.0, rtol=1e-300)
    assert r.simulations <= 2 + 60
    assert abs(r.lambda_cr_time - 500.0) <= 2 * np.spacing(500.0)
