"""``smahc/PanelFlutter-v2`` and its plant (:mod:`smahc_env.sma_plant`): registration,
``check_env``, determinism, v0/v1 untouched, hysteresis through the env, bad input, energy
accounting, the ROM's exact affine dependence on ``sigma_r``, the 2-D table lookups.

Environments are tiny (4 x 4 mesh, a three-point flutter table dT = 0, 10, 20 C, T_max =
41 C, 3 s episodes, three sigma_r columns), built once per module into the session's
temporary cache (shared with tests/test_env_v1.py).
"""

from __future__ import annotations

import hashlib
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smahc_env
from smahc_env.env import PanelFlutterEnv
from smahc_env.env_v2 import PanelFlutterV2Env, table_at
from smahc_env.sma_plant import plant_initial_state, plant_params, plant_step
from solver.errors import SmahcInputError
from solver.materials import recovery_stress

V2 = "smahc/PanelFlutter-v2"
#: the tiny env's 2-D table columns (Pa): 80 MPa apart, up to above the 41 C stress (156 MPa)
SIGMA_GRID = (0.0, 80e6, 160e6)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=3.0, cache=str(d), sigma_r_grid=SIGMA_GRID)


def _v1kw(tiny):
    """tests/test_env_v1.py's tiny v1 panel (its 0.5 s episodes: the same safety table)."""
    kw = {k: v for k, v in tiny.items() if k != "sigma_r_grid"}
    return {**kw, "episode_time": 0.5}


@pytest.fixture(scope="module")
def env2(tiny):
    e = PanelFlutterV2Env(**tiny)
    yield e
    e.close()


def _rollout(env, seed, n=50, actions=None):
    rng = np.random.default_rng(1)
    obs, info = env.reset(seed=seed)
    obs_l, rews, infos = [obs], [], [info]
    for k in range(n):
        a = rng.uniform(-1, 1, 1) if actions is None else np.array([actions(k)])
        obs, r, te, tr, info = env.step(a)
        obs_l.append(obs)
        rews.append(r)
        infos.append(info)
        if te or tr:
            break
    return np.array(obs_l), np.array(rews), infos


def _hash(env, seeds=(3, 4), n=50) -> str:
    h = hashlib.sha256()
    for s in seeds:
        o, r, infos = _rollout(env, s, n)
        h.update(o.tobytes())
        h.update(r.tobytes())
        for i in infos:
            h.update(repr(sorted(i.items())).encode())
    return h.hexdigest()


def test_v2_registered_and_check_env_clean(tiny, env2):
    """Registered with the 400-step limit; Gymnasium's ``check_env`` passes with warnings
    as errors (observations inside the box, float32, seeding)."""
    from gymnasium.utils.env_checker import check_env

    spec = gym.spec(V2)
    assert spec.entry_point == "smahc_env.env_v2:PanelFlutterV2Env"
    assert spec.max_episode_steps == 400
    assert V2 == smahc_env.V2_ENV_ID and V2 not in smahc_env.ENV_VERSIONS
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env2, skip_render_check=True)
        made = gym.make(V2, **tiny)  # through gymnasium's wrappers (the passive checker)
        made.reset(seed=0)
        for _ in range(3):
            made.step(made.action_space.sample())
        made.close()
    assert env2.observation_space.shape == (2 * 3 + 4,)


def test_v2_seeded_episodes_bit_identical(tiny, env2):
    """Two envs reset with the same seed: the same observations, rewards and infos, bit
    for bit; another seed differs from the first observation (the noise)."""
    other = PanelFlutterV2Env(**tiny)
    oa, ra, ia = _rollout(env2, 11)
    ob, rb, ib = _rollout(other, 11)
    assert oa.tobytes() == ob.tobytes() and ra.tobytes() == rb.tobytes()
    assert [sorted(x.items()) for x in ia] == [sorted(x.items()) for x in ib]
    oc, _, _ = _rollout(env2, 12)
    assert not np.array_equal(oa[0], oc[0])


