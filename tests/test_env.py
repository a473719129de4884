"""Gymnasium API, determinism, inputs, spaces, reward bookkeeping and rendering of
``smahc/PanelFlutter-v0`` (:mod:`smahc_env.env`).

All environments here use a 4 x 4 mesh and a three-point flutter table (dT = 0, 10,
20 C), built once per session into a temporary cache.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import smahc_env  # noqa: F401  (registers the environment)
from smahc_env.env import PanelFlutterEnv
from solver.errors import SmahcInputError

ENV_ID = "smahc/PanelFlutter-v0"


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """Keyword arguments of a small, fast environment (session-wide cache directory)."""
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=0.5, cache=str(d))


def _rollout(env, seed, n, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for _ in range(n):
        a = rng.uniform(-1.2, 1.2, size=1).astype(np.float32)
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


# ----------------------------------------------------------------------------- registration
def test_registered_with_time_limit_and_vector_entry_point():
    """The id is registered on ``import smahc_env`` with a time limit (the 4 s default
    episode at 10 ms = 400 steps) and a native vector entry point."""
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "smahc_env.env:PanelFlutterEnv"
    assert spec.vector_entry_point == "smahc_env.vector_env:PanelFlutterVectorEnv"
    assert spec.max_episode_steps == 400
    from smahc_env.params import EnvParams

    assert EnvParams().episode_steps == spec.max_episode_steps


def test_import_is_light():
    """``import smahc_env`` loads neither numba, the FE solver, torch nor stable-baselines3."""
    code = ("import sys, smahc_env, gymnasium as gym; "
            "assert 'smahc/PanelFlutter-v0' in gym.registry; "
            "bad = [m for m in ('numba', 'solver.model', 'torch', 'stable_baselines3', "
            "'smahc_env.env') if m in sys.modules]; print(bad)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


# ----------------------------------------------------------------------------- checkers
def test_gymnasium_check_env_passes_without_warnings(tiny):
    """``gymnasium.utils.env_checker.check_env`` (all checks, render modes included) with
    every warning turned into an error."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, **tiny)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_sb3_check_env_passes_without_warnings(tiny):
    """stable-baselines3's ``check_env`` (warn=True) with warnings as errors."""
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(ENV_ID, **tiny)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)
    env.close()


def test_gym_make_passive_checker_raises_no_warning(tiny):
    """Through gym.make (TimeLimit, OrderEnforcing, PassiveEnvChecker): reset and steps
    emit no warning."""
    env = gym.make(ENV_ID, **tiny)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0)
        for _ in range(3):
            env.step(env.action_space.sample())


# ----------------------------------------------------------------------------- determinism
def _same(a, b):
    assert len(a) == len(b)
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(a, b, strict=True):
        assert o1.tobytes() == o2.tobytes()
        assert r1 == r2 and te1 == te2 and tr1 == tr2
        assert i1.keys() == i2.keys()
        for k in i1:
            v1, v2 = i1[k], i2[k]
            assert v1 == v2 or (isinstance(v1, float) and math.isnan(v1) and math.isnan(v2)), k


def test_same_seed_gives_bit_identical_rollouts(tiny):
    """Two environments reset with the same seed and fed the same actions produce the same
    observation bytes, rewards, flags and infos at every step; another seed differs."""
    a = _rollout(gym.make(ENV_ID, **tiny), 7, 60)
    b = _rollout(gym.make(ENV_ID, **tiny), 7, 60)
    _same(a, b)
    c = _rollout(gym.make(ENV_ID, **tiny), 8, 60)
    assert a[0][0].tobytes() != c[0][0].tobytes()


def test_reset_without_seed_continues_the_generator(tiny):
    """``reset()`` after ``reset(seed=s)`` draws a new episode; repeating the pair repeats it."""
    env = PanelFlutterEnv(**tiny)
    o1, _ = env.reset(seed=3)
    o2, _ = env.reset()
    o3, _ = env.reset(seed=3)
    o4, _ = env.reset()
    assert o1.tobytes() == o3.tobytes() and o2.tobytes() == o4.tobytes()
    assert o1.tobytes() != o2.tobytes()


# ----------------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_value_error_naming_action(tiny, bad):
    env = PanelFlutterEnv(**tiny)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([bad], dtype=np.float32))
    with pytest.raises(SmahcInputError, match="action"):
        env.step(bad)


def test_wrong_action_shape_raises(tiny):
    env = PanelFlutterEnv(**tiny)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(2, dtype=np.float32))


