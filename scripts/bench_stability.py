"""Benchmark the stability driver along lambda (``solver.flutter.stability``, issue 20).

Cases:

* ``map/paper-shell-1``: :func:`~solver.flutter.stability_map` of the preset mesh (8 x 8,
  bilinear membrane) at 25 temperatures (0, 5, ..., 120 C) up to ``lambda = 1200``
  (target: 60 s on 2 cores), in one process (``jobs = 1``, the default) and, with
  ``--jobs 2``, also in two worker processes (``map/paper-shell-1/jobs=2``); the median of
  ``--map-repeats`` runs;
* ``map/paper-shell-1-bicubic`` (``--bicubic``): the same on the converged mesh
  (``nx = ny = 12``, bicubic membrane), reported (no target); ``--bicubic-dT`` restricts it
  to a few temperatures (the figure is then per temperature and extrapolated to 25);
* ``point/<flat preset>``: one :func:`~solver.flutter.flutter_boundary` at ``dT = 0`` on
  ``paper-plate`` and ``paper-smahc-plate`` (what ``smahc flutter CFG --dT 0`` runs after
  building the model), with the new driver (``scan="intervals"``, the default) against the
  former one in the same process (``scan="grid"``, the algorithm of before issue 20, kept,
  on this tree's operators), the two interleaved ``--repeats`` times; medians and the ratio
  ``new / old`` (the target when ``--against`` is not given);
* ``against/<flat preset>`` (``--against DIR``): the same point against another checkout of
  the project (the issue's "today": ``git worktree add /tmp/base ae8bc7b^``), each tree in
  its own processes, interleaved (other, this, other, this, ... ``--processes`` of each,
  ``--repeats`` calls per process after a warm-up); medians of all calls, wall and thread
  CPU time, and the ratio ``this / other`` (target: <= 1).

Each case runs after a warm-up on another temperature (caches filled). The machine is
shared: the load average (``os.getloadavg``) before and after each case and the CPU count
are reported.

Run: ``python scripts/bench_stability.py [--repeats 7] [--map-repeats 1] [--jobs 2]
[--bicubic] [--bicubic-dT 40,50] [--against DIR [--processes 5]] [--json]``.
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


def bench_map(model, dTs, lam_max=1200.0, jobs=1, repeats=1) -> dict:
    from solver.flutter import stability_map

    stability_map(model, [3.0], lam_max=100.0)  # warm-up: caches
    load0 = _load()
    walls = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        smap = stability_map(model, dTs, lam_max=lam_max, jobs=jobs)
        walls.append(time.perf_counter() - t)
    wall = statistics.median(walls)
    n_int = sum(len(s.intervals) for s in smap.scans if s is not None)
    return {"seconds": wall, "all_seconds": walls, "jobs": jobs,
            "per_temperature": wall / len(dTs), "temperatures": len(dTs),
            "intervals": n_int, "folds": int(np.sum(np.isfinite(smap.lambda_fold))),
            "status": [s.status if s is not None else "no_state" for s in smap.scans],
            "load_before": load0, "load_after": _load()}


def bench_point(name: str, repeats: int) -> dict:
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    m = build_model(name)
    flutter_boundary(m, 1.0, lam_max=100.0)
    flutter_boundary(m, 1.0, lam_max=100.0, scan="grid")
    load0 = _load()
    new, old = [], []
    r_new = r_old = None
    for _ in range(repeats):
        t = time.perf_counter()
        r_old = flutter_boundary(m, 0.0, scan="grid")
        old.append(time.perf_counter() - t)
        t = time.perf_counter()
        r_new = flutter_boundary(m, 0.0)
        new.append(time.perf_counter() - t)
    return {"new_median": statistics.median(new), "old_median": statistics.median(old),
            "ratio_new_over_old": statistics.median(new) / statistics.median(old),
            "new_all": new, "old_all": old,
            "lambda_cr": {"new": r_new.lambda_cr, "old": r_old.lambda_cr},
            "lambda_cr_damped": {"new": r_new.lambda_cr_damped, "old": r_old.lambda_cr_damped},
            "load_before": load0, "load_after": _load()}


POINT_PRESETS = ("paper-plate", "paper-smahc-plate")


def _point_child(tree: str, repeats: int) -> dict:
    """One process of ``--against``: ``flutter_boundary(model, 0.0)`` of the flat presets
    with ``tree``'s code (the calls both trees have), after a warm-up."""
    sys.path[:] = [tree] + [p for p in sys.path if Path(p).resolve() != ROOT]
    from solver.config import load_config
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    out = {"load": _load(), "solver": __import__("solver").__file__}
    for name in POINT_PRESETS:
        m = build_model(load_config(name))
        flutter_boundary(m, 1.0, lam_max=100.0)
        flutter_boundary(m, 0.0)
        wall, cpu = [], []
        for _ in range(repeats):
            t, c = time.perf_counter(), time.thread_time()
            r = flutter_boundary(m, 0.0)
            cpu.append(time.thread_time() - c)
            wall.append(time.perf_counter() - t)
        out[name] = {"wall": wall, "cpu": cpu, "lambda_cr": repr(r.lambda_cr),
                     "lambda_cr_damped": repr(r.lambda_cr_damped), "status": r.status}
    return out


