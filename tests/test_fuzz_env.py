"""Fuzz: the ``smahc/PanelFlutter-v0`` environment (issue 24).

Property: a random action (NaN, inf, huge, wrong shape or dtype, lists, strings, None)
either steps the panel, with a finite observation inside ``observation_space`` and a
finite reward, or raises one :class:`~solver.errors.SmahcInputError` and leaves the
environment usable; random parameters are validated into an environment or refused
with a :class:`~solver.errors.SmahcError`; resets with random seeds and options and long
random rollouts (to the episode's end, repeatedly) never produce a non-finite number.

Examples per test: the number below times ``$SMAHC_FUZZ_SCALE``.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from fuzz_support import COUNTS, fuzz_settings, write_counts_if_asked
from hypothesis import given
from hypothesis import strategies as st

from solver.errors import SmahcError

pytestmark = pytest.mark.fuzz

SHORT = {"episode_time": 0.5}


def _count(target: str, outcome: str) -> None:
    COUNTS.setdefault(target, Counter())[outcome] += 1


@pytest.fixture(scope="module")
def env():
    from smahc_env.env import PanelFlutterEnv

    e = PanelFlutterEnv(**SHORT)
    e.reset(seed=0)
    yield e
    e.close()


def _check_step(env, out):
    obs, reward, terminated, truncated, info = out
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    assert np.all(np.isfinite(obs)), obs
    assert env.observation_space.contains(obs), obs
    assert math.isfinite(reward), reward
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    for k, v in info.items():
        if isinstance(v, float):
            assert math.isfinite(v) or k in ("lambda_cr",), (k, v)
    return terminated or truncated


floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([1e308, -1e308, 5e-324, 0.0, -0.0, 1.0, -1.0, 2.0, 1e6]))
actions = st.one_of(
    floats,
    st.integers(-(2**70), 2**70),
    floats.map(lambda x: np.array([x], dtype=np.float64)),
    floats.map(lambda x: np.array([x], dtype=np.float32)),
    floats.map(lambda x: np.float32(x)),
    st.lists(floats, max_size=3),
    st.lists(floats, max_size=3).map(np.array),
    st.lists(floats, min_size=1, max_size=4).map(lambda v: np.array(v).reshape(-1, 1)),
    st.integers(-5, 5).map(lambda i: np.array([i], dtype=np.int64)),
    st.booleans().map(lambda b: np.array([b])),
    st.complex_numbers(allow_nan=True, allow_infinity=True).map(lambda c: np.array([c])),
    st.text(max_size=4),
    st.text(max_size=4).map(lambda s: np.array([s])),
    st.just(None), st.just(np.array([], dtype=np.float32)), st.just(np.zeros((1, 1, 1))),
    st.just(object()), st.just(np.array([None], dtype=object)), st.just({"a": 1}),
)


@fuzz_settings(300)
@given(a=actions)
def test_fuzz_env_actions(env, a):
    try:
        out = env.step(a)
    except SmahcError as exc:
        assert str(exc) and "\n" not in str(exc)
        _count("env: actions", "error")
        out = env.step(np.zeros(1, np.float32))  # still usable
        _check_step(env, out)
        return
    _count("env: actions", "ok")
    if _check_step(env, out):
        env.reset()


seeds = st.one_of(st.none(), st.integers(-(2**70), 2**70), st.integers(0, 2**32),
                  st.floats(allow_nan=True), st.text(max_size=3))
options = st.one_of(
    st.none(),
    st.fixed_dictionaries({}, optional={
        "T_init": st.one_of(floats, st.none(), st.text(max_size=3)),
        "perturbation": st.one_of(floats, st.text(max_size=3)),
        "scenario": st.sampled_from(["default", "cruise", "nope", "", 3, None]),
    }),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    st.just([]), st.just("x"),
)


@fuzz_settings(120)
@given(seed=seeds, opts=options, n=st.integers(0, 5))
def test_fuzz_env_reset(env, seed, opts, n):
    try:
        obs, info = env.reset(seed=seed, options=opts)
    except SmahcError as exc:
        assert str(exc)
        _count("env: resets", "error")
        env.reset(seed=0)  # still usable
        return
    _count("env: resets", "ok")
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    for _ in range(n):
        if _check_step(env, env.step(env.action_space.sample())):
            break


def pv(*good):
    """A random float or, as often, one of the working values ``good``."""
    return st.one_of(floats, st.sampled_from(good))


env_params = st.fixed_dictionaries({}, optional={
    "control_dt": st.one_of(floats, st.sampled_from([0.01, 0.02, 0.005])),
    "dt": st.one_of(floats, st.sampled_from([2e-4, 1e-4, 5e-4])),
    "episode_time": st.one_of(floats, st.sampled_from([0.1, 0.5, 0.03])),
    "thermal_tau": pv(0.5, 2.0), "T_max": pv(30.0, 80.0),
    "T_init": st.one_of(st.none(), pv(25.0)), "amplitude_limit": pv(3.0, 1.0),
    "velocity_scale": pv(50.0, 1.0), "obs_clip": pv(10.0, 1.0), "perturbation": pv(0.01, 0.5),
    "disturbance": pv(0.0, 0.1, 5.0), "newton_tol": pv(1e-8, 1e-3),
    "newton_max_iter": st.one_of(st.integers(-3, 50), floats),
    "w_motion": pv(10.0, 0.0), "w_heating": pv(0.1, 1.0), "termination_penalty": pv(100.0),
    "observation": st.one_of(st.lists(st.sampled_from(
        ["sensors", "temperature", "lambda", "lambda_rate", "modal", "bogus"]), max_size=4),
        st.text(max_size=5)),
    "sensors": st.one_of(st.lists(st.tuples(floats, floats), max_size=3), st.just("x")),
    "lambda_ref": st.one_of(st.none(), floats),
    "scenario": st.sampled_from(["default", "cruise", "climb", "nope", 1]),
})
bad_params = st.fixed_dictionaries({}, optional={
    "n_modes": st.sampled_from([0, -1, 2.5, "x"]), "bogus_key": st.integers(),
    "config": st.sampled_from(["nope", 3]), "table": st.sampled_from(["x", {"bogus": 1}]),
})


@fuzz_settings(150)
@given(kw=env_params, bad=st.one_of(st.just({}), st.just({}), bad_params))
def test_fuzz_env_params(kw, bad):
    """Parameters: validated (fast) for every draw; an environment is built and rolled
    out for the valid ones with the default panel (its ROM and table cached), at most a
    few per run (each costs a second or more)."""
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.params import make_params

    kw = {**kw, **bad}
    try:
        make_params(**kw)
    except SmahcError as exc:
        assert str(exc)
        _count("env: params", "error")
        return
    _count("env: params", "ok")
    built = COUNTS.setdefault("env: params built", Counter())
    if sum(built.values()) >= 6:
        return
    try:
        e = PanelFlutterEnv(**kw)
    except SmahcError:
        built["error"] += 1
        return
    built["ok"] += 1
    obs, _ = e.reset(seed=1)
    assert np.all(np.isfinite(obs)) and e.observation_space.contains(obs)
    for _ in range(20):
        if _check_step(e, e.step(e.action_space.sample())):
            break


@fuzz_settings(4)
@given(seed=st.integers(0, 2**31), mode=st.sampled_from(["uniform", "extreme", "bang"]))
def test_fuzz_env_long_rollouts(env, seed, mode):
    """Three whole episodes of random actions (uniform, +-huge clipped, bang-bang):
    every observation finite, every episode ends by truncation or termination."""
    rng = np.random.default_rng(seed)
    for ep in range(3):
        env.reset(seed=seed + ep)
        for k in range(10_000):
            if mode == "uniform":
                a = rng.uniform(-1, 1, 1).astype(np.float32)
            elif mode == "extreme":
                a = np.array([rng.choice([-1e30, 1e30, 0.0])])
            else:
                a = np.array([1.0 if (k // 7) % 2 else -1.0], np.float32)
            if _check_step(env, env.step(a)):
                break
        else:
            raise AssertionError("episode did not end")
        _count("env: long rollouts (episodes)", "ok")


def teardown_module(module):
    write_counts_if_asked()
