"""The flutter-margin estimator (:mod:`agents.estimator`, the ``"damping"`` observation
feature), the identifying floor (:mod:`agents.identifying`) and shielded training
(:mod:`agents.shielded`).

On a synthetic sampled process with known poles, and on the 4 x 4 heating panel of
``tests/conftest.py`` under v1 with a two-member family (``V_s`` 0.10 / 0.105, as in
``tests/test_floor.py``, so the suite builds it once).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smahc_env
from agents.estimator import DampingEstimator, true_decay_rate
from smahc_env.env import PanelFlutterEnv
from smahc_env.observations import DAMPING_ITEM, damping_estimator
from solver.errors import SmahcInputError

V1 = "smahc/PanelFlutter-v1"
FAMILY = {"thermal_tau": [0.4, 0.6], "T_amb_offset": [0.0, 1.0],
          "volume_fraction": [0.10, 0.105], "prestrain": [0.03]}
OBS = ("sensors", "temperature", "lambda", DAMPING_ITEM)


def _sampled_modes(alphas, freqs, n, dt, rng, channels=6, noise=0.05):
    """``n`` instants of kicked damped oscillators sampled every ``dt`` (exact: ``x_{k+1} =
    Phi x_k + (0, kick)``, ``Phi = exp(A dt)`` per mode) seen by ``channels`` random mixes of
    their positions and velocities, plus white noise (relative to the rms)."""
    from scipy.linalg import expm

    blocks = []
    for a, f in zip(alphas, freqs, strict=True):
        w = 2 * math.pi * f
        blocks.append(expm(np.array([[0.0, 1.0], [-(a * a + w * w), -2 * a]]) * dt))
    m = len(blocks)
    x = np.zeros((m, 2))
    out = np.empty((n, 2 * m))
    for k in range(n):
        for j, B in enumerate(blocks):
            x[j] = B @ x[j] + np.array([0.0, rng.normal()])
        out[k] = x.ravel()
    mix = rng.normal(size=(2 * m, channels))
    y = out @ mix
    y /= y.std()
    return 1e-2 * (y + noise * rng.normal(size=y.shape))


def test_estimator_recovers_a_known_pole_through_aliasing():
    """Two kicked modes, decay rates 12 and 60 1/s, at 30 and 230 Hz (the second aliases
    to 30 Hz at the 100 Hz sampling), 6 noisy channels: the estimator of the ``"damping"``
    feature (AR(6), forgetting 0.99) finds the least-damped one. Reference: the exact
    ``alpha = 12`` of the simulated process. Tolerance: its mean over the last 1500 of 2000
    instants within 30 % (the relative standard deviation of a single estimate measured on
    the held-out members, docs/benchmark.md section 12; the mean's own spread is about 0.6
    1/s here, the rest is the bias of an AR fit to an ARMA process, measured -2.3 to +0.5
    1/s on two seeds). A heavily damped single mode (40 1/s) reads below its truth and well
    above 0: the AR fit's excess roots put a ceiling near 20 1/s (section 12), on the safe
    side."""
    rng = np.random.default_rng(7)
    y = _sampled_modes([12.0, 60.0], [30.0, 230.0], 2000, 0.01, rng)
    est = damping_estimator(3, 0.01)
    a = np.array([est.update(row).alpha for row in y])
    assert np.isnan(a[:15]).all()  # the warm-up reports nothing
    assert abs(np.mean(a[500:]) - 12.0) < 0.3 * 12.0
    assert est.feature() == pytest.approx(est.last.alpha * 0.01)
    est.reset()
    y2 = _sampled_modes([40.0], [70.0], 2000, 0.01, np.random.default_rng(8), noise=0.02)
    a2 = np.array([est.update(row).alpha for row in y2])
    assert 12.0 < np.mean(a2[500:]) < 40.0


def test_estimator_is_causal_and_bad_input():
    """The estimate at instant k depends only on the samples up to k: two sequences that
    share their first 300 samples give bit-identical estimates there and different ones
    after; non-finite samples are skipped; bad options raise naming the field."""
    rng = np.random.default_rng(3)
    y = _sampled_modes([15.0], [40.0], 600, 0.01, rng)
    z = y.copy()
    z[300:] = _sampled_modes([50.0], [40.0], 300, 0.01, np.random.default_rng(4))
    e1, e2 = damping_estimator(3, 0.01), damping_estimator(3, 0.01)
    a1 = np.array([e1.update(r).alpha for r in y])
    a2 = np.array([e2.update(r).alpha for r in z])
    np.testing.assert_array_equal(a1[:300], a2[:300])
    assert not np.array_equal(a1[300:], a2[300:])
    before = e1.last
    e1.update(np.full(6, np.nan))
    assert e1.last.alpha == before.alpha
    for kw, field in (({"order": 1}, "order"), ({"ff": 0.0}, "ff"), ({"warmup": 2}, "warmup"),
                      ({"scale": -1.0}, "scale")):
        with pytest.raises(SmahcInputError) as e:
            DampingEstimator(6, 0.01, **kw)
        assert e.value.field == field
    with pytest.raises(SmahcInputError) as e:
        DampingEstimator(0, 0.01)
    assert e.value.field == "n_sensors"


@pytest.fixture(scope="module")
def family_kw(heating_kw):
    kw = dict(heating_kw)
    kw["randomization"] = FAMILY
    return kw


@pytest.mark.slow
def test_feature_against_the_true_damping_on_two_members(family_kw):
    """The ``"damping"`` feature of the env against the linearisation's decay rate of the
    episode's own member (:func:`agents.estimator.true_decay_rate`, the linearisation of
    :mod:`smahc_env.safety`), a constant flight at 0.95 ``lambda_ref`` held at a constant
    command for 4 s, on episodes of both members: the mean estimate after 1 s within 10 1/s
    of the true ``alpha`` (3 standard deviations of a 300-instant mean measured on the
    held-out members, docs/benchmark.md section 12). Also: the first components are the
    default observation's, bit for bit, at every step; ``"damping"`` needs the sensors."""
    kw = dict(family_kw, episode_time=4.0, observation=OBS,
              scenario={"kind": "constant", "lam": 0.95, "T_amb": 21.0})
    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, kw))
    plain = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, dict(kw, observation=OBS[:-1])))
    seen: dict = {}
    for seed in range(12):
        o, info = env.reset(seed=seed)
        if seen.get(info["V_s"], 0) >= 2:
            continue
        p, _ = plain.reset(seed=seed)
        assert np.array_equal(o[:-1], p) and env.observation_space.shape[0] == p.size + 1
        ph = env.unwrapped.core.lane_physics(0)
        est = []
        for _ in range(400):
            o, *_, info = env.step(np.array([-0.5]))
            p, *_ = plain.step(np.array([-0.5]))
            assert np.array_equal(o[:-1], p)
            est.append(env.damping_estimator.last.alpha)
        truth = true_decay_rate(ph, info["T"], info["lambda"])
        mean = float(np.mean(est[100:]))
        assert truth > 10.0 and abs(mean - truth) < 10.0, (seed, truth, mean)
        assert o[-1] == pytest.approx(min(max(env.damping_estimator.feature(), 0.0), 10.0))
        seen[info["V_s"]] = seen.get(info["V_s"], 0) + 1
        if len(seen) == 2 and sum(seen.values()) >= 3:
            break
    env.close()
    plain.close()
    assert len(seen) == 2, seen  # both members
    with pytest.raises(SmahcInputError) as e:
        PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, dict(kw, observation=("lambda",
                                                                               DAMPING_ITEM))))
    assert e.value.field == "observation"