@pytest.mark.parametrize("over, edge", [(5.0, 1.0), (-7.0, -1.0), (1.0001, 1.0)])
def test_out_of_range_action_is_clipped(tiny, over, edge):
    """An action beyond the box acts exactly as the box edge (same bytes)."""
    runs = []
    for a in (over, edge):
        env = PanelFlutterEnv(**tiny)
        env.reset(seed=1)
        runs.append([env.step(np.array([a], dtype=np.float32)) for _ in range(5)])
    for s1, s2 in zip(*runs, strict=True):
        assert s1[0].tobytes() == s2[0].tobytes() and s1[1] == s2[1]
        assert s1[4]["T_cmd"] == s2[4]["T_cmd"]


def test_action_maps_to_commanded_temperature(tiny):
    """``T_cmd = T_amb + (a + 1)/2 (T_max - T_amb)``: -1 -> T_amb, +1 -> T_max, 0 -> midpoint."""
    for a, frac in ((-1.0, 0.0), (0.0, 0.5), (1.0, 1.0)):
        env = PanelFlutterEnv(**tiny)
        _, info0 = env.reset(seed=2)
        _, _, _, _, info = env.step(np.array([a], dtype=np.float32))
        ta = info0["T_amb"]
        assert info["T_cmd"] == pytest.approx(ta + frac * (41.0 - ta), rel=0, abs=1e-12)


# ----------------------------------------------------------------------------- spaces
def test_spaces_and_default_observation_layout(tiny):
    env = PanelFlutterEnv(**tiny)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    box = env.observation_space
    assert box.dtype == np.float32 and box.shape == (9,)
    assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))
    assert env.observation_labels[6:] == ("T", "T_amb", "lambda")
    # sensors on the centre line at a/4, a/2, 3a/4 (FE nodes of the 4 x 4 mesh)
    a, b = env.rom.a, env.rom.b
    np.testing.assert_allclose(env.sensor_positions,
                               [[a / 4, b / 2], [a / 2, b / 2], [3 * a / 4, b / 2]], atol=1e-12)


def test_observation_normalisation_at_reset(tiny):
    """At reset the temperature entries are ``(T - 21)/(T_max - 21)`` and lambda is
    ``lambda / lambda_ref`` (exact up to float32 rounding)."""
    env = PanelFlutterEnv(**tiny)
    obs, info = env.reset(seed=4)
    span = 41.0 - 21.0
    assert obs[6] == np.float32((info["T"] - 21.0) / span)
    assert obs[7] == np.float32((info["T_amb"] - 21.0) / span)
    assert obs[8] == np.float32(info["lambda"] / env.lambda_ref)


def test_observations_finite_and_inside_the_box_during_flutter(tiny):
    """Deep in flutter (3x lambda_ref, unheated) every observation stays finite and in the
    box; with a tiny obs_clip the values are clipped to it."""
    kw = dict(tiny, scenario={"kind": "constant", "lam": 3.0, "T_amb": 21.0},
              amplitude_limit=50.0, obs_clip=0.05)
    env = PanelFlutterEnv(**kw)
    obs, _ = env.reset(seed=0)
    seen_clip = False
    for _ in range(50):
        obs, r, te, tr, info = env.step(np.array([-1.0], dtype=np.float32))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        seen_clip |= bool(np.any(np.abs(obs) == np.float32(0.05)))
        if te or tr:
            break
    assert seen_clip


def test_integration_failure_terminates_with_finite_observation(tiny):
    """With one Newton iteration allowed per Newmark step the first step cannot converge:
    the episode terminates, regime "diverged", and the observation is the last finite
    state (the reset one)."""
    env = PanelFlutterEnv(**dict(tiny, newton_max_iter=1))
    obs0, _ = env.reset(seed=0)
    obs, r, te, tr, info = env.step(np.array([0.0], dtype=np.float32))
    assert te and not tr
    assert info["regime"] == "diverged"
    assert info["integration_status"] == "newton_not_converged"
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[:6], obs0[:6])  # sensors: the state did not move
    assert math.isfinite(r)


# ----------------------------------------------------------------------------- episode end
def test_truncated_only_at_the_time_limit(tiny):
    """episode_time = 0.5 s at 10 ms: truncated exactly at step 50, never before."""
    env = gym.make(ENV_ID, **tiny)
    env.reset(seed=5)
    for k in range(1, 51):
        _, _, te, tr, info = env.step(np.array([1.0], dtype=np.float32))
        assert not te
        assert tr == (k == 50)
        assert info["time"] == pytest.approx(0.01 * k, abs=1e-12)


