"""Tests of the controllers, the evaluation metrics and the RL training plumbing (``agents``).

Environments here are tiny (4 x 4 FE mesh) and short, so the whole file runs in well under
two minutes once the ROM/table caches and numba kernels are warm. Full training is not
tested here (see ``scripts/train_default_agents.py``).

Short scenario (``SHORT``): ``lambda`` ramps from 0.6 to 1.5 ``lambda_ref`` (818)
between ``t = 0.1`` and ``0.3`` s at a constant ``T_amb = 21 C``, 1 s episodes, thermal
lag ``tau = 0.2`` s. The tiny panel's boundary (its ROM agrees with the FE table within
0.1 %: 545 unheated, 748 at ``dT = 10 C``, 845 at 15, 1000 at 30) is far below 818
unheated, so ``none`` flutters (LCO near 1 ``h``); fully heated (``T_max = 55 C``,
``T = 55 - 34 e^{-t/0.2}``: 45 C at 0.2 s) or scheduled on the table it is stable.
"""

from __future__ import annotations

import json
import math
import pickle
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.base import Controller, action_for_temperature, check_env_overrides
from agents.baselines import (
    ConstantController,
    FeedbackController,
    ScheduledController,
    least_sufficient_temperature,
    overcommand,
)
from agents.evaluate import FlutterCriteria, evaluate, make_env
from solver.errors import SmahcInputError

TINY = {"config_overrides": {"mesh.nx": 4, "mesh.ny": 4}, "n_modes": 6}
RAMP = {"kind": "ramp", "lam0": 0.6, "lam1": 1.5, "t0": 0.1, "t1": 0.3, "T_amb0": 21.0,
        "T_amb1": 21.0}
SHORT = {**TINY, "episode_time": 1.0, "thermal_tau": 0.2, "scenario": RAMP}
CRIT = FlutterCriteria(amplitude_threshold=0.1, transient=0.3)


def _ramp(t, lo, hi):
    s = np.clip((np.asarray(t) - RAMP["t0"]) / (RAMP["t1"] - RAMP["t0"]), 0.0, 1.0)
    return lo + (hi - lo) * s


@pytest.fixture(scope="module")
def short_results():
    """The four baselines on the short scenario, 3 episodes from seed 0 (with traces)."""
    return {c: evaluate(c, episodes=3, seed=0, env_kwargs=SHORT, criteria=CRIT,
                        keep_traces=True) for c in ("none", "max", "scheduled", "feedback")}


@pytest.fixture(scope="module")
def tiny_env():
    env = make_env(SHORT)
    yield env
    env.close()


# ----------------------------------------------------------------------------- baselines
def test_short_scenario_none_flutters_where_max_and_scheduled_do_not(short_results):
    """On the short ramp, ``none`` flutters in every episode; ``max`` and ``scheduled`` never.

    Reference: the boundary (545 unheated against the final 818; 845 from ``dT = 15 C``)
    and the lag ``T(t) = 55 - 34 e^{-t/0.2}`` for full heating (``dT = 15`` from 0.12 s on).
    ``none`` must end with an amplitude of order ``h`` (LCO, > 0.3 h), the others below
    a tenth of it and of the 0.1 h threshold; scheduled heats less than max.
    """
    s = {k: r.summary() for k, r in short_results.items()}
    assert s["none"]["flutter_free_fraction"] == 0.0
    assert s["none"]["max_amplitude_over_h"] > 0.3
    for c in ("max", "scheduled"):
        assert s[c]["flutter_free_fraction"] == 1.0, c
        assert s[c]["max_amplitude_over_h"] < 0.1 * s["none"]["max_amplitude_over_h"], c
        assert s[c]["mean_amplitude_over_h"] < s["none"]["mean_amplitude_over_h"], c
    assert 0.0 < s["scheduled"]["heating_energy"] < s["max"]["heating_energy"]
    assert set(s["none"]) >= {"flutter_free_fraction", "mean_amplitude_over_h",
                              "max_amplitude_over_h", "heating_energy",
                              "time_beyond_lambda_cr", "episodes"}
    assert all(e.end == "truncated" for r in short_results.values() for e in r.episodes)


