"""The shield's guarantee, measured: random actions through it on many episodes.

Plays uniformly random actions through :class:`agents.floor.Shield` (the floor-tracking
controller's projection) on the 4 x 4 test panel of ``tests/conftest.py`` (the tiny heating
scenario, lag 0.5 s, episodes of 2 s) under v1 (excitation and sensor noise), nominal and
with a small randomised family (two ``V_s``, lag 0.4-0.6 s, ``T_amb`` offset 0-1 C), and
counts the steps that break the safety rule (``info["cost"] > 0``), the episodes that are
not flutter-free (amplitude >= 0.1 h after 0.5 s, or terminated) and the shield's
interventions. docs/benchmark.md, section 9, records a run.

    python scripts/shield_check.py --episodes 1000 --randomization none small
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np

SCENARIO = {"kind": "random", "levels": [[1.15, 1.45], [0.5, 1.0]], "start": [0.5, 0.9],
            "first_hold": [0.4, 0.6], "hold": [0.2, 0.5], "ramp": [0.2, 0.5],
            "T_amb_range": [21.0, 23.0]}
SMALL_FAMILY = {"thermal_tau": [0.4, 0.6], "T_amb_offset": [0.0, 1.0],
                "volume_fraction": [0.10, 0.105], "prestrain": [0.03]}


def env_kwargs(cache: str, randomization=None) -> dict:
    """The tiny heating panel's keywords (``tests/conftest.py``'s ``heating_kw``)."""
    import smahc_env

    kw = dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
              T_max=41.0, episode_time=2.0, thermal_tau=0.5, scenario=SCENARIO, cache=cache)
    if randomization is not None:
        kw["randomization"] = randomization
    return smahc_env.env_version_kwargs("smahc/PanelFlutter-v1", kw)


class RandomController:
    name = "random"
    env_overrides: dict = {}

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, seed=None, info=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed + 10_000)

    def act(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, 1)


def run(kw: dict, episodes: int, seed: int, span: float, threshold: float = 0.1,
        transient: float = 0.5) -> dict:
    """Episodes ``seed ..`` of random actions through the shield; counts (module docstring)."""
    from agents.floor import FloorController, Shield
    from smahc_env.env import PanelFlutterEnv

    env = PanelFlutterEnv(**kw)
    shield = Shield(RandomController(), FloorController.from_env(env, span=span))
    dt = env.unwrapped.params.control_dt
    cost_steps = steps = bad = term = interventions = 0
    worst = 0.0
    bad_seeds = []
    for i in range(episodes):
        s = seed + i
        obs, info = env.reset(seed=s)
        shield.reset(s, info)
        k, peak, c_ep = 0, 0.0, 0.0
        while True:
            obs, _, te, tr, info = env.step(shield.act(obs, info))
            k += 1
            c_ep += info["cost"]
            if k * dt > transient:
                peak = max(peak, info["motion_peak"])
            if te or tr:
                break
        steps += k
        cost_steps += int(c_ep)
        term += int(te)
        interventions += shield.interventions
        worst = max(worst, peak)
        if te or peak >= threshold or c_ep > 0:
            bad += 1
            bad_seeds.append(s)
    env.close()
    return {"episodes": episodes, "steps": steps, "cost_steps": cost_steps,
            "unsafe_episodes": bad, "terminated": term, "max_amplitude_over_h": worst,
            "interventions_per_step": interventions / max(steps, 1), "bad_seeds": bad_seeds[:20]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--span", type=float, default=1.5)
    ap.add_argument("--randomization", nargs="+", default=["none", "small"],
                    choices=["none", "small"])
    ap.add_argument("--cache", default=None, help="ROM/table cache (default: a temporary one)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cache = a.cache or tempfile.mkdtemp(prefix="smahc-shield-")
    rows = []
    for r in a.randomization:
        t0 = time.perf_counter()
        row = run(env_kwargs(cache, SMALL_FAMILY if r == "small" else None), a.episodes,
                  a.seed, a.span)
        row.update(randomization=r, wall_time=time.perf_counter() - t0)
        rows.append(row)
        if not a.json:
            print(f"{r:>6}: {row['episodes']} episodes, {row['steps']} steps, "
                  f"{row['cost_steps']} steps with cost > 0, {row['unsafe_episodes']} unsafe "
                  f"episodes, max amplitude {row['max_amplitude_over_h']:.4f} h, shield "
                  f"active on {100 * row['interventions_per_step']:.1f} % of the steps "
                  f"({row['wall_time']:.0f} s)", flush=True)
    if a.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