def test_structural_limit_terminates_with_the_remaining_steps_penalty(tiny):
    """In flutter with amplitude_limit 0.3 the episode terminates once |w|/h > 0.3, with
    reward_termination = -w_motion * limit^2 * remaining_steps (the default penalty)."""
    kw = dict(tiny, scenario={"kind": "constant", "lam": 1.5, "T_amb": 21.0},
              amplitude_limit=0.3)
    env = PanelFlutterEnv(**kw)
    env.reset(seed=0)
    for k in range(1, 51):  # noqa: B007  (k is the step count after the loop)
        _, r, te, tr, info = env.step(np.array([-1.0], dtype=np.float32))
        if te:
            break
    assert te and not tr and k < 50
    assert info["amplitude"] > 0.3
    assert info["regime"] == "flutter"
    expected = -10.0 * 0.3**2 * (50 - k)
    assert info["reward_termination"] == pytest.approx(expected, rel=1e-12)


def test_motion_peak_bounds_the_sensor_motion(tiny):
    """info["motion_peak"] is the largest sensor |w - w_s|/h over the interval: at least the
    interval's rms (sqrt(motion)) and at least the end-of-interval deflection about the
    static state (the last substep is part of the interval), computed here from the panel
    state. Flutter (lam = 1.5, unheated): it rises from the perturbation into a steady
    limit cycle."""
    kw = dict(tiny, scenario={"kind": "constant", "lam": 1.5, "T_amb": 21.0},
              amplitude_limit=3.0)
    env = PanelFlutterEnv(**kw)
    env.reset(seed=0)
    core = env.core
    peaks = []
    for _ in range(50):
        _, _, te, _, info = env.step(np.array([-1.0], dtype=np.float32))
        end = np.max(np.abs(core.spec.S @ (core.X[0, 0] - core.X[0, 3])))
        assert info["motion_peak"] >= math.sqrt(info["motion"]) * (1 - 1e-12)
        assert info["motion_peak"] >= end * (1 - 1e-12)
        peaks.append(info["motion_peak"])
        if te:
            break
    # grows from the perturbation (0.07 h in the first interval) into a limit cycle
    # (observed 1.29 h, constant to 0.2 % over the last 20 intervals)
    assert not te and peaks[0] < 0.1 and peaks[-1] > 10 * peaks[0]
    assert max(peaks[-20:]) < 1.01 * min(peaks[-20:])


def test_fixed_termination_penalty(tiny):
    kw = dict(tiny, scenario={"kind": "constant", "lam": 1.5, "T_amb": 21.0},
              amplitude_limit=0.3, reward={"termination": 7.5})
    env = PanelFlutterEnv(**kw)
    env.reset(seed=0)
    for _ in range(50):
        _, _, te, _, info = env.step(np.array([-1.0], dtype=np.float32))
        if te:
            break
    assert te and info["reward_termination"] == -7.5


# ----------------------------------------------------------------------------- reward & info
def test_reward_is_the_sum_of_its_terms(tiny):
    """reward = reward_motion + reward_heating + reward_termination at every step (exact
    up to one rounding), with reward_motion = -w_m motion, reward_heating = -w_h heating."""
    env = PanelFlutterEnv(**dict(tiny, reward={"motion": 2.0, "heating": 0.3}))
    for _, r, _, _, info in _rollout(env, 11, 50)[1:]:
        terms = info["reward_motion"] + info["reward_heating"] + info["reward_termination"]
        assert r == pytest.approx(terms, rel=1e-14, abs=1e-300)
        assert info["reward_motion"] == -2.0 * info["motion"]
        assert info["reward_heating"] == -0.3 * info["heating"]
        assert 0.0 <= info["heating"] <= 1.0


def test_info_keys_and_margin(tiny):
    """Info holds lambda, T, T_cmd, T_amb, lambda_cr(T) from the table and the margin
    lambda_cr / lambda; the regime label follows the margin."""
    env = PanelFlutterEnv(**tiny)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.3], dtype=np.float32))
    for key in ("lambda", "T", "T_cmd", "T_amb", "lambda_cr", "flutter_margin", "regime",
                "reward_motion", "reward_heating", "reward_termination", "time"):
        assert key in info
    assert info["lambda_cr"] == env.flutter_table(info["T"])
    assert info["flutter_margin"] == pytest.approx(info["lambda_cr"] / info["lambda"], rel=1e-15)
    assert info["regime"] == ("stable" if info["flutter_margin"] >= 1 else "flutter")


