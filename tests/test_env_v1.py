"""``smahc/PanelFlutter-v1``: registration, determinism, the excitation's and the noise's
documented statistics (measured from long rollouts), domain randomisation, v0 unchanged.

Environments are tiny (4 x 4 mesh, a three-point flutter table dT = 0, 10, 20 C, T_max =
41 C), built once per session into a temporary cache.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.signal import welch

import smahc_env
from smahc_env.disturbance import (
    RANDOMIZATION_TEST,
    RANDOMIZATION_TRAIN,
    Excitation,
    area_weights,
    excitation_factor,
)
from smahc_env.env import PanelFlutterEnv
from smahc_env.layout import P_TAU
from smahc_env.observations import SC_TSPAN
from smahc_env.vector_env import PanelFlutterVectorEnv
from solver.errors import SmahcInputError

V1 = "smahc/PanelFlutter-v1"


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=0.5, cache=str(d))


def _v1(tiny, **kw):
    return PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, {**tiny, **kw}))


def _episode(env, seed, n=50):
    rng = np.random.default_rng(1)
    obs, info = env.reset(seed=seed)
    out = [obs]
    rews, infos = [], [info]
    for _ in range(n):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, 1))
        out.append(obs)
        rews.append(r)
        infos.append(info)
        if te or tr:
            break
    return np.array(out), np.array(rews), infos


def test_v1_is_registered_with_its_defaults_and_v0_is_unchanged():
    """v1: same entry points and time limit as v0, the excitation and the noise on by
    default (its registered kwargs); v0 registers no kwargs (published results stay)."""
    s1, s0 = gym.spec(V1), gym.spec("smahc/PanelFlutter-v0")
    assert s1.entry_point == s0.entry_point and s1.vector_entry_point == s0.vector_entry_point
    assert s1.max_episode_steps == s0.max_episode_steps == 400
    assert s1.kwargs == {"excitation": "default", "sensor_noise": "default"}
    assert not s0.kwargs
    assert smahc_env.DEFAULT_ENV_ID == V1
    with pytest.raises(SmahcInputError, match="env_id"):
        smahc_env.env_version_kwargs("smahc/PanelFlutter-v9")


def test_check_env_is_clean_on_v1(tiny):
    """Gymnasium's ``check_env`` passes without a warning on v1 (noise keeps the box)."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = _v1(tiny)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    env.close()


def test_v1_episodes_are_bit_identical_by_seed_and_differ_across_seeds(tiny):
    """Two environments reset with the same seed give the same observations, rewards and
    infos, bit for bit (the excitation and the noise come from ``np_random``); another
    seed gives other noise from the first observation on."""
    a, b = _v1(tiny), _v1(tiny)
    oa, ra, ia = _episode(a, 11)
    ob, rb, ib = _episode(b, 11)
    assert oa.tobytes() == ob.tobytes() and ra.tobytes() == rb.tobytes()
    assert [sorted(x.items()) for x in ia] == [sorted(x.items()) for x in ib]
    oc, _, _ = _episode(a, 12)
    assert not np.array_equal(oa[0], oc[0])


def test_v1_vector_env_equals_single_envs(tiny):
    """Sub-environment ``i`` of the native vector env (seed ``s + i``) is the single v1
    env reset with that seed: observations (with their noise) and rewards identical."""
    kw = smahc_env.env_version_kwargs(V1, tiny)
    venv = PanelFlutterVectorEnv(num_envs=3, **kw)
    obs, _ = venv.reset(seed=40)
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 1, (20, 3, 1))
    vo, vr = [obs], []
    for a in acts:
        o, r, *_ = venv.step(a)
        vo.append(o)
        vr.append(r)
    for i in range(3):
        env = PanelFlutterEnv(**kw)
        o, _ = env.reset(seed=40 + i)
        so, sr = [o], []
        for a in acts:
            o, r, *_ = env.step(a[i])
            so.append(o)
            sr.append(r)
        assert np.array_equal(np.array(so), np.array(vo)[:, i])
        assert np.array_equal(np.array(sr), np.array(vr)[:, i])


