"""The benchmark's safety rule (:mod:`smahc_env.safety`) and its per-step cost.

The random-vibration pieces are checked against the single-degree-of-freedom oscillator's
closed form and a Monte Carlo simulation; the panel's excited boundary against the
environment's own (nonlinear, Newmark) time integration; the cost against the rule
recomputed from the info. Panels are the 4 x 4 test panel of ``tests/conftest.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smahc_env
from smahc_env.env import PanelFlutterEnv
from smahc_env.safety import (
    SafetyRule,
    exceedance_probability,
    kicked_covariance,
    stationary_response,
)
from smahc_env.vector_env import PanelFlutterVectorEnv
from solver.errors import SmahcInputError

V1 = "smahc/PanelFlutter-v1"


def _sdof(omega, alpha):
    return np.array([[0.0, 1.0], [-omega**2, -2.0 * alpha]])


def test_kicked_sdof_variance_is_the_energy_balance_and_scales_as_one_over_damping():
    """SDOF ``x'' + 2 alpha x' + omega^2 x`` kicked by ``s xi`` every ``Delta``: the energy
    balance gives ``E[v^2] = s^2 / (4 alpha Delta)``, ``E[x^2] = E[v^2] / omega^2``
    (Crandall & Mark 1963, ch. 2, for white noise of the same energy input). With
    ``omega Delta = 0.05`` and ``alpha Delta = 1e-4`` the discrete kicks are that white
    noise to 1 %; tolerance 2 %. The rms grows as ``1 / sqrt(alpha)``: 4 x the damping,
    half the rms (2 %)."""
    s, om, dt = 0.3, 1.0, 0.05
    for alpha in (0.002, 0.008):
        sig, sv = kicked_covariance(_sdof(om, alpha), np.array([[s]]), np.eye(1), dt, phases=1)
        v2 = s * s / (4.0 * alpha * dt)
        assert sv[0] ** 2 == pytest.approx(v2, rel=0.02)
        assert sig[0] ** 2 == pytest.approx(v2 / om**2, rel=0.02)
    a1 = kicked_covariance(_sdof(om, 0.002), np.array([[s]]), np.eye(1), dt)[0][0]
    a4 = kicked_covariance(_sdof(om, 0.008), np.array([[s]]), np.eye(1), dt)[0][0]
    assert a1 / a4 == pytest.approx(2.0, rel=0.02)
    assert kicked_covariance(_sdof(om, -0.001), np.array([[s]]), np.eye(1), dt) == (None, None)


def test_rice_bound_is_above_a_monte_carlo_exceedance_and_not_vacuous():
    """Monte Carlo of the kicked SDOF (4000 runs from the stationary state, the response
    sampled 8 times per kick interval, exact ``exp(A t)`` propagation): the fraction of
    runs whose ``|x|`` exceeds ``a`` within ``T_e`` is at most the Rice-Poisson bound
    :func:`exceedance_probability` (plus 3 binomial standard deviations) and not 20 x below
    it (the bound is conservative, by the clumping of a narrow-band response's crossings
    and the kicks' broadband velocity, but it speaks of the same event)."""
    from scipy.linalg import expm

    om, alpha, dt, s = 1.0, 0.02, 0.5, 0.1
    A = _sdof(om, alpha)
    sig, sv = kicked_covariance(A, np.array([[s]]), np.eye(1), dt, phases=8)
    a = 3.2 * sig[0]
    Te = 200.0
    p_bound = exceedance_probability(sig, sv, a, Te)
    assert 0.05 < p_bound < 0.6
    rng = np.random.default_rng(7)
    runs, sub = 4000, 8
    E = expm(A * dt / sub)
    P = np.diag([sig[0] ** 2, sv[0] ** 2])  # start near stationary (burn-in below)
    x = rng.multivariate_normal(np.zeros(2), P, size=runs)
    for _ in range(int(10 / (alpha * dt))):  # burn-in: 10 relaxation times
        x[:, 1] += s * rng.standard_normal(runs)
        x = x @ np.linalg.matrix_power(E, sub).T
    hit = np.zeros(runs, dtype=bool)
    for _ in range(int(Te / dt)):
        x[:, 1] += s * rng.standard_normal(runs)
        for _ in range(sub):
            x = x @ E.T
            hit |= np.abs(x[:, 0]) > a
    p_mc = hit.mean()
    se = math.sqrt(max(p_mc * (1 - p_mc), 1e-4) / runs)
    assert p_mc <= p_bound + 3 * se
    assert p_mc >= p_bound / 20


@pytest.fixture(scope="module")
def v1_env(heating_kw):
    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, heating_kw))
    yield env
    env.close()


