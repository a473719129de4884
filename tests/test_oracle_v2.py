"""The v2 oracle (:mod:`agents.oracle_v2`): the DP against brute force, its grid's
convergence, its plans played by the plant itself.

The plant is the v2 actuator of ``paper-smahc-plate`` (:mod:`smahc_env.sma_plant`: the
lumped thermal model, the deadbeat heater bounded by 30 kW/m^2, Brinson's restrained
recovery). The boundary is a synthetic ``lambda_s(T, sigma_r) = 540 - 8 (T - 21) + 3.2
sigma_r / MPa`` (falls with the laminate's temperature, rises with the recovery stress, as
the 2-D table does): the claims tested here are about the DP given a boundary, not about
the boundary. The flight asks for ``lambda = 560`` after 0.1 s: with the laminate still at
21 C that needs ``sigma_r >= 6.25 MPa``, and a fibre heated to ~25 C keeps its stress
while it cools (the hysteresis), so the least energy is a short pulse, neither zero nor
full heating.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.oracle_v2 import V2Plant, enumerate_plans, play_plan, solve_dp

DT = 0.01
T_MAX = 55.0


def _boundary(T, sigma):
    return 540.0 - 8.0 * (T - 21.0) + 3.2 * sigma / 1e6


@pytest.fixture(scope="module")
def plant():
    from smahc_env.sma_plant import plant_params

    return V2Plant(plant_params("paper-smahc-plate"), _boundary)


def _episode(n, level=560.0, t_climb=0.1):
    t = DT * np.arange(n + 1)
    return np.where(t > t_climb + 1e-9, level, 450.0), np.full(n + 1, 21.0)


@pytest.fixture(scope="module")
def tiny(plant):
    """Four stages of 5 intervals, commands {off, full, T_f, T_f + 2 C} (171 distinct
    plans: at 21 C, ``T_f`` is off)."""
    lam, ta = _episode(20)
    s0 = plant.initial(21.0)
    kw = dict(offsets=(0.0, 2.0), hold=5)
    brute = {obj: enumerate_plans(plant, s0, lam, ta, DT, [21.0, T_MAX], T_MAX,
                                  objective=obj, **kw) for obj in ("energy", "heating")}
    return s0, lam, ta, kw, brute


def test_adapter_is_the_plant(plant):
    """``V2Plant.step`` (``plant_step`` on the recovery model with knots hashed once) equals
    :func:`smahc_env.sma_plant.plant_step` bit for bit along heating to 55 C, cooling below
    the martensite start line (``M_s + sigma_r / C_M`` = 24 C at 153 MPa) and reheating (an inner
    loop; the host cools in its 5 s time constant): the DP plays exactly the plant."""
    from smahc_env.sma_plant import plant_step

    cmds = [T_MAX] * 30 + [21.0] * 180 + [35.0] * 20  # 1.5 s, 9 s, 1 s at 50 ms
    ta = 21.0
    a = b = plant.initial(21.0)
    inner = False
    for u in cmds:
        a, pa = plant.step(a, u, ta, ta, 0.05)
        b, pb = plant_step(plant.params, b, u, ta, 0.05)
        assert (a.T_f, a.T_h, a.sma, pa) == (b.T_f, b.T_h, b.sma, pb)
        inner |= bool(b.sma.minima)
    assert inner, "the path should open an inner loop"


@pytest.mark.parametrize("objective", ["energy", "heating"])
def test_dp_equals_brute_force(plant, tiny, objective):
    """Without aggregation (cells 0) the DP's optimum equals the least objective of the
    brute-force enumeration (every distinct command sequence, 171 of them, played from the start
    by :func:`play_plan`, an independent path through the plant), to 1e-9 relative; with
    coarse cells (2 C, 1 C, 20 MPa, states merged) it is never below it (every DP plan is a
    real plan), and its plan is safe on replay."""
    s0, lam, ta, kw, brute = tiny
    best, arg, count = brute[objective]
    assert count > 100 and math.isfinite(best) and best > 0.0  # 171 distinct plans
    r = solve_dp(plant, s0, lam, ta, DT, [21.0, T_MAX], T_MAX, cells=(0.0, 0.0, 0.0),
                 objective=objective, **kw)
    val = r.energy_J if objective == "energy" else r.heating_Cs
    assert r.feasible and val == pytest.approx(best, rel=1e-9)
    coarse = solve_dp(plant, s0, lam, ta, DT, [21.0, T_MAX], T_MAX, cells=(2.0, 1.0, 20e6),
                      objective=objective, **kw)
    cval = coarse.energy_J if objective == "energy" else coarse.heating_Cs
    assert cval >= best * (1 - 1e-12)
    rep = play_plan(plant, s0, coarse.T_cmd, lam, ta, DT)
    assert rep["safe"]


def test_brute_force_optimum_is_a_pulse(tiny):
    """The tiny case is not trivial: the least-energy plan heats (no plan without heating is
    safe) and switches the heater off before the end (the stress held on cooling)."""
    *_, brute = tiny
    _, arg, _ = brute["energy"]
    assert max(arg) > 21.0 and arg[-1] == 21.0  # (21, 23, 21, 21): one pulse


def test_plan_safe_on_plant_step(plant):
    """The DP's least-energy plan over 0.6 s (3 stages of 0.2 s, cells 1 C, 0.5 C, 5 MPa),
    played by :func:`smahc_env.sma_plant.plant_step` itself: safe at every control
    instant, and its energy (sum of power x dt) is the DP's to 1e-9."""
    from smahc_env.sma_plant import plant_step

    lam, ta = _episode(60, level=600.0)
    s0 = plant.initial(21.0)
    r = solve_dp(plant, s0, lam, ta, DT, [21.0, T_MAX], T_MAX, offsets=(-1.0, 0.0, 1.0, 3.0),
                 hold=20, cells=(1.0, 0.5, 5e6))
    assert r.feasible and r.energy_J > 0
    s, E = s0, 0.0
    for k, u in enumerate(r.T_cmd):
        s, P = plant_step(plant.params, s, float(u), float(ta[k]), DT)
        E += P * DT
        assert _boundary(s.T_lam, s.sigma_r) >= lam[k + 1]
    assert E == pytest.approx(r.energy_J, rel=1e-9)


