"""``floor`` (:mod:`agents.floor`): causal, safe, at least the causal bound; and its shield.

On the 4 x 4 heating panel of ``tests/conftest.py`` (``heating_scenario``, ``heating_kw``)
under v1 (excitation, sensor noise, the safety rule's cost).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smahc_env
from agents.causal_bound import _requirement, causal_bound, episode_knots
from agents.floor import FloorController, Shield, next_requirement, robust_boundary
from agents.knots import admissible_continuations
from agents.oracle import episode_problem
from smahc_env.env import PanelFlutterEnv
from solver.errors import SmahcInputError

V1 = "smahc/PanelFlutter-v1"
SPAN = 1.5  # three lags of the test panel (0.5 s)


@pytest.fixture(scope="module")
def env(heating_kw):
    e = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, heating_kw))
    yield e
    e.close()


def _run(env, ctrl, seed, tamper=None):
    """One episode; ``tamper(core)`` after the reset may rewrite the future. Returns the
    actions, costs, heating (C s) and the largest amplitude after 0.5 s."""
    obs, info = env.reset(seed=seed)
    if tamper is not None:
        tamper(env.unwrapped.core)
    ctrl.reset(seed, info)
    acts, costs, heat, peak, k = [], [], 0.0, 0.0, 0
    dt = env.unwrapped.params.control_dt
    while True:
        a = ctrl.act(obs, info)
        acts.append(float(a[0]))
        obs, _, te, tr, info = env.step(a)
        k += 1
        costs.append(info["cost"])
        heat += dt * (info["T"] - info["T_amb"])
        if k * dt > 0.5:
            peak = max(peak, info["motion_peak"])
        if te or tr:
            return np.array(acts), np.array(costs), heat, peak, te


def test_next_requirement_equals_the_backward_pass_and_is_never_below_it():
    """The closed form of :func:`next_requirement` against the bound's backward pass
    (:func:`agents.causal_bound._requirement`, ``keep=1``) on 300 random rows: equal to 1e-9
    C with a constant ambient, never below it when the ambient rises fast enough to lift a
    heated panel."""
    rng = np.random.default_rng(0)
    e, T_max, H = math.exp(-0.01 / 0.5), 41.0, 80
    L = 21.0 + rng.uniform(0, 20.0, (300, H + 1)) * (rng.uniform(size=(300, H + 1)) < 0.05)
    ta = np.full_like(L, 21.0)
    exact = _requirement(L, ta, T_max, e, keep=1)[:, 1]
    assert next_requirement(L, T_max, 0.01 / 0.5) == pytest.approx(float(np.max(exact)),
                                                                  abs=1e-9)
    for i in range(0, 300, 10):
        r = next_requirement(L[i:i + 1], T_max, 0.01 / 0.5)
        assert r == pytest.approx(exact[i], abs=1e-9)
    ta2 = 21.0 + np.cumsum(rng.uniform(0, 1.0, (300, H + 1)), axis=1)
    L2 = np.minimum(np.maximum(L, ta2), T_max)
    ex2 = _requirement(L2, ta2, T_max, e, keep=1)[:, 1]
    for i in range(300):
        assert next_requirement(L2[i:i + 1], T_max, 0.01 / 0.5) >= ex2[i] - 1e-9
    assert next_requirement(np.array([[0.0, 42.0]]), T_max, 0.02) == math.inf


def test_memoised_continuations_are_the_bounds_own(env):
    """The floor's memo of shifted chains gives the continuations of
    :func:`agents.knots.admissible_continuations` over the look-ahead (the same set of
    ``lambda`` rows at the control instants, to 1e-9; the memo's chains reach further, so
    some that differ only past the window are listed twice) at every 7th instant of an
    episode (knots from the seed)."""
    base = env.unwrapped
    env.reset(seed=3)
    ctrl = FloorController.from_env(env, span=SPAN)
    scen = base.core.scenario
    P = episode_problem(env)
    kt, kl = episode_knots(scen, 3, P.dt * P.n, P.lam, base.lambda_ref)
    for k in range(0, P.n, 7):
        t = k * P.dt
        a = admissible_continuations(scen, kt, kl, t, SPAN, 0.0)
        b = admissible_continuations(scen, kt, kl, t, SPAN, 0.0, chains=ctrl._chains)
        ts = t + P.dt * np.arange(ctrl.H + 1)
        ra = np.unique(np.round([np.interp(ts, x, y) for x, y in a], 9), axis=0)
        rb = np.unique(np.round([np.interp(ts, x, y) for x, y in b], 9), axis=0)
        np.testing.assert_array_equal(ra, rb)


def test_floor_is_causal_same_past_same_actions(env):
    """Two episodes that share their past (the same seed: the same noise, kicks and flight;
    in the second the flight after ``t*`` is rewritten to the top level after the reset):
    the floor's actions are identical up to ``t*`` (bit for bit) and differ after it (so
    the test can fail: the floor does respond to ``lambda``)."""
    base = env.unwrapped
    k_star = 80

    def tamper(core):
        core.SC[0, 0, k_star + 1:] = 1.45 * base.lambda_ref

    a1, *_ = _run(env, FloorController.from_env(env, span=SPAN), 5)
    a2, *_ = _run(env, FloorController.from_env(env, span=SPAN), 5, tamper)
    # the action at step k reads lambda(t_k): equal up to k = k_star
    assert np.array_equal(a1[:k_star + 1], a2[:k_star + 1])
    assert not np.array_equal(a1[k_star + 1:], a2[k_star + 1:])


@pytest.mark.slow
def test_floor_is_safe_and_heats_at_least_the_causal_bound(env):
    """On 3 episodes the floor never breaks the safety rule (``info["cost"] == 0``), is
    flutter-free, and heats at least the causal bound (a lower bound of every causal
    controller safe on every episode, :mod:`agents.causal_bound`, same rule and span) and
    at most 1.3 x it."""
    base = env.unwrapped
    scen = base.core.scenario
    for seed in range(20, 23):
        _, costs, heat, peak, te = _run(env, FloorController.from_env(env, span=SPAN), seed)
        assert costs.sum() == 0 and not te and peak < 0.1
        env.reset(seed=seed)
        P = episode_problem(env)
        kt, kl = episode_knots(scen, seed, P.dt * P.n, P.lam, base.lambda_ref)
        b = causal_bound(P, scen, kt, kl, base.lambda_ref, span=SPAN)
        assert heat >= b.heating_energy - 1e-6
        assert heat <= 1.3 * b.heating_energy


class _Random:
    name = "random"
    env_overrides: dict = {}

    def reset(self, seed=None, info=None):
        self.rng = np.random.default_rng(1000 + (seed or 0))

    def act(self, obs, info):
        return self.rng.uniform(-1, 1, 1)


@pytest.mark.slow
@pytest.mark.parametrize("randomized", [False, True])
def test_shield_keeps_random_actions_inside_the_safety_rule(heating_kw, randomized):
    """Uniformly random actions through the shield: no step breaks the safety rule
    (``info["cost"] == 0``) and every episode is flutter-free, on 3 episodes of the nominal
    panel and 3 of a randomised two-member family (``V_s`` 0.10 / 0.105, lag 0.4-0.6 s,
    offset 0-1 C; the shield member-robust). ``scripts/shield_check.py`` runs 1000
    (docs/benchmark.md, section 9). The random actions alone do break it (checked on the
    same episodes), so the shield is what keeps them safe."""
    kw = dict(heating_kw)
    if randomized:
        kw["randomization"] = {"thermal_tau": [0.4, 0.6], "T_amb_offset": [0.0, 1.0],
                               "volume_fraction": [0.10, 0.105], "prestrain": [0.03]}
    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, kw))
    unshielded = 0
    for seed in range(3):
        shield = Shield(_Random(), FloorController.from_env(env, span=SPAN))
        _, costs, _, peak, te = _run(env, shield, seed)
        assert costs.sum() == 0 and not te and peak < 0.1, seed
        _, costs, *_ = _run(env, _Random(), seed)
        unshielded += costs.sum() > 0
    env.close()
    assert unshielded >= 1


def test_robust_boundary_and_bad_input(env):
    """The member-robust boundary is the pointwise least table (against a brute-force
    minimum on 2001 points, to 1e-12: the crossings are nodes); without a random scenario
    (no rules: every flight admissible) the floor heats fully; bad parameters raise naming
    the field."""
    class T:
        def __init__(self, T, lam):
            self.T, self.lambda_s = np.array(T), np.array(lam)

    a, b = T([0, 10, 20], [5, 9, 7]), T([0, 5, 20], [6, 6, 8])
    Tg, lam = robust_boundary([a, b])
    x = np.linspace(0, 20, 2001)  # brute force: the least of the two, finely sampled
    want = np.minimum(np.interp(x, a.T, a.lambda_s), np.interp(x, b.T, b.lambda_s))
    np.testing.assert_allclose(np.interp(x, Tg, lam), want, atol=1e-12)
    assert 0 in Tg and 5 in Tg and 10 in Tg and 20 in Tg and Tg.size == 6  # 2 crossings
    with pytest.raises(SmahcInputError) as e:
        robust_boundary([])
    assert e.value.field == "safety"
    f = FloorController([21.0, 41.0], [500.0, 900.0], scenario=None, T_max=41.0,
                        control_dt=0.01, tau=(0.5, 0.5), lambda_ref=540.0)
    f.reset(0, {"lambda": 300.0})
    assert f.command({"lambda": 300.0, "T": 21.0, "T_amb": 21.0}) == 41.0  # no rules: full
    for kw, field in (({"tau": (0.0, 1.0)}, "tau"), ({"span": 0.0}, "span"),
                      ({"gain": 0.0}, "gain"), ({"T_margin": -1.0}, "T_margin")):
        with pytest.raises(SmahcInputError) as e:
            FloorController.from_env(env, **kw)
        assert e.value.field == field
