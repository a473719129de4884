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
    recent step), ``+linearised predictor`` (linear part of the step solved exactly, the
    nonlinear force extrapolated), ``+adaptive Jacobian`` (matrix kept across steps while
    they converge at once), the same with full Newton, the alternative ``reuse across
    steps``, and the default (``jacobian="auto"`` = adaptive, ``predictor="linearised"``,
    ``stop="predicted"``);

* batched throughput (B panels, 1 and 2 threads) of both engines of ``advance``
  (``serial``: one panel after another; ``lanes``: 8 panels in lock-step, one per SIMD
  lane, the default for B >= 64), per-call overhead of ``advance``;
* numba compile time: cold (empty cache) and cached load, each in a fresh subprocess; and
  the parallel warm-up ``solver.rom.precompile.precompile(jobs=2)`` (``smahc compile``)
  from an empty cache, then the cached load after it.
  The cold run points ``NUMBA_CACHE_DIR`` at a new empty directory instead of deleting the
  shared ``__pycache__`` (other people use it); the cached run reuses that directory;
* at the end, issue #5's speed targets against what the run measured (:data:`TARGETS`), and
  the dense N = 6 step against the issue's figure for it on these machines (about 3 us),
  which says how fast the shared host was during the run.

Usage::

    python scripts/bench_newmark.py            # table
    python scripts/bench_newmark.py --json out.json --sizes 6,12 --batch 1024
    python scripts/bench_newmark.py --json          # JSON on stdout after the table

Timings are wall-clock medians (and minima) after a warm-up call; the CPU time of the
process (all threads) is printed beside them, and the machine's load average, because the
machine is shared: other processes make the wall times worse, never better, while the CPU
time does not count the time spent waiting for a core. On a virtual machine the hypervisor
may also take CPU time from it (steal time): the share of the machine's CPU time stolen
over the run (``/proc/stat``, Linux) is printed at the end; runs with much of it are slow.

The record of what each optimisation gained in past runs is ``docs/performance.md``.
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
from solver.rom.integrator import NewmarkStepper  # noqa: E402
from solver.rom.system import CubicSystem  # noqa: E402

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
    linearised predictor (``A0 u = -(d + 2 r_nl(q_n) - r_nl(q_{n-1}))``, A0 factorised once);
    iteration matrix factorised (scipy LU) at every iterate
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
        self.A0_lu = sla.lu_factor(self.A0)

    def nonlinear_force(self, q):
        K3q = np.tensordot(self.K3, q, axes=([3], [0]))
        return np.tensordot(self.K2, q, axes=([2], [0])) @ q + (K3q @ q) @ q

    def run(self, q, v, a, n_steps):
        h, M = self.h, self.M
        iters = 0
        c_newton, since = -1.0, 0
        rnl = self.nonlinear_force(q)
        rnl_prev = None
        for _ in range(n_steps):
            d = self.Kl @ q + self.f0 - M @ ((4.0 / h + self.c) * v + a)
            r_ext = rnl if rnl_prev is None else 2.0 * rnl - rnl_prev
            u = -sla.lu_solve(self.A0_lu, d + r_ext)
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
            rnl_prev, rnl = rnl, -(d + self.A0 @ u)
            a_new = 4.0 / h**2 * (u - h * v) - a
            v = 2.0 / h * u - v
            a = a_new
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
    "+linearised predictor": dict(jacobian="predictor", predictor="linearised",
                                  stop="predicted"),
    "+adaptive Jacobian": dict(jacobian="adaptive", predictor="linearised", stop="predicted"),
    "full Newton, linearised, predicted": dict(jacobian="full", predictor="linearised",
                                               stop="predicted"),
    "reuse across steps": dict(jacobian="reuse", predictor="extrapolated",
                               stop="contraction"),
}


def _interleaved(cases, repeats):
    """Time several cases round-robin: repeat r runs every case once, in order, so a slow
    phase of a shared machine slows every case alike (the ratios stay meaningful).

    ``cases``: name -> (fn, n_steps). Returns name -> (median wall, min wall, median CPU,
    last output), times per step (s)."""
    wall = {k: [] for k in cases}
    cpu = {k: [] for k in cases}
    out = {}
    for _ in range(repeats):
        for name, (fn, n_steps) in cases.items():
            c0 = time.process_time()
            t0 = time.perf_counter()
            out[name] = fn()
            wall[name].append((time.perf_counter() - t0) / n_steps)
            cpu[name].append((time.process_time() - c0) / n_steps)
    return {k: (float(np.median(wall[k])), float(np.min(wall[k])), float(np.median(cpu[k])),
                out[k]) for k in cases}


