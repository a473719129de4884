"""Held-out evaluation of the member-robust, identifying and member-known floors and of
shielded agents (docs/benchmark.md, section 12).

Usage::

    python scripts/evaluate_identifying.py --controllers floor floor-identifying \
        floor-member-known --randomization test --episodes 100 --seed 1000 \
        --out out/identifying/test.json
    python scripts/evaluate_identifying.py \
        --controllers agent:agents/models/sac-shield-damping.json \
        --randomization none test --episodes 100

``agent:PATH`` is a trained agent run through ``Shield(agent, floor)`` with the member-robust
floor of the environment (as it was trained); ``agent+adaptive:PATH`` the same agent through
the adaptive floor's shield (the lag, offset and member identified in flight). Prints one
JSON line per (randomisation, controller): flutter-free fraction and its Wilson 95 %
interval, the mean heating (C s), the largest amplitude, and for the identifying floor the
members ruled out per episode.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


class _Shielded:
    """Factory ``env -> Shield(agent, FloorController.from_env(env))``; with ``adaptive``
    the agent (its own shield removed) through ``AdaptiveFloor.from_env(env, member_level=
    1e-6)``, the shipped setting of the identifying floor."""

    def __init__(self, path: str, adaptive: bool = False):
        from agents.saved import AgentSpec

        self.spec = AgentSpec.locate(path)
        self.adaptive = bool(adaptive)
        self.env_overrides = dict(self.spec.env_overrides)
        self.name = f"{self.spec.name}+{'adaptive-shield' if adaptive else 'shield'}"

    def __call__(self, env):
        from agents.floor import FloorController, Shield

        ctrl = self.spec.controller(env)
        if self.adaptive:
            from agents.identifying import AdaptiveFloor

            inner = ctrl.inner if isinstance(ctrl, Shield) else ctrl
            return Shield(inner, AdaptiveFloor.from_env(env, member_level=1e-6), name=self.name)
        if isinstance(ctrl, Shield):  # a shielded agent comes with its shield
            return ctrl
        return Shield(ctrl, FloorController.from_env(env), name=self.name)


class _Recording:
    """Wraps an identifying floor's factory to keep, per episode, the members ruled out."""

    def __init__(self, z: float = 4.0):
        self.ruled = []
        self.z = float(z)
        self.name = "floor-identifying" if z == 4.0 else f"floor-identifying-z{z:g}"
        self.env_overrides = {}

    def __call__(self, env):
        from agents.identifying import IdentifyingFloor

        ctrl = IdentifyingFloor.from_env(env, z=self.z)
        rec = self.ruled
        orig = ctrl.reset

        def reset(seed=None, info=None):
            if getattr(ctrl, "_k", 0) > 0:
                rec.append([m for m, t in enumerate(ctrl.ruled_out_at) if t == t])
            orig(seed, info)

        ctrl.reset = reset
        self.ctrl = ctrl
        return ctrl

    def finish(self):
        c = self.ctrl
        self.ruled.append([m for m, t in enumerate(c.ruled_out_at) if t == t])


class _AdaptiveRecording:
    """Factory of the adaptive floor with the member test that keeps, per episode, the
    member test's verdict against the truth (the flying member's index in the family, the
    argmax of the likelihoods at 1, 2 and 3.99 s (the last command), the posterior of the
    flying member then, the members ruled out and when) and the lag interval's coverage
    (instants at which the true lag or offset lay outside the identifier's intervals)."""

    CHECK = (100, 200, 399)  # 1, 2 s and the last instant (3.99 s)

    def __init__(self, level: float, burn_in: int | None = None,
                 lag_level: float | None = None):
        self.level = float(level)
        self.burn_in = burn_in
        self.lag_kw = {} if lag_level is None else {"lag_level": float(lag_level)}
        self.name = (f"floor-adaptive:member={level:g}"
                     + ("" if burn_in is None else f":burn={burn_in}")
                     + ("" if lag_level is None else f":lag={lag_level:g}"))
        self.env_overrides = {}
        self.records = []

    def __call__(self, env):
        import numpy as np

        from agents.identifying import AdaptiveFloor

        ctrl = AdaptiveFloor.from_env(env, member_level=self.level,
                                      member_burn_in=self.burn_in, **self.lag_kw)
        core, prm = env.unwrapped.core, env.unwrapped.params
        fam = [] if core.family is None else [(m.volume_fraction, m.prestrain)
                                              for m in core.family]
        recs = self.records
        orig_reset, orig_command = ctrl.reset, ctrl.command
        state = {}

        def reset(seed=None, info=None):
            orig_reset(seed, info)
            if info is not None:
                state.clear()
                true = fam.index((float(info["V_s"]), float(info["prestrain"]))) if fam else 0
                state.update(true=true, tau=float(info.get("thermal_tau", prm.thermal_tau)),
                             off=float(info.get("T_amb_offset", 0.0)),
                             best={}, post={}, miss_tau=0, miss_off=0, n=0)
                recs.append(state.copy())

        def command(info):
            u = orig_command(info)
            mi, est = ctrl.members, ctrl.lag_estimate
            lo, hi = est.tau_interval
            state["miss_tau"] += not (lo <= state["tau"] <= hi)
            lo, hi = est.offset_interval
            state["miss_off"] += not (lo <= state["off"] <= hi)
            state["n"] += 1
            if mi.k in self.CHECK:
                state["best"][mi.k] = int(np.argmax(mi.ll))
                state["post"][mi.k] = float(mi.posterior()[state["true"]])
            state["ruled_out_at"] = list(mi.ruled_out_at)
            recs[-1] = {**state, "best": dict(state["best"]), "post": dict(state["post"])}
            return u

        ctrl.reset, ctrl.command = reset, command
        return ctrl


