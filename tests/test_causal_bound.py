"""The causal lower bound (:mod:`agents.causal_bound`): admissible, exact where nothing is
uncertain, and below every controller that is safe on every episode.

Tiny heating panel of ``tests/conftest.py`` (4 x 4 mesh, table at dT = 0, 10, 20 C,
T_max = 41 C, lag 0.5 s, episodes of 2 s) and its random scenario.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.causal_bound import (
    _requirement,
    admissible_continuations,
    causal_bound,
    critical_lag,
    episode_knots,
    evaluate_bound,
)
from agents.evaluate import evaluate, make_env
from agents.mpc import MPCController
from agents.oracle import episode_problem, play_lag
from smahc_env.scenarios import RandomPiecewiseScenario, make_scenario
from solver.errors import SmahcInputError

#: the same scenario with every range of zero width: the future is known from the start
FIXED = {"kind": "random", "levels": [[1.4, 1.4], [0.7, 0.7]], "start": [0.8, 0.8],
         "first_hold": [0.5, 0.5], "hold": [0.3, 0.3], "ramp": [0.25, 0.25],
         "T_amb_range": [21.0, 23.0]}


@pytest.fixture(scope="module")
def kw(heating_kw):
    """The tiny heating panel (tests/conftest.py)."""
    return heating_kw


def _episode(env, seed):
    env.reset(seed=seed)
    base = env.unwrapped
    P = episode_problem(env)
    scen = base.core.scenario
    kt, kl = episode_knots(scen, seed, base.params.control_dt * base.core.n_episode, P.lam,
                           base.lambda_ref)
    return P, scen, kt, kl, base.lambda_ref


def _in(v, rng, tol=1e-9):
    return rng[0] - tol <= v <= rng[1] + tol


def _admissible(scen: RandomPiecewiseScenario, ts, ls) -> bool:
    """Independent reading of the scenario's draw rules (its docstring): start level in
    ``start``, first hold in ``first_hold``, then (ramp in ``ramp`` to a level in
    ``levels[i % n]``, hold in ``hold`` at that level) repeated."""
    ts, ls = list(ts), list(ls)
    if ts[0] != 0.0 or not _in(ls[0], scen.start) or ls[1] != ls[0]:
        return False
    if not _in(ts[1] - ts[0], scen.first_hold):
        return False
    i = 0
    for a in range(1, len(ts) - 2, 2):
        if not (_in(ts[a + 1] - ts[a], scen.ramp) and _in(ls[a + 1], scen.levels[i % 2])):
            return False
        if not (_in(ts[a + 2] - ts[a + 1], scen.hold) and ls[a + 2] == ls[a + 1]):
            return False
        i += 1
    return True


def test_continuations_are_admissible_and_agree_with_the_past(heating_scenario):
    """Every continuation built at an instant ``t`` follows the scenario's draw rules
    (checked by an independent reading of them, to 1e-9) and coincides with the episode's
    own profile on ``[0, t]`` (on a grid of 1 ms, to 1e-12), on 30 episodes x 8 instants;
    each reaches ``span`` past ``t``."""
    from gymnasium.utils import seeding

    scen = make_scenario(heating_scenario)
    checked = 0
    for seed in range(30):
        rng, _ = seeding.np_random(seed)
        kt, kl = scen.knots(rng, 4.0)
        assert _admissible(scen, kt, kl)
        for t in np.random.default_rng(seed).uniform(0.0, 3.5, 8):
            past = np.linspace(0.0, t, max(2, int(t / 1e-3)))
            for ts, ls in admissible_continuations(scen, kt, kl, float(t), span=1.5):
                assert _admissible(scen, ts, ls), (seed, t, ts, ls)
                assert np.allclose(np.interp(past, ts, ls), np.interp(past, kt, kl),
                                   rtol=0, atol=1e-12)
                assert ts[-1] >= t + 1.5 or np.array_equal(ts, kt)
                checked += 1
    assert checked > 1000


def test_requirement_equals_a_bisection_on_full_heating():
    """``_requirement`` (a backward pass) against bisection on ``T_0`` with full heating
    played forward through the clipped lag (:func:`agents.oracle.play_lag`): 200 random
    rows of floors and ambients, agreement to 1e-7 C."""
    rng = np.random.default_rng(3)
    T_max, dt, tau = 41.0, 0.01, 0.5
    e = math.exp(-dt / tau)
    m, H = 200, 60
    ta = 21.0 + np.cumsum(rng.uniform(-0.05, 0.1, (m, H + 1)), axis=1)
    L = ta + np.where(rng.random((m, H + 1)) < 0.2, rng.uniform(0, 12, (m, H + 1)), 0.0)
    R = _requirement(L, ta, T_max, e)
    for r in range(m):
        def ok(T0, r=r):
            T = play_lag(T0, np.full(H, T_max), ta[r], dt, tau)
            return bool(np.all(T[1:] >= L[r, 1:] - 1e-12))
        lo, hi = -200.0, T_max
        assert ok(hi)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if ok(mid) else (mid, hi)
        # below ambient the clip lifts the panel: any T0 that low is as good as ambient
        assert (R[r] <= -199.0 and lo < -199.0) or abs(R[r] - hi) < 1e-7, (r, R[r], hi)


def test_bound_equals_the_oracle_when_nothing_is_uncertain(kw):
    """With every range of the scenario of zero width the only admissible continuation is
    the episode itself: the bound is the oracle's heating (to 1e-9 C s) on 3 seeds."""
    env = make_env({**kw, "scenario": FIXED})
    try:
        for seed in (0, 1, 2):
            b = causal_bound(*_episode(env, seed))
            assert b.oracle_heating_energy > 0.5
            assert b.heating_energy == pytest.approx(b.oracle_heating_energy, abs=1e-9)
    finally:
        env.close()