def bench_single(n, steps, repeats, numpy_steps):
    s = make_system(n)
    q0, v0 = initial_state(n)
    a0 = s.consistent_acceleration(q0, v0, T_RUN, 0.0, 0.0)
    default = NewmarkStepper(s, DT, n_slots=1)  # the defaults
    ref = NumpyNewmark(s, DT, T_RUN, 0.0, 0.0, full=default.jacobian == "full")
    dense = DenseNumba(s, DT, T_RUN, 0.0, 0.0)
    cases = {"numpy": (lambda: ref.run(q0, v0, a0, numpy_steps), numpy_steps),
             "dense": (lambda: dense.run(q0, v0, a0, steps), steps)}
    steppers = {name: NewmarkStepper(s, DT, n_slots=1, **opts) for name, opts in VARIANTS.items()}
    steppers[f"default (auto: {default.jacobian})"] = default
    for name, st in steppers.items():
        cases[name] = (lambda st=st: st.integrate(q0, v0, T_RUN, 0.0, 0.0, steps, a0=a0), steps)
    for fn, _ in cases.values():  # warm-up (compilation, caches)
        fn()
    timed = _interleaved(cases, repeats)
    rows = {}
    for name, (med, mn, cpu, out) in timed.items():
        row = dict(us_per_step=med * 1e6, min_us=mn * 1e6, cpu_us=cpu * 1e6)
        if name in ("numpy", "dense"):
            row["iterations"] = out[3]
        else:
            if not out.converged:
                raise RuntimeError(f"{name}: {out.status}")
            row["iterations"] = out.newton_iterations_mean
            row["refreshes_per_step"] = out.jacobian_refreshes / steps
        rows[name] = row
    # same algorithm check: numpy vs default kernel over numpy_steps
    q_np = timed["numpy"][3][0]
    r = default.integrate(q0, v0, T_RUN, 0.0, 0.0, numpy_steps, a0=a0)
    agree = float(np.max(np.abs(r.q - q_np)))
    return rows, agree


def bench_batch(n, B, steps, repeats, threads, engines=("serial", "lanes")):
    """Batched throughput per engine (``NewmarkStepper(engine=...)``) and thread count,
    interleaved; the engines' results are checked to agree bit for bit."""
    s = make_system(n)
    q0, v0 = initial_state(n)
    rng = np.random.default_rng(5)
    Q0 = np.tile(q0, (B, 1)) * (1.0 + 0.1 * rng.standard_normal((B, 1)))
    V0 = np.zeros((B, n))
    T = T_RUN + rng.uniform(-5.0, 5.0, B)
    A0 = s.consistent_acceleration(Q0, V0, T, 0.0, 0.0)
    steppers = {e: NewmarkStepper(s, DT, engine=e) for e in engines}
    info = steppers[engines[0]].make_info(B)
    out = {}
    saved = numba.get_num_threads()
    try:
        cases = {}
        finals = {}
        for e, nt in itertools.product(engines, threads):
            Q, V, A = Q0.copy(), V0.copy(), A0.copy()

            def call(Q=Q, V=V, A=A, nt=nt, st=steppers[e]):
                numba.set_num_threads(min(nt, numba.config.NUMBA_NUM_THREADS))
                return st.advance(Q, V, A, T, 0.0, 0.0, steps, info=info)

            call()  # warm-up
            finals[e] = Q.copy()
            cases[(e, nt)] = (call, B * steps)
        same = all(np.array_equal(finals[e], finals[engines[0]]) for e in engines)
        for (e, nt), (med, mn, cpu, res) in _interleaved(cases, repeats).items():
            if not res.all_ok:
                raise RuntimeError("batch: a panel failed")
            out[f"{e}, {nt}"] = dict(engine=e, threads=nt, panel_steps_per_s=1.0 / med,
                                     best=1.0 / mn, cpu_us_per_panel_step=cpu * 1e6,
                                     iterations=float(np.mean(res.newton_iterations_mean)),
                                     same_as_serial=same)
        numba.set_num_threads(min(max(threads), numba.config.NUMBA_NUM_THREADS))
        st = steppers[engines[-1]]
        Q, V, A = Q0[:1].copy(), V0[:1].copy(), A0[:1].copy()
        med1, _, _ = _median_time(lambda: st.advance(Q, V, A, T[:1], 0.0, 0.0, 0), 200)
        QB, VB, AB = Q0.copy(), V0.copy(), A0.copy()
        medB, _, _ = _median_time(lambda: st.advance(QB, VB, AB, T, 0.0, 0.0, 0, info=info),
                                  50)
    finally:
        numba.set_num_threads(saved)
    return out, dict(call_us_B1=med1 * 1e6, call_us_B=medB * 1e6)


