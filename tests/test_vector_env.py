"""The native vector environment and the stable-baselines3 adapter
(:mod:`smahc_env.vector_env`, :mod:`smahc_env.sb3`).

The central claim: the vector environment equals ``N`` single environments reset with
seeds ``seed + i``, step for step and bit for bit, autoreset included. Small 4 x 4
panels, short episodes (some end by the time limit, some by the structural limit).
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import smahc_env  # noqa: F401
from smahc_env.layout import INFO_KEYS
from smahc_env.vector_env import PanelFlutterVectorEnv
from solver.errors import SmahcInputError

ENV_ID = "smahc/PanelFlutter-v0"


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=0.5, cache=str(d))


@pytest.fixture(scope="session")
def mixed(tiny):
    """Episodes ending both ways: lambda at 0.9-1.6 lambda_ref (flutter grows past the
    limit 0.5 within about 0.1 s, or not, depending on the level and the heating) and
    0.15 s episodes."""
    return dict(tiny, scenario={"kind": "random", "levels": (0.9, 1.6), "start": (0.9, 1.6),
                                "first_hold": (0.05, 0.1)},
                amplitude_limit=0.5, episode_time=0.15)


def _actions(rng, n):
    return rng.uniform(-1.3, 1.3, size=(n, 1)).astype(np.float32)


def _single_info_equal(vinfo, i, sinfo):
    for k, _ in INFO_KEYS:
        a, b = vinfo[k][i], sinfo[k]
        assert a == b or (math.isnan(a) and math.isnan(b)), k
    for k in ("regime", "integration_status", "static_converged"):
        assert vinfo[k][i] == sinfo[k], k


def _next_step_lockstep(venv, singles, seed, n_steps, action_seed):
    """Reset ``venv`` with ``seed`` and ``singles[i]`` with ``seed + i``, then step them
    together (next-step autoreset: a single env is reset, without a seed, on the step after
    its episode ended and reports reward 0), asserting equal observations, rewards, flags
    and infos throughout. Returns the numbers of terminations and truncations."""
    vobs, vinfo = venv.reset(seed=seed)
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=seed + i)
        assert obs.tobytes() == vobs[i].tobytes()
        _single_info_equal(vinfo, i, info)
    rng = np.random.default_rng(action_seed)
    pending = [False] * len(singles)
    n_term = n_trunc = 0
    for _ in range(n_steps):
        acts = _actions(rng, len(singles))
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(acts)
        for i, env in enumerate(singles):
            if pending[i]:
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
                pending[i] = False
            else:
                obs, rew, term, trunc, info = env.step(acts[i])
                pending[i] = term or trunc
                n_term += term
                n_trunc += trunc
            assert obs.tobytes() == vobs[i].tobytes()
            assert rew == vrew[i] and term == vterm[i] and trunc == vtrunc[i]
            _single_info_equal(vinfo, i, info)
    return n_term, n_trunc


# ----------------------------------------------------------------------------- equivalence
def test_vector_equals_single_envs_next_step_autoreset(mixed):
    """NEXT_STEP: for 3 sub-environments over 40 steps (several episodes each, both
    terminations and truncations) observations, rewards, flags and infos equal those of
    3 single environments (gym.make) reset with seeds 10, 11, 12, where a single env is
    reset (no seed) on the step after its episode ended and reports reward 0."""
    N = 3
    venv = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", **mixed)
    assert isinstance(venv, PanelFlutterVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    singles = [gym.make(ENV_ID, **mixed) for _ in range(N)]
    n_term, n_trunc = _next_step_lockstep(venv, singles, 10, 40, 0)
    assert n_term > 0 and n_trunc > 0


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_native_vector_env_equals_gymnasium_sync_vector_env(mixed, mode):
    """Cross-check of the autoreset semantics against Gymnasium's own SyncVectorEnv over
    single environments (same seeds, same actions): identical observations, rewards,
    flags and info arrays, in both modes."""
    N = 3
    native = PanelFlutterVectorEnv(num_envs=N, autoreset_mode=mode, **mixed)
    sync = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **mixed)
    o1, _ = native.reset(seed=40)
    o2, _ = sync.reset(seed=40)
    assert o1.tobytes() == o2.tobytes()
    rng = np.random.default_rng(5)
    n_final = 0
    for _ in range(30):
        acts = _actions(rng, N)
        a, b = native.step(acts), sync.step(acts)
        for x, y in zip(a[:4], b[:4], strict=True):
            assert x.tobytes() == y.tobytes()
        for k in ("lambda", "T", "reward_motion", "amplitude"):
            assert a[4][k].tobytes() == b[4][k].tobytes()
        assert ("final_obs" in a[4]) == ("final_obs" in b[4])
        if "final_obs" in b[4]:
            n_final += 1
            np.testing.assert_array_equal(a[4]["_final_obs"], b[4]["_final_obs"])
            for i in np.flatnonzero(b[4]["_final_obs"]):
                assert a[4]["final_obs"][i].tobytes() == b[4]["final_obs"][i].tobytes()
    # same-step mode hands final observations out (some episodes end in 30 steps)
    assert (n_final > 0) == (mode == AutoresetMode.SAME_STEP)


def test_vector_equals_single_envs_same_step_autoreset(mixed):
    """SAME_STEP: the step that ends an episode returns the reset observation; the final
    observation and info are in info["final_obs"] / info["final_info"] and equal the single
    environment's terminal step. On a step where no sub-environment ended there are no
    ``final_*`` keys; on one where some did, the others' ``_final_obs`` flag is False and
    their entry None (gymnasium's same-step convention, ``SyncVectorEnv``)."""
    N = 3
    venv = PanelFlutterVectorEnv(num_envs=N, autoreset_mode=AutoresetMode.SAME_STEP, **mixed)
    singles = [gym.make(ENV_ID, **mixed) for _ in range(N)]
    venv.reset(seed=20)
    for i, env in enumerate(singles):
        env.reset(seed=20 + i)
    rng = np.random.default_rng(1)
    n_done = 0
    n_mixed = 0  # steps where some, not all, sub-environments ended
    for _ in range(40):
        acts = _actions(rng, N)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(acts)
        ended = [False] * N
        for i, env in enumerate(singles):
            obs, rew, term, trunc, info = env.step(acts[i])
            assert rew == vrew[i] and term == vterm[i] and trunc == vtrunc[i]
            if term or trunc:
                n_done += 1
                ended[i] = True
                assert vinfo["_final_obs"][i]
                assert vinfo["final_obs"][i].tobytes() == obs.tobytes()
                _single_info_equal(vinfo["final_info"], i, info)
                obs, info = env.reset()
            assert obs.tobytes() == vobs[i].tobytes()
            _single_info_equal(vinfo, i, info)
        if not any(ended):
            assert not {"final_obs", "_final_obs", "final_info", "_final_info"} & set(vinfo)
        else:
            np.testing.assert_array_equal(vinfo["_final_obs"], ended)
            np.testing.assert_array_equal(vinfo["_final_info"], ended)
            assert all((vinfo["final_obs"][i] is None) != e for i, e in enumerate(ended))
            n_mixed += not all(ended)
    assert n_done >= 3 and n_mixed >= 1, (n_done, n_mixed)


def test_same_seed_vector_rollouts_are_bit_identical(mixed):
    runs = []
    for _ in range(2):
        venv = PanelFlutterVectorEnv(num_envs=4, **mixed)
        obs, _ = venv.reset(seed=5)
        rng = np.random.default_rng(2)
        traj = [obs]
        for _ in range(25):
            o, r, te, tr, _ = venv.step(_actions(rng, 4))
            traj += [o, r, te, tr]
        runs.append(traj)
    for a, b in zip(*runs, strict=True):
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("n", [5, 37])
def test_parallel_kernel_equals_serial_kernel(mixed, n):
    """Threaded stepping (chunks taken from an atomic counter by the pool's threads; 37
    envs on 2 threads make 18 chunks of 2 panels and one of 1) gives the unthreaded step's
    bytes."""
    outs = []
    for parallel in (False, True):
        venv = PanelFlutterVectorEnv(num_envs=n, parallel=parallel, **mixed)
        venv.reset(seed=3)
        rng = np.random.default_rng(4)
        traj = []
        for _ in range(15):
            o, r, te, tr, _ = venv.step(_actions(rng, n))
            traj += [o, r, te, tr, venv.core.X.copy()]
        outs.append(traj)
    for a, b in zip(*outs, strict=True):
        assert a.tobytes() == b.tobytes()


# ----------------------------------------------------------------------------- API
def test_vector_spaces_and_metadata(tiny):
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", **tiny)
    assert venv.num_envs == 4
    assert venv.single_action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    assert venv.action_space.shape == (4, 1)
    assert venv.observation_space.shape == (4,) + venv.single_observation_space.shape
    assert venv.max_episode_steps == 50  # min(registered 400, 0.5 s / 10 ms)
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert info["_lambda"].all() and info["lambda"].shape == (4,)
    obs, r, te, tr, info = venv.step(venv.action_space.sample())
    assert obs.dtype == np.float32 and r.shape == (4,) and te.dtype == np.bool_
    assert venv.observation_space.contains(obs)


def test_vector_bad_actions(tiny):
    venv = PanelFlutterVectorEnv(num_envs=2, **tiny)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        venv.step(np.array([[0.0], [np.nan]], dtype=np.float32))
    with pytest.raises(SmahcInputError):
        venv.step(np.zeros((3, 1), dtype=np.float32))
    with pytest.raises(SmahcInputError, match="autoreset_mode"):
        PanelFlutterVectorEnv(num_envs=2, autoreset_mode="sometimes", **tiny)


def test_disabled_autoreset_with_reset_mask(mixed):
    """DISABLED: stepping an ended sub-environment is refused; reset_mask resets only it."""
    venv = PanelFlutterVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.DISABLED, **mixed)
    venv.reset(seed=0)
    done = np.zeros(2, dtype=bool)
    for _ in range(20):
        _, _, te, tr, _ = venv.step(np.zeros((2, 1), dtype=np.float32))
        done = te | tr
        if done.any():
            break
    assert done.any()
    with pytest.raises(SmahcInputError, match="reset_mask"):
        venv.step(np.zeros((2, 1), dtype=np.float32))
    before = venv.core.X[~done].copy()
    obs, info = venv.reset(options={"reset_mask": done})
    np.testing.assert_array_equal(info["_lambda"], done)
    np.testing.assert_array_equal(venv.core.X[~done], before)
    venv.step(np.zeros((2, 1), dtype=np.float32))