def test_thermal_lag_is_the_exact_exponential(tiny):
    """Constant command from T_amb: T(t) = T_cmd + (T0 - T_cmd) exp(-t/tau) (analytic,
    1e-12 C), for tau = 2 s and 0.5 s, and T = T_cmd at once for tau = 0."""
    for tau in (2.0, 0.5, 0.0):
        kw = dict(tiny, scenario={"kind": "constant", "lam": 0.5, "T_amb": 25.0},
                  thermal_tau=tau)
        env = PanelFlutterEnv(**kw)
        env.reset(seed=0)
        for k in range(1, 31):
            _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
            t = 0.01 * k
            expect = 41.0 + (25.0 - 41.0) * (math.exp(-t / tau) if tau > 0 else 0.0)
            assert info["T"] == pytest.approx(expect, abs=1e-12)


def test_temperature_never_below_ambient(tiny):
    """With T_amb ramping up faster than the lag and no heating, T = T_amb exactly (the
    floor), never below; the heating cost is then zero."""
    kw = dict(tiny, scenario={"kind": "ramp", "lam0": 0.5, "lam1": 0.6, "t0": 0.0, "t1": 0.4,
                              "T_amb0": 21.0, "T_amb1": 35.0})
    env = PanelFlutterEnv(**kw)
    env.reset(seed=0)
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([-1.0], dtype=np.float32))
        assert info["T"] >= info["T_amb"]
        assert info["T"] == info["T_amb"]
        assert info["heating"] == 0.0


def test_reset_options_override_the_episode(tiny):
    env = PanelFlutterEnv(**tiny)
    _, info = env.reset(seed=0, options={"scenario": {"kind": "constant", "lam": 0.7,
                                                      "T_amb": 30.0}, "T_init": 35.0})
    assert info["T_amb"] == 30.0 and info["T"] == 35.0
    assert info["lambda"] == pytest.approx(0.7 * env.lambda_ref, rel=1e-15)
    with pytest.raises(SmahcInputError, match="options"):
        env.reset(seed=0, options={"nonsense": 1})


# ----------------------------------------------------------------------------- parameters
@pytest.mark.parametrize("kwargs, field", [
    ({"nonsense": 1}, "nonsense"),
    ({"control_dt": 0.01, "dt": 3e-4}, "dt"),
    ({"thermal_tau": -1.0}, "thermal_tau"),
    ({"amplitude_limit": 0.0}, "amplitude_limit"),
    ({"observation": ("sensors", "bogus")}, "observation"),
    ({"sensors": ((1.5, 0.5),)}, "sensors"),
    ({"reward": {"motion": -1.0}}, "reward.motion"),
    ({"scenario": "bogus"}, "scenario"),
    ({"scenario": {"kind": "constant", "lam": float("nan")}}, "scenario.lam"),
    ({"render_mode": "human"}, "render_mode"),
    ({"T_max": 20.0}, "T_max"),
    # found by the fuzz run of test_fuzz_env_params: gymnasium's Box raised a ValueError
    ({"obs_clip": 1e308}, "obs_clip"),
])
def test_bad_parameters_raise_one_clear_error(tiny, kwargs, field):
    with pytest.raises(SmahcInputError) as exc:
        PanelFlutterEnv(**{**tiny, **kwargs})
    assert exc.value.field == field


def test_optional_observation_groups(tiny):
    """``lambda_rate`` and ``modal`` add 1 and 2N components; the rate is the backward
    difference of lambda over the interval (ramp: slope exactly)."""
    kw = dict(tiny, observation=("sensors", "temperature", "lambda", "lambda_rate", "modal"),
              scenario={"kind": "ramp", "lam0": 0.5, "lam1": 1.0, "t0": 0.0, "t1": 0.5,
                        "T_amb0": 21.0, "T_amb1": 21.0})
    env = PanelFlutterEnv(**kw)
    n = env.rom.N
    assert env.observation_space.shape == (9 + 1 + 2 * n,)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.0], dtype=np.float32))
    assert obs[9] == pytest.approx(0.5 / 0.5, rel=1e-6)  # (d lambda/dt) / lambda_ref = 1 /s


