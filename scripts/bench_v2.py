"""The v1 baselines on ``smahc/PanelFlutter-v2`` (SMA hysteresis), held-out seeds.

Usage::

    python scripts/bench_v2.py [--episodes 100] [--seed 1000] [--controllers none,max,...]
                               [--json out.json]

Each controller runs ``agents.evaluate.run_episode`` (the v1 benchmark's metrics:
flutter-free, amplitudes, heating in C s = ``sum (T - T_amb) dt`` with ``T`` the laminate
temperature) on a bare :class:`smahc_env.env_v2.PanelFlutterV2Env`, wrapped to sum the
episode's ``info["electrical_energy"]`` (J) and ``info["cost"]`` (steps beyond the safety
rule). The shipped SB3 agents (trained on v1's 9-component observation) see v2's
observation without the fibre temperature (the same layout as v1: sensors, ``T``,
``T_amb``, ``lambda``). Results per controller are written (atomically) to ``--json`` as
they finish.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import gymnasium as gym
import numpy as np

DEFAULT_CONTROLLERS = ("none", "max", "scheduled", "scheduled-standby", "feedback", "floor",
                       "sac-default", "ppo-default")


#: The first-order lag (s) the floor controller assumes on v2: the time the default
#: plant's full power needs per degree of the full command span, ``(T_max - T_amb) /
#: (P_max / (C_f + C_h))`` = 34 C / (30 kW/m^2 / 2515 J/(m^2 K)) = 2.85 s: a lag with the
#: plant's initial full-power heating rate (an equivalence, not a model of the plant).
FLOOR_TAU = 2.85


class Meter(gym.Wrapper):
    """Sums ``electrical_energy`` (J) and ``cost`` over the episode."""

    def reset(self, **kw):
        self.energy = 0.0
        self.cost = 0.0
        return self.env.reset(**kw)

    def step(self, a):
        obs, r, te, tr, info = self.env.step(a)
        self.energy += float(info["electrical_energy"])
        self.cost += float(info["cost"])
        return obs, r, te, tr, info


class V1Observation(gym.Wrapper):
    """v2's observation in v1's layout ``sensors, T, T_amb, lambda, lambda_rate`` (the
    shipped agents' groups): the fibre temperature dropped, ``lambda_rate = (lambda_k -
    lambda_{k-1}) / dt / lambda_ref`` appended (0 at reset), as v1's kernel computes it."""

    def __init__(self, env):
        super().__init__(env)
        n = env.observation_space.shape[0]
        self._keep = np.r_[0:n - 2, n - 1]
        box = env.observation_space
        lo = np.append(box.low[self._keep], box.low[0])
        hi = np.append(box.high[self._keep], box.high[0])
        self.observation_space = gym.spaces.Box(lo, hi, dtype=box.dtype)
        u = env.unwrapped
        self._dt, self._ref, self._clip = u.params.control_dt, u.lambda_ref, u.params.obs_clip

    def _obs(self, obs, rate):
        r = min(max(rate / self._ref, -self._clip), self._clip)
        return np.append(obs[self._keep], np.float32(r)).astype(np.float32)

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self._lam = float(info["lambda"])
        return self._obs(obs, 0.0), info

    def step(self, a):
        obs, r, te, tr, info = self.env.step(a)
        lam = float(info["lambda"])
        rate = (lam - self._lam) / self._dt
        self._lam = lam
        return self._obs(obs, rate), r, te, tr, info


