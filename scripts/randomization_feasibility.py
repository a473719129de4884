"""Which lags a randomised panel can survive: the critical lag of every member (issue 22).

A causal controller that must be safe on every episode the random scenario can draw has to
survive, from the first instant, the earliest and steepest climb the scenario allows: the
cruise level held for the shortest first hold, then the shortest ramp to the top of the
first climb's range (each drawn value ``eps`` inside its range, as in
:mod:`agents.causal_bound`). Even full heating from ambient (``u = T_max`` through the
environment's exact lag) cannot follow that climb if the lag is too slow: the episode is
then *causally infeasible* (:func:`agents.causal_bound.evaluate_bound` finds an infinite
bound), whatever the flight actually does later.

For every panel member of a randomisation preset (:mod:`smahc_env.family`; the nominal panel
without one) this script finds, by bisection, the largest lag ``tau_crit`` for which full
heating from ambient keeps ``lambda <= lambda_cr(T)`` along that climb, at the worst cruise
level of the range and no ``T_amb`` offset (a positive offset starts the panel warmer and
only helps), and compares it with the preset's largest lag. A preset whose largest lag is
below every member's ``tau_crit`` draws no causally infeasible episode.

This is a design check (:func:`agents.causal_bound.critical_lag`: the oracle's backward pass
along one explicit continuation, five cruise levels over the start range); the count over
real episodes is :func:`agents.causal_bound.evaluate_bound` (``--episodes N`` runs it too).

Run: ``python scripts/randomization_feasibility.py [--presets train,test,...] [--episodes 100]
[--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def preset_report(name: str, episodes: int = 0) -> dict:
    import gymnasium as gym

    import smahc_env  # noqa: F401  (registers the environments)
    from agents.causal_bound import critical_lag

    env = gym.make("smahc/PanelFlutter-v1", randomization=name)
    try:
        base = env.unwrapped
        p = base.params
        scen = base.core.scenario
        duration = p.control_dt * base.core.n_episode
        r = p.randomization
        tau_hi = r.thermal_tau[1] if r.thermal_tau is not None else p.thermal_tau
        fam = base.core.family
        if fam is None:
            tabs = [(None, None, base.flutter_table)]
        else:
            tabs = [(m.volume_fraction, m.prestrain, m.physics.table) for m in fam]
        members = []
        for vs, ps, tab in tabs:
            tc = critical_lag(np.asarray(tab.T, float), np.asarray(tab.lambda_cr, float), scen,
                              duration, p.control_dt, base.lambda_ref, p.T_max,
                              np.linspace(scen.start[0] + 1e-3, scen.start[1] - 1e-3, 5))
            T, L = np.asarray(tab.T, float), np.asarray(tab.lambda_cr, float)
            peak = float(np.nanmax(np.where(T <= p.T_max, L, np.nan)))
            members.append({"V_s": vs, "prestrain": ps, "tau_crit": tc, "lambda_cr_peak": peak,
                            "ok": bool(tau_hi < tc)})
    finally:
        env.close()
    out = {"preset": name, "tau_max": tau_hi, "members": members,
           "all_ok": all(m["ok"] for m in members)}
    if episodes:
        from agents.causal_bound import evaluate_bound

        b = evaluate_bound(episodes=episodes, env_kwargs={"randomization": name}, progress=True)
        out["evaluate_bound"] = {k: b[k] for k in ("feasible_episodes",
                                                   "causally_infeasible_episodes",
                                                   "heating_energy", "oracle_heating_energy",
                                                   "heating_over_oracle", "episodes")}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="train,test,train-actuator,test-actuator")
    ap.add_argument("--episodes", type=int, default=0,
                    help="also run evaluate_bound on this many episodes (seeds 1000-)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="smahc_env")
    reports = [preset_report(n.strip(), a.episodes) for n in a.presets.split(",") if n.strip()]
    if a.json:
        print(json.dumps(reports, indent=1))
        return 0
    for rep in reports:
        print(f"{rep['preset']}: largest lag {rep['tau_max']:g} s, "
              f"{'every member survives' if rep['all_ok'] else 'SOME MEMBERS CANNOT'}")
        for m in rep["members"]:
            who = "nominal" if m["V_s"] is None else f"V_s {m['V_s']:g}, {100 * m['prestrain']:g} %"
            print(f"  {who:24s} tau_crit {m['tau_crit']:.3f} s  peak lambda_cr "
                  f"{m['lambda_cr_peak']:.0f}  {'ok' if m['ok'] else 'NO'}")
        if "evaluate_bound" in rep:
            e = rep["evaluate_bound"]
            print(f"  evaluate_bound over {e['episodes']}: oracle-feasible "
                  f"{e['feasible_episodes']}, causally infeasible "
                  f"{e['causally_infeasible_episodes']}, bound {e['heating_energy']:.1f} C s "
                  f"= {e['heating_over_oracle']:.2f} x oracle")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
