"""Physics of ``PanelFlutter-v0`` checked against independent references.

* time domain (the environment's Newmark integration of the ROM) against the frequency
  domain (the FE damped flutter boundary of :mod:`smahc_env.flutter_table`, formulation
  sec. 6): decay below ``lambda_cr(T)``, growth into a limit cycle above it;
* the onset against the ROM's own eigen boundary (the average-acceleration rule keeps
  the imaginary axis: the onset does not depend on the step);
* the ROM boundary (12 modes) against the FE boundary (converged reference);
* the static state of a curved panel against :func:`solver.rom.static.rom_static_state`;
* the flutter table: published value, interpolation, cache validation;
* the default scenario's design claims (slow).

4 x 4 meshes (the 4 x 4 damped boundary is within 1 % of the 8 x 8 one: 545 vs 547 at
dT = 0, 922 vs 935 at dT = 20 C).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from smahc_env.env import PanelFlutterEnv
from smahc_env.flutter_table import (
    _MEMO,
    FlutterTable,
    FlutterTableWarning,
    flutter_table,
    rom_flutter_boundary,
)
from solver.errors import SmahcInputError


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=1.0, cache=str(d))


def _constant_run(kw, lam, T, n=100, seed=1, **extra):
    """Unheated run at fixed T (T_amb = T, action -1) and absolute lambda; motion per step."""
    env = PanelFlutterEnv(**{**kw, **extra, "scenario": {"kind": "constant", "lam": lam,
                                                          "T_amb": T, "relative": False}})
    env.reset(seed=seed)
    motion, amp, infos = [], [], []
    for _ in range(n):
        _, _, te, tr, info = env.step(np.array([-1.0], dtype=np.float32))
        motion.append(info["motion"])
        amp.append(info["amplitude"])
        infos.append(info)
        if te or tr:
            break
    return np.array(motion), np.array(amp), infos, env


# ----------------------------------------------------------------------------- time vs frequency
@pytest.mark.parametrize("T", [21.0, 41.0])
def test_perturbation_decays_below_and_grows_into_an_lco_above_the_fe_boundary(tiny, T):
    """At fixed T and lambda = f lambda_cr(T) (FE damped boundary from the table):
    f = 0.8 decays (mean-square motion falls by > 1e6 over 1 s), f = 1.2 and 1.5 grow
    (> 100x the first interval's mean square) into a settled limit cycle (rms over 0.8-1.0 s within
    5 % of 0.6-0.8 s) of bounded amplitude (< the 3 h limit), larger at 1.5 than at 1.2.
    Source: formulation secs. 6-7 (the growth rate changes sign at the damped boundary;
    the cubic terms bound the motion). Tolerance: the 12-mode ROM boundary is within 4 %
    of the FE one at 4 x 4 (test below; 6.5 % at 8 x 8), so 20 % either side is
    unambiguous."""
    env = PanelFlutterEnv(**tiny)
    lcr = env.flutter_table(T)
    assert np.isfinite(lcr)
    m08, *_ = _constant_run(tiny, 0.8 * lcr, T)
    assert m08[-5:].mean() < 1e-6 * m08[:5].mean()
    lco = {}
    for f in (1.2, 1.5):
        m, amp, infos, _ = _constant_run(tiny, f * lcr, T)
        assert len(m) == 100 and not any(i["regime"] == "diverged" for i in infos)
        assert infos[-1]["regime"] == "flutter"
        assert m[-20:].mean() > 100 * m[0]
        r1, r2 = math.sqrt(m[60:80].mean()), math.sqrt(m[80:100].mean())
        assert abs(r2 - r1) < 0.05 * r2
        assert amp.max() < 3.0
        lco[f] = r2
    assert lco[1.5] > lco[1.2]


@pytest.mark.parametrize("dt", [2e-4, 1e-4])
def test_onset_matches_the_rom_eigen_boundary_for_any_step(tiny, dt):
    """A 1e-4 h perturbation decays at 0.99 and grows at 1.01 times the ROM's own damped
    boundary (eigenvalues of Mq^-1 (K1 + lam Aq), bisected to 0.01): Newmark average
    acceleration is the trapezoidal rule, which maps the imaginary axis onto the unit
    circle, so the time-domain onset equals the eigen boundary for the default 0.2 ms step
    as for 0.1 ms (1 % bracket)."""
    env = PanelFlutterEnv(**tiny)
    lr = rom_flutter_boundary(env.rom, 0.0, tol=0.01)
    m_lo, *_ = _constant_run(tiny, 0.99 * lr, 21.0, n=40, perturbation=1e-4, dt=dt)
    m_hi, *_ = _constant_run(tiny, 1.01 * lr, 21.0, n=40, perturbation=1e-4, dt=dt)
    assert m_lo[-5:].mean() < 1e-3 * m_lo[:5].mean()
    assert m_hi[-5:].mean() > 1e3 * m_hi[:5].mean()


@pytest.mark.parametrize("dT", [0.0, 10.0, 20.0])
def test_default_rom_boundary_is_within_1_percent_of_the_fe_boundary(tiny, dT):
    """The default ROM (8 in-vacuo modes plus the FE critical flutter modes at dT = 0 and
    30 C): its damped boundary vs the FE damped boundary (the converged frequency-domain
    reference, formulation sec. 7); measured within 0.2 % at 8 x 8 over 0-40 C; tolerance
    1 % (the issue's "default N within 1 %")."""
    env = PanelFlutterEnv(**tiny)
    fe = env.flutter_table.at_dT(dT)
    rom = rom_flutter_boundary(env.rom, dT, tol=0.1)
    assert abs(rom - fe) / fe < 0.01


# ----------------------------------------------------------------------------- static state
@pytest.fixture(scope="session")
def shell_kw(tiny):
    """Curved SMAHC shell (H/h = 1): a nonzero aerostatic state. One-point table."""
    return dict(tiny, config="paper-smahc-shell-1", table={"dT": (0.0,)}, lambda_ref=500.0,
                perturbation=0.0, scenario={"kind": "constant", "lam": 0.5, "T_amb": 21.0})


def test_curved_panel_rests_at_the_rom_static_state(shell_kw):
    """Without perturbation the shell starts at q_s(dT, lambda) and stays there: q_s equals
    rom_static_state (1e-9), is not zero (aerostatic deflection of a curved panel), and the
    motion about it stays at round-off (< 1e-20 h^2)."""
    from solver.rom.static import rom_static_state

    motion, _, _, env = _constant_run(shell_kw, 250.0, 21.0, n=20)
    ref = rom_static_state(env.rom, 0.0, 250.0).q
    qs = env.core.X[0, 3]
    assert np.max(np.abs(ref)) > 1e-3
    np.testing.assert_allclose(qs, ref, atol=1e-9)
    assert np.max(motion) < 1e-20


def test_static_state_moves_with_temperature(shell_kw):
    """Heating at full command: after a step the kernel's q_s is the static state at the
    interval's held temperature (the mean of the exact exponential lag) and lambda, as
    rom_static_state gives it (1e-9). The panel tracks it quasi-statically (thermal time
    scale >> structural periods): the motion the reward measures, about q_s, is the ringing
    left by the zero-order hold's jumps of q_s (mean square about the squared jump delta^2
    of one interval: an undamped step response of amplitude delta), far below the squared
    shift of the static deflection itself (what a reward about the initial state would
    count): < 1e-2 of it after 30 intervals, and < 10 delta^2."""
    from solver.rom.static import rom_static_state

    env = PanelFlutterEnv(**shell_kw)
    env.reset(seed=0)
    S = env.core.spec.S
    ws0 = S @ env.core.X[0, 3]
    tau, d, T0, Tc = 2.0, 0.01, 21.0, 41.0
    motions, jumps = [], []
    for k in range(30):
        prev = S @ env.core.X[0, 3]
        _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
        motions.append(info["motion"])
        jumps.append(np.mean((S @ env.core.X[0, 3] - prev) ** 2))
        if k == 0:
            Th = Tc + (T0 - Tc) * tau / d * (1 - math.exp(-d / tau))
            ref = rom_static_state(env.rom, Th - 21.0, 250.0).q
            np.testing.assert_allclose(env.core.X[0, 3], ref, atol=1e-9)
    dws = np.mean((S @ env.core.X[0, 3] - ws0) ** 2)
    assert dws > 0
    assert max(motions) < 1e-2 * dws
    assert max(motions) < 10 * max(jumps)


# ----------------------------------------------------------------------------- flutter table
def test_unheated_boundary_matches_the_published_value(tiny):
    """lambda_cr at dT = 0 (clamped SMAHC plate, mu/M = 0.01): about 540 (independent Ritz
    calculation, spec/environment.md); 3 % tolerance. And the SMA effect: the boundary
    rises with heating above A_s (> 1.5x by dT = 20 C; environment.md: ~1000 near 40 C)."""
    table = PanelFlutterEnv(**tiny).flutter_table
    assert table.at_dT(0.0) == pytest.approx(540.0, rel=0.03)
    assert table.at_dT(20.0) > 1.5 * table.at_dT(0.0)
    assert table.status == ("flutter",) * 3


def _synthetic(dT, values):
    n = len(dT)
    nan = [math.nan] * n
    return FlutterTable("h", "x", "damped", 21.0, dT, values, values, nan, nan, nan,
                        ["flutter"] * n)


def test_table_interpolation_is_linear_and_never_extrapolates():
    """Linear between nodes (exact for a linear function), exact at nodes, NaN outside the
    grid and on intervals next to a NaN entry; __call__ takes absolute temperatures."""
    t = _synthetic([0.0, 10.0, 20.0, 30.0], [500.0, 700.0, 900.0, math.nan])
    assert t.at_dT(5.0) == 600.0 and t.at_dT(10.0) == 700.0 and t.at_dT(17.5) == 850.0
    assert math.isnan(t.at_dT(-0.1)) and math.isnan(t.at_dT(25.0))
    assert math.isnan(t.at_dT(31.0))
    assert t(36.0) == 800.0
    np.testing.assert_array_equal(t.at_dT(np.array([0.0, 20.0])), [500.0, 900.0])
    assert t.best_temperature() == (41.0, 900.0)


def test_table_cache_roundtrip_and_corrupt_file(tmp_path):
    """The cached JSON reloads to identical arrays; an edited file fails its checksum,
    warns and is recomputed (the same values)."""
    from solver.config import load_config, with_overrides

    cfg = with_overrides(load_config("paper-smahc-plate"), {"mesh.nx": 4, "mesh.ny": 4})
    t1 = flutter_table(cfg, [0.0], cache=tmp_path, lam_step=100.0, tol=2.0)
    files = list(tmp_path.glob("flutter-table-*.json"))
    assert len(files) == 1
    _MEMO.clear()
    t2 = flutter_table(cfg, [0.0], cache=tmp_path, lam_step=100.0, tol=2.0)
    assert t2.lambda_cr.tobytes() == t1.lambda_cr.tobytes() and t2.status == t1.status
    d = json.loads(files[0].read_text())
    d["lambda_cr"][0] = 1.0
    files[0].write_text(json.dumps(d))
    _MEMO.clear()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        t3 = flutter_table(cfg, [0.0], cache=tmp_path, lam_step=100.0, tol=2.0)
    assert any(issubclass(w.category, FlutterTableWarning) for w in rec)
    assert t3.lambda_cr[0] == t1.lambda_cr[0]
    _MEMO.clear()
    assert flutter_table(cfg, [0.0], cache=tmp_path, lam_step=100.0,
                         tol=2.0).lambda_cr[0] == t1.lambda_cr[0]


# ----------------------------------------------------------------------------- default scenario
@pytest.mark.slow
def test_default_scenario_design_claims(tmp_path_factory):
    """The default scenario (formulation of the task, scenarios module docstring), on the
    4 x 4 panel with the default T_max = 55 C: no heating flutters (sensor rms > 0.05 h
    over 0.1 s) in most of 12 episodes, full heating in none, a constant partial command
    (a = 0: T_cmd halfway between T_amb and T_max) in fewer than no heating."""
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    kw = dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, cache=str(d),
              table={"dT": tuple(np.arange(0.0, 36.0, 5.0))})
    env = PanelFlutterEnv(**kw)

    def fluttered(action, seed):
        env.reset(seed=seed)
        m = []
        for _ in range(400):
            _, _, te, tr, info = env.step(np.array([action], dtype=np.float32))
            m.append(info["motion"])
            if te or tr:
                break
        rms = np.sqrt(np.convolve(m, np.ones(10) / 10, "valid"))
        return bool(rms[20:].max() > 0.05)

    count = {a: sum(fluttered(a, s) for s in range(12)) for a in (-1.0, 1.0, 0.0)}
    assert count[-1.0] >= 8
    assert count[1.0] == 0
    assert count[0.0] < count[-1.0]


