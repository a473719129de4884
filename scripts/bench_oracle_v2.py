"""The v2 oracle (:mod:`agents.oracle_v2`) on ``smahc/PanelFlutter-v2``: per-episode energy,
heating, safety, and the DP's grid convergence.

Usage::

    python scripts/bench_oracle_v2.py [--episodes 12] [--seed 1000] [--objective energy]
                                      [--hold 20] [--cells 2,1,10] [--json out.json]
    python scripts/bench_oracle_v2.py --convergence --seed 1000 [--json out.json]

Each episode runs ``agents.evaluate.run_episode`` (v1's metrics: flutter-free, heating in
C s with ``T`` the laminate temperature) on a bare :class:`smahc_env.env_v2.PanelFlutterV2Env`,
wrapped to sum ``info["electrical_energy"]`` (J) and ``info["cost"]`` (steps beyond the
safety rule), as ``scripts/bench_v2.py`` does for the baselines. ``--cells`` is
``dT_f,dT_h,d_sigma`` in C, C, MPa. ``--convergence`` solves one episode's DP on a
sequence of grids (cells halved, stages halved) and prints the energies. Results are
written atomically to ``--json`` after each episode.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from bench_v2 import Meter  # the same episode meter as the baselines (scripts/)


def _cells(text: str) -> tuple[float, float, float]:
    a, b, c = (float(x) for x in text.split(","))
    return a, b, c * 1e6


def episodes(n: int, seed: int, objective: str, hold: int, cells, out=None) -> list[dict]:
    from agents.evaluate import run_episode
    from agents.oracle_v2 import OracleV2Controller
    from smahc_env.env_v2 import PanelFlutterV2Env
    from solver.io import write_atomic

    env = Meter(PanelFlutterV2Env())
    ctrl = OracleV2Controller(env, objective=objective, hold=hold, cells=cells)
    rows = []
    for i in range(n):
        t0 = time.perf_counter()
        r = run_episode(env, ctrl, seed + i)
        d = ctrl.result
        rows.append({"seed": seed + i, "energy_J": env.energy, "heating_C_s": r.heating_energy,
                     "cost_steps": env.cost, "flutter_free": bool(r.flutter_free),
                     "max_amplitude_over_h": r.max_amplitude_over_h,
                     "dp_energy_J": d.energy_J, "dp_heating_C_s": d.heating_Cs,
                     "feasible": d.feasible, "min_margin": d.min_margin,
                     "max_nodes": int(d.nodes.max()), "expansions": d.expansions,
                     "solve_time_s": d.solve_time, "wall_s": time.perf_counter() - t0})
        print(json.dumps(rows[-1]), flush=True)
        if out:
            write_atomic(out, json.dumps({"objective": objective, "hold": hold,
                                          "cells": list(cells), "episodes": rows}, indent=1))
    return rows


def convergence(seed: int, grids, out=None) -> list[dict]:
    from agents.oracle_v2 import episode_from_env, solve_dp
    from smahc_env.env_v2 import PanelFlutterV2Env
    from solver.io import write_atomic

    env = PanelFlutterV2Env()
    env.reset(seed=seed)
    plant, s0, lam, ta, dt, T_max = episode_from_env(env)
    rows = []
    for hold, cells, offsets in grids:
        r = solve_dp(plant, s0, lam, ta, dt, [float(ta.min()), T_max], T_max, hold=hold,
                     cells=cells, offsets=offsets)
        rows.append({"seed": seed, "hold": hold, "cells": list(cells), "offsets": list(offsets),
                     **r.to_dict()})
        print(json.dumps(rows[-1]), flush=True)
        if out:
            write_atomic(out, json.dumps(rows, indent=1))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--objective", default="energy", choices=("energy", "heating"))
    ap.add_argument("--hold", type=int, default=20)
    ap.add_argument("--cells", type=_cells, default=(2.0, 1.0, 10e6))
    ap.add_argument("--convergence", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.convergence:
        off = (-2.0, 0.0, 2.0)
        grids = [(20, (4.0, 2.0, 20e6), off), (20, (2.0, 1.0, 10e6), off),
                 (20, (1.0, 0.5, 5e6), off), (10, (2.0, 1.0, 10e6), off),
                 (10, (2.0, 1.0, 10e6), (-2.0, -1.0, 0.0, 1.0, 2.0))]
        convergence(a.seed, grids, a.json)
        return 0
    rows = episodes(a.episodes, a.seed, a.objective, a.hold, a.cells, a.json)
    e = np.array([r["energy_J"] for r in rows])
    h = np.array([r["heating_C_s"] for r in rows])
    print(json.dumps({"episodes": len(rows), "energy_J_mean": float(e.mean()),
                      "heating_C_s_mean": float(h.mean()),
                      "cost_steps_total": float(sum(r["cost_steps"] for r in rows)),
                      "flutter_free": float(np.mean([r["flutter_free"] for r in rows]))}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