# ----------------------------------------------------------------------------- rendering
def test_render_rgb_array_shows_the_deflection(tiny):
    """``rgb_array`` frames are uint8 (H, W, 3); a flat panel is white, a deflected one is
    coloured. (Its speed is a benchmark's business, not a timed test's: it failed under load.)"""
    kw = dict(tiny, scenario={"kind": "constant", "lam": 1.5, "T_amb": 21.0},
              amplitude_limit=50.0, perturbation=0.0)
    env = PanelFlutterEnv(render_mode="rgb_array", **kw)
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    panel = img[: env._renderer.panel_h]
    assert np.all(panel == 255)  # no perturbation: w = 0 everywhere
    env.reset(seed=0, options={"perturbation": 0.5})
    img = env.render()
    assert np.any(img[: env._renderer.panel_h] != 255)
    assert PanelFlutterEnv(**tiny).render() is None


# ----------------------------------------------------------------------------- scenarios
def test_random_scenario_is_seeded_and_follows_its_design():
    """Same generator state -> the same trace; a cruise hold of >= 1 s at 0.5-0.9, then
    ramps alternating to climbs in [1.15, 1.6] and descents in [0.5, 1.0]; T_amb is the
    linear map 21 C (lambda = 0.5) -> 28 C (lambda = 1.6) (exact)."""
    from smahc_env.scenarios import DEFAULT_SCENARIO

    lam_ref = 500.0
    a = DEFAULT_SCENARIO.sample(np.random.default_rng(5), 400, 0.01, lam_ref)
    b = DEFAULT_SCENARIO.sample(np.random.default_rng(5), 400, 0.01, lam_ref)
    assert a.lam.tobytes() == b.lam.tobytes() and a.T_amb.tobytes() == b.T_amb.tobytes()
    rel = a.lam / lam_ref
    assert np.all(rel[a.t <= 1.0] == rel[0]) and 0.5 <= rel[0] <= 0.9
    assert rel.min() >= 0.5 - 1e-12 and rel.max() <= 1.6 + 1e-12
    np.testing.assert_allclose(a.T_amb, 21.0 + 7.0 * (rel - 0.5) / 1.1, rtol=0, atol=1e-12)
    kt, kl = DEFAULT_SCENARIO.knots(np.random.default_rng(5), 4.0)
    assert 1.15 <= kl[2] <= 1.6 and 0.5 <= kl[4] <= 1.0  # climb, then descent
    assert np.all(np.diff(kt) > 0)


def test_ramp_and_table_scenarios_are_exact():
    from smahc_env.scenarios import RampScenario, TableScenario, make_scenario

    r = RampScenario(0.6, 1.5, 1.0, 2.0, 21.0, 28.0).sample(None, 300, 0.01, 500.0)
    assert r.lam[150] == pytest.approx(0.5 * (0.6 + 1.5) * 500.0, rel=1e-14)
    assert r.T_amb[150] == pytest.approx(24.5, rel=1e-14)
    assert r.lam[0] == 300.0 and r.lam[-1] == 750.0
    t = TableScenario((0.0, 0.5, 1.0), (100.0, 300.0, 200.0), (21.0, 25.0, 23.0))
    tr = t.sample(None, 100, 0.01, 1.0)
    np.testing.assert_allclose(tr.lam, np.interp(tr.t, t.t, t.lam), rtol=0, atol=1e-12)
    held_lam, held_T = tr.held()
    assert held_lam[0] == pytest.approx(0.5 * (tr.lam[0] + tr.lam[1]))
    assert make_scenario({"kind": "constant", "lam": 0.7}).lam == 0.7
    with pytest.raises(SmahcInputError, match="scenario.t"):
        TableScenario((0.0, 0.0), (1.0, 1.0), (21.0, 21.0))


# ----------------------------------------------------------------------------- reward terms
def test_reward_functions_on_hand_computed_cases():
    """interval_motion: rows 1.. of the record about q_s, through S (mean square, peak total
    and peak dynamic deflection); heating_fraction clips
    to [0, 1] and is 0 without available heating; the default termination penalty."""
    from smahc_env.rewards import heating_fraction, interval_motion, termination_penalty

    S = np.array([[1.0, 0.0], [0.0, 2.0]])
    rec = np.array([[9.0, 9.0], [1.0, 1.0], [3.0, 1.0]])  # row 0 (the start) is skipped
    ms, peak, motion_peak = interval_motion(rec, 2, np.array([1.0, 0.0]), S, np.empty(2))
    # about q_s = (1, 0) the sensors read (0, 2) and (2, 2); in total (1, 2) and (3, 2)
    assert ms == pytest.approx((0 + 4 + 4 + 4) / 4) and peak == 3.0 and motion_peak == 2.0
    assert heating_fraction(30.0, 20.0, 40.0) == 0.5
    assert heating_fraction(50.0, 20.0, 40.0) == 1.0 and heating_fraction(10.0, 20.0, 40.0) == 0
    assert heating_fraction(30.0, 40.0, 40.0) == 0.0
    assert termination_penalty(True, 10.0, 3.0, 7, -1.0) == 630.0
    assert termination_penalty(False, 10.0, 3.0, 7, -1.0) == 0.0


