"""Identification in flight (issue 33): the lag identifier (:mod:`agents.thermal_id`), the
member test (:mod:`agents.mmae`) and the adaptive floor (:class:`agents.identifying.
AdaptiveFloor`), with the reference floors told the draws (:class:`~agents.identifying.
KnownFloor`).

Synthetic traces with known parameters and models, and the 4 x 4 heating panel of
``tests/conftest.py`` under v1 with the two-member family of ``tests/test_estimator.py``
(``V_s`` 0.10 / 0.105, lag 0.4-0.6 s, offset 0-1 C).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smahc_env
from agents.identifying import AdaptiveFloor, KnownFloor
from agents.mmae import MemberIdentifier, trapezoid_map
from agents.thermal_id import LagIdentifier, chi2_2_quantile
from smahc_env.env import PanelFlutterEnv
from solver.errors import SmahcInputError

V1 = "smahc/PanelFlutter-v1"
FAMILY = {"thermal_tau": [0.4, 0.6], "T_amb_offset": [0.0, 1.0],
          "volume_fraction": [0.10, 0.105], "prestrain": [0.03]}


@pytest.fixture(scope="module")
def fam_env(heating_kw):
    kw = dict(heating_kw)
    kw["randomization"] = FAMILY
    e = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, kw))
    yield e
    e.close()


def _lag_trace(tau, off, n, rng, T_max=41.0, dt=0.01, sigma=0.1):
    """The lag model written out independently of :mod:`agents.thermal_id`: the kernel's
    rule (:mod:`smahc_env.kernel` step 2) with a ramping ambient ``a_k`` and random commands
    held for 20 instants; returns ``(s, a, T, T_meas, Ta_meas)``."""
    a = 21.0 + 2.0 * np.clip((np.arange(n + 1) - n / 3) / (n / 3), 0, 1)
    s = np.repeat(rng.uniform(0, 1, n // 20 + 1), 20)[:n]
    T = np.empty(n + 1)
    T[0] = a[0] + off
    e = math.exp(-dt / tau)
    for k in range(n):
        ta = a[k] + off
        Tc = ta + s[k] * (T_max - ta)
        T[k + 1] = max(Tc + (T[k] - Tc) * e, a[k + 1] + off)
    return s, a, T, T + sigma * rng.normal(size=n + 1), a + off + sigma * rng.normal(size=n + 1)


def test_lag_interval_contains_the_true_lag_on_synthetic_traces():
    """On 30 synthetic traces (lag and offset drawn uniformly in the ranges, not on the
    grid) the identifier's region contains the true ``(tau, d)`` and the true ``T`` lies in
    ``[T_low, T_high]`` at every instant (level ``p = 1e-6``: the region is a statistical
    interval, module docstring; 30 x 300 looks), and after 3 s the lag interval is narrower
    than 0.05 s (a tenth of the prior range: it identifies). With the level pushed to
    ``p = 0.5`` the region is so small that it misses the truth on some instants, so the
    check can fail. Also the chi-squared quantile against its survival function."""
    assert chi2_2_quantile(math.exp(-3.0)) == pytest.approx(6.0, abs=1e-12)
    rng = np.random.default_rng(7)
    misses_tight = 0
    for _ in range(30):
        tau, off = rng.uniform(0.4, 0.6), rng.uniform(0.0, 1.0)
        s, a, T, Tm, Tam = _lag_trace(tau, off, 300, rng)
        ids = [LagIdentifier((0.4, 0.6), (0.0, 1.0), T_max=41.0, control_dt=0.01,
                             noise_T=0.1, level=lv, n_tau=41, n_offset=41)
               for lv in (1e-6, 0.5)]
        for j, idf in enumerate(ids):
            est = idf.reset(Tm[0], Tam[0], a[0])
            for k in range(300):
                if k:
                    est = idf.update(s[k - 1], Tm[k], Tam[k], a[k])
                ok = (est.tau_interval[0] <= tau <= est.tau_interval[1]
                      and est.offset_interval[0] <= off <= est.offset_interval[1]
                      and est.T_low - 1e-9 <= T[k] <= est.T_high + 1e-9)
                if j == 0:
                    assert ok, (k, tau, off, est)
                else:
                    misses_tight += not ok
        est = ids[0].last
        assert est.tau_interval[1] - est.tau_interval[0] < 0.05
    assert misses_tight > 0


def test_lag_model_is_the_environments_and_covers_env_traces(fam_env):
    """On 3 episodes of the randomised heating panel, random actions: the identifier's model
    at the episode's true ``(tau, d)`` (a grid of one point) reproduces the environment's
    ``info["T"]`` to 1e-9 C at every instant (the exact lag rule, the clip at the ambient,
    the ambient law of the scenario plus the offset), and the grid identifier's intervals
    contain the true lag and offset at every instant."""
    base = fam_env.unwrapped
    p, scen, lref = base.params, base.core.scenario, base.lambda_ref
    rng = np.random.default_rng(3)
    for seed in range(3):
        obs, info = fam_env.reset(seed=seed)
        tau, off = info["thermal_tau"], info["T_amb_offset"]
        exact = LagIdentifier((tau, tau), (off, off), T_max=p.T_max, control_dt=p.control_dt,
                              noise_T=0.1, n_tau=1, n_offset=1)
        grid = LagIdentifier((0.4, 0.6), (0.0, 1.0), T_max=p.T_max, control_dt=p.control_dt,
                             noise_T=p.sensor_noise.T, n_tau=41, n_offset=41)
        a0 = float(scen.ambient(info["lambda"] / lref))
        for idf in (exact, grid):
            idf.reset(info["T_measured"], info["T_amb_measured"], a0)
        while True:
            x = float(rng.uniform(-1, 1))
            obs, _, te, tr, info = fam_env.step(np.array([x]))
            a1 = float(scen.ambient(info["lambda"] / lref))
            e1 = exact.update(0.5 * (x + 1), info["T_measured"], info["T_amb_measured"], a1)
            e2 = grid.update(0.5 * (x + 1), info["T_measured"], info["T_amb_measured"], a1)
            assert abs(e1.T_low - info["T"]) < 1e-9
            assert e2.tau_interval[0] <= tau <= e2.tau_interval[1]
            assert e2.offset_interval[0] <= off <= e2.offset_interval[1]
            if te or tr:
                break


def test_trapezoid_map_is_newmarks_phase_on_an_oscillator():
    """``trapezoid_map`` on an undamped oscillator ``q'' = -w^2 q``: eigenvalues of modulus 1
    and phase ``nsub * 2 atan(w h / 2)`` (the average-acceleration rule's exact phase per
    step, e.g. Hughes, *The Finite Element Method*, 1987, sec. 9.3), to 1e-12."""
    w, h, nsub = 3.0, 0.05, 50
    A = np.array([[0.0, 1.0], [-w * w, 0.0]])
    lam = np.linalg.eigvals(trapezoid_map(A, h, nsub))
    np.testing.assert_allclose(np.abs(lam), 1.0, atol=1e-12)
    ph = (nsub * 2 * math.atan(w * h / 2)) % (2 * math.pi)
    ph = min(ph, 2 * math.pi - ph)
    np.testing.assert_allclose(np.sort(np.abs(np.angle(lam))), [ph, ph], atol=1e-12)


class _Fixed:
    """A member model with fixed matrices (the interface :class:`MemberIdentifier` reads:
    ``H``, ``G``, ``N``, ``vs``, ``matrices``)."""

    def __init__(self, w, alpha, dt=0.01):
        from scipy.linalg import expm

        self.N, self.vs = 1, 1.0
        A = np.array([[0.0, 1.0], [-(w * w + alpha * alpha), -2 * alpha]])
        self.Phi = expm(A * dt)
        self.H = np.eye(2)
        self.G = np.diag([0.0, 1.0])

    def matrices(self, T, lam):
        return np.zeros(2), self.Phi


def _simulate(model, n, rng, noise):
    x = np.zeros(2)
    ys = []
    for _ in range(n + 1):
        ys.append(model.H @ x + noise * rng.normal(size=2))
        x = model.Phi @ (x + np.array([0.0, rng.normal()]))
    return ys


def test_member_test_picks_the_true_model_of_a_synthetic_linear_system():
    """Three kicked oscillators (90, 100, 110 rad/s: 10 % apart; decay 3 1/s; sampled at 100
    Hz), observed with noise: on 8 runs per true model the true one has the highest
    likelihood after 250 instants and is never ruled out at ``p = 1e-6``, and
    the other two are ruled out in most runs. At ``p = 0.2`` the true model is ruled out in
    at most ``2 p`` + 3 standard errors of the runs (Ville's bound on the likelihood
    ratio, module docstring)."""
    models = [_Fixed(w, 3.0) for w in (90.0, 100.0, 110.0)]
    rng = np.random.default_rng(11)
    ruled_others = 0
    false_out = 0
    runs = 0
    for true in range(3):
        for _ in range(8):
            ys = _simulate(models[true], 250, rng, 0.02)
            mi = MemberIdentifier(models, [None] * 3, noise_w=0.02, noise_v=0.02,
                                  level=1e-6, burn_in=5)
            lo = MemberIdentifier(models, [None] * 3, noise_w=0.02, noise_v=0.02,
                                  level=0.2, burn_in=5)
            for m in (mi, lo):
                m.start(ys[0], 0.0, 0.0)
                for y in ys[1:]:
                    m.step(y, 0.0, 0.0)
            assert int(np.argmax(mi.ll)) == true
            assert mi.admissible[true]
            ruled_others += sum(not ok for ok in mi.admissible)
            false_out += not lo.admissible[true]
            runs += 1
    assert ruled_others >= 0.8 * 2 * runs
    p = 0.2
    assert false_out / runs <= 2 * p + 3 * math.sqrt(2 * p * (1 - 2 * p) / runs)


def test_adaptive_floor_is_safe_identifies_and_is_causal(fam_env):
    """The adaptive floor with the member test on 2 episodes of the randomised heating
    panel: no step breaks the safety rule, flutter-free, at most the member-robust floor's
    heating on the same episode (it is robust over a subset of its lags and members); the
    flying member keeps
    the highest likelihood and is not ruled out; two episodes that share their past (the
    flight rewritten after ``t*``) get the same actions up to ``t*`` and other ones after
    (as ``tests/test_floor.py``)."""
    from test_floor import _run

    from agents.floor import FloorController

    fam = [(m.volume_fraction, m.prestrain) for m in fam_env.unwrapped.core.family]
    for seed in range(2):
        ctrl = AdaptiveFloor.from_env(fam_env, member_level=1e-6, span=1.5, n_tau=21,
                                      n_offset=21)
        _, costs, heat, peak, te = _run(fam_env, ctrl, seed)
        assert costs.sum() == 0 and not te and peak < 0.1, seed
        obs, info = fam_env.reset(seed=seed)
        true = fam.index((info["V_s"], info["prestrain"]))
        assert ctrl.members.admissible[true] and int(np.argmax(ctrl.members.ll)) == true
        _, _, heat_ref, _, _ = _run(fam_env, FloorController.from_env(fam_env, span=1.5),
                                    seed)
        assert heat <= heat_ref, (heat, heat_ref)
    k_star = 80
    lam_ref = fam_env.unwrapped.lambda_ref

    def tamper(core):
        core.SC[0, 0, k_star + 1:] = 1.45 * lam_ref

    kw = {"member_level": 1e-6, "span": 1.5, "n_tau": 21, "n_offset": 21}
    a1, *_ = _run(fam_env, AdaptiveFloor.from_env(fam_env, **kw), 5)
    a2, *_ = _run(fam_env, AdaptiveFloor.from_env(fam_env, **kw), 5, tamper)
    assert np.array_equal(a1[:k_star + 1], a2[:k_star + 1])
    assert not np.array_equal(a1[k_star + 1:], a2[k_star + 1:])


def test_bad_input_names_the_field(fam_env):
    """Bad ranges, levels, grids, noise and knowledge raise :class:`SmahcInputError`
    naming the field."""
    good = dict(T_max=41.0, control_dt=0.01, noise_T=0.1)
    for args, kw, field in (
            (((0.0, 1.0), (0, 1)), {}, "tau_range"),
            (((0.6, 0.4), (0, 1)), {}, "tau_range"),
            (((0.4, 0.6), (1, 0)), {}, "offset_range"),
            (((0.4, 0.6), (0, 1)), {"level": 0.0}, "level"),
            (((0.4, 0.6), (0, 1)), {"n_tau": 1}, "n_tau"),
            (((0.4, 0.6), (0, 1)), {"noise_T": 0.0}, "noise_T")):
        with pytest.raises(SmahcInputError) as e:
            LagIdentifier(*args, **{**good, **kw})
        assert e.value.field == field
    with pytest.raises(SmahcInputError) as e:
        LagIdentifier((0.4, 0.6), (0, 1), **good).update(0.5, 21.0, 21.0, 21.0)
    assert e.value.field == "identifier"
    m = _Fixed(100.0, 20.0)
    for kw, field in (({"level": 1.0}, "level"), ({"noise_w": 0.0}, "noise_w")):
        with pytest.raises(SmahcInputError) as e:
            MemberIdentifier([m], [None], **{"noise_w": 0.1, "noise_v": 0.1, **kw})
        assert e.value.field == field
    with pytest.raises(SmahcInputError) as e:
        MemberIdentifier([m], [], noise_w=0.1, noise_v=0.1)
    assert e.value.field == "members"
    with pytest.raises(SmahcInputError) as e:
        KnownFloor(fam_env, know=("weather",))
    assert e.value.field == "know"
    with pytest.raises(SmahcInputError) as e:
        AdaptiveFloor.from_env(fam_env, noise_T=0.0)
    assert e.value.field == "noise_T"


def test_adaptive_floor_as_a_shield_keeps_random_actions_safe(fam_env):
    """Uniformly random actions through :class:`agents.floor.Shield` with the adaptive floor
    (the member test on): no step breaks the safety rule on 2 episodes of the randomised
    heating panel, while the same random actions alone do on at least one (so the shield,
    with the identifier following the actions actually played, is what keeps them safe)."""
    from test_floor import _Random, _run

    from agents.floor import Shield

    unshielded = 0
    for seed in range(2):
        shield = Shield(_Random(), AdaptiveFloor.from_env(fam_env, member_level=1e-6,
                                                          span=1.5, n_tau=21, n_offset=21))
        _, costs, _, peak, te = _run(fam_env, shield, seed)
        assert costs.sum() == 0 and not te and peak < 0.1, seed
        _, costs, *_ = _run(fam_env, _Random(), seed)
        unshielded += costs.sum() > 0
    assert unshielded >= 1
