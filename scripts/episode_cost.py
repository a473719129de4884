"""The safety rule's cost (``info["cost"]``) of controllers on the benchmark's episodes.

Usage::

    python scripts/episode_cost.py --controllers ppo-lagrangian ppo-default sac-default \
        [--episodes 100] [--seed 1000] [--randomization test] [--limit 1]

Each controller flies episodes ``seed ..`` of ``smahc/PanelFlutter-v1`` (as
``smahc evaluate`` does: the controller's factory on a bare env, reset with the seed) and
the per-step cost is summed per episode: the constrained-RL view of the benchmark (the
episode cost ``J_c`` that PPO-Lagrangian's constraint ``J_c <= d`` bounds). Prints, per
controller, the mean episode cost (control steps beyond ``lambda_s(T)``), the episodes
whose cost exceeds ``--limit``, the largest episode cost and the cost rate per step.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def episode_costs(name: str, episodes: int, seed: int, randomization=None) -> list[float]:
    """The summed ``info["cost"]`` of each episode ``seed, seed + 1, ...``."""
    from agents.evaluate import make_env, resolve_controller
    from smahc_env import env_version_kwargs

    factory, over, _ = resolve_controller(name)
    kw = env_version_kwargs("smahc/PanelFlutter-v1")
    if randomization:
        kw["randomization"] = randomization
    env = make_env(kw, over)
    ctrl = factory(env)
    out = []
    for s in range(seed, seed + episodes):
        obs, info = env.reset(seed=s)
        ctrl.reset(s, info)
        c = 0.0
        while True:
            obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
            c += float(info["cost"])
            if term or trunc:
                break
        out.append(c)
    env.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controllers", nargs="+", default=["ppo-lagrangian", "ppo-default"])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--randomization", default=None)
    ap.add_argument("--limit", type=float, default=1.0, help="d: allowed episode cost")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = {}
    for name in args.controllers:
        c = episode_costs(name, args.episodes, args.seed, args.randomization)
        res[name] = {"mean_episode_cost": sum(c) / len(c),
                     "episodes_above_limit": sum(x > args.limit for x in c),
                     "episodes_with_cost": sum(x > 0 for x in c), "max_episode_cost": max(c),
                     "episodes": len(c)}
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"| controller | mean episode cost (steps) | episodes with cost > 0 | above d = "
          f"{args.limit:g} | largest |")
    print("|---|---:|---:|---:|---:|")
    for name, r in res.items():
        print(f"| {name} | {r['mean_episode_cost']:.2f} | {r['episodes_with_cost']} | "
              f"{r['episodes_above_limit']} | {r['max_episode_cost']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
