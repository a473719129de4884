"""Benchmark of the Newmark kernels of the cubic ROM (solver.rom.newmark / integrator).

Measures, in one run and on the same synthetic panel-like ROM (N modal coordinates,
frequencies ``30 k^1.3`` in units of omega_0, cubic stiffening comparable to the linear
stiffness at ``|q| ~ 1``, temperature grid of 8 nodes, T between nodes, a free nonlinear
oscillation with ``|q_1| ~ 1``, ``dt = 0.004`` i.e. ~40 steps per period of the first mode):

* single-panel time per step (median of repeats, after warm-up) of

  - ``numpy``: the same algorithm as the default kernel in plain numpy (tensordot residual
    and tangent, scipy LU) -- the baseline of the ">= 20x" target;
  - ``dense``: a straightforward numba kernel (dense K2/K3 loops, full Newton, constant-
    acceleration predictor, plain stopping test);
  - the shipped kernel with its optimisations switched on one at a time (ablation; each
    row adds one to the row above): ``packed`` (symmetric packed E(q), fused r and dr/dq,
    column padding; same Newton as ``dense``), ``+extrapolated predictor``,
    ``+contraction stop`` (stop on the estimated remaining error; with full Newton the
    quadratic estimate), ``+modified Newton`` (Jacobian factorised once a step),
    ``+predicted stop`` (accept after one Newton step on the Newton constant measured at a
    recent step), the same with full Newton, the alternative ``reuse across steps``, and the
    default (``jacobian="auto"``, ``stop="predicted"``);

* batched throughput (B panels, 1 and 2 threads), per-call overhead of ``advance``;
* numba compile time: cold (empty cache) and cached load, each in a fresh subprocess.
  The cold run points ``NUMBA_CACHE_DIR`` at a new empty directory instead of deleting the
  shared ``__pycache__`` (other people use it); the cached run reuses that directory.

Usage::

    python scripts/bench_newmark.py            # table
    python scripts/bench_newmark.py --json out.json --sizes 6,12 --batch 1024
    python scripts/bench_newmark.py --json          # JSON on stdout after the table

Timings are wall-clock medians (and minima) after a warm-up call; the CPU time of the
process (all threads) is printed beside them, and the machine's load average, because the
machine is shared: other processes make the wall times worse, never better, while the CPU
time does not count the time spent waiting for a core.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numba
import numpy as np
import scipy.linalg as sla
from numba import njit

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from solver.rom import newmark as nm  # noqa: E402
from solver.rom.integrator import CubicSystem, NewmarkStepper  # noqa: E402

DT = 0.004
T_RUN = 47.0


# --------------------------------------------------------------------------- problem
def _sym(K):
    axes = list(range(1, K.ndim))
    perms = list(itertools.permutations(axes))
    return sum(np.transpose(K, [0, *p]) for p in perms) / len(perms)


def make_system(n, nT=8, seed=0):
    """Synthetic panel-like cubic ROM with N = n modes on a grid of nT temperatures."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) * 0.1
    M = np.eye(n) + A @ A.T / n
    om = 30.0 * np.arange(1, n + 1) ** 1.3
    K1 = np.diag(om**2)
    T_grid = 20.0 + 10.0 * np.arange(nT)
    S = rng.standard_normal((2 * n, n, n))
    S = S + S.transpose(0, 2, 1)
    K3 = np.einsum("sij,skl->ijkl", S, S) * om[0] ** 2 / (4 * n)
    K1g = np.stack([K1 * (1.0 - 0.02 * t) for t in range(nT)])
    K2g = _sym(rng.standard_normal((nT, n, n, n))) * om[0] ** 2 * 0.1
    K3g = _sym(np.stack([K3 * (1.0 + 0.05 * t) for t in range(nT)]))
    r0g = rng.standard_normal((nT, n)) * om[0] ** 2 * 0.01
    Aq = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if (i + j) % 2 == 1:
                Aq[i, j] = 4.0 * (i + 1) * (j + 1) / ((i + 1) ** 2 - (j + 1) ** 2)
    return CubicSystem(M, Aq, np.zeros(n), T_grid, K1g, K2g, K3g, r0g, mu_over_M=0.01)


