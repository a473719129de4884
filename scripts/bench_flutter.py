"""Benchmark the frequency-domain flutter solver (``solver.flutter``).

Cases (8 x 8 meshes, the presets' bilinear membrane), each timed as the median of
``--repeats`` runs on a model built (and warmed up: numba compiled, caches filled for
*another* temperature) beforehand:

* ``lambda_cr/paper-plate`` and ``lambda_cr/paper-shell-1``: one
  :func:`~solver.flutter.flutter_boundary` at ``dT = 0`` (default options, tol 0.1);
* ``boundary/paper-plate`` (20 temperatures, 0..60 C) and ``boundary/paper-smahc-plate``
  (20 temperatures, 0..140 C): :func:`~solver.flutter.boundary_over_temperature`.

The baseline is the implementation of the last commit (``git show HEAD:solver/flutter/``,
loaded as ``solver._flutter_baseline``), timed in the same run twice: as it runs (BLAS
threads as configured by the environment) and inside
:func:`solver.flutter_kernels.blas_threads` (one BLAS thread), which separates the gain
of the thread setting from the algorithmic one. Ratios are ``baseline / current``.

The machine is shared: the load average (``os.getloadavg``) before and after is reported.
``--profile CASE`` prints the top of a cProfile of one case instead.

Run: ``python scripts/bench_flutter.py [--repeats 5] [--baseline-repeats 1]
[--no-baseline] [--json] [--profile lambda_cr/paper-shell-1]``.

Targets (issue "Frequency-domain flutter boundary"): one ``lambda_cr`` <= 0.5 s, a
20-temperature boundary <= 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

CASES = {
    "lambda_cr/paper-plate": ("paper-plate", "single", None),
    "lambda_cr/paper-shell-1": ("paper-shell-1", "single", None),
    "boundary/paper-plate": ("paper-plate", "boundary", np.linspace(0.0, 60.0, 20)),
    "boundary/paper-smahc-plate": ("paper-smahc-plate", "boundary", np.linspace(0.0, 140.0, 20)),
}


def load_baseline():
    """The committed ``solver/flutter/`` package as ``solver._flutter_baseline`` (or None)."""
    try:
        names = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", "HEAD",
                                "solver/flutter/"], check=True, capture_output=True,
                               text=True).stdout.split()
        tmp = Path(tempfile.mkdtemp()) / "_flutter_baseline"
        tmp.mkdir()
        for name in names:
            if name.endswith(".py"):
                src = subprocess.run(["git", "-C", str(ROOT), "show", f"HEAD:{name}"],
                                     check=True, capture_output=True, text=True).stdout
                (tmp / Path(name).name).write_text(src)
    except (OSError, subprocess.CalledProcessError):
        return None
    if not (tmp / "__init__.py").is_file():
        return None
    spec = importlib.util.spec_from_file_location(
        "solver._flutter_baseline", tmp / "__init__.py", submodule_search_locations=[str(tmp)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["solver._flutter_baseline"] = mod
    spec.loader.exec_module(mod)
    return mod


def run_case(mod, model, kind, dTs):
    if kind == "single":
        r = mod.flutter_boundary(model, 0.0)
        return {"lambda_cr": r.lambda_cr, "lambda_cr_damped": r.lambda_cr_damped,
                "status": r.status, "evaluations": r.evaluations}
    res = mod.boundary_over_temperature(model, dTs)
    return {"lambda_cr": [r.lambda_cr for r in res], "status": [r.status for r in res],
            "evaluations": int(sum(r.evaluations for r in res))}


def timed(mod, model, kind, dTs, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = run_case(mod, model, kind, dTs)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline-repeats", type=int, default=1)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--profile", default=None, help="profile one case and print the top")
    args = ap.parse_args(argv)

    import solver.flutter as current
    from solver.flutter_kernels import blas_threads
    from solver.model import build_model

    models = {}

    def model_for(preset):
        if preset not in models:
            m = build_model(preset)
            current.flutter_boundary(m, 1.0, lam_max=100.0)  # warm-up (numba, caches)
            models[preset] = m
        return models[preset]

    if args.profile:
        import cProfile
        import pstats

        preset, kind, dTs = CASES[args.profile]
        m = model_for(preset)
        prof = cProfile.Profile()
        prof.enable()
        run_case(current, m, kind, dTs)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
        return 0

    base = None if args.no_baseline else load_baseline()
    load_before = os.getloadavg()
    report = {"python": platform.python_version(), "numpy": np.__version__,
              "cpu_count": os.cpu_count(), "load_before": load_before, "cases": {}}
    for name in args.cases.split(","):
        preset, kind, dTs = CASES[name]
        m = model_for(preset)
        reps = args.repeats if kind == "single" else max(1, args.repeats // 2)
        med, times, out = timed(current, m, kind, dTs, reps)
        case = {"median_s": med, "min_s": min(times), "times_s": times, "result": out}
        if base is not None:
            mb = build_model(preset)
            base.flutter_boundary(mb, 1.0, lam_max=100.0)
            bmed, btimes, bout = timed(base, mb, kind, dTs, args.baseline_repeats)
            with blas_threads(1):
                b1med, b1times, _ = timed(base, mb, kind, dTs, args.baseline_repeats)
            case.update(baseline_s=bmed, baseline_1thread_s=b1med, baseline_result=bout,
                        ratio=bmed / med, ratio_1thread=b1med / med)
        report["cases"][name] = case
        if not args.json:
            line = f"{name:28s} {med:8.3f} s (min {min(times):.3f})"
            if base is not None:
                line += (f"   baseline {case['baseline_s']:8.3f} s (x{case['ratio']:.1f}),"
                         f" baseline 1 BLAS thread {case['baseline_1thread_s']:8.3f} s"
                         f" (x{case['ratio_1thread']:.1f})")
            print(line, flush=True)
    report["load_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(report, default=float))
    else:
        print(f"load average before {load_before}, after {report['load_after']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