def bench_panel(steps, repeats, numpy_steps):
    """The environment's own ROM (``smahc/PanelFlutter-v0`` defaults: paper-smahc-plate,
    8 modes + 2 flutter shapes, N = 12, dt = 0.2 ms) at dT = 20 C in its two regimes:
    a decaying perturbation at 0.8 lambda_cr and the limit cycle at 1.15 lambda_cr (after
    20,000 untimed steps). Default kernel, "predictor" and the numpy baseline, interleaved."""
    from smahc_env.params import make_params
    from smahc_env.physics import load_physics

    prm = make_params()
    ph = load_physics(prm)
    sysm, h = ph.system, ph.rom.omega0 * prm.dt
    dT = 20.0
    cases, start = {}, {}
    for regime, factor, pert in (("stable", 0.8, 1e-3), ("limit cycle", 1.15, 1e-2)):
        lam = factor * float(ph.table.at_dT(dT))
        qs, _ = ph.static_state(dT, lam)
        q0 = qs + pert * np.random.default_rng(0).standard_normal(sysm.N)
        r = NewmarkStepper(sysm, h, n_slots=1).integrate(q0, np.zeros(sysm.N), dT, lam,
                                                         None, 20000)
        c = float(sysm.damping(lam, None))
        start[regime] = (r.q, r.v, r.a, lam, c)
        for name, opts in (("default", {}), ("predictor", dict(jacobian="predictor"))):
            st = NewmarkStepper(sysm, h, n_slots=1, **opts)
            cases[(regime, name)] = (lambda st=st, r=r, lam=lam, c=c: st.integrate(
                r.q, r.v, dT, lam, c, steps, a0=r.a), steps)
        ref = NumpyNewmark(sysm, h, dT, lam, c, full=False)
        cases[(regime, "numpy")] = (lambda ref=ref, r=r: ref.run(r.q, r.v, r.a, numpy_steps),
                                    numpy_steps)
    for fn, _ in cases.values():
        fn()
    out = {}
    for (regime, name), (med, mn, cpu, res) in _interleaved(cases, repeats).items():
        it = res[3] if name == "numpy" else res.newton_iterations_mean
        lu = None if name == "numpy" else res.jacobian_refreshes / steps
        out.setdefault(regime, {})[name] = dict(us_per_step=med * 1e6, min_us=mn * 1e6,
                                                cpu_us=cpu * 1e6, iterations=it,
                                                refreshes_per_step=lu)
    # batched: B panels about each regime's state (perturbed), dT spread over 15-25 C,
    # 50 steps a call (one control interval), all threads
    batch = {}
    B, n_call = 1024, 50
    rng = np.random.default_rng(1)
    st = NewmarkStepper(sysm, h)
    bcases = {}
    for regime, (q, v, _a, lam, c) in start.items():
        Q = np.ascontiguousarray(q + 1e-4 * rng.standard_normal((B, sysm.N)))
        V = np.tile(v, (B, 1))
        T = dT + rng.uniform(-5.0, 5.0, B)
        A = sysm.consistent_acceleration(Q, V, T, lam, c)
        info = st.make_info(B)

        def call(Q=Q, V=V, A=A, T=T, lam=lam, c=c, info=info):
            return st.advance(Q, V, A, T, lam, c, n_call, info=info)

        call()
        bcases[regime] = (call, B * n_call)
    for regime, (med, mn, _cpu, res) in _interleaved(bcases, repeats).items():
        if not res.all_ok:
            raise RuntimeError(f"panel batch ({regime}): a panel failed")
        batch[regime] = dict(panel_steps_per_s=1.0 / med, best=1.0 / mn,
                             iterations=float(np.mean(res.newton_iterations_mean)),
                             threads=numba.get_num_threads(), B=B)
    return dict(N=sysm.N, h=h, dT=dT, regimes=out, batch=batch)


