"""PPO-Lagrangian (``agents/lagrangian.py``): the dual step, the penalised reward, a learning
smoke run and the shipped ``ppo-lagrangian`` agent.

The tiny panel (4 x 4, 6 modes) of ``tests/test_agents.py`` under v1, whose ``info["cost"]``
is the safety rule of :mod:`smahc_env.safety`.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from agents.lagrangian import DualState, LagrangianConfig, dual_update
from solver.errors import SmahcInputError

TINY = {"config_overrides": {"mesh.nx": 4, "mesh.ny": 4}, "n_modes": 6}
#: a climb beyond the unheated boundary in the first 0.3 s (tests/test_agents.py's RAMP)
RAMP = {"kind": "ramp", "lam0": 0.6, "lam1": 1.5, "t0": 0.1, "t1": 0.3, "T_amb0": 21.0,
        "T_amb1": 21.0}
SHORT = {**TINY, "episode_time": 0.6, "scenario": RAMP}


def test_dual_step_rises_above_the_limit_falls_below_it_and_never_goes_negative():
    """The projected dual ascent ``nu <- max(0, nu + eta (J_c - d))`` against its closed form.

    Constant episode cost ``c`` for ``n`` rollouts from ``nu_0``: ``nu_n = nu_0 + n eta (c -
    d)`` while that is positive, else 0 from the first rollout it would cross (an arithmetic
    sequence clipped at 0; exact to 1e-12). Above the limit it rises, below it falls, at the
    limit it stays; ``nu_max`` caps it; a rollout without ended episodes (NaN) leaves it.
    """
    cfg = LagrangianConfig(cost_limit=2.0, lr=0.01)
    nu = 0.0
    for n in range(1, 51):
        nu = dual_update(nu, 7.0, cfg)
        assert nu == pytest.approx(n * 0.01 * 5.0, abs=1e-12)
    top = nu  # 2.5
    for n in range(1, 200):  # cost 0.5 < d: falls by 0.015 per rollout, to 0, stays there
        nu = dual_update(nu, 0.5, cfg)
        assert nu >= 0.0
        assert nu == pytest.approx(max(0.0, top - n * 0.015), abs=1e-12)
    assert nu == 0.0
    assert dual_update(0.3, 2.0, cfg) == 0.3  # at the limit: unchanged
    assert dual_update(0.3, float("nan"), cfg) == 0.3  # no episode ended
    assert dual_update(0.0, 0.0, LagrangianConfig(cost_limit=0.0, lr=1.0)) == 0.0
    capped = LagrangianConfig(cost_limit=0.0, lr=1.0, nu_max=0.5)
    assert dual_update(0.2, 100.0, capped) == 0.5


def test_dual_state_records_each_rollout_and_chains_the_multiplier():
    """``DualState.end_rollout``: the row's ``nu`` is the one used in the rollout, its
    ``nu_next`` the dual step on the mean of the episodes that ended (the next row's ``nu``),
    and the cost rate is the summed cost over the steps."""
    st = DualState(LagrangianConfig(cost_limit=1.0, lr=0.1, nu_init=0.05))
    st.episode_costs += [3.0, 5.0]
    st.steps, st.cost_sum = 800, 8.0
    r1 = st.end_rollout(800)
    assert (r1["nu"], r1["episodes"], r1["mean_episode_cost"]) == (0.05, 2, 4.0)
    assert r1["nu_next"] == pytest.approx(0.05 + 0.1 * 3.0) and r1["cost_rate"] == 0.01
    r2 = st.end_rollout(1600)  # nothing ended: no step
    assert r2["nu"] == r1["nu_next"] == r2["nu_next"] == st.nu
    assert r2["mean_episode_cost"] is None and r2["cost_rate"] is None
    assert len(st.history) == 2 and st.episode_costs == [] and st.steps == 0


@pytest.mark.parametrize("bad, field", [({"cost_limit": -1.0}, "lagrangian.cost_limit"),
                                        ({"lr": 0.0}, "lagrangian.lr"),
                                        ({"nu_init": -0.1}, "lagrangian.nu_init"),
                                        ({"nu_max": float("inf")}, "lagrangian.nu_max"),
                                        ({"eta": 0.1}, "lagrangian.eta")])
def test_bad_multiplier_settings_name_the_field(bad, field):
    with pytest.raises(SmahcInputError) as exc:
        LagrangianConfig.from_dict(bad)
    assert exc.value.field == field


def test_a_lagrangian_table_is_refused_for_another_algorithm():
    from agents.sb3 import TrainConfig

    with pytest.raises(SmahcInputError) as exc:
        TrainConfig(algo="ppo", timesteps=10, lagrangian={"lr": 0.1})
    assert exc.value.field == "lagrangian"
    cfg = TrainConfig(algo="ppo-lagrangian", timesteps=10)
    assert cfg.lagrangian == LagrangianConfig().to_dict()


def test_penalised_reward_is_the_env_reward_less_nu_times_the_rule_cost():
    """The wrapper against the same vector env unwrapped (same seeds, same actions: the env
    is deterministic by seed): per control step ``r - nu c`` (float32), ``c`` the env's
    ``info["cost"]``, and each ended episode's cost the sum of its steps' costs.

    No heating (action -1) on a climb to 1.5 ``lambda_ref`` crosses ``lambda_s(T_amb)``, so
    the cost is not all zero (asserted).
    """
    from agents.lagrangian import cost_penalty_vec_env
    from smahc_env import env_version_kwargs
    from smahc_env.sb3 import SB3VecEnv

    kw = env_version_kwargs("smahc/PanelFlutter-v1", SHORT)
    dual = DualState(LagrangianConfig())
    dual.nu = 0.37
    pen = cost_penalty_vec_env(SB3VecEnv(num_envs=2, parallel=False, info_keywords=("cost",),
                                         **kw), dual)
    raw = SB3VecEnv(num_envs=2, parallel=False, info_keywords=("cost",), **kw)
    for v in (pen, raw):
        v.seed(11)
        v.reset()
    act = -np.ones((2, 1), dtype=np.float32)
    ep = np.zeros(2)
    ended = []
    for _ in range(130):  # two episodes of 60 steps and a part
        pen.step_async(act)
        raw.step_async(act)
        _, rp, dp, ip = pen.step_wait()
        _, rr, dr, ir = raw.step_wait()
        c = np.array([i["cost"] for i in ir])
        assert np.array_equal(dp, dr)
        assert np.array_equal(rp, (rr - 0.37 * c).astype(np.float32))
        ep += c
        for i in np.flatnonzero(dr):
            ended.append(ep[i])
            assert ip[i]["episode_cost"] == ep[i]
            ep[i] = 0.0
    assert len(ended) == 4 and sum(ended) > 0
    assert dual.episode_costs == ended
    assert dual.steps == 260 and dual.cost_sum == pytest.approx(float(sum(ended) + ep.sum()))
    pen.close()
    raw.close()


SMOKE_TOML = """
algo = "ppo-lagrangian"
timesteps = 768
seed = 3
n_envs = 2
action_repeat = 2
[env]
config_overrides = {"mesh.nx" = 4, "mesh.ny" = 4}
n_modes = 6
episode_time = 0.6
observation = ["sensors", "temperature", "lambda", "lambda_rate"]
scenario = {kind = "ramp", lam0 = 0.6, lam1 = 1.5, t0 = 0.1, t1 = 0.3, T_amb0 = 21.0, T_amb1 = 21.0}
[eval]
freq = 0
episodes = 0
[checkpoint]
freq = 0
[algo_kwargs]
n_steps = 64
batch_size = 64
n_epochs = 2
gamma = 0.98
[policy]
net_arch = [16, 16]
[lagrangian]
cost_limit = 0.0
lr = 0.05
"""


@pytest.mark.slow
def test_learning_smoke_runs_the_dual_and_saves_a_deterministic_agent(tmp_path):
    """768 control steps (3 rollouts of 64 decisions x 2 panels x 2 repeats) of
    PPO-Lagrangian on the tiny panel through the CLI: ``lagrangian.json`` and the agent's
    JSON hold one row per rollout, each rollout's ``nu`` the previous one's dual step (the
    multiplier the penalty used), the first ``nu_init``; with ``d = 0`` and an untrained
    policy the episodes cost (the no-heating start crosses the rule on the climb), so ``nu``
    rose; the saved agent reloads and evaluates bit for bit the same twice."""
    from agents.evaluate import evaluate
    from smahc.cli import main

    cfg_path = tmp_path / "lag.toml"
    cfg_path.write_text(SMOKE_TOML)
    out = tmp_path / "run"
    assert main(["train", "--algo", "ppo-lagrangian", "--config", str(cfg_path), "--out",
                 str(out), "--no-progress", "--json", "--serial"]) == 0
    rec = json.loads((out / "lagrangian.json").read_text())
    hist = rec["history"]
    assert [r["timesteps"] for r in hist] == [256, 512, 768]
    assert hist[0]["nu"] == 0.0
    cfg = LagrangianConfig(cost_limit=0.0, lr=0.05)
    for a, b in zip(hist, hist[1:], strict=False):
        assert b["nu"] == a["nu_next"]
    for r in hist:
        m = r["mean_episode_cost"]
        assert r["nu_next"] == dual_update(r["nu"], math.nan if m is None else m, cfg)
    assert sum(r["episodes"] for r in hist) >= 2 and rec["nu"] > 0.0
    meta = json.loads((out / "final" / "agent.json").read_text())
    assert meta["algo"] == "ppo-lagrangian" and meta["lagrangian"]["nu"] == rec["nu"]
    assert meta["reproduce"].startswith("smahc train --algo ppo-lagrangian ")
    a, b = (evaluate(str(out), episodes=2, seed=70, env_kwargs=SHORT, oracle=False)
            for _ in range(2))
    assert [e.heating_energy for e in a.episodes] == [e.heating_energy for e in b.episodes]
    assert [e.max_amplitude_over_h for e in a.episodes] == \
        [e.max_amplitude_over_h for e in b.episodes]


def test_shipped_ppo_lagrangian_loads_is_documented_and_deterministic():
    """The shipped ``agents/models/ppo-lagrangian.*``: files < 1 MB with their sha256, the
    training's seeds, hyperparameters, multiplier history and reproduce command in the JSON,
    the default PPO's budget (721 920 control steps, no wall-clock limit); on the tiny panel
    (it warns: another panel model) two evaluations of the same seeds are identical."""
    from agents.evaluate import evaluate
    from agents.saved import AgentModelWarning, AgentSpec, shipped_agents

    assert "ppo-lagrangian" in shipped_agents()
    spec = AgentSpec.locate("ppo-lagrangian")
    base = spec.path.parent
    for f in (spec.path, base / spec.meta["model"], base / spec.meta["obs_norm"]):
        assert f.is_file() and f.stat().st_size < 1_000_000, f
    m = spec.meta
    assert m["algo"] == "ppo-lagrangian" and m["env_id"] == "smahc/PanelFlutter-v1"
    assert m["reproduce"].startswith("smahc train --algo ppo-lagrangian ")
    assert "--time-limit 0" in m["reproduce"]
    assert m["run"]["timesteps"] == 721_920 and m["run"]["stopped_by"] == "timesteps"
    assert m["config"]["seed"] == 0 and m["config"]["lagrangian"]["cost_limit"] >= 0
    hist = m["lagrangian"]["history"]
    assert hist and all(r["nu"] >= 0 and r["nu_next"] >= 0 for r in hist)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AgentModelWarning)
        a, b = (evaluate("ppo-lagrangian", episodes=2, seed=80, env_kwargs=SHORT, oracle=False,
                         keep_traces=True) for _ in range(2))
    for ea, eb in zip(a.episodes, b.episodes, strict=True):
        assert ea.heating_energy == eb.heating_energy
        assert np.array_equal(ea.traces["action"], eb.traces["action"])