def test_grid_convergence(plant):
    """Halving the cells converges to the exhaustive optimum. A 0.3 s flight (450, 560 after
    0.1 s, 600 after 0.2 s), stages of 50 ms, commands {off, full, T_f - 1, T_f, T_f + 1}:
    the reference is the DP without aggregation (cells 0: every distinct plan, the brute
    force of :func:`test_dp_equals_brute_force`; 6452 plans, 348.6 J when enumerated
    directly). With cells ``(c, c/2, 5 c MPa)`` for ``c = 8, 4, 2, 1`` C the excess energy
    never rises as ``c`` halves, is never negative (upper bounds), is positive on the
    coarsest grid (the merge loses the better state: the test can fail) and zero at
    ``c = 1`` (measured: 80.0, 80.0, 75.2, 0 J)."""
    n = 30
    t = DT * np.arange(n + 1)
    lam = np.where(t > 0.2 + 1e-9, 600.0, np.where(t > 0.1 + 1e-9, 560.0, 450.0))
    ta = np.full(n + 1, 21.0)
    s0 = plant.initial(21.0)
    kw = dict(offsets=(-1.0, 0.0, 1.0), hold=5)
    ref = solve_dp(plant, s0, lam, ta, DT, [21.0, T_MAX], T_MAX, cells=(0.0, 0.0, 0.0), **kw)
    excess = []
    for c in (8.0, 4.0, 2.0, 1.0):
        r = solve_dp(plant, s0, lam, ta, DT, [21.0, T_MAX], T_MAX, cells=(c, c / 2, c * 5e6),
                     **kw)
        excess.append(r.energy_J - ref.energy_J)
    assert all(e >= -1e-9 for e in excess)
    assert all(b <= a + 1e-9 for a, b in zip(excess, excess[1:], strict=False))
    assert excess[0] > 1.0 and abs(excess[-1]) < 1e-9


@pytest.fixture(scope="module")
def env2(tmp_path_factory, heating_scenario):
    """The tiny v2 panel of tests/test_env_v2.py (4 x 4, table at dT = 0, 10, 20 C, columns
    every 50 MPa, ``T_max`` 41 C, the suite's shared cache) on the heating scenario of
    tests/conftest.py, episodes of 1 s."""
    from smahc_env.env_v2 import PanelFlutterV2Env

    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    e = PanelFlutterV2Env(config_overrides={"mesh.nx": 4, "mesh.ny": 4},
                          table={"dT": (0.0, 10.0, 20.0)}, T_max=41.0, episode_time=1.0,
                          cache=str(d), sigma_r_grid=(0.0, 50e6, 100e6, 150e6, 200e6),
                          scenario=heating_scenario)
    yield e
    e.close()