def test_none_heats_nothing_and_its_time_beyond_matches_the_table(short_results, tiny_env):
    """``none``: ``T = T_amb`` at every instant, so heating is exactly 0 and the time beyond
    the boundary is ``dt * #{k : lambda(t_k) > lambda_cr(T_amb(t_k))}``.

    Reference: the scenario's closed form (``lambda = lambda_ref (0.6 + 0.9 s)``,
    ``T_amb = 21``, ``s`` the ramp fraction) and the table interpolated with
    ``numpy.interp`` (independent of the kernel's interpolation); exact to 1e-9.
    """
    r = short_results["none"]
    dt = 0.01
    t = dt * np.arange(1, 101)
    lam = tiny_env.unwrapped.lambda_ref * _ramp(t, 0.6, 1.5)
    Ta = np.full(t.shape, 21.0)
    tab = tiny_env.unwrapped.flutter_table
    lcr = np.interp(Ta, tab.T, tab.lambda_cr)
    expected = dt * np.count_nonzero(lam > lcr)
    assert expected > 0.5  # the scenario does cross the boundary
    for e in r.episodes:
        np.testing.assert_allclose(e.traces["T"], e.traces["T_amb"], rtol=0, atol=1e-12)
        assert e.heating_energy == pytest.approx(0.0, abs=1e-10)
        assert e.time_beyond_lambda_cr == pytest.approx(expected, abs=1e-9)
        np.testing.assert_allclose(e.traces["lambda_cr"], lcr, rtol=1e-12)


def test_max_heating_energy_is_the_integral_of_the_lag_solution(short_results):
    """``max``: ``T(t_k) = T_max - (T_max - T_amb(0)) e^{-t_k/tau}`` (constant command),
    heating ``= sum_k (T(t_k) - T_amb(t_k)) dt``.

    Reference: closed form of the first-order lag (exact exponential update), ``T_max =
    55``, ``T_amb = 21``, ``tau = 0.2`` s, ``dt = 0.01`` s; relative tolerance 1e-10.
    """
    dt, tau = 0.01, 0.2
    t = dt * np.arange(1, 101)
    T = 55.0 - 34.0 * np.exp(-t / tau)
    expected = float(np.sum(T - 21.0) * dt)
    for e in short_results["max"].episodes:
        np.testing.assert_allclose(e.traces["T"], T, rtol=1e-12)
        assert e.heating_energy == pytest.approx(expected, rel=1e-10)
        assert e.time_beyond_lambda_cr == 0.0


def test_scheduled_reaches_its_target_and_is_never_past_the_boundary(short_results):
    """Scheduled: the over-command inverts the lag, so ``T`` tracks the least sufficient
    temperature and ``lambda <= lambda_cr(T)`` at every instant on the short ramp.

    Reference: the boundary table (``time_beyond_lambda_cr`` exactly 0) and the ordering
    ``T_amb <= T <= T_max`` (55 C).
    """
    for e in short_results["scheduled"].episodes:
        tr = e.traces
        assert e.time_beyond_lambda_cr == 0.0
        assert np.all(tr["T"] >= tr["T_amb"] - 1e-12) and np.all(tr["T"] <= 55.0 + 1e-12)
        assert np.all(tr["lambda"] <= tr["lambda_cr"])