def test_v0_v1_rollouts_unchanged_by_running_v2(tiny):
    """v2 shares v1's physics (ROM, tables) in the process and writes only its own copies:
    seeded v0 and v1 rollouts hash the same before and after a v2 episode."""
    v0 = PanelFlutterEnv(**_v1kw(tiny))
    v1 = PanelFlutterEnv(**smahc_env.env_version_kwargs("smahc/PanelFlutter-v1", _v1kw(tiny)))
    before = (_hash(v0), _hash(v1))
    e2 = PanelFlutterV2Env(**tiny)
    _rollout(e2, 5, n=50, actions=lambda k: 1.0)
    assert (_hash(v0), _hash(v1)) == before


def test_hysteresis_through_the_env(tiny):
    """Heat, then cool: sigma_r stays at its peak on cooling (Brinson 1993 with Theta = 0:
    no forward transformation until ``T_f <= M_s + sigma_r / C_M``, 4.9 + 150/8 = 24 C
    here), above the heating table at the same fibre temperature, and lambda_cr follows the
    state, not the temperature. Exact (1e-12 relative) on the held stress."""
    env = PanelFlutterV2Env(**tiny, P_max=3.0e5)
    _, _, infos = _rollout(env, 2, n=200, actions=lambda k: 1.0 if k < 40 else -1.0)
    peak = infos[40]
    end = infos[-1]
    assert end["T_fibre"] < peak["T_fibre"] - 4.0  # cooled by more than 4 C
    assert abs(end["sigma_r"] - peak["sigma_r"]) <= 1e-12 * peak["sigma_r"]
    model = env.plant.model
    onset = model.params.M_s + peak["sigma_r"] / model.params.C_M
    assert end["T_fibre"] > onset
    cfg = env.core.physics.config
    s_heat = float(recovery_stress(end["T_fibre"], cfg.sma.prestrain, cfg.sma.recovery))
    assert end["sigma_r"] > s_heat + 5e6  # the heating branch is > 5 MPa lower there
    # the 2-D boundary on cooling differs from the heating-curve table at the same T
    v1_lcr = float(env.flutter_table(end["T"]))
    assert abs(end["lambda_cr"] - v1_lcr) > 0.01 * v1_lcr
    assert end["lambda_cr"] == table_at(*env._tab, end["T"] - env.T_ref, end["sigma_r"])


def test_structure_follows_the_held_stress(tiny):
    """The ROM sees ``sigma_r``: from 41 C on the heating curve with the heater off at
    ``lambda`` = 872 (below the 922 of the 41 C boundary), the laminate cools to 32 C in
    3 s, where v1's boundary is 765 but the held 156 MPa give 1018; v2's panel stays quiet
    (peak below 0.03 h after 0.5 s) while the same env with the ROM's arrays at the
    heating curve's stress (the control) flutters (peak above 0.3 h)."""
    cfg_kw = {**tiny, "T_init": 41.0,
              "scenario": {"kind": "constant", "lam": 1.6, "T_amb": 21.0}}

    class HeatingCurveArrays(PanelFlutterV2Env):
        def _set_sigma(self, s):
            sma = self.core.physics.config.sma
            T = 41.0 if self._state is None else self._state.T_h
            super()._set_sigma(float(recovery_stress(T, sma.prestrain, sma.recovery)))

    peaks, ends = [], []
    for cls in (PanelFlutterV2Env, HeatingCurveArrays):
        env = cls(**cfg_kw)
        _, _, infos = _rollout(env, 0, n=300, actions=lambda k: -1.0)
        peaks.append(max(i["motion_peak"] for i in infos[51:]))
        ends.append(infos[-1])
    end = ends[0]
    assert end["time"] == pytest.approx(3.0)
    assert end["T"] < 33.0 and end["lambda_cr"] > end["lambda"] > float(env.flutter_table(end["T"]))
    assert peaks[0] < 0.03 and peaks[1] > 0.3


