"""Domain randomisation of the panel (``V_s``, prestrain): the family of FE panels.

Small panels (4 x 4 mesh, a three-point flutter table dT = 0, 10, 20 C, T_max = 41 C),
built once per session into a temporary cache; the two-member family of most tests is
``V_s`` in {0.09, 0.11} at a prestrain of 4 % (the presets' draws are tested on the
presets' own families).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smahc_env
from smahc_env.disturbance import RANDOMIZATION_TEST, RANDOMIZATION_TRAIN, Randomization
from smahc_env.env import PanelFlutterEnv
from smahc_env.family import member_overrides
from smahc_env.layout import P_TAU
from smahc_env.vector_env import PanelFlutterVectorEnv
from solver.errors import SmahcInputError

V1 = "smahc/PanelFlutter-v1"
FAMILY = {"volume_fraction": (0.09, 0.11), "prestrain": (0.04,)}


@pytest.fixture(scope="session")
def small(tmp_path_factory):
    d = tmp_path_factory.getbasetemp() / "smahc_family_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=0.3, cache=str(d),
                scenario={"kind": "constant", "lam": 0.9, "T_amb": 21.0})


def _v1(small, **kw):
    return PanelFlutterEnv(**smahc_env.env_version_kwargs(V1, {**small, **kw}))


def _rollout(env, n, actions):
    rows = []
    for k in range(n):
        obs, r, term, trunc, info = env.step(np.array([actions[k]]))
        rows.append((obs.copy(), r, term, trunc, info))
        if term or trunc:
            break
    return rows


def test_draws_are_deterministic_by_seed_and_cover_the_documented_values(small):
    """``"train"`` draws ``V_s`` from {0.10, 0.105, 0.11} and the prestrain from {3, 3.25} %
    (each pair of the 3 x 2 family within 60 episodes), ``"test"`` from {0.1025, 0.1075,
    0.1125} x {3.125, 3.375} %, none a training value; ``info`` carries them with
    the lag and the offset (which stay in their ranges); the same seed draws the same
    member."""
    for name, preset in (("train", RANDOMIZATION_TRAIN), ("test", RANDOMIZATION_TEST)):
        env = _v1(small, randomization=name)
        seen = set()
        for s in range(60):
            _, info = env.reset(seed=s)
            seen.add((info["V_s"], info["prestrain"]))
            assert preset.thermal_tau[0] <= info["thermal_tau"] <= preset.thermal_tau[1]
            assert info["thermal_tau"] == env.unwrapped.core.pan[0, P_TAU]
            assert 0.0 <= info["T_amb_offset"] <= preset.T_amb_offset[1]
            assert info["T_amb"] == pytest.approx(21.0 + info["T_amb_offset"], abs=1e-12)
        assert seen == {(v, p) for v in preset.volume_fraction for p in preset.prestrain}
        _, a = env.reset(seed=7)
        _, b = env.reset(seed=7)
        assert (a["V_s"], a["prestrain"], a["thermal_tau"]) == \
            (b["V_s"], b["prestrain"], b["thermal_tau"])
    assert not set(RANDOMIZATION_TEST.volume_fraction) & set(RANDOMIZATION_TRAIN.volume_fraction)
    assert not set(RANDOMIZATION_TEST.prestrain) & set(RANDOMIZATION_TRAIN.prestrain)


def test_member_table_is_the_flutter_boundary_of_that_panel_in_the_nominal_flight(small):
    """Each member's table is an independent FE ``flutter_boundary`` of its panel (damped,
    4 x 4): computed on the member's plain configuration (``V_s``, prestrain and the
    physical mass ratio ``mu`` scaled by ``(rho h)_nom / (rho h)_member``, its own computed
    ``D110``) and converted to the nominal ``lambda`` by ``D110_member / D110_nom``
    (``lambda D110 = 2 q a^3 / beta`` is the flight, the same for every panel;
    :mod:`smahc_env.family`). Tolerance 1.2 in ``lambda`` (0.2 %): both boundaries are
    bisected to 0.5. Physics check: the panel with more SMA is the stronger when heated."""
    from smahc_env.physics import _resolve_config
    from solver.config import with_overrides
    from solver.flutter import flutter_boundary
    from solver.laminate import d110, laminate_state
    from solver.model import build_model

    env = _v1(small, randomization=FAMILY)
    fam = env.unwrapped.core.family
    nom = _resolve_config(env.unwrapped.params)
    rho_nom = laminate_state(nom, nom.T_ref).rho_h
    peaks = []
    for m in fam:
        cfg = with_overrides(nom, {"sma.volume_fraction": m.volume_fraction,
                                   "sma.prestrain": m.prestrain})
        cfg = with_overrides(cfg, {"aero.mu_over_M": nom.aero.mu_over_M * rho_nom
                                   / laminate_state(cfg, cfg.T_ref).rho_h})
        model = build_model(cfg)
        scale = d110(cfg) / d110(nom)
        assert abs(scale - 1.0) > 1e-3  # the conversion is tested, not trivially 1
        tab = m.physics.table
        for dT, lcr in zip(tab.dT, tab.lambda_cr, strict=True):
            ref = flutter_boundary(model, float(dT), criterion="damped", tol=0.5)
            assert ref.status in ("flutter", "flutter_postbuckled"), (m, dT, ref.status)
            assert lcr == pytest.approx(ref.lambda_cr_damped * scale, abs=1.2), (m, dT)
        peaks.append(float(np.max(tab.lambda_cr)))
    assert peaks[1] > peaks[0]


def test_member_episode_equals_an_env_built_with_that_members_config(small):
    """An episode on a drawn member evolves exactly as an environment built directly with
    the member's configuration (``config_overrides`` of :func:`member_overrides`, the
    nominal ``lambda_ref``, the drawn lag; its ROM and table built afresh, ``cache=False``)
    from the same state: observations, rewards and infos bit for bit over 30 steps."""
    from smahc_env.physics import _resolve_config

    env = _v1(small, randomization=FAMILY)
    core = env.unwrapped.core
    actions = np.random.default_rng(3).uniform(-1, 1, 30)
    for seed in (0, 1, 2, 3):
        _, info = env.reset(seed=seed)
        ov = member_overrides(_resolve_config(env.unwrapped.params), info["V_s"],
                              info["prestrain"])
        direct = _v1(small, config_overrides={**small["config_overrides"], **ov},
                     lambda_ref=env.unwrapped.lambda_ref, thermal_tau=info["thermal_tau"],
                     cache=False)
        dc = direct.unwrapped.core
        direct.reset(seed=seed)
        assert dc.physics is not core.physics
        np.testing.assert_array_equal(dc.physics.table.lambda_cr, core.physics.table.lambda_cr)
        for name in ("X", "SC", "pan", "out", "obs", "noise"):
            getattr(dc, name)[...] = getattr(core, name)
        a = _rollout(env, 30, actions)
        b = _rollout(direct, 30, actions)
        assert len(a) == len(b) == 30
        for (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) in zip(a, b, strict=True):
            np.testing.assert_array_equal(o1, o2)
            assert (r1, t1, u1) == (r2, t2, u2)
            for k, v in i2.items():
                assert i1[k] == v or (v != v and i1[k] != i1[k]), k
        direct.close()
    # both members were drawn
    assert len({env.reset(seed=s)[1]["V_s"] for s in range(8)}) == 2


def test_check_env_is_clean_with_panel_randomisation(small):
    """Gymnasium's ``check_env`` passes without a warning with a panel family (the
    observation space is the nominal panel's for every member)."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = _v1(small, randomization=FAMILY)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    env.close()


