"""Benchmark the static aerothermal solver: one converged state and 30-point temperature paths.

Cases, at the presets' 8 x 8 mesh with the bilinear membrane (the paper's) and the bicubic
one, each timed as the median of ``--repeats`` runs after one warm-up run:

* ``state/plate/dT=40/from-previous``: ``solve_static(paper-plate, dT=40, W0=W(35))``, the
  postbuckled state from the previous point of a 5 C path, which is what continuation does;
* ``state/shell-1/dT=20/from-zero``: ``solve_static(paper-shell-1, dT=20)`` from ``W = 0``;
* ``path30/plate/0-150`` and ``path30/shell-1/0-150``: ``static_path`` over 30 temperatures
  ``linspace(0, 150, 30)`` (the plate's includes the buckling check and seed);
* ``baseline/assembly``: one ``internal_force`` (``f`` and ``K_tan``) at the dT = 40 state;
  every case is also reported as a ratio to it ("assemblies' worth").

Every timed run starts cold for temperatures: the per-model section cache and the laminate
cache are cleared first, so a path pays for the section constants of each new temperature
as a real continuation does (the element tables, scatter map and banded-solver map are kept:
they are built once per model). Targets (issue "FE panel model and the static aerothermal
state"): <= 20 ms for one state, <= 0.5 s for a 30-point path.

A second, instrumented run of each case splits its time (exclusive, wall clock) into:
``assembly`` (``residual`` / ``internal_force``), ``section`` (laminate constants and the
section tensors of a new temperature), ``linear_solve`` (banded LU of the Newton systems),
``stability`` (banded Cholesky test and the lowest stiffness eigenpair in the postbuckling
seed), ``state`` (building the result: nodal and centre deflections) and ``other``.

OpenBLAS threads: the script defaults ``OPENBLAS_NUM_THREADS`` to 1 (like tests/conftest.py;
set it in the environment to override; the value is recorded in the output): on a shared
2-core machine oversubscribed BLAS threads slow the solver 8-30 x.

Run: ``python scripts/bench_static.py [--repeats 7] [--json]``.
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

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TARGET_STATE_S = 0.020
TARGET_PATH_S = 0.5
PATH_VALUES = np.linspace(0.0, 150.0, 30)


def _clear_temperature_caches(model) -> None:
    """Forget section constants of every temperature (model cache and laminate cache)."""
    from solver import laminate

    for key in [k for k in model.cache if isinstance(k, tuple)]:
        del model.cache[key]
    laminate._laminate_state_cached.cache_clear()


class SplitTimer:
    """Exclusive wall-clock time per category of wrapped functions (nested calls subtracted)."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self._stack: list[list[float]] = []

    def wrap(self, category: str, fn):
        def timed(*args, **kwargs):
            self._stack.append([0.0])
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                child = self._stack.pop()[0]
                self.totals[category] = self.totals.get(category, 0.0) + elapsed - child
                if self._stack:
                    self._stack[-1][0] += elapsed

        return timed


def _instrumented(fn, model) -> dict[str, float]:
    """Run ``fn`` once with the solver's hot functions wrapped; return the time split."""
    from solver import assembly, static
    from solver import model as model_mod

    timer = SplitTimer()
    banded = model_mod.banded_solver(model)
    patches = [
        (static, "residual", "assembly"),
        (static, "internal_force", "assembly"),
        (static, "_solve", "linear_solve"),
        (static, "lowest_stiffness_mode", "stability"),
        (static, "make_state", "state"),
        (model_mod, "section_at", "section"),
        (assembly, "section_tensors", "section"),
        (banded, "is_positive_definite", "stability"),
    ]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in patches]
    for obj, name, cat in patches:
        setattr(obj, name, timer.wrap(cat, getattr(obj, name)))
    try:
        _clear_temperature_caches(model)
        t0 = time.perf_counter()
        fn()
        total = time.perf_counter() - t0
    finally:
        for obj, name, orig in saved:
            if obj is banded:
                del banded.is_positive_definite  # back to the class method
            else:
                setattr(obj, name, orig)
    split = {k: timer.totals.get(k, 0.0) for k in
             ("assembly", "section", "linear_solve", "stability", "state")}
    split["other"] = total - sum(split.values())
    split["total"] = total
    return split