def test_cost_is_the_2d_rule(tiny, env2):
    """``info["cost"]`` is ``lambda > lambda_s(T, sigma_r)`` of the columns' excited
    boundaries; at ``(T_ref, 0)`` (the heating curve's start, the same ROM as v1's) the
    column rule equals v1's rule to the bisection tolerance (1e-6); every rule lies below
    its column's boundary (cap) and above 0.9 of it."""
    assert len(env2.safety_tables) == len(SIGMA_GRID)
    v1 = env2.safety_table.at(env2.T_ref)
    assert env2.lambda_s(env2.T_ref, 0.0) == pytest.approx(v1, rel=2e-6)
    for st in env2.safety_tables:
        ok = np.isfinite(st.lambda_cr)
        assert np.all(st.lambda_s[ok] <= st.lambda_cr[ok])
        assert np.all(st.lambda_s[ok] >= 0.9 * st.lambda_cr[ok])
    _, _, infos = _rollout(env2, 13, n=50)
    for i in infos:
        ls = env2.lambda_s(i["T"], i["sigma_r"])
        assert i["lambda_s"] == ls and i["cost"] == (0.0 if i["lambda"] <= ls else 1.0)


def test_bad_input_one_line_errors(tiny, env2):
    """NaN / inf / mis-shaped actions, temperatures outside the SMA tables (plant and env),
    refused v1 knobs and a bad P_max: SmahcInputError naming the field, one line."""
    env2.reset(seed=0)
    for a, field in ((np.array([np.nan]), "action"), (np.array([np.inf]), "action"),
                     (np.zeros(2), "action"), ("x", "action")):
        with pytest.raises(SmahcInputError) as ei:
            env2.step(a)
        assert ei.value.field == field and "\n" not in str(ei.value)
    p = env2.plant
    st = plant_initial_state(p, 25.0)
    lo, hi = p.T_range
    for kw, field in (({"action": hi + 1.0}, "action"), ({"action": math.nan}, "action"),
                      ({"T_amb": lo - 5.0}, "T_amb"), ({"dt": 0.0}, "dt")):
        args = {"action": 30.0, "T_amb": 25.0, "dt": 0.01, **kw}
        with pytest.raises(SmahcInputError) as ei:
            plant_step(p, st, **args)
        assert ei.value.field == field and "\n" not in str(ei.value)
    with pytest.raises(SmahcInputError, match="T_init"):
        plant_initial_state(p, lo - 1.0)
    for opts, field in (({"T_init": 45.0}, "T_init"),  # above the ROM nodes v2 built
                        ({"scenario": {"kind": "constant", "lam": 0.5, "T_amb": 44.0}},
                         "scenario T_amb")):
        with pytest.raises(SmahcInputError) as ei:
            env2.reset(seed=0, options=opts)
        assert ei.value.field == field and "\n" not in str(ei.value)
    for kw, field in (({"scenario": {"kind": "constant", "lam": 300.0, "T_amb": 15.0}},
                       "scenario T_amb"), ({"thermal_tau": 1.0}, "thermal_tau"),
                      ({"P_max": -1.0}, "P_max"), ({"randomization": "train"},
                                                   "randomization")):
        with pytest.raises(SmahcInputError) as ei:
            PanelFlutterV2Env(**{**tiny, **kw})
        assert ei.value.field == field and "\n" not in str(ei.value)


