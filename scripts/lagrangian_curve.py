"""The cost-rate curve of a PPO-Lagrangian training run, as a markdown table.

Usage::

    python scripts/lagrangian_curve.py agents/models/ppo-lagrangian.json [--block 10]
    python scripts/lagrangian_curve.py out/ppo-lagrangian/lagrangian.json

Reads the multiplier's per-rollout history (``lagrangian_run`` of a shipped agent's JSON,
``lagrangian`` of a run's ``agent.json`` or the run's ``lagrangian.json``, written by
:func:`agents.sb3.train`) and prints one row per block of ``--block`` rollouts: the control
steps at the block's end, the multiplier ``nu`` used in its last rollout, the cost rate
(cost per control step, the block's mean), the mean cost of the episodes that ended in it
and their number.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def history(path) -> list[dict]:
    """The per-rollout rows of the file (see the module docstring)."""
    d = json.loads(Path(path).read_text())
    for key in ("lagrangian_run", "lagrangian"):
        if isinstance(d.get(key), dict):
            d = d[key]
            break
    return list(d["history"])


def blocks(rows: list[dict], block: int) -> list[dict]:
    """One summary per ``block`` consecutive rollouts."""
    out = []
    for i in range(0, len(rows), block):
        b = rows[i:i + block]
        rates = [r["cost_rate"] for r in b if r["cost_rate"] is not None]
        costs = [(r["mean_episode_cost"], r["episodes"]) for r in b
                 if r["mean_episode_cost"] is not None]
        n_ep = sum(n for _, n in costs)
        out.append({"timesteps": b[-1]["timesteps"], "nu": b[-1]["nu"],
                    "cost_rate": sum(rates) / len(rates) if rates else None,
                    "mean_episode_cost": (sum(c * n for c, n in costs) / n_ep) if n_ep else None,
                    "episodes": n_ep})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("path")
    ap.add_argument("--block", type=int, default=10, help="rollouts per row")
    args = ap.parse_args(argv)
    rows = blocks(history(args.path), max(1, args.block))
    print("| control steps | nu (last rollout) | cost rate (per step) | mean episode cost "
          "(steps) | episodes |")
    print("|---:|---:|---:|---:|---:|")
    for r in rows:
        rate = "" if r["cost_rate"] is None else f"{r['cost_rate']:.4f}"
        cost = "" if r["mean_episode_cost"] is None else f"{r['mean_episode_cost']:.2f}"
        print(f"| {r['timesteps']:,} | {r['nu']:.3f} | {rate} | {cost} | {r['episodes']} |"
              .replace(",", " "))
    return 0


if __name__ == "__main__":
    sys.exit(main())
