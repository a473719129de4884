"""Time-domain check of the stability intervals (issue 20): the cubic ROM (solver.rom, an
independent model of the same panel: 12 in-vacuo modes, exact cubic condensation) integrated
by Newmark at points inside and just outside the driver's intervals agrees with the
frequency-domain driver: a perturbation grows inside a flutter interval and decays outside,
and past a fold the panel leaves the branch (snap-through) while just before it it stays."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from solver.flutter import stability_along_lambda
from solver.model import build_model


@functools.cache
def _rom(tmp):
    from solver.rom.reduce import reduce_model

    return reduce_model(build_model("paper-plate"), 12, dT_grid=[0.0, 10.0, 20.0, 30.0, 40.0],
                        cache=tmp)


@pytest.fixture(scope="module")
def rom(tmp_path_factory):
    return _rom(str(tmp_path_factory.mktemp("rom")))


@pytest.mark.slow
def test_growth_inside_flutter_interval_decay_outside(rom):
    """paper-plate, dT = 0: the driver's damped flutter interval starts at lambda_d (measured
    539.7, open to 700). The ROM, from its static state plus a 1e-2 perturbation over 0.3 s:
    growth rate < 0 at 0.9 lambda_d and > 0 at 1.1 lambda_d (the ROM's own onset is within a
    few per cent of the FE one: tests of solver.rom)."""
    from solver.rom.simulate import simulate

    scan = stability_along_lambda(build_model("paper-plate"), 0.0, lam_max=700.0)
    damped = [i for i in scan.intervals if i.kind == "flutter" and i.criterion == "damped"]
    assert len(damped) == 1 and damped[0].end is None
    lam_d = damped[0].start
    below = simulate(rom, 0.0, 0.9 * lam_d, t_end=0.3)
    above = simulate(rom, 0.0, 1.1 * lam_d, t_end=0.3)
    assert below.status == "ok" and above.status == "ok"
    assert below.growth_rate < 0 < above.growth_rate, (below.growth_rate, above.growth_rate)
    assert above.regime == "flutter_lco"


@pytest.mark.slow
def test_snap_through_past_a_fold(rom):
    """paper-plate, dT = 30: the driver reports a fold at lambda_f (measured 138.51, no state
    beyond). The ROM's buckled branch (continued in lambda from its state at lambda = 0)
    converges at 0.95 lambda_f; started there with a 1e-3 perturbation at 0.95 lambda_f the
    panel stays within 0.05 h of it over 0.3 s, while started from the same state at 1.05
    lambda_f (past the fold) it moves away by more than 0.3 h: snap-through."""
    from solver.rom.simulate import simulate
    from solver.rom.static import rom_static_path, rom_static_state_at

    scan = stability_along_lambda(build_model("paper-plate"), 30.0, lam_max=300.0)
    folds = [i for i in scan.intervals if i.kind == "fold"]
    assert len(folds) == 1 and folds[0].end is None
    lam_f = folds[0].start
    st0, _ = rom_static_state_at(rom, 30.0, 0.0)
    lam_b = 0.95 * lam_f
    path = rom_static_path(rom, np.linspace(0.0, lam_b, 40), "lam", dT=30.0, q0=st0.q)
    qb = np.asarray(path.states[-1].q)
    assert path.states[-1].converged
    d = np.random.default_rng(0).standard_normal(rom.N)
    q0 = qb + 1e-3 * d / np.linalg.norm(d)
    wn = rom.w_nodes.reshape(-1, rom.N)

    def excursion(lam):
        r = simulate(rom, 30.0, lam, t_end=0.3, q0=q0, q_static=qb)
        assert r.status == "ok"
        return float(np.max(np.abs(r.q @ wn.T - wn @ qb)))

    assert excursion(lam_b) < 0.05
    assert excursion(1.05 * lam_f) > 0.3