def initial_state(n, seed=1):
    rng = np.random.default_rng(seed)
    q = rng.standard_normal(n) / np.arange(1, n + 1) ** 2
    q[0] = 1.0
    return q, np.zeros(n)


# --------------------------------------------------------------------------- numpy
class NumpyNewmark:
    """Plain numpy implementation of the default kernel's algorithm (the same step):
    extrapolated predictor; iteration matrix factorised (scipy LU) at every iterate
    (``full=True``, quadratic error estimate) or at the predictor and refreshed when the
    contraction ratio exceeds rho (``full=False``, linear estimate); the predicted
    one-iteration stop (Newton constant re-measured every 8 steps); residual and tangent
    from the dense tensors with tensordot."""

    def __init__(self, system, dt, T, lam, c, *, full, tol=1e-10, max_iter=20, rho=0.25):
        co = system.coefficients(T, lam)
        self.M, self.Kl, self.f0, self.K2, self.K3 = system.M, co.Kl, co.f0, co.K2, co.K3
        self.h, self.c, self.tol, self.max_iter, self.rho = dt, c, tol, max_iter, rho
        self.full = full
        self.a0 = 4.0 / dt**2 + 2.0 * c / dt
        self.A0 = self.a0 * self.M + self.Kl

    def run(self, q, v, a, n_steps):
        h, M = self.h, self.M
        a_prev = a.copy()
        iters = 0
        c_newton, since = -1.0, 0
        for _ in range(n_steps):
            d = self.Kl @ q + self.f0 - M @ ((4.0 / h + self.c) * v + a)
            u = h * v + 0.25 * h * h * (3.0 * a - a_prev)
            need_J, fresh_prev, dq_prev, ok, dq1 = True, False, 0.0, False, 0.0
            for k in range(1, self.max_iter + 1):
                fresh = need_J
                x = q + u
                K3x = np.tensordot(self.K3, x, axes=([3], [0]))  # (N, N, N)
                K3xx = np.tensordot(K3x, x, axes=([2], [0]))  # (N, N)
                K2x = np.tensordot(self.K2, x, axes=([2], [0]))
                if need_J:
                    lu = sla.lu_factor(self.A0 + 2.0 * K2x + 3.0 * K3xx)
                R = d + self.A0 @ u + K2x @ x + K3xx @ x
                du = -sla.lu_solve(lu, R)
                u = u + du
                dqn, bound = np.max(np.abs(du)), self.tol * (1.0 + np.max(np.abs(q + u)))
                if k == 1:
                    dq1 = dqn
                elif k == 2 and dq1 > 0.0:
                    c_newton, since = max(dqn, 0.01 * bound) / dq1**2, 0
                if dqn <= bound:
                    ok = True
                    break
                if k == 1 and 0.0 <= c_newton and since < 8 and 4 * c_newton * dqn**2 <= bound:
                    ok = True
                    break
                theta = dqn / dq_prev if (k >= 2 and dqn < dq_prev) else 1.0
                if fresh and fresh_prev:
                    if theta <= 0.1 and 4.0 * theta * theta * dqn <= bound:
                        ok = True
                        break
                elif theta <= 0.5 and theta * dqn <= (1.0 - theta) * bound:
                    ok = True
                    break
                fresh_prev = fresh
                need_J = self.full or (k >= 2 and theta > self.rho)
                dq_prev = dqn
            if not ok:
                raise RuntimeError("numpy Newmark: Newton did not converge")
            iters += k
            since += 1
            a_new = 4.0 / h**2 * (u - h * v) - a
            v = 2.0 / h * u - v
            a_prev, a = a, a_new
            q = q + u
        return q, v, a, iters / max(n_steps, 1)


