"""The receding-horizon MPC (:mod:`agents.mpc`): safety against ``max``, the perfect-forecast
limit (the oracle), the causal forecast.

Tiny panel (4 x 4 mesh, table at dT = 0, 10, 20 C, T_max = 41 C), thermal lag 0.5 s; the
scenario of ``test_oracle`` (climbs to 1.15-1.45 ``lambda_ref``).
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.evaluate import FlutterCriteria, evaluate, make_env, run_episode
from agents.mpc import MPCController
from agents.oracle import episode_problem, solve_oracle
from solver.errors import SmahcInputError

CRIT = FlutterCriteria(transient=0.3)


@pytest.fixture(scope="module")
def kw(heating_kw):
    """The tiny heating panel (tests/conftest.py)."""
    return heating_kw


def test_mpc_is_never_less_safe_than_max(kw):
    """On v1 (excitation and sensor noise), 4 episodes: the MPC (its defaults: the prior
    climb at the scenario's steepest rate to the top level, margin 3 %) is flutter-free
    wherever ``max`` is, is never longer beyond ``lambda_cr`` than ``max`` plus one
    control interval, and heats less than ``max``; ``none`` flutters (the test has teeth:
    the climbs need heating)."""
    kw1 = {**kw, "scenario": {**kw["scenario"], "levels": [[1.3, 1.45], [0.5, 1.0]]}}
    res = {c: evaluate(c, episodes=4, seed=10, env_kwargs=kw1, criteria=CRIT)
           for c in ("none", "max", "mpc")}
    assert res["none"].summary()["flutter_free_fraction"] < 1.0
    # the implication below is not vacuous: max (full heating) is flutter-free on all 4
    assert all(ex.flutter_free for ex in res["max"].episodes)
    for em, ex in zip(res["mpc"].episodes, res["max"].episodes, strict=True):
        assert em.flutter_free or not ex.flutter_free, em.seed
        assert em.time_beyond_lambda_cr <= ex.time_beyond_lambda_cr + 0.01 + 1e-12
        assert em.heating_energy < ex.heating_energy


@pytest.mark.parametrize("fast", [True, False])
def test_mpc_with_a_perfect_forecast_over_the_episode_is_the_oracle(kw, fast):
    """Principle of optimality: with the true future, a horizon covering the episode, no
    margin, replanning every interval and no noise (v0), the receding-horizon plan is the
    oracle's: the same heating within 1e-3 C s and the temperatures within 1e-3 C, on 2
    seeds (the first solution already is the oracle's LP; the later ones re-solve its
    tails). Both solvers of the plan: the closed form (``fast``) and HiGHS."""
    env = make_env({**kw, "episode_time": 1.0})
    for seed in (0, 1):
        ctrl = MPCController.from_env(env, perfect=True, horizon=1.0, replan=1, margin=0.0,
                                      fast=fast)
        res = run_episode(env, ctrl, seed, keep_traces=True)
        env.reset(seed=seed)
        o = solve_oracle(episode_problem(env))
        assert abs(res.heating_energy - o.heating_energy) < 1e-3, seed
        np.testing.assert_allclose(res.traces["T"], o.T[1:], atol=1e-3)
        assert res.time_beyond_lambda_cr == 0.0
    env.close()


def test_causal_forecast_is_the_envelope():
    """``lambda_hat(s) = max(lambda + max(rate, 0) s, min(lambda + r s, lambda_env))``:
    checked by hand at three times; a falling ``lambda`` is not extrapolated; ``T_amb`` is
    held."""
    c = MPCController(np.array([21.0, 61.0]), np.array([500.0, 1300.0]), T_max=55.0,
                      control_dt=0.01, thermal_tau=2.0, lambda_ref=500.0, horizon=1.0,
                      climb_rate=1.0, climb_level=1.5)
    lam, ta = c.forecast(400.0, 1000.0, 24.0)  # measured climb: 2 lambda_ref per s
    assert lam.shape == (101,) and np.all(ta == 24.0)
    assert lam[0] == 400.0 and lam[10] == pytest.approx(500.0)  # 0.1 s: 400 + 100 vs 450
    assert lam[10] == pytest.approx(max(400 + 1000 * 0.1, min(400 + 500 * 0.1, 750)))
    assert lam[100] == pytest.approx(1400.0)
    lam, _ = c.forecast(400.0, -1000.0, 24.0)
    assert lam[20] == pytest.approx(500.0) and lam[100] == pytest.approx(750.0)


def test_mpc_rejects_bad_parameters():
    """Non-positive horizon, negative margin, a fractional ``replan`` or a perfect forecast
    without the environment raise :class:`SmahcInputError` naming the field."""
    base = dict(T_max=55.0, control_dt=0.01, thermal_tau=2.0, lambda_ref=500.0)
    T, L = np.array([21.0, 61.0]), np.array([500.0, 1300.0])
    for extra, field in (({"horizon": 0.0}, "horizon"), ({"margin": -0.1}, "margin"),
                         ({"replan": 1.5}, "replan"), ({"perfect": True}, "perfect")):
        with pytest.raises(SmahcInputError) as ei:
            MPCController(T, L, **base, **extra)
        assert ei.value.field == field