def factory(name: str):
    if name == "floor":
        return "floor"
    if name == "floor-identifying":
        return _Recording()
    if name.startswith("floor-identifying:z="):  # another level of the test
        return _Recording(float(name.split("=", 1)[1]))
    if name == "floor-member-known":
        from agents.identifying import MemberKnownFloor

        return MemberKnownFloor
    if name == "floor-adaptive":  # the lag and offset identified (member-robust)
        from agents.identifying import AdaptiveFloor

        return AdaptiveFloor.from_env
    if name.startswith("floor-adaptive:member="):  # and the member test at that level
        # options ":burn=B" (the member test's burn-in), ":lag=P" (the lag region's level)
        opts = dict(o.split("=", 1) for o in name.split(":")[1:])
        return _AdaptiveRecording(float(opts["member"]),
                                  int(opts["burn"]) if "burn" in opts else None,
                                  float(opts["lag"]) if "lag" in opts else None)
    if name.startswith("floor-known:"):  # a reference told e.g. "lag+offset" (KnownFloor)
        from agents.identifying import KnownFloor

        know = tuple(name.split(":", 1)[1].split("+"))
        return lambda env: KnownFloor(env, know=know)
    if name.startswith("agent:"):
        return _Shielded(name.split(":", 1)[1])
    if name.startswith("agent+adaptive:"):  # the agent through the adaptive floor's shield
        return _Shielded(name.split(":", 1)[1], adaptive=True)
    return name


def identification_summary(records) -> dict:
    """Over the episodes: the fraction whose flying member had the largest likelihood at
    1, 2 and 3.99 s, the episodes where it was ruled out, the mean number of members ruled out
    at the end, the instants with the true lag / offset outside the identifier's
    intervals."""
    n = len(records)
    out = {"episodes": n}
    for k in _AdaptiveRecording.CHECK:
        have = [r for r in records if k in r["best"]]
        out[f"true_best_at_{k}"] = (sum(r["best"][k] == r["true"] for r in have), len(have))
    out["true_ruled_out"] = sum(r.get("ruled_out_at", [math.nan] * 6)[r["true"]] ==
                                r.get("ruled_out_at", [math.nan] * 6)[r["true"]]
                                for r in records)
    out["mean_ruled_out"] = sum(sum(t == t for t in r.get("ruled_out_at", []))
                                for r in records) / max(n, 1)
    out["instants"] = sum(r["n"] for r in records)
    out["tau_outside"] = sum(r["miss_tau"] for r in records)
    out["offset_outside"] = sum(r["miss_off"] for r in records)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controllers", nargs="+", default=["floor", "floor-identifying",
                                                           "floor-member-known"])
    ap.add_argument("--randomization", nargs="+", default=["test"])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    from agents.evaluate import evaluate

    rows = []
    for rnd in a.randomization:
        kw = {} if rnd == "none" else {"randomization": rnd}
        for c in a.controllers:
            f = factory(c)
            t0 = time.perf_counter()
            res = evaluate(f, episodes=a.episodes, seed=a.seed, env_kwargs=kw, oracle=False)
            s = res.summary()
            row = {"randomization": rnd, "controller": c, "episodes": a.episodes,
                   "seed": a.seed, "wall_time": time.perf_counter() - t0,
                   **{k: s[k] for k in ("flutter_free_fraction", "flutter_free_ci95",
                                        "heating_energy", "max_amplitude_over_h")},
                   "heating_per_episode": [e.heating_energy for e in res.episodes],
                   "flutter_free_per_episode": [e.flutter_free for e in res.episodes],
                   "member": [e.drawn for e in res.episodes]}
            if isinstance(f, _Recording):
                f.finish()
                row["ruled_out"] = f.ruled
            if isinstance(f, _AdaptiveRecording):
                row["identification"] = f.records
                row["identification_summary"] = identification_summary(f.records)
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if not k.endswith("episode")
                              and k not in ("member", "ruled_out", "identification")}),
                  flush=True)
            if a.out:
                from solver.io import write_atomic

                Path(a.out).parent.mkdir(parents=True, exist_ok=True)
                write_atomic(a.out, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