def build_cases():
    """(name, model, callable, kind) for every case; the callable asserts convergence."""
    from solver.model import build_model, internal_force
    from solver.static import solve_static, static_path

    cases = []
    for membrane in ("bilinear", "bicubic"):
        plate = build_model("paper-plate", membrane=membrane)
        shell = build_model("paper-shell-1", membrane=membrane)
        prev = static_path(plate, np.arange(0.0, 36.0, 5.0)).states[-1]
        assert prev.converged and prev.wmax_over_h > 0.5, "plate not postbuckled at 35 C"
        W35 = prev.W

        def state_plate(m=plate, W=W35):
            st = solve_static(m, 40.0, W0=W)
            assert st.converged
            return st

        def state_shell(m=shell):
            st = solve_static(m, 20.0)
            assert st.converged
            return st

        def path(m):
            def run():
                p = static_path(m, PATH_VALUES)
                assert p.converged.all()
                return p
            return run

        def assemble(m=plate, W=W35):
            return internal_force(m, W, 40.0)

        cases += [
            (f"baseline/assembly/{membrane}", plate, assemble, "baseline"),
            (f"state/plate/dT=40/from-previous/{membrane}", plate, state_plate, "state"),
            (f"state/shell-1/dT=20/from-zero/{membrane}", shell, state_shell, "state"),
            (f"path30/plate/0-150/{membrane}", plate, path(plate), "path"),
            (f"path30/shell-1/0-150/{membrane}", shell, path(shell), "path"),
        ]
    return cases


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per case (median)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    import scipy

    cases = build_cases()
    for _, model, fn, _ in cases:  # warm-up: imports, first-call costs, banded maps
        _clear_temperature_caches(model)
        fn()
    times: dict[str, list[float]] = {name: [] for name, *_ in cases}
    for _ in range(args.repeats):  # interleave cases so drifts hit all of them alike
        for name, model, fn, _ in cases:
            _clear_temperature_caches(model)
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)

    results = []
    for name, model, fn, kind in cases:
        membrane = name.rsplit("/", 1)[1]
        base = statistics.median(times[f"baseline/assembly/{membrane}"])
        med = statistics.median(times[name])
        target = {"state": TARGET_STATE_S, "path": TARGET_PATH_S}.get(kind)
        out = fn()
        extra = {}
        if kind == "state":
            extra = {"newton_iterations": out.iterations}
        elif kind == "path":
            extra = {"newton_iterations": int(sum(s.iterations for s in out.states)),
                     "log": list(out.log)}
        results.append({
            "case": name, "kind": kind, "n_dof": model.n, "median_s": med,
            "min_s": min(times[name]), "ratio_to_assembly": med / base,
            "target_s": target, "meets_target": None if target is None else med <= target,
            "split_s": _instrumented(fn, model) if kind != "baseline" else None,
            "repeats_s": times[name], **extra,
        })
    meta = {
        "repeats": args.repeats, "mesh": "8 x 8", "path_points": len(PATH_VALUES),
        "python": platform.python_version(), "numpy": np.__version__,
        "scipy": scipy.__version__, "machine": platform.machine(), "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
    if args.json:
        print(json.dumps({"meta": meta, "results": results}, indent=2))
        return 0
    print(f"static solver, 8 x 8, median of {args.repeats} (load {meta['load_average'][0]:.1f}, "
          f"OPENBLAS_NUM_THREADS={meta['OPENBLAS_NUM_THREADS']})")
    print(f"{'case':44s} {'n':>5s} {'median ms':>10s} {'min ms':>8s} {'x assembly':>10s} "
          f"{'target':>8s} {'NR it':>6s}")
    for r in results:
        tgt = "" if r["target_s"] is None else ("ok" if r["meets_target"] else "MISSED")
        print(f"{r['case']:44s} {r['n_dof']:5d} {1e3 * r['median_s']:10.2f} "
              f"{1e3 * r['min_s']:8.2f} {r['ratio_to_assembly']:10.1f} {tgt:>8s} "
              f"{r.get('newton_iterations', ''):>6}")
    print("\ntime split of one instrumented run (ms, exclusive)")
    keys = ("assembly", "section", "linear_solve", "stability", "state", "other", "total")
    print(f"{'case':44s} " + " ".join(f"{k[:8]:>8s}" for k in keys))
    for r in results:
        if r["split_s"] is not None:
            print(f"{r['case']:44s} " + " ".join(f"{1e3 * r['split_s'][k]:8.2f}" for k in keys))
    return 0


if __name__ == "__main__":
    sys.exit(main())