def test_bound_is_below_controllers_safe_on_every_episode(kw):
    """An MPC whose prior climb dominates every admissible continuation (the scenario's
    steepest climb, 4.75 ``lambda_ref``/s, to its top level 1.45) is safe on every episode
    by construction; played in the environment it is never beyond ``lambda_cr`` here, and
    on every episode it heats at least the bound, which is at least the oracle's; so does
    ``max``. The bound is well above the oracle on these episodes (uncertainty costs)."""
    env = make_env(kw)
    try:
        bounds = [causal_bound(*_episode(env, s)) for s in range(6)]
        base = env.unwrapped
        mpc = MPCController.from_env(env, climb_rate=4.75, climb_level=1.45)
        del base
    finally:
        env.close()
    r_mpc = evaluate(mpc, episodes=6, seed=0, env_kwargs=kw)
    r_max = evaluate("max", episodes=6, seed=0, env_kwargs=kw)
    ratios = []
    for b, em, ex in zip(bounds, r_mpc.episodes, r_max.episodes, strict=True):
        assert b.heating_energy >= b.oracle_heating_energy - 1e-9
        assert em.time_beyond_lambda_cr == 0.0
        assert em.heating_energy >= b.heating_energy - 1e-6
        assert ex.heating_energy >= b.heating_energy - 1e-6
        assert em.oracle_heating_energy == pytest.approx(b.oracle_heating_energy, abs=1e-3)
        ratios.append(b.ratio)
    assert np.mean(ratios) > 1.2


def test_evaluate_bound_and_bad_input(kw):
    """``evaluate_bound`` on 2 episodes gives the per-episode bounds of ``causal_bound``
    (same seeds); a scenario that is not random gets ``None``, and ``causal_bound`` itself
    a one-line input error."""
    r = evaluate_bound(episodes=2, seed=5, env_kwargs=kw)
    env = make_env(kw)
    try:
        direct = [causal_bound(*_episode(env, s)).heating_energy for s in (5, 6)]
    finally:
        env.close()
    assert [e["heating_energy"] for e in r["per_episode"]] == pytest.approx(direct, abs=1e-12)
    assert r["heating_over_oracle"] >= 1.0
    assert evaluate_bound(episodes=1, env_kwargs={**kw, "scenario": "constant"}) is None
    env = make_env({**kw, "scenario": "constant"})
    try:
        env.reset(seed=0)
        with pytest.raises(SmahcInputError, match="scenario"):
            causal_bound(episode_problem(env), env.unwrapped.core.scenario, [0, 1], [1, 1],
                         1.0)
    finally:
        env.close()


