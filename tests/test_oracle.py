"""The oracle (:mod:`agents.oracle`): feasible in the environment, optimal, and its place in
the evaluation (``heating_over_oracle``).

Tiny panel (4 x 4 mesh, table at dT = 0, 10, 20 C, T_max = 41 C), thermal lag 0.5 s and a
random scenario whose climbs (to 1.15-1.45 ``lambda_ref``) need 26-36 C and whose
``T_amb`` rises from 21 to 23 C with ``lambda``: the least heating is neither zero nor
full.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.evaluate import FlutterCriteria, evaluate, make_env, run_episode
from agents.oracle import (
    HeatingProblem,
    OracleController,
    _walk_intervals,
    episode_problem,
    least_trajectory,
    play_lag,
    safe_intervals,
    solve_oracle,
)


@pytest.fixture(scope="module")
def kw(heating_kw):
    """The tiny heating panel (tests/conftest.py)."""
    return heating_kw


@pytest.fixture(scope="module")
def env(kw):
    e = make_env(kw)
    yield e
    e.close()


def _problem(env, seed):
    env.reset(seed=seed)
    return episode_problem(env)


def test_oracle_played_open_loop_never_exceeds_the_boundary(env):
    """Played open-loop in the environment (its own lag and clip), the oracle's commands
    give exactly the LP's temperatures (1e-9 C), never ``lambda > lambda_cr(T)`` at a
    control instant, and the evaluation's heating equals the LP's (1e-9 C s); the episodes
    heat (the bound is not trivially zero)."""
    ctrl = OracleController(env)
    for seed in (0, 1, 2):
        res = run_episode(env, ctrl, seed, keep_traces=True, oracle=True)
        o = ctrl.result
        assert o.feasible and o.max_violation == 0.0
        np.testing.assert_allclose(res.traces["T"], o.T[1:], rtol=0, atol=1e-9)
        assert res.time_beyond_lambda_cr == 0.0
        assert np.all(res.traces["lambda"] <= res.traces["lambda_cr"])
        assert abs(res.heating_energy - o.heating_energy) < 1e-9
        assert abs(res.heating_over_oracle - 1.0) < 1e-9
        assert o.heating_energy > 0.5


def test_oracle_equals_the_pointwise_least_trajectory(env):
    """The LP's optimum equals the independent pointwise-least trajectory (backward pass
    for the latest start of full heating, then cooling as fast as the lag allows, with
    the clip at ``T_amb``) within the LP's 1e-4 C raise of the lower ends (at most
    ``n dt 1e-4`` = 2e-4 C s), on 6 seeds."""
    for seed in range(6):
        P = _problem(env, seed)
        o = solve_oracle(P)
        Tg = least_trajectory(P)
        hg = P.dt * float(np.sum(Tg[1:] - P.T_amb[1:]))
        assert o.feasible
        assert hg - 1e-9 <= o.heating_energy <= hg + P.n * P.dt * 1e-4 + 1e-9, seed
        assert np.max(np.abs(o.T - Tg)) < 1e-3


def test_perturbed_feasible_trajectories_never_heat_less(env):
    """300 random perturbations of the oracle's commands per seed (sparse, both signs,
    up to 5 C), replayed through the exact lag: every one that stays safe at every
    instant heats at least as much as the oracle (1e-9 C s); some of those safe ones
    lowered a command somewhere (the test is not only of larger commands)."""
    rng = np.random.default_rng(0)
    lowered = 0
    for seed in (3, 4, 5):
        P = _problem(env, seed)
        o = solve_oracle(P)
        lo, hi = safe_intervals(P.T_grid, P.lcr_grid, P.lam, P.T_amb, P.T_max)
        safe_count = 0
        for _ in range(300):
            d = rng.normal(0.0, 2.5, P.n) * (rng.uniform(size=P.n) < 0.05)
            u = np.clip(o.T_cmd + d, P.T_amb[:-1], P.T_max)
            T = play_lag(P.T0, u, P.T_amb, P.dt, P.tau)
            if np.all(T[1:] >= lo[1:]) and np.all(T[1:] <= hi[1:]):
                safe_count += 1
                lowered += bool(np.any(u < o.T_cmd - 1e-6))
                assert P.dt * np.sum(T[1:] - P.T_amb[1:]) >= o.heating_energy - 1e-9
        assert safe_count > 0
    assert lowered > 0


def test_safe_intervals_vectorised_agrees_with_the_walk_and_a_linear_table():
    """The vectorised inverse (unimodal table) equals the walk along the table on 2000
    random levels and floors (1e-12 C, the same empty sets); on the linear table
    ``lambda_cr = 500 + 20 (T - 21)`` the lower end is ``21 + ((1 + m) lambda - 500)/20``
    and the upper end ``T_max``."""
    Tg = np.array([21.0, 26.0, 31.0, 36.0, 41.0, 46.0, 51.0, 56.0])
    Lg = np.array([547.0, 638.0, 755.0, 855.0, 935.0, 986.0, 1016.0, 1010.0])
    rng = np.random.default_rng(1)
    lam = rng.uniform(300, 1100, 2000)
    fl = rng.uniform(21, 30, 2000)
    for tmax in (41.0, 55.0):
        a = safe_intervals(Tg, Lg, lam, fl, tmax, 0.02)
        b = _walk_intervals(Tg, Lg, lam, fl, tmax, 0.02)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(np.isnan(x), np.isnan(y))
            assert np.nanmax(np.abs(x - y)) < 1e-12
    TL = np.array([21.0, 61.0])
    lo, hi = safe_intervals(TL, 500 + 20 * (TL - 21), np.array([600.0, 900.0]), 21.0, 55.0, 0.05)
    np.testing.assert_allclose(lo, 21 + (1.05 * np.array([600.0, 900.0]) - 500) / 20)
    np.testing.assert_allclose(hi, 55.0)


def test_an_episode_no_heating_can_keep_safe_is_reported_infeasible(kw):
    """``lambda`` = 3 ``lambda_ref``, above the table's highest boundary: the LP reports
    ``feasible=False`` with a positive violation (a plan is still returned)."""
    e = make_env({**kw, "scenario": {"kind": "constant", "lam": 3.0}})
    e.reset(seed=0)
    o = solve_oracle(episode_problem(e))
    assert not o.feasible and o.max_violation > 0.0 and o.T_cmd.shape == (e.unwrapped.core
                                                                           .n_episode,)
    e.close()


def test_lag_replay_is_the_closed_form_for_a_constant_command():
    """``play_lag`` with a constant command ``u`` from ``T0`` is ``u + (T0 - u) e^{-t/tau}``
    (1e-12), and never below ``T_amb``."""
    t = 0.01 * np.arange(101)
    T = play_lag(21.0, np.full(100, 41.0), np.full(101, 21.0), 0.01, 0.5)
    np.testing.assert_allclose(T, 41.0 + (21.0 - 41.0) * np.exp(-t / 0.5), rtol=0, atol=1e-12)
    T = play_lag(30.0, np.full(100, 21.0), np.linspace(21, 40, 101), 0.01, 0.5)
    assert np.all(T >= np.linspace(21, 40, 101) - 1e-12)


def test_evaluation_reports_heating_over_the_oracle(kw):
    """``evaluate`` adds the oracle's heating of every episode; ``heating_over_oracle`` is
    the mean of the per-episode ratios (recomputed here), >= 1 for ``max`` (which heats
    fully), and 1 for the oracle itself; the flutter-free interval is the Wilson one
    (for 3 of 3: ``[n/(n + z^2), 1]`` = [0.4385, 1], from the formula).

    ``max`` is flutter-free on all 3 episodes, by a comparison independent of the
    evaluation: the lag is monotone in its command, so full heating gives the highest
    temperature at every instant, and the table's ``lambda_cr(T)`` increases over
    ``[21, 41] C``; the oracle is feasible on these episodes, so ``max`` is never beyond
    the boundary either."""
    crit = FlutterCriteria(transient=0.3)
    r = evaluate("max", episodes=3, seed=0, env_kwargs=kw, criteria=crit,
                 env_id="smahc/PanelFlutter-v0")
    s = r.summary()
    ratios = [e.heating_energy / e.oracle_heating_energy for e in r.episodes]
    assert s["heating_over_oracle"] == pytest.approx(float(np.mean(ratios)), rel=1e-12)
    assert min(ratios) > 1.0
    assert s["oracle_heating_energy"] == pytest.approx(
        float(np.mean([e.oracle_heating_energy for e in r.episodes])))
    assert s["oracle_feasible_fraction"] == 1.0
    assert s["time_beyond_lambda_cr"] == 0.0 and s["flutter_free_fraction"] == 1.0
    z2 = 1.959963984540054 ** 2
    assert s["flutter_free_ci95"] == pytest.approx([3.0 / (3.0 + z2), 1.0], abs=1e-9)
    so = evaluate("oracle", episodes=2, seed=0, env_kwargs=kw, criteria=crit,
                  env_id="smahc/PanelFlutter-v0").summary()
    assert so["heating_over_oracle"] == pytest.approx(1.0, abs=1e-9)
    assert so["time_beyond_lambda_cr"] == 0.0
    assert math.isfinite(so["oracle_heating_energy"])


def test_problem_dataclass_decay():
    """``e = exp(-dt/tau)``, 0 without a lag."""
    P = HeatingProblem(21.0, np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(2), 41.0, 0.01, 2.0)
    assert P.decay == pytest.approx(math.exp(-0.005)) and P.n == 2
    assert HeatingProblem(21.0, np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(2), 41.0, 0.01,
                          0.0).decay == 0.0