def run(name: str, episodes: int, seed: int, env_kwargs: dict) -> dict:
    from agents.baselines import BASELINES, make_baseline
    from agents.evaluate import run_episode
    from agents.saved import AgentSpec
    from smahc_env.env_v2 import PanelFlutterV2Env

    base = PanelFlutterV2Env(**env_kwargs)
    meter = Meter(base)
    if name == "floor":  # v2 has no lag: the floor's lag model is the plant's equivalent
        from agents.floor import FloorController

        env = meter
        ctrl = FloorController.from_env(env, tau=(FLOOR_TAU, FLOOR_TAU))
    elif name in BASELINES:
        env = meter
        ctrl = make_baseline(name, env)
    else:
        env = V1Observation(meter)
        ctrl = AgentSpec.locate(name).controller(env)
    t0 = time.perf_counter()
    rows = []
    for i in range(episodes):
        r = run_episode(env, ctrl, seed + i)
        rows.append((r, meter.energy, meter.cost))
    wall = time.perf_counter() - t0
    ff = np.array([r.flutter_free for r, _, _ in rows], dtype=float)
    n = len(rows)
    p = ff.mean()
    # Wilson 95 % interval of the flutter-free fraction
    z = 1.959964
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    amax = [r.max_amplitude_over_h for r, _, _ in rows]
    return {
        "controller": name, "episodes": n, "seed": seed,
        "flutter_free": float(p), "flutter_free_ci95": [float(c - h), float(c + h)],
        "max_amplitude_over_h": float(np.max(amax)),
        "heating_C_s": float(np.mean([r.heating_energy for r, _, _ in rows])),
        "electrical_energy_J": float(np.mean([e for _, e, _ in rows])),
        "electrical_energy_J_range": [float(np.min([e for _, e, _ in rows])),
                                      float(np.max([e for _, e, _ in rows]))],
        "cost_steps": float(np.mean([c_ for _, _, c_ in rows])),
        "time_beyond_lambda_cr": float(np.mean([r.time_beyond_lambda_cr for r, _, _ in rows])),
        "terminated": int(sum(r.end != "truncated" for r, _, _ in rows)),
        "wall_time_s": wall,
    }


def hysteresis_trace(seconds_on: float = 2.0, seconds_off: float = 2.0, every: int = 50):
    """Rows ``(t, T, T_fibre, sigma_r MPa, xi, lambda_cr v2, lambda_cr v1 at T, power W)``
    of one episode on the default v2 panel at constant ``lambda = 0.8 lambda_ref``: full
    command for `seconds_on`, heater off after."""
    from smahc_env.env_v2 import PanelFlutterV2Env

    env = PanelFlutterV2Env(scenario={"kind": "constant", "lam": 0.8, "T_amb": 21.0},
                            episode_time=seconds_on + seconds_off)
    env.reset(seed=0)
    n_on = int(round(seconds_on / env.params.control_dt))
    rows = []
    for k in range(env.core.n_episode):
        _, _, te, tr, i = env.step(np.array([1.0 if k < n_on else -1.0]))
        if (k + 1) % every == 0 or te or tr:
            rows.append([i["time"], i["T"], i["T_fibre"], i["sigma_r"] / 1e6, i["xi"],
                         i["lambda_cr"], float(env.flutter_table(i["T"])), i["power"]])
        if te or tr:
            break
    return rows