def test_excited_boundary_is_below_lambda_cr_and_the_bisection_brackets_the_rule(v1_env):
    """At every node of the rule on the 4 x 4 panel (its 3-node table refined to 1 C, 21
    nodes, the table's interpolation between): ``lambda_s <= lambda_cr``; where it is below
    (the bisection's nodes), ``p_e`` at ``lambda_s`` at most ``p = 1e-3`` and 0.5 % higher
    above it (bracketed, not clipped at the bracket's ends); where it is capped, ``p_e`` at
    ``lambda_cr`` itself at most ``p``; both kinds occur."""
    st = v1_env.unwrapped.safety_table
    core = v1_env.unwrapped.core
    ph = core.physics
    assert st.converged and st.rule == SafetyRule() and st.T.size == 21
    np.testing.assert_allclose(st.lambda_cr, np.interp(st.T, ph.table.T, ph.table.lambda_cr))
    dtau = ph.rom.omega0 * v1_env.unwrapped.params.control_dt
    Te = ph.rom.omega0 * st.exposure
    assert np.all(st.lambda_s <= st.lambda_cr) and np.all(st.lambda_s > 0.8 * st.lambda_cr)
    kinds = set()
    for T, ls, lcr in zip(st.T, st.lambda_s, st.lambda_cr, strict=True):
        dT = T - ph.table.T_ref
        s, sv = stationary_response(ph, dT, ls, core.spec.S, core._exc_L, dtau)
        assert exceedance_probability(s, sv, 0.1, Te) <= 1e-3
        if ls < lcr:
            kinds.add("bisected")
            s, sv = stationary_response(ph, dT, 1.005 * ls, core.spec.S, core._exc_L, dtau)
            assert exceedance_probability(s, sv, 0.1, Te) > 1e-3
        else:
            kinds.add("capped")
    assert kinds == {"bisected", "capped"}


def test_excited_response_on_the_rule_matches_the_time_integration(heating_kw):
    """The environment's own integration (nonlinear ROM, Newmark, the kicks of v1) held at
    ``dT = 0`` and ``lambda = lambda_s(T_amb)`` for 30 s: the sensor rms of ``w - w_s``
    sampled at the control instants (right after the kicks' interval: phase 1 of the
    interval) equals the linear Lyapunov prediction within 15 % (3000 samples of a
    response correlated over about ``1 / (2 alpha)``, some tens of intervals: a sampling
    error of about 10 %), and its largest amplitude stays below 0.1 h."""
    kw = dict(heating_kw)
    kw.update(episode_time=30.0, T_max=41.0, sensor_noise=None,
              scenario={"kind": "constant", "lam": 1.0, "T_amb": 21.0})
    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, kw))
    base = env.unwrapped
    st = base.safety_table
    lam_s = float(st.at(21.0))
    env.close()
    kw["scenario"] = {"kind": "constant", "lam": lam_s, "T_amb": 21.0, "relative": False}
    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, kw))
    base = env.unwrapped
    core = base.core
    env.reset(seed=3)
    S = core.spec.S
    qs, _ = core.physics.static_state(0.0, lam_s)
    ws = S @ qs
    w, peak = [], 0.0
    for k in range(3000):
        _, _, te, tr, info = env.step(np.array([-1.0]))
        assert not te
        if k >= 100:
            w.append(S @ core.X[0, 0] - ws)
            peak = max(peak, info["motion_peak"])
    env.close()
    rms = np.sqrt(np.mean(np.array(w) ** 2, axis=0))
    dtau = core.physics.rom.omega0 * base.params.control_dt
    sig, _ = stationary_response(core.physics, 0.0, lam_s, S, core._exc_L, dtau, phases=1)
    np.testing.assert_allclose(rms, sig, rtol=0.15)
    assert peak < 0.1


def test_cost_is_the_rule_recomputed_from_the_info_in_single_and_vector_envs(heating_kw):
    """``info["cost"]`` is 1 exactly when ``lambda > lambda_s(T)`` (``np.interp`` on the
    table, recomputed here) over random-action episodes that cross the rule both ways; the
    vector env's cost is the single env's, sub-environment by sub-environment; v0 has
    none."""
    kw = smahc_env.env_version_kwargs(V1, heating_kw)
    env = PanelFlutterEnv(**kw)
    st = env.unwrapped.safety_table
    rng = np.random.default_rng(5)
    costs = {0.0: 0, 1.0: 0}
    acts = rng.uniform(-1, 1, (200, 3, 1))
    single = []
    for i in range(3):
        _, info = env.reset(seed=70 + i)
        assert "cost" in info
        c = []
        for a in acts[:, i]:
            _, _, te, tr, info = env.step(a)
            want = 0.0 if info["lambda"] <= np.interp(info["T"], st.T, st.lambda_s) else 1.0
            assert info["cost"] == want
            costs[want] += 1
            c.append(info["cost"])
            if te or tr:
                break
        single.append(c)
    env.close()
    assert costs[0.0] > 10 and costs[1.0] > 10
    venv = PanelFlutterVectorEnv(num_envs=3, autoreset_mode="Disabled", **kw)
    venv.reset(seed=70)
    for k in range(min(len(c) for c in single)):
        _, _, _, _, info = venv.step(acts[k])
        assert info["cost"].tolist() == [single[i][k] for i in range(3)]
    venv.close()
    env0 = PanelFlutterEnv(**smahc_env.env_version_kwargs("smahc/PanelFlutter-v0", heating_kw))
    _, info = env0.reset(seed=1)
    assert "cost" not in env0.step(np.array([0.0]))[4] and env0.unwrapped.safety_table is None
    env0.close()


def test_safety_rule_rejects_bad_input_naming_the_field():
    for kw, field in (({"exceedance": 1.5}, "safety.exceedance"),
                      ({"amplitude_threshold": 0.0}, "safety.amplitude_threshold"),
                      ({"exposure": -1.0}, "safety.exposure"), ({"phases": 0}, "safety.phases")):
        with pytest.raises(SmahcInputError) as e:
            SafetyRule(**kw)
        assert e.value.field == field
