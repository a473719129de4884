"""Benchmark the time-domain map (``solver.rom.time_map``, ``smahc time-map``, issue 31).

Case ``time-map/paper-shell-1``: :func:`~solver.rom.time_map.time_map` of ``paper-shell-1``
(preset mesh, 8 x 8 bilinear) at 25 temperatures (0, 5, ..., 120 C) x 40 values of
``lambda`` (0, 30, ..., 1170), 0.5 s of flight each at ``dt = 1e-4`` s (5000 steps,
5 000 000 panel-steps in all): the aerostatic states, the integration (``--engines
serial,lanes``: each point's record in one serial-kernel call, or one lane-kernel batch of
40 panels per temperature) and the analysis of every record. Target: 60 s on 2 cores (the
median of ``--repeats`` runs, each engine and ``record_every`` interleaved).

Reported beside it: the build of the ROMs ``smahc time-map`` uses, the family of certified
ROMs over the 25 temperatures (:func:`solver.rom.temperature_family.rom_family`: one ROM per
range, a range whose certificate fails bisected; cold when the cache is empty), then the
same family again from the cache, the members' ranges and sizes ``N``;
with ``--eigen`` the eigen map at the same temperatures (:func:`solver.flutter.stability_map`,
what ``smahc time-map`` also runs; ``scripts/bench_stability.py`` benchmarks it); with
``--bicubic`` the same time map on the converged mesh (12 x 12, bicubic membrane),
``--bicubic-dT`` restricting its temperatures (figures per temperature and extrapolated
to 25).

The machine is shared: the load average before and after each case is reported, and the
CPU time of the process over each run (both threads) beside the wall time.

``--certify 0,60,120`` uses one ROM certified at those temperatures only instead of the
family (a faster build; the kernels' cost depends on the basis size ``N`` alone).

Run: ``python scripts/bench_time_map.py [--repeats 3] [--record-every 1,5]
[--engines serial,lanes] [--n-dT 25]
[--n-lam 40] [--t-end 0.5] [--certify 0,60,120] [--eigen] [--bicubic [--bicubic-dT 0,60]]
[--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def bench_case(cfg, dTs, lams, *, t_end, record_every, repeats, label, certify=None,
               engines=("serial",)) -> dict:
    from solver.rom.temperature_family import rom_family
    from solver.rom.time_map import time_map, time_map_rom

    load0 = _load()
    t = time.perf_counter()
    if certify is None:
        # what `smahc time-map` builds: the family of certified ROMs over dT
        rom = rom_family(cfg, dTs, 8)
    else:
        rom = time_map_rom(cfg, dTs, 8, certify_dT=certify)
    build = time.perf_counter() - t
    # a second build: every member (and every bisected range) from the cache
    t = time.perf_counter()
    if certify is None:
        rom_family(cfg, dTs, 8, warn=False)
    else:
        time_map_rom(cfg, dTs, 8, certify_dT=certify)
    load_s = time.perf_counter() - t
    # warm-up: the kernels' first call in this process (compiled code loaded from the cache)
    time_map(rom, dTs[:1], lams[:8], t_end=0.01, max_steps=10**9)
    res = {(e, k): [] for e in engines for k in record_every}
    cpu = {key: [] for key in res}
    for _ in range(max(1, repeats)):
        for e, k in res:
            t, c = time.perf_counter(), time.process_time()
            tm = time_map(rom, dTs, lams, t_end=t_end, record_every=k, max_steps=10**9,
                          engine=e)
            res[e, k].append(time.perf_counter() - t)
            cpu[e, k].append(time.process_time() - c)
    regimes: dict[str, int] = {}
    for row in tm.regime:
        for r in row:
            regimes[r] = regimes.get(r, 0) + 1
    steps = len(dTs) * len(lams) * int(np.ceil(t_end / 1e-4))
    fam = getattr(rom, "members", None)
    out = {"label": label, "N": tm.n_modes, "rom_seconds": build, "rom_cached_seconds": load_s,
           "certified_at": "every temperature" if certify is None else list(certify),
           "certificate_passed": (rom.passed if fam is not None else
                                  bool((rom.certificate or {}).get("passed", False))),
           "family": None if fam is None else rom.to_dict(),
           "family_builds": None if fam is None else rom.builds,
           "temperatures": len(dTs), "lambdas": len(lams), "t_end": t_end,
           "panel_steps": steps, "regimes_last": regimes, "load_before": load0}
    for (e, k), walls in res.items():
        med = statistics.median(walls)
        out[f"{e},record_every={k}"] = {"seconds": med, "all_seconds": walls,
                                    "cpu_seconds": cpu[e, k],
                                    "panel_steps_per_s": steps / med}
    out["load_after"] = _load()
    return out


def bench_eigen(cfg, dTs, lam_max) -> dict:
    from solver.flutter import stability_map
    from solver.model import build_model

    model = build_model(cfg)
    load0 = _load()
    t = time.perf_counter()
    stability_map(model, dTs, lam_max=lam_max)
    return {"seconds": time.perf_counter() - t, "temperatures": len(dTs),
            "load_before": load0, "load_after": _load()}


def _say(args, key, r) -> None:
    if args.json:
        return
    parts = [f"{k}: {v['seconds']:.1f} s ({v['panel_steps_per_s'] / 1e6:.2f} M panel-steps/s, "
             f"CPU {statistics.median(v['cpu_seconds']):.1f} s of the process)"
             for k, v in r.items() if "record_every=" in k]
    fam = "" if not r.get("family") else " (family: " + ", ".join(
        f"{m['dT_lo']:g}-{m['dT_hi']:g} C N = {m['N']}"
        + ("" if m["certificate_passed"] else " FAILED") for m in r["family"]) + ")"
    print(f"{key}: N = {r.get('N')}{fam}, ROM {r.get('rom_seconds', 0):.1f} s (cached "
          f"{r.get('rom_cached_seconds', 0):.1f} s); " + "; ".join(parts)
          + f"; load {r['load_before']} -> {r['load_after']}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--record-every", default="1", help="comma-separated, e.g. 1,5")
    ap.add_argument("--engines", default="serial", help="comma-separated: serial,lanes")
    ap.add_argument("--n-dT", type=int, default=25)
    ap.add_argument("--n-lam", type=int, default=40)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--eigen", action="store_true", help="also time the eigen map")
    ap.add_argument("--certify", default=None,
                    help="comma-separated temperatures of the ROM certificate (default: all "
                         "of the map's; fewer build faster, the same N of the kernels)")
    ap.add_argument("--bicubic", action="store_true")
    ap.add_argument("--bicubic-dT", default=None,
                    help="comma-separated temperatures of the bicubic case (default all)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    from solver.config import load_config, with_overrides
    from solver.flutter_kernels import blas_threads

    ks = [int(v) for v in args.record_every.split(",")]
    dTs = np.arange(args.n_dT) * 5.0
    lams = np.arange(args.n_lam) * 30.0
    out = {"host": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_start": _load()}}
    cfg = load_config("paper-shell-1")
    with blas_threads(1):
        key = "time-map/paper-shell-1"
        cert = None if not args.certify else [float(v) for v in args.certify.split(",")]
        out[key] = bench_case(cfg, dTs, lams, t_end=args.t_end, record_every=ks,
                              repeats=args.repeats, label="preset 8 x 8 bilinear",
                              certify=cert, engines=args.engines.split(","))
        _say(args, key, out[key])
        if args.eigen:
            out["eigen-map/paper-shell-1"] = bench_eigen(cfg, dTs, 1.02 * lams.max())
            if not args.json:
                print(f"eigen-map/paper-shell-1: {out['eigen-map/paper-shell-1']}")
        if args.bicubic:
            bc = with_overrides(cfg, {"mesh.nx": 12, "mesh.ny": 12, "mesh.membrane": "bicubic"})
            sub = dTs if not args.bicubic_dT else np.array(
                [float(v) for v in args.bicubic_dT.split(",")])
            r = bench_case(bc, sub, lams, t_end=args.t_end, record_every=ks,
                           repeats=1, label="converged 12 x 12 bicubic",
                           engines=args.engines.split(","))
            for k, v in r.items():
                if "record_every=" in k:
                    v["extrapolated_25"] = v["seconds"] / len(sub) * 25
            out["time-map/paper-shell-1-bicubic"] = r
            _say(args, "time-map/paper-shell-1-bicubic", r)
    out["host"]["load_end"] = _load()
    best = min(v["seconds"] for k, v in out[key].items() if "record_every=" in k)
    full = args.n_dT == 25 and args.n_lam == 40 and args.t_end == 0.5
    out["target_60s"] = ("met" if best <= 60 else "NOT MET") if full else "not the target grid"
    if args.json:
        print(json.dumps(out, indent=1, default=float))
    else:
        print(f"host: {out['host']}")
        print(f"target: time map <= 60 s: {out['target_60s']} (best {best:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