def test_least_sufficient_temperature_on_a_linear_table():
    """Linear table ``lambda_cr = 500 + 20 (T - 21)``: ``T* = 21 + (req - 500)/20`` (exact).

    Also: a requirement already met returns ``T_lo``; an unreachable one returns the best
    admissible temperature with ``found = False``; the falling branch is never chosen.
    """
    T = np.arange(21.0, 57.0, 2.5)
    lcr = 500.0 + 20.0 * (T - 21.0)
    Ts, ok = least_sufficient_temperature(T, lcr, 735.0, 21.0, 55.0)
    assert ok and Ts == pytest.approx(21.0 + 235.0 / 20.0, abs=1e-12)
    assert least_sufficient_temperature(T, lcr, 400.0, 25.0, 55.0) == (25.0, True)
    Ts, ok = least_sufficient_temperature(T, lcr, 5000.0, 21.0, 55.0)
    assert not ok and Ts == 55.0
    hump = 1000.0 - 2.0 * (T - 41.0) ** 2  # peak 1000 at 41 C, falls after
    Ts, ok = least_sufficient_temperature(T, hump, 950.0, 21.0, 55.0)
    assert ok and Ts < 41.0 and 1000.0 - 2.0 * (Ts - 41.0) ** 2 >= 949.0


@given(T=st.floats(21.0, 55.0), target=st.floats(21.0, 55.0), tau=st.floats(0.05, 5.0),
       dt=st.floats(0.001, 0.1))
def test_overcommand_reaches_the_target_in_one_interval(T, target, tau, dt):
    """``T_cmd + (T - T_cmd) e^{-dt/tau} = T*`` for ``T_cmd = overcommand(T, T*, dt, tau)``.

    Reference: the exact lag update (formulation: first-order thermal lag); relative
    tolerance 1e-9 of the temperature span.
    """
    c = overcommand(T, target, dt, tau)
    assert c + (T - c) * math.exp(-dt / tau) == pytest.approx(target, abs=1e-9 * (1 + abs(c)))


def test_scheduled_controller_predicts_one_lag_ahead():
    """With ``lambda`` rising at ``r`` per second the target covers ``lambda + r tau``.

    Linear table ``lambda_cr = 500 + 20 (T - 21)``, margin 0, ``tau = 2`` s: at
    ``lambda = 600`` rising 50/s the target is ``21 + (700 - 500)/20 = 31`` C, not the
    26 C of the current ``lambda``; far below the target the action is +1 (full power),
    and at the target it holds ``T_cmd = T``.
    """
    T = np.arange(21.0, 57.0, 2.5)
    ctrl = ScheduledController(T, 500.0 + 20.0 * (T - 21.0), T_max=55.0, control_dt=0.01,
                               thermal_tau=2.0, margin=0.0)
    assert isinstance(ctrl, Controller)
    ctrl.reset(0, {"lambda": 599.5})
    a = ctrl.act(None, {"lambda": 600.0, "T": 21.0, "T_amb": 21.0})
    assert ctrl.last_target == pytest.approx(31.0, abs=1e-9)
    assert a[0] == 1.0
    ctrl.reset(0, {"lambda": 700.0})
    a = ctrl.act(None, {"lambda": 700.0, "T": 31.0, "T_amb": 21.0})
    assert a[0] == pytest.approx(action_for_temperature(31.0, 21.0, 55.0), abs=1e-6)


def test_feedback_switches_on_growing_oscillation_and_off_after_hold():
    """Bang-bang: a sensor oscillation of 0.05 h (above the 0.02 h threshold) switches
    heating on; after ``hold`` seconds of quiet it switches off.

    Reference: the rule in :mod:`agents.baselines` (deterministic synthetic signal).
    """
    fb = FeedbackController(3, 0.01, hold=0.5)
    fb.reset()
    obs = np.zeros(9, dtype=np.float32)
    assert fb.act(obs, {})[0] == -1.0
    acts = []
    for k in range(20):
        obs[:3] = 0.05 * (-1) ** k
        acts.append(fb.act(obs, {})[0])
    assert acts[-1] == 1.0
    obs[:3] = 0.0
    acts = [fb.act(obs, {})[0] for _ in range(150)]
    assert acts[0] == 1.0 and acts[-1] == -1.0


