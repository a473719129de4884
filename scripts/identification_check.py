"""The lag identifier and the member test against the truth (docs/benchmark.md, section 13).

Usage::

    python scripts/identification_check.py --episodes 100 --seed 1000 \
        --out out/ident/check-test.json

On ``randomization="test"`` episodes flown by the member-robust ``floor`` (its actions, so
the identification does not steer the flight), runs :class:`agents.thermal_id.LagIdentifier`
and :class:`agents.mmae.MemberIdentifier` beside it, as the adaptive floor does (the member
test linearised at the middle of the lag identifier's ``T`` range), and reports against
the episode's drawn lag, offset and member: the instants whose intervals miss the truth,
the lag interval's width, the fraction of episodes whose flying member has the highest
likelihood at 0.5, 1, 2 and 3.99 s, how often it is ruled out, and when the others are.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

CHECK = (50, 100, 200, 399)


def run(episodes: int, seed: int, level: float, lag_level: float, burn_in: int = 0) -> dict:
    import gymnasium as gym
    import numpy as np

    import smahc_env  # noqa: F401  (registers the environments)
    from agents.floor import FloorController
    from agents.mmae import MemberIdentifier
    from agents.thermal_id import LagIdentifier

    env = gym.make("smahc/PanelFlutter-v1", randomization="test")
    base = env.unwrapped
    p, scen, lref = base.params, base.core.scenario, base.lambda_ref
    fam = [(m.volume_fraction, m.prestrain) for m in base.core.family]
    floor = FloorController.from_env(env)
    mi = MemberIdentifier.from_env(env, level=level, burn_in=burn_in)
    lag = LagIdentifier(p.randomization.thermal_tau, p.randomization.T_amb_offset,
                        T_max=p.T_max, control_dt=p.control_dt, noise_T=p.sensor_noise.T,
                        level=lag_level)
    eps = []
    t_mmae = t_lag = 0.0
    steps = 0
    for s in range(seed, seed + episodes):
        obs, info = env.reset(seed=s)
        true = fam.index((float(info["V_s"]), float(info["prestrain"])))
        tau, off = float(info["thermal_tau"]), float(info["T_amb_offset"])
        floor.reset(s, info)
        mi.reset()
        est = lag.reset(info["T_measured"], info["T_amb_measured"],
                        float(scen.ambient(info["lambda"] / lref)))
        mi.start(np.asarray(obs, dtype=float)[:6], 0.5 * (est.T_low + est.T_high),
                 info["lambda"])
        rec = {"seed": s, "true": true, "tau": tau, "offset": off, "miss_tau": 0,
               "miss_offset": 0, "miss_T": 0, "width_tau": {}, "best": {}, "post": {}}
        k = 0
        while True:
            a = floor.act(obs, info)
            x = float(a[0])
            obs, _, te, tr, info = env.step(a)
            k += 1
            steps += 1
            t0 = time.perf_counter()
            est = lag.update(0.5 * (x + 1.0), info["T_measured"], info["T_amb_measured"],
                             float(scen.ambient(info["lambda"] / lref)))
            t1 = time.perf_counter()
            mi.step(np.asarray(obs, dtype=float)[:6], 0.5 * (est.T_low + est.T_high),
                    info["lambda"])
            t_mmae += time.perf_counter() - t1
            t_lag += t1 - t0
            rec["miss_tau"] += not (est.tau_interval[0] <= tau <= est.tau_interval[1])
            rec["miss_offset"] += not (est.offset_interval[0] <= off <= est.offset_interval[1])
            rec["miss_T"] += not (est.T_low <= info["T"] <= est.T_high)
            if k in CHECK:
                rec["width_tau"][k] = est.tau_interval[1] - est.tau_interval[0]
                rec["best"][k] = int(np.argmax(mi.ll))
                rec["post"][k] = float(mi.posterior()[true])
            if te or tr:
                break
        rec["ruled_out_at"] = [None if t != t else int(t) for t in mi.ruled_out_at]
        rec["true_ruled_out"] = not mi.admissible[true]
        eps.append(rec)
        print(json.dumps({k2: rec[k2] for k2 in ("seed", "true", "best", "ruled_out_at",
                                                  "miss_tau", "miss_offset", "miss_T")}),
              flush=True)
    env.close()
    n = len(eps)
    summ = {"episodes": n, "seed": seed, "level": level, "lag_level": lag_level,
            "burn_in": burn_in,
            "instants": steps,
            "tau_outside": sum(r["miss_tau"] for r in eps),
            "offset_outside": sum(r["miss_offset"] for r in eps),
            "T_outside": sum(r["miss_T"] for r in eps),
            "true_ruled_out": sum(r["true_ruled_out"] for r in eps),
            "lag_us_per_step": 1e6 * t_lag / steps, "mmae_ms_per_step": 1e3 * t_mmae / steps}
    for k in CHECK:
        w = [r["width_tau"][k] for r in eps if k in r["width_tau"]]
        summ[f"width_tau_median_at_{k}"] = float(np.median(w)) if w else None
        summ[f"width_tau_max_at_{k}"] = float(np.max(w)) if w else None
        summ[f"true_best_at_{k}"] = sum(r["best"].get(k) == r["true"] for r in eps)
        summ[f"posterior_true_median_at_{k}"] = float(np.median(
            [r["post"][k] for r in eps if k in r["post"]]))
    others = [t for r in eps for m, t in enumerate(r["ruled_out_at"]) if m != r["true"]]
    summ["others_ruled_out"] = sum(t is not None for t in others)
    summ["others"] = len(others)
    done = [t for t in others if t is not None]
    summ["others_ruled_out_at_median"] = float(np.median(done)) if done else None
    summ["others_ruled_out_at_90"] = float(np.percentile(done, 90)) if done else None
    return {"summary": summ, "episodes": eps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--level", type=float, default=1e-6, help="p of the member test")
    ap.add_argument("--lag-level", type=float, default=1e-6, help="p of the lag region")
    ap.add_argument("--burn-in", type=int, default=0, help="instants before the member "
                    "test sums its likelihoods")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    res = run(a.episodes, a.seed, a.level, a.lag_level, a.burn_in)
    print(json.dumps(res["summary"]), flush=True)
    if a.out:
        from solver.io import write_atomic

        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(a.out, json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
