"""Benchmark the full-order time integration (issue 32) and the ROM's speed-up over it.

Cases (``paper-plate``, clamped [0/-45/45/90]s panel, ``dT = 0``, ``lambda = 600``: above
its FE damped boundary, a limit cycle of ~1 h; bicubic membrane):

* ``step/8x8`` and ``step/12x12``: seconds per time step (``dt = 1e-4`` s) of
  :class:`solver.transient.newmark.FullOrderIntegrator` over ``--steps`` steps started on
  the limit cycle (the state after a 0.1 s run), median of ``--repeats`` runs (wall clock
  and process CPU time), with the Newton iterations and factorisations per step;
* ``lco/8x8``: :func:`solver.transient.simulate.simulate_full` for 0.5 s from the static
  state plus a 1e-2 h perturbation (the limit cycle grows and settles), target <= 60 s on
  the 2 shared cores; and the same run with the certified ROM (8 modes plus the flutter
  shapes, :func:`smahc.commands.rom.load_rom`, built once beforehand; its build time is
  reported apart): the ROM's speed-up, and both limit-cycle amplitudes;
* ``lco/12x12`` (``--lco-mesh 12``): the same pair of runs on the converged 12 x 12 mesh
  (``--lco-t-end``, default 0.5 s; no target: the speed-up is what it measures).

The machine is shared: wall-clock times include other users' load; the CPU times are this
process's. OpenBLAS threads default to 1 (as in tests/conftest.py).

Run: ``python scripts/bench_full_order.py [--repeats 3] [--steps 200] [--meshes 8,12]
[--lco-mesh 8 [--lco-mesh 12]] [--lco-t-end 0.5] [--skip-lco] [--json]``.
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

TARGET_LCO_S = 60.0
LAM = 600.0
DT = 1e-4
T_LCO = 0.5


def _model(n):
    from solver.model import build_model

    return build_model("paper-plate", nx=n, ny=n, membrane="bicubic")


def _timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def bench_step(n: int, steps: int, repeats: int) -> dict:
    from solver.transient.newmark import FullOrderIntegrator
    from solver.transient.simulate import simulate_full

    m = _model(n)
    warm = simulate_full(m, 0.0, LAM, t_end=0.1, dt=DT, perturbation=0.1)
    walls, cpus, its, facts = [], [], [], []
    for _ in range(repeats):
        integ = FullOrderIntegrator(m, 0.0, LAM, DT)
        run, w, c = _timed(lambda i=integ: i.run(warm.W_end, warm.V_end, steps, energy=False))
        assert run.status == "ok", run.message
        walls.append(w / steps)
        cpus.append(c / steps)
        its.append(float(np.mean(run.iterations)))
        facts.append(run.factorizations / steps)
    return {"case": f"step/{n}x{n}", "n_dofs": int(m.n), "steps": steps,
            "wall_s_per_step": statistics.median(walls), "cpu_s_per_step": statistics.median(cpus),
            "wall_range": [min(walls), max(walls)], "newton_iterations": statistics.median(its),
            "factorizations_per_step": statistics.median(facts),
            "amplitude_over_h": float(np.max(np.abs(warm.w_nodes[-1])))}


def bench_lco(n: int = 8, t_end: float = T_LCO) -> dict:
    from smahc.commands.rom import load_rom
    from solver.config import with_overrides
    from solver.rom.simulate import simulate
    from solver.transient.simulate import simulate_full

    m = _model(n)
    full, wf, cf = _timed(lambda: simulate_full(m, 0.0, LAM, t_end=t_end, dt=DT,
                                                perturbation=1e-2))
    cfg = with_overrides(m.config, {})
    rom, wb, cb = _timed(lambda: load_rom(cfg, 8, 0.0))
    simulate(rom, 0.0, LAM, t_end=0.01, dt=DT)  # kernels loaded / compiled
    r, wr, cr = _timed(lambda: simulate(rom, 0.0, LAM, t_end=t_end, dt=DT, perturbation=1e-2))
    return {"case": f"lco/{n}x{n}", "t_end": t_end, "dt": DT, "n_dofs": int(m.n),
            "full": {"wall_s": wf, "cpu_s": cf, "regime": full.regime, "status": full.status,
                     "lco_amplitude_over_h": full.lco_amplitude_over_h,
                     "lco_amplitude_075": full.lco_amplitude_075,
                     "frequency_hz": full.frequency_hz, "diagnostics": full.diagnostics},
            "rom": {"N": int(rom.N), "build_wall_s": wb, "build_cpu_s": cb, "wall_s": wr,
                    "cpu_s": cr, "regime": r.regime,
                    "lco_amplitude_over_h": r.lco_amplitude_over_h,
                    "lco_amplitude_075": r.lco_amplitude_075},
            "speedup_wall": wf / max(wr, 1e-12), "speedup_cpu": cf / max(cr, 1e-12),
            "speedup_cpu_with_build": cf / max(cr + cb, 1e-12),
            "target_s": TARGET_LCO_S if (n, t_end) == (8, T_LCO) else None,
            "passed": bool(wf <= TARGET_LCO_S) if (n, t_end) == (8, T_LCO) else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--skip-lco", action="store_true")
    ap.add_argument("--meshes", default="8,12", help="meshes of the step timing (n x n)")
    ap.add_argument("--lco-mesh", dest="lco_mesh", type=int, action="append", default=None,
                    help="mesh of a limit-cycle run (repeatable; default 8)")
    ap.add_argument("--lco-t-end", dest="lco_t_end", type=float, default=T_LCO)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from solver.flutter_kernels import blas_threads

    with blas_threads(1):
        meshes = [int(x) for x in args.meshes.split(",") if x]
        rows = [bench_step(n, args.steps, args.repeats) for n in meshes]
        lcos = [] if args.skip_lco else [bench_lco(n, args.lco_t_end)
                                         for n in (args.lco_mesh or [8])]
    out = {"machine": platform.node(), "python": platform.python_version(),
           "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
           "load_average": list(os.getloadavg()), "steps": rows, "lco": lcos}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"load average {out['load_average'][0]:.1f} (shared machine)")
    for r in rows:
        print(f"{r['case']:12s} n = {r['n_dofs']:5d}: {1e3 * r['wall_s_per_step']:.2f} ms/step "
              f"wall ({1e3 * r['wall_range'][0]:.2f}-{1e3 * r['wall_range'][1]:.2f}), "
              f"{1e3 * r['cpu_s_per_step']:.2f} ms CPU, {r['newton_iterations']:.2f} Newton "
              f"iterations, {r['factorizations_per_step']:.2f} factorisations a step "
              f"(|w|/h ~ {r['amplitude_over_h']:.2f})")
    for lco in lcos:
        f, ro = lco["full"], lco["rom"]
        print(f"{lco['case']:12s} {lco['t_end']:g} s: full order {f['wall_s']:.1f} s wall / "
              f"{f['cpu_s']:.1f} s "
              f"CPU ({f['regime']}, LCO {f['lco_amplitude_over_h']:.4g} h, "
              f"{f['frequency_hz']:.4g} Hz); ROM N = {ro['N']} {ro['wall_s']:.3f} s wall / "
              f"{ro['cpu_s']:.3f} s CPU (LCO {ro['lco_amplitude_over_h']:.4g} h; build "
              f"{ro['build_wall_s']:.1f} s); speed-up {lco['speedup_cpu']:.0f} x CPU "
              f"({lco['speedup_cpu_with_build']:.1f} x with the build)")
        if lco["passed"] is not None:
            print(f"  target 0.5 s limit cycle on 8 x 8 within {TARGET_LCO_S:g} s: "
                  f"{'PASS' if lco['passed'] else 'FAIL'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