def test_bad_inputs_name_the_field():
    """One clear exception naming the field for bad input."""
    with pytest.raises(SmahcInputError, match="action"):
        ConstantController(2.0)
    with pytest.raises(SmahcInputError, match="env_overrides"):
        check_env_overrides({"scenario": "ramp"})
    with pytest.raises(SmahcInputError, match="controller"):
        evaluate("no-such-controller", episodes=1)
    with pytest.raises(SmahcInputError, match="episodes"):
        evaluate("none", episodes=0)
    with pytest.raises(SmahcInputError, match="amplitude_threshold"):
        FlutterCriteria(amplitude_threshold=-1.0)
    with pytest.raises(SmahcInputError, match="transient"):
        evaluate("none", episodes=1, env_kwargs={**TINY, "episode_time": 0.3})


# ----------------------------------------------------------------------------- evaluation
def test_evaluation_is_reproducible_and_seeds_matter():
    """Same seed, same numbers (bit for bit); another seed draws another scenario.

    Default random scenario on the tiny panel, 1 s episodes: the scenario trace and the
    perturbation come from the seeded generator only.
    """
    kw = {**TINY, "episode_time": 1.0}
    a = evaluate("scheduled", episodes=2, seed=11, env_kwargs=kw).to_dict()
    b = evaluate("scheduled", episodes=2, seed=11, env_kwargs=kw).to_dict()
    c = evaluate("scheduled", episodes=2, seed=12, env_kwargs=kw).to_dict()
    for d in (a, b, c):
        d.pop("wall_time")
    assert a == b
    assert a["per_episode"][0] != c["per_episode"][0]
    assert a["per_episode"][1]["seed"] == c["per_episode"][0]["seed"] == 12
    assert a["per_episode"][1] == c["per_episode"][0]  # episode i is reset(seed + i)


def test_observation_override_keeps_episodes_paired():
    """Adding the ``lambda_rate`` group changes the observation, not the episode.

    Same seed and actions: identical ``lambda``, ``T``, ``T_amb`` and rewards (exact); the
    extra component is the backward difference ``(lambda_k - lambda_k-1)/dt / lambda_ref``.
    """
    e1 = make_env(SHORT)
    e2 = make_env(SHORT, {"observation": ("sensors", "temperature", "lambda", "lambda_rate")})
    o1, i1 = e1.reset(seed=3)
    o2, i2 = e2.reset(seed=3)
    assert o2.shape[0] == o1.shape[0] + 1
    lam_prev = i2["lambda"]
    for k in range(30):
        a = np.array([0.3 * math.sin(k)], dtype=np.float32)
        o1, r1, *_, i1 = e1.step(a)
        o2, r2, *_, i2 = e2.step(a)
        assert r1 == r2
        for key in ("lambda", "T", "T_amb", "amplitude"):
            assert i1[key] == i2[key]
        rate = (i2["lambda"] - lam_prev) / 0.01 / e2.lambda_ref
        assert o2[-1] == pytest.approx(rate, rel=1e-5, abs=1e-5)
        lam_prev = i2["lambda"]


