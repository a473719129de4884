"""Benchmark the overhead of rerun logging on a synthetic 10,000-step panel simulation.

A fake stepper stands in for a reduced-order Newmark step (a 16-mode state update by a
32 x 32 matrix, the 81-node deflection ``w = Phi q`` of an 8 x 8 element panel and a few
scalars), so the logging cost is measured against a realistic per-step cost. Cases, each
timed as the median of ``--repeats`` runs, including ``close()`` (file finalised):

* ``baseline``: the stepper alone (no recorder);
* ``step/series``: incremental API, ``log_step`` with scalars only;
* ``step/mesh_every=K``: ``log_step`` with scalars and mesh frames every K steps;
* ``batch/series`` and ``batch/mesh_every=K``: the simulate path, results kept in arrays
  then ``log_time_series`` / ``log_deflection_frames(every=K)`` once;
* ``rows``: like the mesh cases but one ``Mesh3D.from_fields`` update per frame
  (``mesh_mode="rows"``), to compare with the default columnar ``send_columns``.

Reports wall time per step and the ratio to the baseline measured in the same run.
Run: ``python scripts/bench_rerun_logging.py [--steps 10000] [--repeats 5] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NX = NY = 8
A, B, H = 0.381, 0.305, 0.0013
N_MODES = 16
DT = 1.0e-4


class FakeStepper:
    """State update ``x <- M x`` (32 states) and ``w = Phi q`` on 81 nodes, about a ROM step."""

    def __init__(self, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        x = np.linspace(0.0, A, NX + 1)
        y = np.linspace(0.0, B, NY + 1)
        xx, yy = np.meshgrid(x, y)
        self.x_nodes, self.y_nodes = x, y
        self.w0 = 4.0 * 1.1 * H * xx * (A - xx) / A**2
        phi = [
            np.sin((m % 4 + 1) * np.pi * xx / A) * np.sin((m // 4 + 1) * np.pi * yy / B)
            for m in range(N_MODES)
        ]
        self.phi = H * np.stack([p.ravel() for p in phi], axis=1)  # (81, 16)
        omega = 2 * np.pi * np.linspace(50.0, 400.0, N_MODES)
        c, s = np.cos(omega * DT), np.sin(omega * DT)
        m = np.zeros((2 * N_MODES, 2 * N_MODES))
        for k in range(N_MODES):  # exact harmonic rotation per mode, slightly damped
            m[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = 0.99999 * np.array(
                [[c[k], s[k]], [-s[k], c[k]]]
            )
        self.m = m
        self.state = rng.standard_normal(2 * N_MODES)
        self.t = 0.0
        self.temp = 21.0

    def step(self) -> np.ndarray:
        self.state = self.m @ self.state
        self.t += DT
        self.temp += 0.001 * (60.0 - self.temp)
        return (self.phi @ self.state[0::2]).reshape(NY + 1, NX + 1)


def _scalars(sim: FakeStepper, w: np.ndarray) -> dict[str, float]:
    return {
        "w_sensor_0": float(w[NY // 2, NX // 4]),
        "T": sim.temp,
        "T_command": 60.0,
        "lambda": 500.0,
        "lambda_cr": 540.0,
        "reward/total": -abs(float(w[NY // 2, NX // 4])) / H,
    }


def run_baseline(n: int) -> float:
    sim = FakeStepper()
    t0 = time.perf_counter()
    for _ in range(n):
        w = sim.step()
        _scalars(sim, w)
    return time.perf_counter() - t0


def run_step(n: int, path: Path, mesh_every: int | None, mode: str = "columns") -> float:
    from smahc_env.viz import PanelRecorder

    sim = FakeStepper()
    t0 = time.perf_counter()
    rec = PanelRecorder(path, mesh_every=mesh_every or 1, mesh_mode=mode)
    rec.log_panel_topology(sim.x_nodes, sim.y_nodes, sim.w0, A, B, H)
    for _ in range(n):
        w = sim.step()
        rec.log_step(sim.t, w if mesh_every else None, _scalars(sim, w))
    rec.close()
    return time.perf_counter() - t0


def run_batch(n: int, path: Path, every: int | None, mode: str = "columns") -> float:
    from smahc_env.viz import PanelRecorder

    sim = FakeStepper()
    t0 = time.perf_counter()
    ts = np.empty(n)
    ws = np.empty((n, NY + 1, NX + 1)) if every else None
    names = list(_scalars(sim, sim.step() * 0.0))
    series = {k: np.empty(n) for k in names}
    sim = FakeStepper()
    for i in range(n):
        w = sim.step()
        ts[i] = sim.t
        if ws is not None:
            ws[i] = w
        for k, v in _scalars(sim, w).items():
            series[k][i] = v
    rec = PanelRecorder(path, mesh_mode=mode)
    rec.log_panel_topology(sim.x_nodes, sim.y_nodes, sim.w0, A, B, H)
    if ws is not None:
        rec.log_deflection_frames(ts, ws, every=every)
    rec.log_time_series(ts, series)
    rec.close()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)
    try:
        import rerun
    except ImportError:
        print("rerun-sdk is not installed: pip install 'smahc[viz]'", file=sys.stderr)
        return 2
    n, reps = args.steps, args.repeats

    cases: list[tuple[str, object]] = [("baseline", lambda p: run_baseline(n))]
    cases.append(("step/series", lambda p: run_step(n, p, None)))
    for k in (1, 10, 100):
        cases.append((f"step/mesh_every={k}", lambda p, k=k: run_step(n, p, k)))
    cases.append(("batch/series", lambda p: run_batch(n, p, None)))
    for k in (1, 10, 100):
        cases.append((f"batch/mesh_every={k}", lambda p, k=k: run_batch(n, p, k)))
    for k in (1, 10):
        cases.append((f"step/mesh_every={k}/rows", lambda p, k=k: run_step(n, p, k, "rows")))

    times: dict[str, list[float]] = {name: [] for name, _ in cases}
    sizes: dict[str, int] = {}
    run_baseline(200)  # warm up numpy / imports
    with tempfile.TemporaryDirectory() as tmp:
        run_step(200, Path(tmp) / "warmup.rrd", 1)  # first recorder: imports, rerun threads
        for r in range(reps):  # interleave cases so drifts hit all of them alike
            for name, fn in cases:
                path = Path(tmp) / f"{name.replace('/', '_')}_{r}.rrd"
                times[name].append(fn(path))
                if path.exists():
                    sizes[name] = path.stat().st_size
                    path.unlink()

    base = statistics.median(times["baseline"])
    results = []
    for name, _ in cases:
        med = statistics.median(times[name])
        results.append(
            {
                "case": name,
                "median_s": med,
                "per_step_us": 1e6 * med / n,
                "overhead_per_step_us": 1e6 * (med - base) / n,
                "ratio_to_baseline": med / base,
                "rrd_bytes": sizes.get(name),
                "repeats_s": times[name],
            }
        )
    meta = {
        "steps": n,
        "repeats": reps,
        "nodes": (NX + 1) * (NY + 1),
        "rerun_sdk": rerun.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    if args.json:
        print(json.dumps({"meta": meta, "results": results}, indent=2))
    else:
        print(f"{n} steps, {meta['nodes']} nodes, median of {reps}, rerun-sdk {meta['rerun_sdk']}")
        print(f"{'case':28s} {'us/step':>9s} {'+us/step':>9s} {'ratio':>7s} {'rrd kB':>8s}")
        for r in results:
            kb = "" if r["rrd_bytes"] is None else f"{r['rrd_bytes'] / 1024:.0f}"
            print(
                f"{r['case']:28s} {r['per_step_us']:9.2f} {r['overhead_per_step_us']:9.2f} "
                f"{r['ratio_to_baseline']:7.2f} {kb:>8s}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