# ----------------------------------------------------------------------------- disturbance
def test_disturbance_keeps_a_stable_panel_moving_and_is_off_by_default(tiny):
    """Below the boundary (lambda = 0.6 lambda_cr(T_ref), unheated), started exactly at its
    static state (perturbation 0): without disturbance the panel never moves (motion 0 at
    every step; disturbance = 0 is the default's rollout bit for bit); with velocity kicks
    of 1e-3 (largest nodal (dw/dtau)/h) each interval it moves at a steady level (mean
    square over the last 20 intervals within 5x of the 20 before; observed 2e-10 h^2, rms
    1.4e-5 h: a kick of 1e-3 per unit tau moves modes of omega/omega0 ~ 30-50 by ~3e-5 h).
    At this amplitude the panel is linear (cubic terms ~1e-10 relative), so 10x the kicks
    give 100x the mean square (to 1e-4). Same seed, same kicks; another seed, others."""
    lam = 0.6 * PanelFlutterEnv(**tiny).flutter_table.at_dT(0.0)
    kw = dict(tiny, episode_time=1.0, perturbation=0.0)
    m0, _, _, _ = _constant_run(kw, lam, 21.0, n=100)
    m_off, _, _, _ = _constant_run(kw, lam, 21.0, n=100, disturbance=0.0)
    assert np.array_equal(m0, m_off) and not np.any(m0)
    m1, _, infos, _ = _constant_run(kw, lam, 21.0, n=100, disturbance=1e-3)
    assert len(m1) == 100 and not any(i["regime"] == "diverged" for i in infos)
    floor = m1[-20:].mean()
    assert 1e-12 < floor < 1e-8, floor
    assert 0.2 < floor / m1[-40:-20].mean() < 5.0
    m10, _, _, _ = _constant_run(kw, lam, 21.0, n=100, disturbance=1e-2)
    np.testing.assert_allclose(m10, 100.0 * m1, rtol=1e-4)
    m2, _, _, _ = _constant_run(kw, lam, 21.0, n=100, disturbance=1e-3)
    assert np.array_equal(m1, m2)
    m3, _, _, _ = _constant_run(kw, lam, 21.0, n=100, seed=2, disturbance=1e-3)
    assert not np.array_equal(m1, m3)


def test_disturbance_rejects_bad_values(tiny):
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(SmahcInputError, match="disturbance"):
            PanelFlutterEnv(**tiny, disturbance=bad)