# ----------------------------------------------------------------------------- learning smoke
SMOKE_TOML = """
algo = "{algo}"
timesteps = 400
seed = 3
n_envs = 2
action_repeat = 2
[env]
config_overrides = {{"mesh.nx" = 4, "mesh.ny" = 4}}
n_modes = 6
episode_time = 0.6
observation = ["sensors", "temperature", "lambda", "lambda_rate"]
[eval]
freq = 200
episodes = 1
seed = 50
[checkpoint]
freq = 200
[algo_kwargs]
{algo_kwargs}
[policy]
net_arch = [16, 16]
"""
SMOKE_ALGO = {
    "ppo": "n_steps = 32\nbatch_size = 32\nn_epochs = 2\ngamma = 0.98",
    "sac": "learning_starts = 50\nbatch_size = 32\nbuffer_size = 1000\ngamma = 0.98",
}


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_learning_smoke_saves_and_reloads_with_normalisation(algo, tmp_path):
    """A few hundred steps of PPO / SAC on the tiny panel: runs, writes the final model,
    a checkpoint and the best model, each with its normalisation statistics, and the
    reloaded agent gives the same actions as the in-memory one.

    Invariants checked: ``obs_norm.json`` equals the pickled ``VecNormalize`` statistics;
    deterministic actions are identical (exact) after reload on 20 observations; a
    reloaded agent evaluated twice on the same seed gives the same numbers.
    """
    from agents.saved import AgentSpec, NormStats, SB3Controller, _algo_class
    from agents.sb3 import load_train_config
    from agents.sb3 import train as train_agent

    cfg_path = tmp_path / f"{algo}.toml"
    cfg_path.write_text(SMOKE_TOML.format(algo=algo, algo_kwargs=SMOKE_ALGO[algo]))
    cfg = load_train_config(cfg_path)
    out = tmp_path / "run"
    res = train_agent(cfg, out, progress=False)
    assert res.timesteps >= 400 and res.stopped_by == "timesteps"
    assert res.evaluations and res.best_dir is not None
    for d in ("final", "best", "checkpoints/step_200"):
        for f in ("model.zip", "vecnormalize.pkl", "obs_norm.json", "agent.json"):
            assert (out / d / f).is_file(), f"{d}/{f}"
    with open(out / "final" / "vecnormalize.pkl", "rb") as fh:
        vn = pickle.load(fh)
    norm = NormStats.load(out / "final" / "obs_norm.json")
    np.testing.assert_array_equal(norm.mean, vn.obs_rms.mean)
    np.testing.assert_array_equal(norm.var, vn.obs_rms.var)
    assert "smahc train --algo " + algo in res.reproduce

    spec = AgentSpec.locate(str(out))
    assert spec.algo == algo and spec.action_repeat == 2
    ctrl = spec.controller()
    model = _algo_class(algo).load(str(out / "final" / "model.zip"), device="cpu")
    ref = SB3Controller(model, NormStats.from_vecnormalize(vn), action_repeat=1)
    rng = np.random.default_rng(0)
    ctrl.action_repeat = 1
    for _ in range(20):
        o = rng.normal(size=norm.mean.size).astype(np.float32)
        np.testing.assert_array_equal(ctrl.act(o, {}), ref.act(o, {}))

    kw = dict(cfg.env)
    r1 = evaluate(str(out), episodes=1, seed=5, env_kwargs=kw).to_dict()
    r2 = evaluate(str(out), episodes=1, seed=5, env_kwargs=kw).to_dict()
    r1.pop("wall_time")
    r2.pop("wall_time")
    assert r1 == r2