_COMPILE_SNIPPET = textwrap.dedent("""
    import json, sys, time
    t0, c0 = time.perf_counter(), time.process_time()
    import numpy as np
    import numba  # noqa: F401
    sys.path.insert(0, {repo!r})
    t1, c1 = time.perf_counter(), time.process_time()
    from solver.rom.integrator import NewmarkStepper
    from solver.rom.system import CubicSystem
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
    Q = np.ones((64, n)); V = np.zeros((64, n)); A = s.consistent_acceleration(Q, V, 0.5)
    st.advance(Q, V, A, 0.5, 0.0, 0.0, 3)  # 64 panels: the lane kernel
    t3, c3 = time.perf_counter(), time.process_time()
    print(json.dumps(dict(imports=t1 - t0, serial=t2 - t1, lanes=t3 - t2, kernels=t3 - t1,
                          total=t3 - t0, kernels_cpu=c3 - c1, total_cpu=c3 - c0)))
""")


_PRECOMPILE_SNIPPET = textwrap.dedent("""
    import json, sys, time
    t0 = time.perf_counter()
    sys.path.insert(0, {repo!r})
    from solver.rom.precompile import precompile
    r = precompile(jobs={jobs})
    t1 = time.perf_counter()
    print(json.dumps(dict(total=t1 - t0, wall=r.wall_seconds, jobs=r.jobs,
                          parts={{p.part: dict(process=p.process, seconds=p.seconds,
                                                 load=p.load_seconds,
                                                 compiled=len(p.compiled))
                                 for p in r.parts}})))
""")


def bench_compile():
    """Cold compile (empty cache) and cached load, each in a fresh subprocess: the kernels
    compiled one after the other in one process (``cold``, as on first use), then loaded
    (``cached``); and the parallel warm-up ``precompile(jobs=2)`` from another empty cache
    (``precompile``), then the same load from its cache (``cached_after_precompile``)."""
    code = _COMPILE_SNIPPET.format(repo=str(REPO))
    res = {}
    with tempfile.TemporaryDirectory(prefix="nb_cache_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold", "cached"):
            p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
            res[label] = json.loads(p.stdout.strip().splitlines()[-1])
    with tempfile.TemporaryDirectory(prefix="nb_cache_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        p = subprocess.run([sys.executable, "-c",
                            _PRECOMPILE_SNIPPET.format(repo=str(REPO), jobs=2)],
                           env=env, capture_output=True, text=True, check=True)
        res["precompile"] = json.loads(p.stdout.strip().splitlines()[-1])
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True)
        res["cached_after_precompile"] = json.loads(p.stdout.strip().splitlines()[-1])
    return res


# --------------------------------------------------------------------------- targets
#: issue #5's speed targets: (label, where in the results, "<=" or ">=", threshold)
TARGETS = (
    ("one step, N = 6 (us)", ("single", 6, "default"), "<=", 1.5),
    ("one step, N = 12 (us)", ("single", 12, "default"), "<=", 6.0),
    ("against the numpy step, N = 6 (x)", ("single", 6, "vs numpy"), ">=", 20.0),
    ("batched N = 6, B = 1024, 2 threads (M panel-steps/s)", ("batch", "N=6,B=1024"), ">=",
     2.0),
    ("batched N = 12, B = 1024, 2 threads (M panel-steps/s)", ("batch", "N=12,B=1024"), ">=",
     0.5),
    ("cold compile, smahc compile / precompile(jobs=2) (s)", ("compile", "precompile"), "<=",
     30.0),
    ("cold compile, one process (s)", ("compile", "cold"), "<=", 30.0),
    ("cached load, imports included (s)", ("compile", "cached"), "<=", 1.0),
)
#: the issue's figure for a straightforward numba kernel (dense tensors) at N = 6 on these
#: machines, "about 3 us" a step: the dense row of a run against it says how fast the host is
REFERENCE_DENSE_N6_US = 3.0


