"""Record episodes for the flutter-margin estimator's check: the noisy sensor deflections at
the control instants and the true decay rate of the episode's own member.

Usage::

    python scripts/estimator_record.py --episodes 24 --seed 1000 --randomization test \
        --controller floor --out out/estimator/test-floor.npz

Each episode ``env.reset(seed=S + i)`` of ``smahc/PanelFlutter-v1`` runs the controller;
per control instant it stores the observation's sensor deflections (noisy, what an agent
sees), ``T``, ``lambda`` and ``alpha_true = -max Re eig`` of the linearisation of the
episode's member at ``(T, lambda)`` (:func:`agents.estimator.true_decay_rate`, the
linearisation of :mod:`smahc_env.safety`), and the member's ``V_s``, prestrain.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def record(episodes: int, seed: int, randomization, controller: str, every: int = 1):
    import numpy as np

    from agents.estimator import true_decay_rate
    from agents.evaluate import make_env, resolve_controller
    from smahc_env import env_version_kwargs

    kw = env_version_kwargs("smahc/PanelFlutter-v1", {} if randomization is None
                            else {"randomization": randomization})
    factory, over, _ = resolve_controller(controller)
    env = make_env(kw, over)
    ctrl = factory(env)
    ns = env.unwrapped.core.spec.n_sensors
    out = {k: [] for k in ("w", "T", "lam", "alpha", "member", "V_s", "prestrain", "seed")}
    for i in range(episodes):
        s = seed + i
        obs, info = env.reset(seed=s)
        ctrl.reset(s, info)
        ph = env.unwrapped.core.lane_physics(0)
        W, TT, LL, AA = [obs[:2 * ns].astype(float)], [info["T"]], [info["lambda"]], []
        AA.append(true_decay_rate(ph, info["T"], info["lambda"]))
        k = 0
        while True:
            obs, r, term, trunc, info = env.step(ctrl.act(obs, info))
            k += 1
            W.append(obs[:2 * ns].astype(float))
            TT.append(info["T"])
            LL.append(info["lambda"])
            AA.append(true_decay_rate(ph, info["T"], info["lambda"]) if k % every == 0
                      else np.nan)
            if term or trunc:
                break
        out["w"].append(np.array(W))
        out["T"].append(np.array(TT))
        out["lam"].append(np.array(LL))
        out["alpha"].append(np.array(AA))
        out["member"].append(int(env.unwrapped.core.lane_member[0])
                             if env.unwrapped.core.family is not None else 0)
        out["V_s"].append(float(info.get("V_s", np.nan)))
        out["prestrain"].append(float(info.get("prestrain", np.nan)))
        out["seed"].append(s)
    env.close()
    n = max(len(x) for x in out["w"])
    pad = {k: np.full((episodes, n) + out[k][0].shape[1:], np.nan)
           for k in ("w", "T", "lam", "alpha")}
    for k in pad:
        for i, x in enumerate(out[k]):
            pad[k][i, : len(x)] = x
    return {**pad, **{k: np.array(out[k]) for k in ("member", "V_s", "prestrain", "seed")},
            "control_dt": np.array(env.unwrapped.params.control_dt)}


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--randomization", default="test")
    ap.add_argument("--controller", default="floor")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rnd = None if a.randomization == "none" else a.randomization
    d = record(a.episodes, a.seed, rnd, a.controller, a.every)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez(a.out, **d)
    print(f"recorded {a.episodes} episodes in {time.perf_counter() - t0:.1f} s -> {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