def test_energy_accounting_against_first_law(tiny, env2):
    """The episode's electrical energy (sum of ``info["electrical_energy"]``, J) equals
    ``sum power dt`` and the first law of the two-node model integrated independently
    (RK45, rtol 1e-10, with the env's per-step powers): stored heat ``area (C_f dT_f + C_h
    dT_h)`` plus the convected ``area int H (T_h - T_amb) dt``, to 1e-6 relative; the
    temperatures agree to 1e-6 C (the env steps the linear model exactly)."""
    _, _, infos = _rollout(env2, 7, n=50)
    m = env2.plant.thermal
    dt = env2.params.control_dt
    E = sum(i["electrical_energy"] for i in infos[1:])
    assert E == pytest.approx(sum(i["power"] * dt for i in infos[1:]), rel=1e-12)
    assert E > 0.0
    Ta = env2._Tamb
    y = np.array([infos[0]["T_fibre"], infos[0]["T"], 0.0])  # T_f, T_h, convected J/m^2
    for k, inf in enumerate(infos[1:]):
        P, ta = inf["power"] / m.area, 0.5 * (Ta[k] + Ta[k + 1])

        def f(t, z, P=P, ta=ta):
            q = m.G * (z[0] - z[1])
            return [(P - q) / m.C_f, (q - m.H * (z[1] - ta)) / m.C_h, m.H * (z[1] - ta)]

        y = solve_ivp(f, (0.0, dt), y, rtol=1e-10, atol=1e-12).y[:, -1]
        assert y[0] == pytest.approx(inf["T_fibre"], abs=1e-6)
        assert y[1] == pytest.approx(inf["T"], abs=1e-6)
    stored = m.area * (m.C_f * (y[0] - infos[0]["T_fibre"]) + m.C_h * (y[1] - infos[0]["T"]))
    assert stored + m.area * y[2] == pytest.approx(E, rel=1e-6)
    assert all(0.0 <= i["power"] <= env2.plant.P_max * m.area for i in infos[1:])