def _measured(results, where):
    """The value a :data:`TARGETS` entry refers to, or None when the run did not measure it."""
    kind = where[0]
    if kind == "single":
        single = results["single"].get(where[1])
        if single is None:
            return None
        rows = single["rows"]
        default = next(r for name, r in rows.items() if name.startswith("default"))
        if where[2] == "vs numpy":
            return rows["numpy"]["us_per_step"] / default["us_per_step"]
        return default["us_per_step"]
    if kind == "batch":  # the engine advance() picks for the batch: lanes from B = 64
        row = results["batch"].get(where[1], {}).get("lanes, 2")
        return None if row is None else row["panel_steps_per_s"] / 1e6
    comp = results.get("compile")
    return None if comp is None else comp[where[1]]["total"]


def target_rows(results):
    """Issue #5's speed targets against a run's ``results``: a list of dicts (``target``,
    ``threshold``, ``op``, ``measured``, ``met``), only for what the run measured."""
    out = []
    for label, where, op, threshold in TARGETS:
        value = _measured(results, where)
        if value is None:
            continue
        met = value <= threshold if op == "<=" else value >= threshold
        out.append(dict(target=label, op=op, threshold=threshold, measured=value, met=met))
    return out


# --------------------------------------------------------------------------- main
def _cpu_times():
    """The machine's CPU time counters (``/proc/stat``'s ``cpu`` line), or None."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def _steal_fraction(before, after):
    """Share of the CPU time between two :func:`_cpu_times` that the hypervisor stole."""
    if before is None or after is None or len(before) < 8 or len(after) < 8:
        return None
    d = [b - a for a, b in zip(before, after, strict=False)]
    return d[7] / sum(d) if sum(d) > 0 else None


def _fmt_table(rows, header):
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    out = [line, "-" * len(line)]
    for r in rows:
        out.append("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="6,12,24", help="comma-separated N (default 6,12,24)")
    ap.add_argument("--batch", default="64,1024", help="panels in the batch (default 64,1024)")
    ap.add_argument("--batch-sizes", default="6,12", help="N of the batch cases (6,12)")
    ap.add_argument("--steps", type=int, default=20000,
                    help="steps per single timing at N = 6 (scaled by (6/N)^3 above)")
    ap.add_argument("--batch-steps", type=int, default=50, help="steps per batched call")
    ap.add_argument("--numpy-steps", type=int, default=400, help="steps per numpy timing")
    ap.add_argument("--repeats", type=int, default=7, help="repeats (median)")
    ap.add_argument("--threads", default="1,2", help="thread counts for the batch")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile timing")
    ap.add_argument("--panel", action="store_true",
                    help="also time the environment's own N = 12 ROM (builds or loads it)")
    ap.add_argument("--json", nargs="?", const="-", metavar="PATH",
                    help="also write the results as JSON to PATH (stdout without PATH)")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",")]
    batch_sizes = [int(x) for x in args.batch_sizes.split(",")]
    batches = [int(x) for x in args.batch.split(",")]
    threads = [int(x) for x in args.threads.split(",")]

    results = dict(machine=dict(cpus=os.cpu_count(), load_before=os.getloadavg(),
                                numba=numba.__version__, numpy=np.__version__,
                                threading_layer=None),
                   settings=vars(args), single={}, batch={}, overhead={}, compile=None)
    print(f"# bench_newmark: dt = {DT}, tol = 1e-10, load average {os.getloadavg()}")
    cpu0 = _cpu_times()

    for n in sizes:
        n_steps = max(200, int(args.steps * min(1.0, (6.0 / n) ** 3)))
        rows, agree = bench_single(n, n_steps, args.repeats, args.numpy_steps)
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

    for n, B in itertools.product(batch_sizes, batches):
        b, ov = bench_batch(n, B, args.batch_steps, args.repeats, threads)
        results["batch"][f"N={n},B={B}"] = b
        results["overhead"][f"N={n},B={B}"] = ov
        print(f"\n## batch, N = {n}, B = {B}, {args.batch_steps} steps per call")
        print(_fmt_table([[r["engine"], r["threads"], f"{r['panel_steps_per_s'] / 1e6:.3f}",
                           f"{r['best'] / 1e6:.3f}", f"{r['cpu_us_per_panel_step']:.3f}",
                           f"{r['iterations']:.2f}"] for r in b.values()],
                         ["engine", "threads", "M panel-steps/s (median)", "best",
                          "cpu us/panel-step (all threads)", "Newton it/step"]))
        r0 = next(iter(b.values()))
        print(f"engines agree bit for bit: {r0['same_as_serial']}")
        print(f"advance() per-call overhead (n_steps = 0): B = 1: {ov['call_us_B1']:.1f} us, "
              f"B = {B}: {ov['call_us_B']:.1f} us")
    if args.panel:
        pan = bench_panel(args.steps // 4, args.repeats, args.numpy_steps)
        results["panel"] = pan
        print(f"\n## the environment's ROM (N = {pan['N']}, h = {pan['h']:.2e}, "
              f"dT = {pan['dT']:g} C)")
        rows = []
        for regime, d in pan["regimes"].items():
            for name, r in d.items():
                lu = "" if r["refreshes_per_step"] is None else f"{r['refreshes_per_step']:.2f}"
                rows.append([regime, name, f"{r['us_per_step']:.3f}", f"{r['min_us']:.3f}",
                             f"{r['iterations']:.2f}", lu,
                             f"{d['numpy']['us_per_step'] / r['us_per_step']:.1f}x"])
        print(_fmt_table(rows, ["regime", "kernel", "us/step (median)", "min",
                                "Newton it/step", "LU/step", "vs numpy"]))
        print(_fmt_table([[regime, f"{b['B']}", f"{b['threads']}",
                           f"{b['panel_steps_per_s'] / 1e6:.3f}", f"{b['best'] / 1e6:.3f}",
                           f"{b['iterations']:.2f}"] for regime, b in pan["batch"].items()],
                         ["regime", "B", "threads", "M panel-steps/s (median)", "best",
                          "Newton it/step"]))
    try:
        results["machine"]["threading_layer"] = numba.threading_layer()
    except ValueError:
        pass

    if not args.no_compile:
        comp = bench_compile()
        results["compile"] = comp
        print("\n## numba compile (fresh subprocesses, NUMBA_CACHE_DIR = new temp dir)")
        pre = comp["precompile"]
        print(f"precompile (jobs={pre['jobs']}): {pre['total']:.2f} s wall in all "
              f"(imports included); parts: " + ", ".join(
                  f"{k} {v['seconds']:.2f} s ({v['process']})" for k, v in pre["parts"].items()))
        for label, r in comp.items():
            if label == "precompile":
                continue
            print(f"{label:7s}: kernels {r['kernels']:.2f} s wall (serial engine and the rest "
                  f"{r['serial']:.2f} s, lane kernel {r['lanes']:.2f} s), "
                  f"{r['kernels_cpu']:.2f} s cpu "
                  f"(after importing numpy + numba: {r['imports']:.2f} s; total "
                  f"{r['total']:.2f} s wall, {r['total_cpu']:.2f} s cpu)")
    results["machine"]["load_after"] = os.getloadavg()
    steal = _steal_fraction(cpu0, _cpu_times())
    results["machine"]["steal_fraction"] = steal
    print(f"\n# load average after: {os.getloadavg()}; CPU time stolen by the hypervisor "
          f"during the run: {'n/a' if steal is None else f'{100 * steal:.1f} %'}")
    results["targets"] = target_rows(results)
    if results["targets"]:
        print("\n## issue #5's speed targets")
        print(_fmt_table([[t["target"], f"{t['op']} {t['threshold']:g}", f"{t['measured']:.3f}",
                           "met" if t["met"] else "NOT MET"] for t in results["targets"]],
                         ["target", "threshold", "measured", ""]))
    if 6 in results["single"]:
        dense = results["single"][6]["rows"]["dense"]["us_per_step"]
        print(f"host speed: the dense N = 6 step took {dense:.2f} us, the issue's reference "
              f"about {REFERENCE_DENSE_N6_US:g} us ({dense / REFERENCE_DENSE_N6_US:.2f}x)")
    if args.json == "-":
        print(json.dumps(results, indent=2, default=str))
    elif args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str))
    return results


if __name__ == "__main__":
    main()