def test_sensor_noise_has_the_documented_variance_and_is_white(tiny):
    """Noise = the returned observation minus the kernel's clean one, over 20 episodes of
    50 steps (1020 instants x 3 sensors): std 1e-3 h on ``w/h`` and 1e-3 on the velocities,
    0.1 C on ``T`` and ``T_amb`` (``/ (T_max - T_ref)`` in the observation), each within
    6 % (the standard error of a std from 3000 draws is 1.3 %); lag-1 autocorrelation
    below 4/sqrt(n) (white); ``info["T_measured"] - info["T"]`` is the same noise in C."""
    env = _v1(tiny)
    core = env.unwrapped.core
    span = float(core.spec.scales[SC_TSPAN])
    diffs, tm = [], []
    for ep in range(20):
        obs, info = env.reset(seed=100 + ep)
        diffs.append(obs - core.obs[0])
        tm.append(info["T_measured"] - info["T"])
        for _ in range(50):
            obs, _, _, _, info = env.step(np.array([0.0]))
            diffs.append(obs.astype(np.float64) - core.obs[0])
            tm.append(info["T_measured"] - info["T"])
    d = np.array(diffs, dtype=np.float64)
    for cols, std in (((0, 1, 2), 1e-3), ((3, 4, 5), 1e-3), ((6, 7), 0.1 / span)):
        x = d[:, list(cols)].ravel()
        assert abs(x.std() / std - 1) < 0.06, (cols, x.std(), std)
        assert abs(x.mean()) < 4 * std / math.sqrt(x.size)
    assert np.all(d[:, 8] == 0.0)  # lambda is not noisy
    x = d[:, 0] - d[:, 0].mean()
    r1 = float(np.dot(x[1:], x[:-1]) / np.dot(x, x))
    assert abs(r1) < 4 / math.sqrt(x.size)
    tm = np.array(tm)
    assert abs(tm.std() / 0.1 - 1) < 0.1
    np.testing.assert_allclose(tm, d[:, 6] * span, atol=1e-5)  # float32 observation


def _kicks(env, episodes, seed0):
    core = env.unwrapped.core
    n = core.n_episode
    ks = []
    for ep in range(episodes):
        env.reset(seed=seed0 + ep)
        ks.append(core.SC[0, 2:, :n].T.copy())
    return np.array(ks)  # (episodes, n, N)


def test_excitation_has_the_documented_covariance_and_flat_spectrum(tiny):
    """The kicks the kernel adds (``SC`` rows 2.., 40 episodes of 4 s: 16000 kicks):

    * area-weighted nodal rms ``sqrt(E sum_n W_n (Phi dq')_n^2)`` = ``rms`` (0.05) within
      3 %; modal covariance = ``Sigma`` of the module (Frobenius, within 5 %);
    * white: Welch spectrum (segments of 64) flat at ``2 Delta`` per unit variance
      (within 8 % on average over the band, each bin within 25 %), lag-1 correlation
      below 4/sqrt(n).

    ``Sigma`` is recomputed here from its definition ``M^-1 Phi^T W Phi M^-1`` scaled to
    the rms (trapezoidal weights checked on their own: they integrate 1 and ``x^2``
    exactly on the unit square, 1 and 1/3)."""
    env = _v1(tiny, episode_time=4.0)
    rom = env.unwrapped.rom
    W = area_weights(*rom.w_nodes.shape[:2])
    ny1, nx1 = rom.w_nodes.shape[:2]
    X = np.tile(np.linspace(0, 1, nx1), ny1)
    assert abs(W.sum() - 1) < 1e-14 and abs(W @ X**2 - 1 / 3) < 0.02  # trapezoid: h^2/6
    K = _kicks(env, 40, 500)
    dq = K.reshape(-1, K.shape[2])
    Phi = rom.w_nodes.reshape(-1, rom.N)
    ms = float(np.mean(np.sum(W * (dq @ Phi.T) ** 2, axis=1)))
    assert abs(math.sqrt(ms) / 0.05 - 1) < 0.03
    Mi = np.linalg.inv(env.unwrapped.core.physics.MA[0])
    G = Mi @ (Phi.T @ (W[:, None] * Phi)) @ Mi.T
    G *= 0.05**2 / np.trace(Phi.T @ (W[:, None] * Phi) @ G)
    C = np.cov(dq.T)
    assert np.linalg.norm(C - G) / np.linalg.norm(G) < 0.05
    # whiteness of the standardised components (whitened by the factor)
    L = excitation_factor(rom.w_nodes, env.unwrapped.core.physics.MA[0], 0.05)
    U, s, Vt = np.linalg.svd(L)
    keep = s > 1e-8 * s[0]
    xi = (K @ U[:, keep]) / s[keep]  # (episodes, n, r): unit-variance components
    dt = 0.01
    f, P = welch(xi, fs=1 / dt, nperseg=64, axis=1)
    P = P.mean(axis=(0, 2))
    flat = 2 * dt
    assert abs(P[1:-1].mean() / flat - 1) < 0.08
    assert np.all(np.abs(P[1:-1] / flat - 1) < 0.25)
    x = xi[:, :, 0].ravel()
    r1 = float(np.mean(xi[:, 1:, :] * xi[:, :-1, :]))
    assert abs(r1) < 4 / math.sqrt(x.size)