def test_oracle_uses_the_members_table_and_mpc_the_nominal_one(small):
    """The oracle's problem carries the drawn member's table (it knows the panel: its
    safety rule, and with ``rule=False`` its flutter table); the MPC reads the nominal
    table (what an agent may know), also when built mid-run."""
    from agents.mpc import mpc_controller
    from agents.oracle import episode_problem

    env = _v1(small, randomization=FAMILY)
    nominal = np.array(env.unwrapped.flutter_table.lambda_cr)
    mpc = mpc_controller(env)
    for s in range(4):
        _, info = env.reset(seed=s)
        m = env.unwrapped.core.family[env.unwrapped.core._member]
        assert m.volume_fraction == info["V_s"]
        prob = episode_problem(env)  # the safety rule of the member (smahc_env.safety)
        np.testing.assert_array_equal(prob.lcr_grid, env.unwrapped.safety_table.lambda_s)
        assert np.all(prob.lcr_grid <= env.unwrapped.safety_table.lambda_cr)
        prob = episode_problem(env, rule=False)  # the member's flutter table itself
        np.testing.assert_array_equal(prob.lcr_grid, m.physics.table.lambda_cr)
        assert np.max(np.abs(prob.lcr_grid - nominal)) > 1.0
        np.testing.assert_array_equal(mpc.lcr_grid, nominal)
        # built after a reset on another member: still the nominal table
        np.testing.assert_array_equal(mpc_controller(env).lcr_grid, nominal)
        np.testing.assert_array_equal(env.unwrapped.nominal_flutter_table.lambda_cr, nominal)


def test_default_and_actuator_only_randomisation_are_unchanged(small):
    """Without randomisation there is no panel family and no extra info key; the
    actuator-only presets draw exactly the lag and offset of ``"train"`` / ``"test"`` (the
    member is drawn after them) on the nominal panel."""
    env = _v1(small)
    _, info = env.reset(seed=1)
    assert env.unwrapped.core.family is None and "V_s" not in info
    _, r, _, _, info = env.step(np.zeros(1))
    assert "V_s" not in info
    for a, b in (("train", "train-actuator"), ("test", "test-actuator")):
        ea, eb = _v1(small, randomization=a), _v1(small, randomization=b)
        assert eb.unwrapped.core.family is None
        for s in range(3):
            ia, ib = ea.reset(seed=s)[1], eb.reset(seed=s)[1]
            assert (ia["thermal_tau"], ia["T_amb_offset"]) == \
                (ib["thermal_tau"], ib["T_amb_offset"])
            assert ib["V_s"] == 0.1 and ib["prestrain"] == 0.03