def test_rom_arrays_exactly_affine_in_sigma_r(env2):
    """``K1(dT, sigma_r) = K1_0 + sigma_r D1`` of v2 against an independent FE projection
    at ``sigma_r = 0`` (``sma.sigma_r`` override, v1's basis) at two nodes above ``A_s``:
    1e-10 relative (the recovery resultant enters the linear terms linearly,
    solver.laminate); and equal to v1's ``K1`` on the heating curve at every node."""
    from solver.config import with_overrides
    from solver.model import build_model
    from solver.rom.coefficients import coefficients_at, reduction_operators

    ra, rom = env2.rom_arrays, env2.rom
    cfg = env2.core.physics.config
    m0 = build_model(with_overrides(cfg, {"sma.sigma_r": 0.0}))
    op = reduction_operators(m0, rom.basis)
    for t in (1, len(ra.T_grid) - 2):
        co = coefficients_at(op, m0, float(ra.T_grid[t]))
        ref = 0.5 * (co.K1 + co.K1.T)
        assert np.max(np.abs(ra.K1(0.0)[t] - ref)) <= 1e-10 * np.max(np.abs(ref))
    for t, dT in enumerate(ra.T_grid):
        s = float(recovery_stress(env2.T_ref + dT, cfg.sma.prestrain, cfg.sma.recovery))
        i = int(np.flatnonzero(rom.dT_grid == dT)[0])
        ref = rom.K1[i]
        assert np.max(np.abs(ra.K1(s)[t] - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_rom_arrays_disk_cache(tiny, env2):
    """The sigma_r derivatives are cached on disk: a new process (memo cleared) loads them
    bit for bit; a damaged file is recomputed (the same arrays) and rewritten."""
    from pathlib import Path

    from smahc_env import env_v2

    a = env2.rom_arrays
    ph = env2.core.physics
    files = sorted(Path(tiny["cache"]).glob("v2-sigma-rom-*.npz"))
    assert files
    env_v2._memo.clear()
    b = env_v2.recovery_rom_arrays(ph, a.T_grid[0], a.T_grid[-1], cache=tiny["cache"])
    assert b.D1.tobytes() == a.D1.tobytes() and b.K1_0.tobytes() == a.K1_0.tobytes()
    for f in files:
        f.write_bytes(b"damaged")
    env_v2._memo.clear()
    c = env_v2.recovery_rom_arrays(ph, a.T_grid[0], a.T_grid[-1], cache=tiny["cache"])
    assert c.D1.tobytes() == a.D1.tobytes()
    assert any(f.read_bytes()[:2] == b"PK" for f in files)  # rewritten (npz is a zip)


def test_2d_table_lookup_and_heating_curve(env2):
    """``table_at`` equals :meth:`RecoveryFlutterTable.at` bit for bit (random points, grid
    points, NaN cells, outside); on the heating curve the 2-D table reproduces v1's table
    within the linear interpolation error in ``sigma_r`` (bound ``max |second difference
    of the columns| / 8``, doubled)."""
    rt = env2.recovery_table
    rng = np.random.default_rng(0)
    for _ in range(300):
        d = float(rng.choice(rt.dT)) if rng.random() < 0.3 else rng.uniform(-2.0, 22.0)
        s = float(rng.choice(rt.sigma_r)) if rng.random() < 0.3 else rng.uniform(-1e7, 2e8)
        x, y = table_at(*env2._tab, d, s), rt.at(d, s)
        assert x == y or (math.isnan(x) and math.isnan(y))
    L = rt.lambda_cr
    d2 = np.abs(L[2:] - 2 * L[1:-1] + L[:-2])
    bound = 2.0 * np.nanmax(d2) / 8.0
    cfg = env2.core.physics.config
    for dT, v1 in zip(rt.dT, env2.flutter_table.lambda_cr, strict=True):
        s = float(recovery_stress(env2.T_ref + dT, cfg.sma.prestrain, cfg.sma.recovery))
        assert abs(rt.at(dT, s) - v1) <= bound


def test_privileged_observation(tiny):
    """``privileged=True`` appends sigma_r / 300 MPa, xi and the 2-D margin (the info's
    values); the measured part equals the default env's on the same seed."""
    a = PanelFlutterV2Env(**tiny, privileged=True)
    b = PanelFlutterV2Env(**tiny)
    oa, _, ia = _rollout(a, 9, n=10)
    ob, _, _ = _rollout(b, 9, n=10)
    assert oa.shape[1] == ob.shape[1] + 3
    assert oa[:, :-3].tobytes() == ob.tobytes()
    last = ia[-1]
    np.testing.assert_allclose(oa[-1, -3:], [last["sigma_r"] / 300e6, last["xi"],
                                             last["flutter_margin"]], rtol=1e-6)
    with pytest.raises(SmahcInputError, match="privileged"):
        PanelFlutterV2Env(**tiny, privileged=1)


def test_plant_deadbeat_power_and_limit():
    """Unsaturated, the plant's power takes the fibres to the command at the interval's
    end (RK45 with that power, 1e-6 C); saturated, the power is the limit ``P_max area``;
    a command at or below the ambient draws nothing."""
    p = plant_params("paper-smahc-plate")
    st = plant_initial_state(p, 30.0)
    m = p.thermal
    st1, P = plant_step(p, st, 30.5, 25.0, 0.05)
    assert 0.0 < P < p.P_max * m.area
    Pa = P / m.area

    def f(t, z):
        q = m.G * (z[0] - z[1])
        return [(Pa - q) / m.C_f, (q - m.H * (z[1] - 25.0)) / m.C_h]

    z = solve_ivp(f, (0.0, 0.05), [30.0, 30.0], rtol=1e-11, atol=1e-12).y[:, -1]
    assert z[0] == pytest.approx(30.5, abs=1e-6) and st1.T_f == pytest.approx(30.5, abs=1e-9)
    _, P2 = plant_step(p, st, 60.0, 25.0, 0.01)
    assert P2 == p.P_max * m.area
    # a command at or below the ambient: heater off, the fibres cool toward the air
    st3, P3 = plant_step(p, st, 25.0, 25.0, 0.01)
    assert P3 == 0.0 and st3.T_f < st.T_f