def test_vector_render_returns_one_frame_per_env(tiny):
    venv = PanelFlutterVectorEnv(num_envs=3, render_mode="rgb_array", **tiny)
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 3 and all(f.dtype == np.uint8 and f.ndim == 3 for f in frames)


# ----------------------------------------------------------------------------- SB3
def test_sb3_adapter_follows_the_vecenv_api(mixed):
    """reset -> obs only; step -> (obs, rewards, dones, infos) with TimeLimit.truncated,
    terminal_observation (the single env's terminal observation) and episode stats; seeds
    from seed() give the single envs' episodes."""
    from stable_baselines3.common.vec_env import VecEnv

    from smahc_env.sb3 import SB3VecEnv

    N = 2
    venv = SB3VecEnv(num_envs=N, **mixed)
    assert isinstance(venv, VecEnv) and venv.num_envs == N
    assert venv.observation_space.shape == (9,) and venv.action_space.shape == (1,)
    venv.seed(30)
    obs = venv.reset()
    singles = [gym.make(ENV_ID, **mixed) for _ in range(N)]
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=30 + i)
        assert o.tobytes() == obs[i].tobytes()
    rng = np.random.default_rng(3)
    ep_ret = np.zeros(N)
    seen = 0
    for _ in range(30):
        acts = _actions(rng, N)
        obs, rew, dones, infos = venv.step(acts)
        assert rew.dtype == np.float32 and len(infos) == N
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(acts[i])
            ep_ret[i] += r
            assert np.float32(r) == rew[i] and dones[i] == (te or tr)
            assert infos[i]["TimeLimit.truncated"] == (tr and not te)
            if te or tr:
                seen += 1
                assert infos[i]["terminal_observation"].tobytes() == o.tobytes()
                assert infos[i]["episode"]["r"] == pytest.approx(ep_ret[i], rel=1e-12)
                ep_ret[i] = 0.0
                o, _ = env.reset()
            assert o.tobytes() == obs[i].tobytes()
    assert seen > 0
    assert venv.get_attr("render_mode") == [None, None]
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    venv.close()