# --------------------------------------------------------------------------- dense numba
@njit(cache=False)
def dense_run(q, v, a, h, c, n_steps, M, Kl, f0, K2, K3, tol, max_iter,
              J, piv, dinv, d, u, x, R):
    """Straightforward numba Newmark kernel: dense K2/K3 loops, full Newton, constant-
    acceleration predictor, plain stopping test (the 'before' of the optimisations)."""
    n = q.shape[0]
    a0 = 4.0 / (h * h) + 2.0 * c / h
    iters = 0
    for _ in range(n_steps):
        for i in range(n):
            s = f0[i]
            for j in range(n):
                s += Kl[i, j] * q[j] - M[i, j] * ((4.0 / h + c) * v[j] + a[j])
            d[i] = s
        for i in range(n):
            u[i] = h * v[i] + 0.5 * h * h * a[i]
        ok = False
        for _ in range(max_iter):
            iters += 1
            for i in range(n):
                x[i] = q[i] + u[i]
            for i in range(n):
                s = d[i]
                for j in range(n):
                    s += (a0 * M[i, j] + Kl[i, j]) * u[j]
                    t2 = 0.0
                    t3 = 0.0
                    for kk in range(n):
                        t2 += K2[i, j, kk] * x[kk]
                        t4 = 0.0
                        for ll in range(n):
                            t4 += K3[i, j, kk, ll] * x[ll]
                        t3 += t4 * x[kk]
                    s += (t2 + t3) * x[j]
                    J[i, j] = a0 * M[i, j] + Kl[i, j] + 2.0 * t2 + 3.0 * t3
                R[i] = -s
            st = nm.lu_factor(J, piv, dinv)
            if st != 0:
                return -1.0
            nm.lu_solve(J, piv, dinv, R)
            dqn = 0.0
            qn = 0.0
            for i in range(n):
                u[i] += R[i]
                dqn = max(dqn, abs(R[i]))
                qn = max(qn, abs(q[i] + u[i]))
            if dqn <= tol * (1.0 + qn):
                ok = True
                break
        if not ok:
            return -1.0
        for i in range(n):
            an = 4.0 / (h * h) * (u[i] - h * v[i]) - a[i]
            v[i] = 2.0 / h * u[i] - v[i]
            a[i] = an
            q[i] += u[i]
    return iters / max(n_steps, 1)


class DenseNumba:
    def __init__(self, system, dt, T, lam, c, tol=1e-10, max_iter=20):
        co = system.coefficients(T, lam)
        n = system.N
        self.args = (dt, c)
        self.mats = (np.ascontiguousarray(system.M), co.Kl, co.f0, co.K2, co.K3, tol, max_iter)
        self.work = (np.zeros((n, n)), np.zeros(n, np.int64), np.zeros(n), np.zeros(n),
                     np.zeros(n), np.zeros(n), np.zeros(n))

    def run(self, q, v, a, n_steps):
        q, v, a = q.copy(), v.copy(), a.copy()
        it = dense_run(q, v, a, *self.args, n_steps, *self.mats, *self.work)
        return q, v, a, it


# --------------------------------------------------------------------------- timing
_CPU_TIMES = []  # CPU time (all threads of this process) of the last _median_time


def _median_time(fn, repeats):
    """Median and min wall time of ``fn()`` over repeats; the CPU times (process_time,
    all threads) are left in _CPU_TIMES: on a shared machine the wall time also counts
    the time this process waited for a core, the CPU time does not."""
    times = []
    _CPU_TIMES.clear()
    out = None
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
        _CPU_TIMES.append(time.process_time() - c0)
    return float(np.median(times)), float(np.min(times)), out


def _cpu_median():
    return float(np.median(_CPU_TIMES))