def test_correlated_excitation_has_the_ar1_spectrum(tiny):
    """``correlation = 0.6``: the standardised kicks have lag-1 correlation 0.6 (within
    0.03) and the Welch spectrum ``Excitation.psd`` (the AR(1) formula, each bin within
    20 %, the mean ratio within 8 %)."""
    env = _v1(tiny, episode_time=4.0, excitation={"rms": 0.05, "correlation": 0.6})
    rom = env.unwrapped.rom
    L = excitation_factor(rom.w_nodes, env.unwrapped.core.physics.MA[0], 0.05)
    U, s, _ = np.linalg.svd(L)
    keep = s > 1e-8 * s[0]
    xi = (_kicks(env, 40, 900) @ U[:, keep]) / s[keep]
    r1 = float(np.mean(xi[:, 1:, :] * xi[:, :-1, :]) / np.mean(xi * xi))
    assert abs(r1 - 0.6) < 0.03
    f, P = welch(xi, fs=100.0, nperseg=64, axis=1)
    P = P.mean(axis=(0, 2))
    ref = Excitation(0.05, 0.6).psd(f, 0.01)
    assert np.all(np.abs(P[1:-1] / ref[1:-1] - 1) < 0.2)
    assert abs(np.mean(P[1:-1] / ref[1:-1]) - 1) < 0.08


def test_excited_stable_panel_moves_measurably_and_v0_decays(tiny):
    """Constant ``lambda = 0.5 lambda_ref`` (stable): under v1 the sensor motion about the
    static state stays measurable (rms above the 1e-3 h noise's tenth and below 0.05 h)
    over the second half of a 2 s episode, while v0 decays below 1e-6 h."""
    kw = dict(tiny, episode_time=2.0, scenario={"kind": "constant", "lam": 0.5})
    e1 = _v1(tiny, **{k: v for k, v in kw.items() if k not in tiny})
    e0 = PanelFlutterEnv(**kw)
    for env, lo, hi in ((e1, 1e-4, 0.05), (e0, 0.0, 1e-6)):
        env.reset(seed=3)
        m = []
        for _ in range(200):
            _, _, te, tr, info = env.step(np.array([-1.0]))
            m.append(info["motion"])
        rms = math.sqrt(float(np.mean(m[100:])))
        assert lo < rms < hi, (rms, lo, hi)


def test_domain_randomisation_draws_lag_and_offset_in_range(tiny):
    """``randomization="train-actuator"``: per episode ``tau`` in [1.2, 1.65] s (in the
    kernel's per-panel state) and ``T_amb`` shifted by an offset in [0, 2] C;
    ``"test-actuator"`` (1-1.6 s, 0-3 C) draws faster lags than any training one; same seed,
    same draw. (``"train"`` / ``"test"`` draw the same lag and offset and a panel on top,
    tests/test_env_family.py.)"""
    base = dict(tiny, scenario={"kind": "constant", "lam": 0.5, "T_amb": 21.0})
    taus, offs = [], []
    env = _v1(base, randomization="train-actuator")
    for s in range(30):
        _, info = env.reset(seed=s)
        taus.append(env.unwrapped.core.pan[0, P_TAU])
        offs.append(info["T_amb"] - 21.0)
    assert 1.2 <= min(taus) and max(taus) <= 1.65 and np.ptp(taus) > 0.3
    assert 0.0 <= min(offs) and max(offs) <= 2.0 and np.ptp(offs) > 1.0
    env.reset(seed=4)
    t4 = env.unwrapped.core.pan[0, P_TAU]
    env.reset(seed=4)
    assert env.unwrapped.core.pan[0, P_TAU] == t4
    assert RANDOMIZATION_TEST.thermal_tau[0] < RANDOMIZATION_TRAIN.thermal_tau[0]
    env = _v1(base, randomization="test-actuator")
    tt = []
    for s in range(40):
        env.reset(seed=s)
        tt.append(env.unwrapped.core.pan[0, P_TAU])
    assert min(tt) < 1.15 and max(tt) <= 1.6


def test_v1_knobs_reject_bad_input_naming_the_field(tiny):
    """Unknown presets, bad fields and mixing v0's ``disturbance`` with the excitation
    raise :class:`SmahcInputError` naming the field."""
    for kw, field in (({"excitation": "strong"}, "excitation"),
                      ({"excitation": {"rms": -1}}, "excitation.rms"),
                      ({"excitation": {"correlation": 1.0}}, "excitation.correlation"),
                      ({"sensor_noise": {"q": 1}}, "sensor_noise.q"),
                      ({"randomization": {"thermal_tau": (2, 1)}}, "randomization.thermal_tau"),
                      ({"excitation": "default", "disturbance": 0.1}, "excitation")):
        with pytest.raises(SmahcInputError) as ei:
            PanelFlutterEnv(**tiny, **kw)
        assert ei.value.field == field, (kw, ei.value.field)