@pytest.mark.slow
def test_identifying_floor_is_safe_and_causal(family_kw):
    """The identifying floor on 2 episodes of the randomised heating panel (its random
    scenario): no step breaks the safety rule (``info["cost"] == 0``), flutter-free; it
    heats at most what the member-robust floor heats on the same episode (it keeps the
    least rule of a subset of the members) plus 1 %; and two episodes that share their past
    (the flight rewritten after ``t*``) get the same actions up to ``t*``."""
    from test_floor import _run

    from agents.floor import FloorController
    from agents.identifying import IdentifyingFloor

    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, family_kw))
    kw = {"span": 1.5, "fractions": (0.5, 0.9, 0.98, 1.0)}
    for seed in range(2):
        _, costs, heat, peak, te = _run(env, IdentifyingFloor.from_env(env, **kw), seed)
        assert costs.sum() == 0 and not te and peak < 0.1, seed
        _, _, heat_r, _, _ = _run(env, FloorController.from_env(env, span=1.5), seed)
        assert heat <= 1.01 * heat_r + 1e-9, (heat, heat_r)
    k_star = 80
    lam_ref = env.unwrapped.lambda_ref

    def tamper(core):
        core.SC[0, 0, k_star + 1:] = 1.45 * lam_ref

    a1, *_ = _run(env, IdentifyingFloor.from_env(env, **kw), 5)
    a2, *_ = _run(env, IdentifyingFloor.from_env(env, **kw), 5, tamper)
    assert np.array_equal(a1[:k_star + 1], a2[:k_star + 1])
    assert not np.array_equal(a1[k_star + 1:], a2[k_star + 1:])
    env.close()


@pytest.mark.slow
def test_shielded_training_smoke(family_kw, tmp_path):
    """A tiny SAC run with the shield in the loop and ``"damping"`` in the observation
    (:mod:`agents.shielded`, 400 control steps on 2 panels): the shield acts (it raises some
    of the untrained policy's actions), the policy sees one more component than the default
    observation, the saved agent records the shield and the feature, and, loaded and run
    through the ``Shield(agent, floor)`` it comes with on one episode, it keeps the safety
    rule."""
    pytest.importorskip("stable_baselines3")
    from agents.floor import FloorController, Shield
    from agents.saved import AgentSpec
    from agents.sb3 import build_train_env, load_train_config, train

    env_kw = dict(family_kw, observation=["sensors", "temperature", "lambda", DAMPING_ITEM])
    cfg = load_train_config(algo="sac", timesteps=400, n_envs=2, shield=True,
                            time_limit_minutes=None).replace(
        env=env_kw, eval={"freq": 0, "episodes": 0}, checkpoint={"freq": 0},
        algo_kwargs={"learning_starts": 20, "buffer_size": 2000, "batch_size": 32,
                     "gradient_steps": 1, "gamma": 0.98})
    venv = build_train_env(cfg)
    obs = venv.reset()
    assert obs.shape == (2, 6 + 2 + 1 + 1)  # sensors, T and T_amb, lambda, damping
    v = venv
    while not hasattr(v, "interventions"):
        v = v.venv
    for _ in range(20):
        venv.step(np.full((2, 1), -1.0, dtype=np.float32))
    assert v.interventions > 0
    venv.close()
    res = train(cfg, tmp_path / "run", progress=False)
    assert res.timesteps >= 400
    spec = AgentSpec.locate(str(tmp_path / "run" / "final"))
    assert DAMPING_ITEM in spec.observation and spec.meta["config"]["shield"] is True
    env = PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, dict(family_kw,
                                                                  observation=spec.observation)))
    from test_floor import _run

    shield = spec.controller(env)  # a shielded agent comes with its shield
    assert isinstance(shield, Shield) and isinstance(shield.floor, FloorController)
    _, costs, _, peak, te = _run(env, shield, 0)
    assert costs.sum() == 0 and not te and peak < 0.1
    env.close()