def test_benchmark_reports_the_bound_row(kw, tmp_path):
    """``benchmark`` (random scenario) ends its table with the row ``causal bound``: its
    heating below that of ``max`` (safe on every episode) and at least the oracle's; the
    JSON carries it apart from the controllers; ``causal_bound=False`` leaves it out."""
    from agents.benchmark import CAUSAL_BOUND_ROW, benchmark

    d = benchmark(["max"], out_dir=tmp_path / "b", episodes=2, seed=3, env_kwargs=kw)
    assert set(d["controllers"]) == {"max"}
    cb = d["causal_bound"]
    assert 1.0 <= cb["heating_over_oracle"]
    assert cb["heating_energy"] <= d["controllers"]["max"]["heating_energy"]
    assert f"| {CAUSAL_BOUND_ROW} |" in (tmp_path / "b" / "benchmark.md").read_text()
    assert d["notes"] == []
    d = benchmark(["max"], out_dir=tmp_path / "c", episodes=1, seed=3, env_kwargs=kw,
                  causal_bound=False)
    assert "causal_bound" not in d and CAUSAL_BOUND_ROW not in d["table"]


def test_benchmark_says_which_episodes_the_bound_leaves_out(kw, tmp_path):
    """With a lag 3 x the tiny panel's (slower than its critical lag on these episodes) the
    bound leaves out the episodes no causal controller (or not even the oracle) can keep
    safe, and the benchmark says how many, in its JSON ``notes`` and in benchmark.md, with
    the counts of ``evaluate_bound``."""
    from agents.benchmark import benchmark

    d = benchmark(["max"], out_dir=tmp_path / "b", episodes=3, seed=0,
                  env_kwargs={**kw, "thermal_tau": 1.5})
    cb = d["causal_bound"]
    n_oracle = 3 - cb["feasible_episodes"]
    n_causal = cb["causally_infeasible_episodes"]
    assert n_oracle + n_causal > 0
    (note,) = d["notes"]
    assert f"over {3 - n_oracle - n_causal} of 3 episodes; on {n_causal} no causal" in note
    assert f"on {n_oracle} not even the oracle" in note
    assert note in (tmp_path / "b" / "benchmark.md").read_text()


def test_knot_tracker_rebuilds_the_past_from_the_samples(heating_scenario):
    """:class:`agents.knots.KnotTracker`, fed the profile's samples one by one (10 ms), has
    after every sample the episode's knots up to that instant (times to 1e-9 s, levels to
    1e-12), plus one continuing the segment in progress on the true profile (where no knot
    comes before the next sample), except for
    exactly one interval after each ramp start (pending); 20 episodes of 6 s."""
    from gymnasium.utils import seeding

    from agents.knots import KnotTracker

    scen = make_scenario(heating_scenario)
    dt = 0.01
    pendings = ramps = 0
    for seed in range(20):
        rng, _ = seeding.np_random(seed)
        kt, kl = scen.knots(rng, 6.0)
        t = dt * np.arange(601)
        x = np.interp(t, kt, kl)
        tr = KnotTracker(dt)
        tr.reset(x[0])
        for k in range(1, t.size):
            tr.update(t[k], x[k])
            got = tr.knots(t[k])
            past = int(np.searchsorted(kt, t[k], side="right"))  # knots at or before t_k
            if got is None:
                pendings += 1
                # a ramp started in (t_k-1, t_k]: the knot just passed is a hold's end
                assert past % 2 == 0 and t[k - 1] < kt[past - 1] <= t[k] + 1e-12
                continue
            ts, xs = got
            assert ts.size == past + 1
            assert np.allclose(ts[:-1], kt[:past], atol=1e-9, rtol=0)
            assert np.allclose(xs[:-1], kl[:past], atol=1e-12, rtol=0)
            if not np.any((kt > t[k]) & (kt <= t[k] + dt)):  # no knot before the next sample
                assert xs[-1] == pytest.approx(np.interp(t[k] + dt, kt, kl), abs=1e-9)
        ramps += int(np.sum((kt[1:] < 6.0) & (np.arange(1, kt.size) % 2 == 1)))
    assert pendings == ramps > 40