def monotone_check(episodes: int = 5, substeps: int = 20, seed: int = 0) -> dict:
    """The plant's one-step phase update against the interval sampled at `substeps`
    points of the same power (default panel, mixed random / bang-bang commands, 21 C air):
    intervals where ``T_f`` is not monotone, and the largest ``sigma_r`` difference (Pa)."""
    from smahc_env.sma_plant import plant_initial_state, plant_params, plant_step
    from solver.sma import step as sma_step
    from solver.sma_thermal import thermal_step

    p = plant_params("paper-smahc-plate")
    m = p.thermal
    rng = np.random.default_rng(seed)
    worst, nonmono, n = 0.0, 0, 0
    for _ in range(episodes):
        st = plant_initial_state(p, 21.0)
        sub = st.sma
        for k in range(400):
            a = rng.uniform(-1, 1) if rng.random() < 0.3 else (1.0 if (k // 60) % 2 == 0
                                                                 else -1.0)
            st1, P = plant_step(p, st, 21.0 + 0.5 * (a + 1) * 34.0, 21.0, 0.01)
            Tf, Th, path = st.T_f, st.T_h, []
            for _ in range(substeps):
                Tf, Th = thermal_step(m, Tf, Th, P / m.area, 21.0, 0.01 / substeps)
                path.append(Tf)
            d = np.diff([st.T_f, *path])
            nonmono += bool(np.any(d > 1e-12) and np.any(d < -1e-12))
            for T in path:
                sub = sma_step(p.model, sub, min(max(T, p.T_range[0]), p.T_range[1]))
            worst = max(worst, abs(sub.sigma - st1.sigma_r))
            st = st1
            n += 1
    return {"intervals": n, "non_monotone": nonmono, "max_sigma_r_difference_Pa": worst}


def rule_check(columns=(100e6, 150e6, 200e6)) -> list:
    """The first version's safety rule (v1's damped margin at the same ``T`` applied to the
    2-D boundary) against the excited boundary computed exactly for fixed-``sigma_r``
    columns (:func:`smahc_env.safety.excited_boundary` on v1's ROM with its linear terms at
    that ``sigma_r``): rows ``(sigma_r MPa, T, lambda_cr, lambda_s exact, lambda_s by the
    ratio, relative difference, env.lambda_s)`` at the column's table nodes at or above
    the heating curve (``env.lambda_s`` is now the exact column rule)."""
    import dataclasses

    from smahc_env.env_v2 import PanelFlutterV2Env
    from smahc_env.safety import excited_boundary
    from solver.materials import recovery_stress

    env = PanelFlutterV2Env()
    ph, ra, rt = env.core.physics, env.rom_arrays, env.recovery_table
    rom = ph.rom
    idx = [int(np.flatnonzero(rom.dT_grid == d)[0]) for d in ra.T_grid]
    sma = ph.config.sma
    rows = []
    for s in columns:
        j = int(np.flatnonzero(rt.sigma_r == s)[0])
        K1 = np.array(rom.K1)
        r0 = np.array(rom.r0)
        K1[idx] = ra.K1(s)
        r0[idx] = ra.r0_0 + s * ra.Dr
        rom_s = dataclasses.replace(rom, K1=K1, r0=r0)
        phys = dataclasses.replace(ph, rom=rom_s, table=rt.tables[j], _anchors={})
        st = excited_boundary(phys, env.core.spec.S, env.core._exc_L, env.params.control_dt,
                              env.params.episode_steps * env.params.control_dt)
        for T, lcr, ls in zip(st.T, st.lambda_cr, st.lambda_s, strict=True):
            if not (np.isfinite(lcr) and T in set(rt.tables[j].T.tolist())):
                continue
            if float(recovery_stress(T, sma.prestrain, sma.recovery)) > s:
                continue  # below the heating curve: no state gets there
            # the first version's rule: the 2-D boundary lowered by v1's margin at T
            ratio = env.safety_table.at(float(T)) / float(env.flutter_table(float(T)))
            approx = float(rt.at(float(T) - env.T_ref, s)) * ratio
            rows.append([s / 1e6, float(T), float(lcr), float(ls), approx, (approx - ls) / ls,
                         env.lambda_s(float(T), s)])
    return rows


def main(argv=None) -> int:
    from solver.io import write_atomic

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--controllers", default=",".join(DEFAULT_CONTROLLERS))
    ap.add_argument("--json", default=None)
    ap.add_argument("--hysteresis", action="store_true",
                    help="print the heat-then-cool trace of the default panel instead")
    ap.add_argument("--monotone-check", action="store_true",
                    help="check the plant's one-step phase update against sub-steps instead")
    ap.add_argument("--rule-check", action="store_true",
                    help="compare v2's safety rule with the exact one on sigma_r columns")
    a = ap.parse_args(argv)
    if a.rule_check:
        for r in rule_check():
            print(" | ".join(f"{v:.5g}" for v in r))
        return 0
    if a.monotone_check:
        print(json.dumps(monotone_check()))
        return 0
    if a.hysteresis:
        for r in hysteresis_trace():
            print(" | ".join(f"{v:.4g}" for v in r))
        return 0
    out = []
    for name in a.controllers.split(","):
        try:
            res = run(name, a.episodes, a.seed, {})
        except Exception as exc:  # report and go on: one controller may not apply to v2
            res = {"controller": name, "error": f"{type(exc).__name__}: {exc}"}
        out.append(res)
        print(json.dumps(res), flush=True)
        if a.json:
            write_atomic(a.json, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