@pytest.mark.parametrize("seed", [4])
def test_oracle_safe_in_the_environment(env2, seed):
    """:class:`OracleV2Controller` played through ``smahc/PanelFlutter-v2`` itself (its
    step: the action's round trip, the heater off at ``a = -1``, the mean ambient, the
    boundary ``lambda_s(T_h, sigma_r)`` of its ``info["cost"]``): no step beyond the safety
    rule, and the episode's electrical energy (sum of ``info["electrical_energy"]``) and
    heating (``sum (T - T_amb) dt``) are the DP's to 1e-9 (the DP played the plant as the
    environment does)."""
    from agents.oracle_v2 import OracleV2Controller

    obs, info = env2.reset(seed=seed)
    ctrl = OracleV2Controller(env2, hold=10, cells=(2.0, 1.0, 10e6))
    ctrl.reset(seed, info)
    r = ctrl.result
    assert r.feasible and r.energy_J > 0.0  # the climb needs heat: not a trivial plan
    E = H = cost = 0.0
    dt = env2.params.control_dt
    while True:
        obs, _, te, tr, info = env2.step(ctrl.act(obs, info))
        E += info["electrical_energy"]
        H += dt * (info["T"] - info["T_amb"])
        cost += info["cost"]
        if te or tr:
            break
    assert tr and not te and cost == 0.0
    assert E == pytest.approx(r.energy_J, rel=1e-9, abs=1e-9)
    assert H == pytest.approx(r.heating_Cs, rel=1e-9, abs=1e-12)


def test_make_baseline_oracle_dispatches_on_v2(env2):
    """``make_baseline("oracle", env)`` gives the v2 dynamic program on v2 (v1's LP assumes a
    stress that retraces the heating curve), and still v1's LP oracle on v1."""
    import gymnasium as gym

    from agents.baselines import make_baseline
    from agents.oracle import OracleController
    from agents.oracle_v2 import OracleV2Controller

    assert isinstance(make_baseline("oracle", env2), OracleV2Controller)
    assert isinstance(make_baseline("oracle", gym.wrappers.TimeLimit(env2, 10)),
                      OracleV2Controller)
    from smahc_env.env import PanelFlutterEnv

    v1 = PanelFlutterEnv.__new__(PanelFlutterEnv)  # the type decides; no panel is built
    assert isinstance(make_baseline("oracle", v1), OracleController)


def test_held_stress_never_below_the_heating_table(plant):
    """The premise of docs/benchmark.md ("The causal bound and the floor on v2"): every
    branch of the model lies on or above the major heating branch, so along any plant
    history ``sigma_r >= sigma_table(T_h)`` whenever the fibres are not colder than the host
    (then v1's heating-curve boundary at ``T_h`` is inside v2's safe set). Random commands
    held 1 s (off, 30, 40, 55 C, hold) under an ambient drifting in 21-28 C, 3 x 80 steps of
    50 ms, and the cool-down of :func:`test_adapter_is_the_plant` (below the martensite
    start line, an inner loop); equality (0 MPa) is reached on the heating branch itself."""
    from smahc_env.sma_plant import plant_step
    from solver.materials import recovery_stress

    rng = np.random.default_rng(0)
    worst, n = math.inf, 0
    for _ in range(3):
        s, ta, u = plant.initial(21.0), 21.0, 21.0
        for k in range(80):
            if k % 20 == 0:
                u = float(rng.choice([21.0, 30.0, 40.0, 55.0, s.T_f]))
                ta = float(np.clip(ta + rng.normal(0.0, 1.5), 21.0, 28.0))
            s, _ = plant_step(plant.params, s, max(u, ta), ta, 0.05)
            if s.T_f >= s.T_h:
                n += 1
                worst = min(worst, s.sigma_r - float(recovery_stress(s.T_h, 0.03)))
    # and a cool-down through the martensite start line with an inner loop (as above)
    s = plant.initial(21.0)
    for u in [T_MAX] * 30 + [21.0] * 180 + [35.0] * 20:
        s, _ = plant_step(plant.params, s, u, 21.0, 0.05)
        if s.T_f >= s.T_h:
            n += 1
            worst = min(worst, s.sigma_r - float(recovery_stress(s.T_h, 0.03)))
    assert n > 300 and worst >= -1.0  # Pa: equality on the heating branch, to round-off