VARIANTS = {
    # name: NewmarkStepper options; each row adds one optimisation to the previous one
    "packed": dict(jacobian="full", predictor="constant", stop="plain"),
    "+extrapolated predictor": dict(jacobian="full", predictor="extrapolated", stop="plain"),
    "+contraction stop": dict(jacobian="full", predictor="extrapolated", stop="contraction"),
    "+modified Newton": dict(jacobian="predictor", predictor="extrapolated",
                             stop="contraction"),
    "+predicted stop": dict(jacobian="predictor", predictor="extrapolated", stop="predicted"),
    "full Newton, predicted stop": dict(jacobian="full", predictor="extrapolated",
                                        stop="predicted"),
    "reuse across steps": dict(jacobian="reuse", predictor="extrapolated",
                               stop="contraction"),
}


def bench_single(n, steps, repeats, numpy_steps):
    s = make_system(n)
    q0, v0 = initial_state(n)
    a0 = s.consistent_acceleration(q0, v0, T_RUN, 0.0, 0.0)
    rows = {}
    # numpy baseline
    default = NewmarkStepper(s, DT, n_slots=1)  # jacobian="auto"
    ref = NumpyNewmark(s, DT, T_RUN, 0.0, 0.0, full=default.jacobian == "full")
    ref.run(q0, v0, a0, 2)
    med, mn, out = _median_time(lambda: ref.run(q0, v0, a0, numpy_steps), max(2, repeats // 2))
    rows["numpy"] = dict(us_per_step=med / numpy_steps * 1e6, min_us=mn / numpy_steps * 1e6,
                         cpu_us=_cpu_median() / numpy_steps * 1e6, iterations=out[3])
    q_np = out[0]
    dense = DenseNumba(s, DT, T_RUN, 0.0, 0.0)
    dense.run(q0, v0, a0, 2)
    med, mn, out = _median_time(lambda: dense.run(q0, v0, a0, steps), repeats)
    rows["dense"] = dict(us_per_step=med / steps * 1e6, min_us=mn / steps * 1e6,
                         cpu_us=_cpu_median() / steps * 1e6, iterations=out[3])
    for name, opts in VARIANTS.items():
        st = NewmarkStepper(s, DT, n_slots=1, **opts)
        st.integrate(q0, v0, T_RUN, 0.0, 0.0, 2, a0=a0)
        med, mn, r = _median_time(lambda st=st: st.integrate(q0, v0, T_RUN, 0.0, 0.0, steps,
                                                             a0=a0), repeats)
        if not r.converged:
            raise RuntimeError(f"{name}: {r.status}")
        rows[name] = dict(us_per_step=med / steps * 1e6, min_us=mn / steps * 1e6,
                          cpu_us=_cpu_median() / steps * 1e6,
                          iterations=r.newton_iterations_mean,
                          refreshes_per_step=r.jacobian_refreshes / steps)
    default.integrate(q0, v0, T_RUN, 0.0, 0.0, 2, a0=a0)
    med, mn, r = _median_time(lambda: default.integrate(q0, v0, T_RUN, 0.0, 0.0, steps, a0=a0),
                              repeats)
    rows[f"default (auto: {default.jacobian})"] = dict(
        us_per_step=med / steps * 1e6, min_us=mn / steps * 1e6,
        cpu_us=_cpu_median() / steps * 1e6,
        iterations=r.newton_iterations_mean, refreshes_per_step=r.jacobian_refreshes / steps)
    # same algorithm check: numpy vs default kernel over numpy_steps
    r = default.integrate(q0, v0, T_RUN, 0.0, 0.0, numpy_steps, a0=a0)
    agree = float(np.max(np.abs(r.q - q_np)))
    return rows, agree


def bench_batch(n, B, steps, repeats, threads):
    s = make_system(n)
    q0, v0 = initial_state(n)
    rng = np.random.default_rng(5)
    Q0 = np.tile(q0, (B, 1)) * (1.0 + 0.1 * rng.standard_normal((B, 1)))
    V0 = np.zeros((B, n))
    T = T_RUN + rng.uniform(-5.0, 5.0, B)
    A0 = s.consistent_acceleration(Q0, V0, T, 0.0, 0.0)
    st = NewmarkStepper(s, DT)
    info = st.make_info(B)
    out = {}
    saved = numba.get_num_threads()
    try:
        for nt in threads:
            numba.set_num_threads(min(nt, numba.config.NUMBA_NUM_THREADS))
            Q, V, A = Q0.copy(), V0.copy(), A0.copy()
            st.advance(Q, V, A, T, 0.0, 0.0, 2, info=info)

            def call(Q=Q, V=V, A=A):
                return st.advance(Q, V, A, T, 0.0, 0.0, steps, info=info)

            med, mn, res = _median_time(call, repeats)
            if not res.all_ok:
                raise RuntimeError("batch: a panel failed")
            out[nt] = dict(panel_steps_per_s=B * steps / med, best=B * steps / mn,
                           cpu_us_per_panel_step=_cpu_median() / (B * steps) * 1e6,
                           iterations=float(np.mean(res.newton_iterations_mean)))
        numba.set_num_threads(min(max(threads), numba.config.NUMBA_NUM_THREADS))
        Q, V, A = Q0[:1].copy(), V0[:1].copy(), A0[:1].copy()
        med1, _, _ = _median_time(lambda: st.advance(Q, V, A, T[:1], 0.0, 0.0, 0), 200)
        QB, VB, AB = Q0.copy(), V0.copy(), A0.copy()
        medB, _, _ = _median_time(lambda: st.advance(QB, VB, AB, T, 0.0, 0.0, 0, info=info),
                                  50)
    finally:
        numba.set_num_threads(saved)
    return out, dict(call_us_B1=med1 * 1e6, call_us_B=medB * 1e6)


_COMPILE_SNIPPET = textwrap.dedent("""
    import json, sys, time
    t0, c0 = time.perf_counter(), time.process_time()
    import numpy as np
    import numba  # noqa: F401
    sys.path.insert(0, {repo!r})
    t1, c1 = time.perf_counter(), time.process_time()
    from solver.rom.integrator import CubicSystem, NewmarkStepper
    n = 3
    K3 = np.zeros((2, n, n, n, n)); K3[:, 0, 0, 0, 0] = 1.0
    s = CubicSystem(np.eye(n), np.zeros((n, n)), np.zeros(n), [0.0, 1.0],
                    np.stack([np.eye(n)] * 2), None, K3, None)
    st = NewmarkStepper(s, 0.01)
    s.residual(np.ones(n), 0.5)
    st.integrate(np.ones(n), np.zeros(n), 0.5, 0.0, 0.0, 3, record_every=1)
    Q = np.ones((4, n)); V = np.zeros((4, n)); A = s.consistent_acceleration(Q, V, 0.5)
    st.advance(Q, V, A, 0.5, 0.0, 0.0, 3)
    t2, c2 = time.perf_counter(), time.process_time()
    print(json.dumps(dict(imports=t1 - t0, kernels=t2 - t1, total=t2 - t0,
                          kernels_cpu=c2 - c1, total_cpu=c2 - c0)))
""")


def bench_compile():
    with tempfile.TemporaryDirectory(prefix="nb_cache_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        code = _COMPILE_SNIPPET.format(repo=str(REPO))
        res = {}
        for label in ("cold", "cached"):
            p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
            res[label] = json.loads(p.stdout.strip().splitlines()[-1])
    return res


# --------------------------------------------------------------------------- main
def _fmt_table(rows, header):
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    out = [line, "-" * len(line)]
    for r in rows:
        out.append("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="6,12", help="comma-separated N (default 6,12)")
    ap.add_argument("--batch", type=int, default=1024, help="panels in the batch (1024)")
    ap.add_argument("--steps", type=int, default=20000, help="steps per single timing")
    ap.add_argument("--batch-steps", type=int, default=50, help="steps per batched call")
    ap.add_argument("--numpy-steps", type=int, default=400, help="steps per numpy timing")
    ap.add_argument("--repeats", type=int, default=7, help="repeats (median)")
    ap.add_argument("--threads", default="1,2", help="thread counts for the batch")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile timing")
    ap.add_argument("--json", nargs="?", const="-", metavar="PATH",
                    help="also write the results as JSON to PATH (stdout without PATH)")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",")]
    threads = [int(x) for x in args.threads.split(",")]

    results = dict(machine=dict(cpus=os.cpu_count(), load_before=os.getloadavg(),
                                numba=numba.__version__, numpy=np.__version__,
                                threading_layer=None),
                   settings=vars(args), single={}, batch={}, overhead={}, compile=None)
    print(f"# bench_newmark: dt = {DT}, tol = 1e-10, load average {os.getloadavg()}")

    for n in sizes:
        rows, agree = bench_single(n, args.steps, args.repeats, args.numpy_steps)
        results["single"][n] = dict(rows=rows, numpy_vs_kernel_max_dq=agree)
        base = rows["dense"]["us_per_step"]
        npy = rows["numpy"]["us_per_step"]
        table = []
        names = list(rows)
        for i, (name, r) in enumerate(rows.items()):
            us = r["us_per_step"]
            gain = ""
            if name in VARIANTS:  # gain of this row's optimisation over the row above
                gain = f"{rows[names[i - 1]]['us_per_step'] / us:.2f}x"
            table.append([name, f"{us:.3f}", f"{r['min_us']:.3f}", f"{r['cpu_us']:.3f}",
                          f"{r['iterations']:.2f}",
                          f"{r.get('refreshes_per_step', r['iterations']):.2f}",
                          f"{npy / us:.1f}x", f"{base / us:.2f}x", gain])
        print(f"\n## single panel, N = {n} (P = {n * (n + 1) // 2} packed pairs); "
              f"numpy vs kernel after {args.numpy_steps} steps: max|dq| = {agree:.1e}")
        print(_fmt_table(table, ["variant", "us/step (median)", "min", "cpu us/step",
                                 "Newton it/step", "LU/step", "vs numpy", "vs dense",
                                 "gain vs row above"]))

    for n in sizes:
        b, ov = bench_batch(n, args.batch, args.batch_steps, args.repeats, threads)
        results["batch"][n] = b
        results["overhead"][n] = ov
        print(f"\n## batch, N = {n}, B = {args.batch}, {args.batch_steps} steps per call")
        print(_fmt_table([[nt, f"{r['panel_steps_per_s'] / 1e6:.3f}", f"{r['best'] / 1e6:.3f}",
                           f"{r['cpu_us_per_panel_step']:.3f}", f"{r['iterations']:.2f}"]
                          for nt, r in b.items()],
                         ["threads", "M panel-steps/s (median)", "best",
                          "cpu us/panel-step (all threads)", "Newton it/step"]))
        print(f"advance() per-call overhead (n_steps = 0): B = 1: {ov['call_us_B1']:.1f} us, "
              f"B = {args.batch}: {ov['call_us_B']:.1f} us")
    try:
        results["machine"]["threading_layer"] = numba.threading_layer()
    except ValueError:
        pass

    if not args.no_compile:
        comp = bench_compile()
        results["compile"] = comp
        print("\n## numba compile (fresh subprocesses, NUMBA_CACHE_DIR = new temp dir)")
        for label, r in comp.items():
            print(f"{label:7s}: kernels {r['kernels']:.2f} s wall, {r['kernels_cpu']:.2f} s cpu "
                  f"(after importing numpy + numba: {r['imports']:.2f} s; total "
                  f"{r['total']:.2f} s wall, {r['total_cpu']:.2f} s cpu)")
    results["machine"]["load_after"] = os.getloadavg()
    print(f"\n# load average after: {os.getloadavg()}")
    if args.json == "-":
        print(json.dumps(results, indent=2, default=str))
    elif args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str))
    return results


if __name__ == "__main__":
    main()
