"""Cost per step of the ``"damping"`` observation feature (docs/benchmark.md, section 12).

Usage::

    python scripts/bench_damping.py [--steps 300] [--repeats 5]

``smahc/PanelFlutter-v1`` (8 x 8, default panel) with the default observation and with
``"damping"`` added, stepped round-robin with the same actions; prints the median time per
step of each and their difference, and the estimator's own update alone.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    import numpy as np

    from smahc_env import env_version_kwargs
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.observations import damping_estimator

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    base = env_version_kwargs("smahc/PanelFlutter-v1", {})
    envs = {"default": PanelFlutterEnv(**base),
            "damping": PanelFlutterEnv(**dict(base, observation=(*base.get(
                "observation", ("sensors", "temperature", "lambda")), "damping")))}
    acts = np.random.default_rng(0).uniform(-1, 1, (a.steps, 1))
    times = {k: [] for k in envs}
    for r in range(a.repeats + 1):
        for name, env in envs.items():
            env.reset(seed=r)
            t0 = time.perf_counter()
            for k in range(a.steps):
                env.step(acts[k])
            if r > 0:  # the first round warms up
                times[name].append((time.perf_counter() - t0) / a.steps * 1e6)
    est = damping_estimator(3, 0.01)
    y = np.random.default_rng(1).normal(size=(a.steps, 6)) * 1e-2
    tu = []
    for _ in range(a.repeats):
        est.reset()
        t0 = time.perf_counter()
        for row in y:
            est.update(row)
        tu.append((time.perf_counter() - t0) / a.steps * 1e6)
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k}: median {med[k]:.1f} us/step (runs {', '.join(f'{x:.0f}' for x in v)})")
    print(f"difference: {med['damping'] - med['default']:.1f} us/step; estimator update alone: "
          f"median {statistics.median(tu):.1f} us (runs {', '.join(f'{x:.0f}' for x in tu)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