def test_info_dict_maps_every_out_column_to_its_key():
    """info_dict (one dict display, for speed) against the out layout: key c of INFO_NAMES
    holds column c of the row (distinct values per column, so a swapped name fails);
    regime "diverged" on a failed integration, else from the margin lambda_cr / lambda
    ("stable" >= 1, "flutter" < 1, "unknown" for NaN); static_converged when the static
    status is 0."""
    from smahc_env.layout import INFO_NAMES, N_OUT, O_MARGIN, O_STATIC, O_STATUS, info_dict

    row = np.arange(N_OUT, dtype=float) + 0.5
    row[O_STATUS] = 0.0
    row[O_STATIC] = 0.0
    d = info_dict(row.tolist())
    assert list(d)[:len(INFO_NAMES)] == list(INFO_NAMES)
    assert set(d) == set(INFO_NAMES) | {"regime", "integration_status", "static_converged"}
    for c, k in enumerate(INFO_NAMES):
        assert d[k] == row[c], k
    assert d["integration_status"] == "ok" and d["static_converged"] is True
    for status, margin, regime in ((0.0, 1.0, "stable"), (0.0, 0.99, "flutter"),
                                   (0.0, np.nan, "unknown"), (2.0, 5.0, "diverged")):
        row[O_STATUS] = status
        row[O_MARGIN] = margin
        row[O_STATIC] = 1.0
        d = info_dict(row.tolist())
        assert d["regime"] == regime and d["static_converged"] is False
    assert d["integration_status"] == "nonfinite"


def test_static_zero_shortcut_matches_the_full_test_at_q_zero():
    """_static_zero_converged (static_newton's test at q = 0 with only R and diag J formed,
    taken at every interval of the flat panel) against static_residual_jacobian's R and J at
    q = 0: the same verdict for a load-free panel (converged) and a loaded one (not), on
    and between grid nodes and clamped outside; static_newton then returns q = 0 exactly
    or solves the loaded case (R(q_s) ~ 0)."""
    from smahc_env.kernel import (
        _static_zero_converged,
        static_newton,
        static_residual_jacobian,
    )

    rng = np.random.default_rng(4)
    n, nT = 4, 3
    grid = np.array([0.0, 10.0, 20.0])
    K1g = np.stack([np.diag(100.0 + 10.0 * np.arange(n)) * (1.0 - 0.01 * t) for t in range(nT)])
    K2g = np.zeros((nT, n, n, n))
    K3g = np.zeros((nT, n, n, n, n))
    for t in range(nT):
        for i in range(n):
            K3g[t, i, i, i, i] = 50.0
    Aq = rng.standard_normal((n, n))
    for r0_scale, pq_scale, expect in ((0.0, 0.0, True), (1.0, 0.0, False), (0.0, 1.0, False)):
        r0g = r0_scale * rng.standard_normal((nT, n))
        pq = pq_scale * rng.standard_normal(n)
        for dT in (-5.0, 0.0, 4.0, 10.0, 17.5, 25.0):
            r, J = np.empty(n), np.empty((n, n))
            static_residual_jacobian(np.zeros(n), dT, 3.0, grid, K1g, K2g, K3g, r0g, Aq, pq, r, J)
            full = np.abs(r).max() <= 1e-14 * np.abs(np.diag(J)).max()
            got = _static_zero_converged(dT, 3.0, grid, K1g, r0g, Aq, pq)
            assert got == full == expect, (r0_scale, pq_scale, dT)
            q = np.zeros(n)
            st, _ = static_newton(q, dT, 3.0, grid, K1g, K2g, K3g, r0g, Aq, pq, 1e-12, 30,
                                  np.empty(n), np.empty((n, n)), np.empty(n, np.int64),
                                  np.empty(n))
            assert st == 0
            if expect:
                assert np.all(q == 0.0)
            else:
                static_residual_jacobian(q, dT, 3.0, grid, K1g, K2g, K3g, r0g, Aq, pq, r, J)
                assert np.abs(r).max() < 1e-9 * np.abs(r0g).max() + 1e-9 * np.abs(pq).max()