def test_structured_mpc_between_the_bound_and_the_envelope_mpc(kw):
    """``mpc-structure`` (the MPC forecasting the largest admissible continuation from the
    knots it infers) on 6 episodes of the tiny panel, with the envelope MPC's margin (3 %):
    never beyond ``lambda_cr`` and flutter-free wherever ``max`` is; on every episode it
    heats at least the causal bound and at most the MPC whose prior envelope dominates
    every continuation (its forecast is pointwise below that envelope); less in total.
    (With its default 1 % margin one of these episodes, seed 2, is never beyond
    ``lambda_cr`` but not flutter-free: so close to the damped boundary the excitation's
    response on this tiny panel passes the 0.1 h threshold.)"""
    from agents.mpc import StructuredMPC

    env = make_env(kw)
    try:
        bounds = [causal_bound(*_episode(env, s)).heating_energy for s in range(6)]
    finally:
        env.close()

    def structured(env):
        return StructuredMPC.from_env(env, margin=0.03)

    def envelope(env):
        return MPCController.from_env(env, climb_rate=4.75, climb_level=1.45)

    r_s = evaluate(structured, episodes=6, seed=0, env_kwargs=kw)
    r_e = evaluate(envelope, episodes=6, seed=0, env_kwargs=kw)
    r_x = evaluate("max", episodes=6, seed=0, env_kwargs=kw)
    assert any(ex.flutter_free for ex in r_x.episodes)  # the implication has a premise
    for b, es, ee, ex in zip(bounds, r_s.episodes, r_e.episodes, r_x.episodes, strict=True):
        assert es.time_beyond_lambda_cr == 0.0
        assert es.flutter_free or not ex.flutter_free
        assert b - 1e-6 <= es.heating_energy <= ee.heating_energy + 1e-6
    assert sum(e.heating_energy for e in r_s.episodes) < sum(e.heating_energy
                                                            for e in r_e.episodes)
    env = make_env(kw)
    try:
        with pytest.raises(SmahcInputError, match="margin"):
            StructuredMPC.from_env(env, margin=-1.0)
    finally:
        env.close()


def test_evaluate_bound_leaves_out_episodes_nobody_can_keep_safe(kw):
    """With ``T_max`` too low for the climbs even the oracle is infeasible: the bound
    leaves those episodes out (``feasible_episodes``) and does not fail."""
    r = evaluate_bound(episodes=2, seed=0, env_kwargs={**kw, "T_max": 22.5})
    assert r["feasible_episodes"] < 2
    bad = [e for e in r["per_episode"] if not math.isfinite(e["oracle_heating_energy"])]
    assert len(bad) == 2 - r["feasible_episodes"]
    assert all(math.isnan(e["heating_energy"]) for e in bad)


def test_critical_lag_separates_feasible_from_causally_infeasible_lags(kw):
    """``critical_lag`` (full heating along one explicit continuation, the earliest and
    steepest first climb, bisected on the lag) against the bound's own continuations
    (:func:`admissible_continuations` at every instant): on 3 episodes, with the episode's
    start level, a lag 3 % below the critical one gives a finite bound and a lag 5 % above
    it an infinite one (no causal controller safe against every continuation)."""
    env = make_env(kw)
    try:
        base = env.unwrapped
        p = base.params
        duration = p.control_dt * base.core.n_episode
        tab = base.flutter_table
        crit = {}
        for seed in (0, 1, 2):
            P, scen, kt, kl, lam_ref = _episode(env, seed)
            crit[seed] = critical_lag(tab.T, tab.lambda_cr, scen, duration, p.control_dt,
                                      lam_ref, p.T_max, [kl[0]])
    finally:
        env.close()
    assert all(0.05 < tc < 10.0 for tc in crit.values()), crit
    for seed, tc in crit.items():
        for factor, finite in ((0.97, True), (1.05, False)):
            e = make_env({**kw, "thermal_tau": factor * tc})
            try:
                b = causal_bound(*_episode(e, seed))
            finally:
                e.close()
            assert math.isfinite(b.heating_energy) is finite, (seed, factor, tc)