def test_bad_panel_randomisation_gives_one_line_errors_naming_the_field(small):
    """``V_s`` outside [0, 1), a prestrain the recovery table does not cover and an empty
    set are refused, naming the field, in one line."""
    for spec, field in (({"volume_fraction": (0.1, 1.0)}, "randomization.volume_fraction"),
                        ({"volume_fraction": (-0.1,)}, "randomization.volume_fraction"),
                        ({"volume_fraction": ()}, "randomization.volume_fraction"),
                        ({"prestrain": (0.03, 0.06)}, "randomization.prestrain"),
                        ({"prestrain": (0.02,)}, "randomization.prestrain")):
        with pytest.raises(SmahcInputError) as ei:
            _v1(small, randomization=spec)
        assert ei.value.field == field, (spec, ei.value.field)
        assert "\n" not in str(ei.value)
    assert Randomization(volume_fraction=[0.1]).randomizes_panel


@pytest.mark.parametrize("parallel", [False, True])
def test_vector_env_runs_each_panel_on_its_own_member(small, parallel):
    """The native vector env (4 panels, serial and threaded kernel) equals 4 single envs
    reset with seeds ``seed + i``, with panel randomisation: observations, rewards,
    terminations and every info column bit for bit over 25 steps, through an autoreset
    (each sub-environment draws its own member; both members run at once)."""
    kw = smahc_env.env_version_kwargs(V1, {**small, "randomization": FAMILY,
                                           "episode_time": 0.15})
    vec = PanelFlutterVectorEnv(num_envs=4, parallel=parallel, **kw)
    singles = [PanelFlutterEnv(**kw) for _ in range(4)]
    obs, info = vec.reset(seed=10)
    refs = [e.reset(seed=10 + i) for i, e in enumerate(singles)]
    assert len(set(info["V_s"])) == 2
    for i, (o, inf) in enumerate(refs):
        np.testing.assert_array_equal(obs[i], o)
        assert info["V_s"][i] == inf["V_s"] and info["thermal_tau"][i] == inf["thermal_tau"]
    rng = np.random.default_rng(0)
    ended = np.zeros(4, dtype=bool)
    resets = 0
    for _ in range(25):
        a = rng.uniform(-1, 1, (4, 1))
        obs, r, term, trunc, info = vec.step(a)
        for i, e in enumerate(singles):
            if ended[i]:  # next-step autoreset: the single env resets with its own stream
                o, inf = e.reset()
                resets += 1
                np.testing.assert_array_equal(obs[i], o)
                assert info["V_s"][i] == inf["V_s"]
                continue
            o, ri, ti, ui, inf = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert (r[i], term[i], trunc[i]) == (ri, ti, ui)
            for k in ("T", "lambda_cr", "motion_peak", "amplitude", "V_s", "T_measured"):
                assert info[k][i] == inf[k] or (info[k][i] != info[k][i] and inf[k] != inf[k])
        ended = term | trunc
    assert resets >= 4
    vec.close()


@pytest.mark.slow
def test_cli_benchmark_on_the_held_out_distribution_says_so(small, tmp_path):
    """``smahc benchmark --randomization test``: every row and the JSON say which
    distribution ran, each episode records its draws (from the test family, within the
    test ranges), the oracle solves the drawn panel's problem (its heating is finite and
    ``max`` heats more); a bad ``--randomization`` exits 2 with one line on stderr."""
    import json
    import subprocess
    import sys

    # a climb above the unheated boundary that the oracle must heat for
    env = json.dumps({**small, "episode_time": 0.6, "scenario": {
        "kind": "ramp", "lam0": 0.8, "lam1": 1.03, "t0": 0.3, "t1": 0.4, "T_amb0": 21.0,
        "T_amb1": 21.0}})
    out = tmp_path / "bench"
    args = [sys.executable, "-m", "smahc.cli", "benchmark", "--controllers", "max,oracle",
            "--episodes", "3", "--transient", "0.1", "--env", env, "--randomization", "test",
            "--out", str(out), "--json"]
    p = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["randomization"] == "test"
    assert all(s["randomization"] == "test" for s in d["controllers"].values())
    md = (out / "benchmark.md").read_text()
    assert "| max (randomised: test) |" in md and "| oracle (randomised: test) |" in md
    per = json.loads((out / "benchmark.json").read_text())["per_episode"]
    for e in per["oracle"]:
        dr = e["drawn"]
        assert dr["V_s"] in RANDOMIZATION_TEST.volume_fraction
        assert dr["prestrain"] in RANDOMIZATION_TEST.prestrain
        assert 1.0 <= dr["thermal_tau"] <= 3.0 and 0.0 <= dr["T_amb_offset"] <= 3.0
        assert math.isfinite(e["oracle_heating_energy"])
    assert [e["drawn"] for e in per["max"]] == [e["drawn"] for e in per["oracle"]]
    assert d["controllers"]["max"]["heating_over_oracle"] > 1.0
    assert d["controllers"]["oracle"]["oracle_feasible_fraction"] == 1.0
    bad = subprocess.run(args[:-5] + ["--randomization", "bogus", "--out", str(out), "--json"],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