def test_sb3_adapter_needs_same_step_autoreset(tiny):
    from smahc_env.sb3 import SB3VecEnv

    with pytest.raises(SmahcInputError, match="same-step"):
        SB3VecEnv(PanelFlutterVectorEnv(num_envs=2, **tiny))


@pytest.mark.slow
def test_ppo_trains_on_the_native_vector_env(tiny):
    """A few PPO updates run on the adapter without warnings, and the rollout buffer holds
    exactly the observations the adapter handed out (the last rollout: the observation
    before each of its 32 steps, i.e. those returned by steps 32-63 of 64; recorded here
    by wrapping ``reset``/``step_wait``), finite, and not stuck at the clip."""
    from stable_baselines3 import PPO

    from smahc_env.sb3 import SB3VecEnv

    venv = SB3VecEnv(num_envs=4, **tiny)
    handed: list[np.ndarray] = []
    reset0, step0 = venv.reset, venv.step_wait

    def reset():
        o = reset0()
        handed.append(np.array(o, copy=True))
        return o

    def step_wait():
        out = step0()
        handed.append(np.array(out[0], copy=True))
        return out

    venv.reset, venv.step_wait = reset, step_wait
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=0,
                    device="cpu")
        model.learn(total_timesteps=256)
    # after the updates SB3 keeps the buffer flattened env-major: (n_envs * n_steps, dim)
    obs = model.rollout_buffer.observations.reshape(4, 32, -1).swapaxes(0, 1)
    assert len(handed) == 1 + 64
    np.testing.assert_array_equal(obs, np.stack(handed[32:64]).astype(obs.dtype))
    assert np.all(np.isfinite(obs)) and np.mean(np.abs(obs) >= 10.0) < 0.5


