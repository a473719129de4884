"""The oracle under the benchmark's safety rule: flutter-free by the score, or not.

Plays the oracle (:mod:`agents.oracle`) riding the flutter table's ``lambda_cr`` (the
oracle before the rule, ``rule=False``) and riding the excited boundary ``lambda_s``
(:mod:`smahc_env.safety`, the default) on the same seeds of v1, for each randomisation
asked, and prints the flutter-free fraction, its Wilson 95 % interval, the largest and the
mean amplitude, the heating and the seeds that are not flutter-free. docs/benchmark.md,
section 8, records a run.

    python scripts/safety_rule_check.py --episodes 200 --randomization none test train
"""

from __future__ import annotations

import argparse
import json
import time


def run(randomization: str | None, episodes: int, seed: int, rule: bool) -> dict:
    from agents.evaluate import evaluate
    from agents.oracle import OracleController

    kw = {} if randomization in (None, "none") else {"randomization": randomization}
    t0 = time.perf_counter()
    res = evaluate(lambda env: OracleController(env, rule=rule,
                                                name="oracle" if rule else "oracle-lcr"),
                   episodes=episodes, seed=seed, env_kwargs=kw, oracle=False)
    s = res.summary()
    bad = [e.seed for e in res.episodes if not e.flutter_free]
    return {"randomization": randomization or "none", "rule": "lambda_s" if rule else "lambda_cr",
            "episodes": episodes, "flutter_free": s["flutter_free_fraction"],
            "ci95": s.get("flutter_free_ci95"), "max_A": s["max_amplitude_over_h"],
            "mean_A": s["mean_amplitude_over_h"], "heating": s["heating_energy"],
            "not_flutter_free_seeds": bad, "wall_time": time.perf_counter() - t0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--randomization", nargs="+", default=["none", "test"])
    ap.add_argument("--rules", nargs="+", default=["lambda_cr", "lambda_s"],
                    choices=["lambda_cr", "lambda_s"])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = [run(r, a.episodes, a.seed, rule == "lambda_s") for r in a.randomization
            for rule in a.rules]
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'randomization':>14} {'rule':>9} {'flutter-free':>12} {'95 % CI':>14} "
          f"{'max A/h':>8} {'mean A/h':>9} {'heating':>8}  not flutter-free")
    for r in rows:
        ci = r["ci95"]
        cis = f"[{ci[0]:.3f}, {ci[1]:.3f}]" if ci else ""
        print(f"{r['randomization']:>14} {r['rule']:>9} {r['flutter_free']:>12.3f} {cis:>14} "
              f"{r['max_A']:>8.4f} {r['mean_A']:>9.4f} {r['heating']:>8.2f}  "
              f"{r['not_flutter_free_seeds']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