def bench_against(other: str, processes: int, repeats: int) -> dict:
    """This tree against ``other`` (a checkout), interleaved processes (see the docstring)."""
    import subprocess

    runs: dict = {"other": [], "this": []}
    load0 = _load()
    for _ in range(max(1, processes)):
        for key, tree in (("other", str(Path(other).resolve())), ("this", str(ROOT))):
            cmd = [sys.executable, str(Path(__file__).resolve()), "--point-child", tree,
                   "--repeats", str(repeats)]
            done = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=tree)
            res = json.loads(done.stdout.strip().splitlines()[-1])
            if not Path(res["solver"]).resolve().is_relative_to(tree):
                raise RuntimeError(f"the child imported {res['solver']}, not {tree}'s solver")
            runs[key].append(res)
    out = {"other": str(Path(other).resolve()), "processes": processes, "repeats": repeats,
           "load_before": load0, "load_after": _load(),
           "loads": {k: [r["load"][0] for r in v] for k, v in runs.items()}}
    for name in POINT_PRESETS:
        res = {}
        for what in ("wall", "cpu"):
            med = {k: statistics.median([x for r in v for x in r[name][what]])
                   for k, v in runs.items()}
            res[what] = {"other_median": med["other"], "this_median": med["this"],
                         "ratio_this_over_other": med["this"] / med["other"]}
        res["lambda_cr"] = {k: v[-1][name]["lambda_cr"] for k, v in runs.items()}
        res["lambda_cr_damped"] = {k: v[-1][name]["lambda_cr_damped"] for k, v in runs.items()}
        out[name] = res
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--map-repeats", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1,
                    help="also run the preset map with this many worker processes")
    ap.add_argument("--no-points", action="store_true", help="skip the flat-preset points")
    ap.add_argument("--bicubic", action="store_true")
    ap.add_argument("--bicubic-dT", default=None,
                    help="comma-separated temperatures of the bicubic map (default all 25)")
    ap.add_argument("--no-map", action="store_true", help="skip the preset map")
    ap.add_argument("--against", default=None, metavar="DIR",
                    help="also time the flat-preset point against this checkout")
    ap.add_argument("--processes", type=int, default=5,
                    help="--against: processes of each tree (interleaved)")
    ap.add_argument("--point-child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.point_child:
        print(json.dumps(_point_child(args.point_child, args.repeats)))
        return 0

    from solver.config import load_config, with_overrides
    from solver.flutter_kernels import blas_threads
    from solver.model import build_model

    out = {"host": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_start": _load()}}
    dTs = np.arange(0.0, 121.0, 5.0)
    with blas_threads(1):
        for name in () if args.no_points else ("paper-plate", "paper-smahc-plate"):
            out[f"point/{name}"] = bench_point(name, args.repeats)
            _say(args, f"point/{name}", out[f"point/{name}"])
        if not args.no_map:
            shell = build_model("paper-shell-1")
            out["map/paper-shell-1"] = bench_map(shell, dTs, repeats=args.map_repeats)
            _say(args, "map/paper-shell-1", out["map/paper-shell-1"])
            if args.jobs > 1:
                key = f"map/paper-shell-1/jobs={args.jobs}"
                out[key] = bench_map(shell, dTs, jobs=args.jobs, repeats=args.map_repeats)
                _say(args, key, out[key])
        if args.bicubic:
            cfg = with_overrides(load_config("paper-shell-1"),
                                 {"mesh.nx": 12, "mesh.ny": 12, "mesh.membrane": "bicubic"})
            sub = dTs if not args.bicubic_dT else np.array(
                [float(v) for v in args.bicubic_dT.split(",")])
            r = bench_map(build_model(cfg), sub)
            r["extrapolated_25"] = r["per_temperature"] * 25
            out["map/paper-shell-1-bicubic"] = r
            _say(args, "map/paper-shell-1-bicubic", r)
    if args.against:
        r = bench_against(args.against, args.processes, args.repeats)
        for name in POINT_PRESETS:
            out[f"against/{name}"] = dict(r[name], other=r["other"], loads=r["loads"],
                                          load_before=r["load_before"],
                                          load_after=r["load_after"])
            _say(args, f"against/{name}", out[f"against/{name}"])
    out["host"]["load_end"] = _load()
    if "map/paper-shell-1" in out:
        best = min(v["seconds"] for k, v in out.items() if k.startswith("map/paper-shell-1")
                   and "bicubic" not in k)
        out["target_map_60s"] = "met" if best <= 60 else "NOT MET"
    # the target is against the code of its time (--against a checkout of ae8bc7b^);
    # without it, against the former grid driver kept in this tree (which shares this
    # tree's faster operators, statics and eigensolvers: a stricter reference)
    against = {k: v for k, v in out.items() if k.startswith("against/")}
    out["target_point_no_slower"] = {
        k: ("met" if v["wall"]["ratio_this_over_other"] <= 1.0 else "NOT MET")
        for k, v in against.items()} or {
        k: ("met" if v["ratio_new_over_old"] <= 1.0 else "NOT MET")
        for k, v in out.items() if k.startswith("point/")}
    if args.json:
        print(json.dumps(out, indent=1, default=float))
    else:
        print(f"host: {out['host']}")
        print(f"targets: map <= 60 s: {out.get('target_map_60s')}; "
              f"point no slower: {out['target_point_no_slower']}")
    return 0


def _say(args, name, r):
    if args.json:
        return
    if name.startswith("against/"):
        w, c = r["wall"], r["cpu"]
        print(f"{name}: this {w['this_median']:.4f} s, other {w['other_median']:.4f} s, "
              f"this/other {w['ratio_this_over_other']:.3f} (thread CPU "
              f"{c['ratio_this_over_other']:.3f}; load {r['load_before']} -> "
              f"{r['load_after']})", flush=True)
    elif name.startswith("point/"):
        print(f"{name}: new {r['new_median']:.3f} s, old {r['old_median']:.3f} s, "
              f"new/old {r['ratio_new_over_old']:.2f} (load {r['load_before']} -> "
              f"{r['load_after']})", flush=True)
    else:
        print(f"{name}: {r['seconds']:.1f} s (median of {len(r['all_seconds'])}) for "
              f"{r['temperatures']} temperatures "
              f"({r['per_temperature']:.2f} s each), {r['intervals']} intervals, "
              f"{r['folds']} folds (load {r['load_before']} -> {r['load_after']})", flush=True)


if __name__ == "__main__":
    sys.exit(main())