# ----------------------------------------------------------------------------- CLI
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "smahc.cli", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_cli_evaluate_and_benchmark_contract(tmp_path):
    """``smahc evaluate --json`` prints one JSON object with the documented keys (today's,
    plus ``heating_over_oracle`` and ``oracle_heating_energy``: ``max`` heats more than the
    oracle), on v1 by default and on v0 with ``--env-id``; ``smahc benchmark`` writes the
    table (with the oracle ratio), JSON and three plots; a bad controller or environment
    id exits 2 with one line on stderr.

    ``max`` on the short ramp is flutter-free (module docstring: fully heated, the tiny
    panel's boundary stays above the ramp's 818), so the one episode counts 1 of 1, never
    beyond ``lambda_cr``, and its interval is Wilson's for 1 of 1 at z = 1.96,
    ``[1/(1 + z^2), 1]`` = [0.2065, 1] (computed here from the formula)."""
    env = json.dumps({**SHORT, "episode_time": 0.6})  # the climb needs heating
    p = _cli("evaluate", "--controller", "max", "--episodes", "1", "--seed", "4",
             "--env", env, "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["episodes"] == 1 and d["flutter_free_fraction"] == 1.0
    assert d["time_beyond_lambda_cr"] == 0.0 and d["max_amplitude_over_h"] < 0.1
    z2 = 1.959963984540054 ** 2
    assert d["flutter_free_ci95"] == pytest.approx([1.0 / (1.0 + z2), 1.0], abs=1e-9)
    for k in ("mean_amplitude_over_h", "max_amplitude_over_h", "heating_energy",
              "time_beyond_lambda_cr", "heating_over_oracle", "oracle_heating_energy"):
        assert isinstance(d[k], float)
    assert d["heating_over_oracle"] > 1.0
    assert d["heating_over_oracle"] == pytest.approx(d["heating_energy"]
                                                     / d["oracle_heating_energy"])
    p0 = _cli("evaluate", "--controller", "max", "--episodes", "1", "--seed", "4",
              "--env", env, "--env-id", "smahc/PanelFlutter-v0", "--json")
    assert p0.returncode == 0, p0.stderr
    d0 = json.loads(p0.stdout)
    # same trace; v1's oracle rides the safety rule, below lambda_cr (smahc_env.safety)
    assert d0["oracle_heating_energy"] <= d["oracle_heating_energy"] + 1e-9
    assert d["oracle_heating_energy"] <= 1.05 * d0["oracle_heating_energy"] + 1e-9
    assert d0["max_amplitude_over_h"] < d["max_amplitude_over_h"]  # v0: no excitation
    p = _cli("evaluate", "--controller", "max", "--env-id", "smahc/PanelFlutter-v7", "--json")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    p = _cli("evaluate", "--controller", "bogus", "--env", env, "--json")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "controller" in p.stderr
    out = tmp_path / "bench"
    p = _cli("benchmark", "--controllers", "none,max", "--episodes", "1", "--env", env,
             "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d["controllers"]) == {"none", "max"}
    for f in ("benchmark.md", "benchmark.json", "temperature.png", "lambda.png",
              "amplitude.png"):
        assert (out / f).is_file(), f
    md = (out / "benchmark.md").read_text()
    assert "| none |" in md and "heating / oracle" in md


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_time_limited_run_is_reproduced_by_its_step_count(algo, tmp_path):
    """A run stopped by the wall-clock limit records the steps of its last rollout
    boundary; ``timesteps = <that>`` without a limit gives the same model and statistics.

    Invariant (determinism): policy parameters and ``obs_norm.json`` identical (exact).
    """
    import torch

    from agents.saved import _algo_class
    from agents.sb3 import load_train_config
    from agents.sb3 import train as train_agent

    cfg_path = tmp_path / f"{algo}.toml"
    cfg_path.write_text(SMOKE_TOML.format(algo=algo, algo_kwargs=SMOKE_ALGO[algo]))
    base = load_train_config(cfg_path).replace(eval={"freq": 0}, checkpoint={"freq": 0})
    a = train_agent(base.replace(timesteps=10**7, time_limit_minutes=0.04), tmp_path / "a",
                    progress=False)
    rollout = 2 * 2 * 32 if algo == "ppo" else 2 * 2  # env steps: n_envs x repeat (x n_steps)
    assert a.stopped_by == "time_limit" and a.timesteps % rollout == 0
    assert a.timesteps > 2 * 50  # past SAC's learning_starts (50 transitions): it trained
    assert "--time-limit 0" in a.reproduce and f"--timesteps {a.timesteps}" in a.reproduce
    b = train_agent(base.replace(timesteps=a.timesteps), tmp_path / "b", progress=False)
    assert b.timesteps == a.timesteps and b.stopped_by == "timesteps"
    pa = _algo_class(algo).load(str(tmp_path / "a/final/model.zip")).policy.state_dict()
    pb = _algo_class(algo).load(str(tmp_path / "b/final/model.zip")).policy.state_dict()
    for k in pa:
        assert torch.equal(pa[k], pb[k]), k
    assert (tmp_path / "a/final/obs_norm.json").read_text() == \
        (tmp_path / "b/final/obs_norm.json").read_text()


@pytest.mark.slow
def test_cli_train_writes_a_loadable_agent(tmp_path, capsys):
    """``smahc train --json`` (in process) trains, prints one JSON object and the output
    directory is a valid ``--controller`` path."""
    from agents.saved import AgentSpec
    from smahc.cli import main

    cfg_path = tmp_path / "ppo.toml"
    cfg_path.write_text(SMOKE_TOML.format(algo="ppo", algo_kwargs=SMOKE_ALGO["ppo"]))
    out = tmp_path / "cli-run"
    rc = main(["train", "--algo", "ppo", "--config", str(cfg_path), "--timesteps", "128",
               "--seed", "1", "--n-envs", "2", "--out", str(out), "--no-progress", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["timesteps"] == 128 and d["algo"] == "ppo"
    assert "--seed 1" in d["reproduce"] and "--n-envs 2" in d["reproduce"]
    assert AgentSpec.locate(str(out)).path == out / "final" / "agent.json"
    assert main(["train", "--algo", "sac", "--config", str(cfg_path), "--out",
                 str(tmp_path / "x"), "--json"]) == 2  # the file is for ppo


@pytest.mark.parametrize("name", ["ppo-default", "sac-default"])
def test_shipped_agent_is_small_loadable_and_documented(name):
    """The shipped agents: model + statistics + JSON (< 1 MB each), a reproduce command,
    and a controller whose observation size matches the environment it asks for.

    The agent records the ROM / table keys it was trained on: loading it on the tiny
    panel warns (:class:`AgentModelWarning`), on the default one it must not.
    """
    import warnings

    from agents.saved import AgentModelWarning, AgentSpec, shipped_agents

    assert name in shipped_agents()  # the README's benchmark rows are of these two
    spec = AgentSpec.locate(name)
    base = spec.path.parent
    for f in (spec.path, base / spec.meta["model"], base / spec.meta["obs_norm"]):
        assert f.is_file() and f.stat().st_size < 1_000_000, f
    assert spec.meta["reproduce"].startswith(f"smahc train --algo {spec.algo} ")
    assert spec.meta["env_id"] == "smahc/PanelFlutter-v1"  # retrained on v1 (issue 22)
    default_env = make_env({}, spec.env_overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("error", AgentModelWarning)
        spec.controller(default_env)
    default_env.close()
    env = make_env(TINY, spec.env_overrides)
    with pytest.warns(AgentModelWarning) as rec:
        ctrl = spec.controller(env)
    assert {"rom_key", "table_key"} <= {k for w in rec for k in ("rom_key", "table_key")
                                       if k in str(w.message)}
    obs, info = env.reset(seed=0)
    ctrl.reset(0, info)
    a = ctrl.act(obs, info)
    assert a.shape == (1,) and -1.0 <= a[0] <= 1.0
    env.close()


def test_standby_structure_training_wrapper_matches_the_evaluation_controller():
    """``structure = "standby"``: the training wrapper (one scheduler per panel, from the
    vector env's info) and the evaluation controller (scheduler on the single env) turn
    the same agent action into the same temperatures.

    Invariant: the vector env equals single envs reset with the same seeds (bit for bit),
    so with a constant agent action ``a = -0.4`` (stand-by ``T_amb + 0.3 (T_max -
    T_amb)``) the two paths give identical ``T`` traces (exact) over 60 steps.
    """
    from agents.saved import standby_temperature
    from agents.sb3 import _standby_class
    from smahc_env.sb3 import SB3VecEnv

    kw = {**TINY, "episode_time": 1.0}
    venv = _standby_class()(SB3VecEnv(num_envs=2, parallel=False,
                                      info_keywords=("lambda", "T", "T_amb"), **kw))
    venv.seed(21)
    venv.reset()
    env = make_env(kw)
    ref = ScheduledController.from_env(env)
    _, info = env.reset(seed=22)  # sub-environment 1 is seeded 21 + 1
    ref.reset(22, info)
    a = np.full((2, 1), -0.4, dtype=np.float32)
    for _ in range(60):
        venv.step_async(a)
        _, _, _, infos = venv.step_wait()
        ref.standby = standby_temperature(-0.4, info["T_amb"], ref.T_max)
        _, _, _, _, info = env.step(ref.act(None, info))
        assert infos[1]["T"] == info["T"]
    assert info["T"] > info["T_amb"] + 1.0  # the stand-by heats
    venv.close()
    env.close()
