"""The causal lower bound (agents.causal_bound) on the benchmark's episodes, and how it moves.

Rows: the bound as the benchmark reports it (``span`` 3 s, ``eps`` 1e-3, safety exactly
``lambda <= lambda_cr``); with a longer look-ahead (5 s: the bound may only rise); for a
controller allowed 2 % and 5 % beyond the boundary (``margin`` -0.02, -0.05: the bound and
its oracle both fall). Heating in deg C s (means over the episodes) and the mean of the
per-episode ratios to the oracle of the same row.

Run: ``python scripts/causal_bound_sensitivity.py [--episodes 100] [--seed 1000]
[--env-id smahc/PanelFlutter-v1] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--env-id", default=None)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from agents.causal_bound import evaluate_bound

    rows = []
    for label, kw in (("benchmark (span 3 s)", {}), ("span 5 s", {"span": 5.0}),
                      ("2 % beyond allowed", {"margin": -0.02}),
                      ("5 % beyond allowed", {"margin": -0.05})):
        t = time.perf_counter()
        r = evaluate_bound(episodes=a.episodes, seed=a.seed, env_id=a.env_id,
                           progress=not a.json, **kw)
        if r is None:
            print("the environment's scenario is not a random one: no bound", file=sys.stderr)
            return 2
        r.pop("per_episode")
        r["label"] = label
        r["seconds"] = time.perf_counter() - t
        rows.append(r)
        if not a.json:
            lo, hi = r["heating_over_oracle_ci95"]
            print(f"{label:24s} bound {r['heating_energy']:6.2f} C s  oracle "
                  f"{r['oracle_heating_energy']:6.2f} C s  ratio {r['heating_over_oracle']:.2f} "
                  f"[{lo:.2f}, {hi:.2f}]  ({r['seconds']:.0f} s)", flush=True)
    if a.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