def test_vector_equals_single_envs_with_disturbance(mixed):
    """With velocity kicks (disturbance 1e-3, drawn per sub-environment at each reset) the
    vector env still equals 2 single envs reset with seeds 3, 4, step for step, across
    autoresets (next-step mode)."""
    kw = dict(mixed, disturbance=1e-3)
    N = 2
    venv = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(ENV_ID, **kw) for _ in range(N)]
    n_term, n_trunc = _next_step_lockstep(venv, singles, 3, 30, 1)
    assert n_term + n_trunc > 0  # at least one autoreset was crossed


def test_info_batch_regimes_and_status_names(tiny):
    """info_batch per sub-environment equals the single env's info_dict of the same out
    row: four rows set by hand to stable (margin >= 1), flutter (< 1), unknown (NaN
    margin) and diverged (status 2, whatever the margin), every numeric column and every
    _mask (all True)."""
    from smahc_env.layout import N_INFO, O_MARGIN, O_STATIC, O_STATUS, info_dict

    venv = PanelFlutterVectorEnv(num_envs=4, **tiny)
    venv.reset(seed=0)
    core = venv.core
    rng = np.random.default_rng(0)
    core.out[:, :N_INFO] = rng.standard_normal((4, N_INFO))
    core.out[:, O_MARGIN] = [1.0, 0.5, np.nan, 3.0]
    core.out[:, O_STATUS] = [0.0, 0.0, 0.0, 2.0]
    core.out[:, O_STATIC] = [0.0, 1.0, 0.0, 0.0]
    info = core.info_batch()
    assert list(info["regime"]) == ["stable", "flutter", "unknown", "diverged"]
    for b in range(4):
        single = info_dict(core.out[b].tolist())
        for k, val in single.items():
            got = info[k][b]
            assert (got == val) or (val != val and got != got), (b, k)
            assert info["_" + k][b]
    venv.close()
