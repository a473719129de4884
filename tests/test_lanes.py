"""The lock-step lane kernel (:mod:`solver.rom.lanes`) against the serial kernel.

The lane kernel carries out, per lane, the serial kernel's floating-point operations in the
same order, with per-lane masks for every decision. So the reference here is the serial
kernel itself (:func:`solver.rom.newmark.panels_run`, tested against analytic solutions in
``test_newmark.py``), and the comparison is exact: ``np.array_equal``, no tolerance, on the
states and on every diagnostic.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from test_newmark import _random_system, _sdof

from solver.errors import SmahcInputError
from solver.rom import lanes
from solver.rom import lanevec as lv
from solver.rom.integrator import AUTO_LANES_MIN_BATCH, NewmarkStepper
from solver.rom.system import CubicSystem


@pytest.fixture
def restore_threads():
    n = numba.get_num_threads()
    yield
    numba.set_num_threads(n)


def _advance(st, Q0, V0, A0, T, lam, c, n_steps, calls=1):
    Q, V, A = Q0.copy(), V0.copy(), A0.copy()
    infos = []
    for _ in range(calls):
        info = st.make_info(Q.shape[0])
        st.advance(Q, V, A, T, lam, c, n_steps, info=info)
        infos.append(info)
    return Q, V, A, np.concatenate(infos)


def _assert_same(ref, got):
    for name, x, y in zip(("q", "v", "a", "info"), ref, got, strict=True):
        assert np.array_equal(x, y), name


def _mixed_batch(n, B, seed):
    """No static load (q = 0 is an equilibrium); amplitudes log-uniform over 1e-9 .. 1
    (linear steps, near-linear steps on a kept matrix, nonlinear Newton steps),
    temperatures on, between and outside the grid nodes, assorted lambda and damping:
    panels of one lane group take different paths."""
    s = _random_system(n, seed=seed, nT=3, aero=0.5, k3=1.0, mu_over_M=0.02, loads=False)
    rng = np.random.default_rng(seed + 1)
    amp = np.exp(rng.uniform(np.log(1e-9), 0.0, (B, 1)))
    Q0 = rng.standard_normal((B, n)) * amp
    V0 = rng.standard_normal((B, n)) * amp * 0.3
    T = rng.choice([20.0, 40.0, 60.0, 10.0, 75.0], B) + rng.choice([0.0, 7.3], B)
    lam = rng.uniform(0.0, 2.0, B)
    c = rng.uniform(0.0, 0.3, B)
    A0 = s.consistent_acceleration(Q0, V0, T, lam, c)
    return s, Q0, V0, A0, T, lam, c


@pytest.mark.parametrize("n, B", [(5, 37), (6, 8), (12, 19)])
def test_lanes_equal_serial_bit_for_bit(n, B, restore_threads):
    """Mixed batches (B not a multiple of LANES: the last group has idle lanes), two calls
    of 60 steps, 1 and 2 threads: states and diagnostics identical to the serial kernel's.
    The batch is checked to mix the paths (all-linear panels with no Newton iteration, and
    panels averaging more than one iteration a step)."""
    s, Q0, V0, A0, T, lam, c = _mixed_batch(n, B, seed=40 + n)
    serial = NewmarkStepper(s, 0.02, tol=1e-9, engine="serial")
    ref = _advance(serial, Q0, V0, A0, T, lam, c, 60, calls=2)
    iters = ref[3][:, 3].reshape(2, B).sum(axis=0) / 120.0
    assert np.any(iters == 0.0) and np.any(iters > 1.0), iters
    assert np.all(ref[3][:, 0] == 0)
    st = NewmarkStepper(s, 0.02, tol=1e-9, engine="lanes")
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        _assert_same(ref, _advance(st, Q0, V0, A0, T, lam, c, 60, calls=2))


def test_lanes_failures_match_serial():
    """q'' + q - q^3 = 0 started beyond the barrier (q0 = 2) escapes to infinity: each such
    panel fails (nonfinite or no Newton convergence) at the step the serial kernel fails,
    keeping its last accepted state, while the panels inside the well (q0 = 0.5) of the
    same lane group go on; with max_iter = 1 nonlinear steps fail for lack of iterations
    (STATUS_NEWTON). Same states, statuses and step counts as the serial kernel."""
    s = _sdof(1.0, k3=-1.0)
    Q0 = np.array([[0.5], [2.0], [0.3], [2.5], [1e-6], [0.5], [2.0], [0.9], [3.0], [0.1],
                   [2.2]])
    V0 = np.zeros_like(Q0)
    A0 = s.consistent_acceleration(Q0, V0, 0.0, 0.0, 0.0)
    for max_iter in (20, 1):
        ref = _advance(NewmarkStepper(s, 0.01, max_iter=max_iter, engine="serial"),
                       Q0, V0, A0, 0.0, 0.0, 0.0, 3000)
        got = _advance(NewmarkStepper(s, 0.01, max_iter=max_iter, engine="lanes"),
                       Q0, V0, A0, 0.0, 0.0, 0.0, 3000)
        _assert_same(ref, got)
        status = ref[3][:, 0]
        assert np.any(status == 0) and np.any(status != 0), status
        assert np.all(np.isfinite(got[0]))


def test_singular_linear_matrix_falls_back_to_serial():
    """Where A0 = a0 M + K_l is exactly singular (K_1 = -a0 M at the T_grid node 0, c = 0,
    lambda = 0) the serial kernel drops the linearised predictor; the lane kernel leaves
    that panel (STATUS_FALLBACK) and advance() runs it serially. The result equals the
    serial engine's for every panel and no STATUS_FALLBACK is left in the diagnostics."""
    h = 0.05
    a0 = 4.0 / h**2
    n = 2
    K1 = np.stack([-a0 * np.eye(n), np.diag([1.0, 2.0])])
    K3 = np.zeros((2, n, n, n, n))
    K3[:, 0, 0, 0, 0] = 0.5
    K3[:, 1, 1, 1, 1] = 0.5
    s = CubicSystem(np.eye(n), None, None, [0.0, 1.0], K1, None, K3, None)
    B = 10
    rng = np.random.default_rng(3)
    Q0 = rng.standard_normal((B, n)) * 0.1
    V0 = np.zeros((B, n))
    T = np.where(np.arange(B) % 3 == 0, 0.0, 1.0)
    A0 = s.consistent_acceleration(Q0, V0, T, 0.0, 0.0)
    ref = _advance(NewmarkStepper(s, h, engine="serial"), Q0, V0, A0, T, 0.0, 0.0, 40)
    got = _advance(NewmarkStepper(s, h, engine="lanes"), Q0, V0, A0, T, 0.0, 0.0, 40)
    _assert_same(ref, got)
    assert not np.any(got[3][:, 0] == lanes.STATUS_FALLBACK)


def test_engine_choice_and_validation():
    """engine="auto" takes the lane kernel for batches of at least AUTO_LANES_MIN_BATCH
    panels with the default policy only; "lanes" with another policy stays serial;
    n_steps = 0 leaves the state as it is (no step, zero counts); a wrong engine name is a
    SmahcInputError naming the field."""
    s = _random_system(3, seed=5)
    auto = NewmarkStepper(s, 0.02)
    assert auto._use_lanes(AUTO_LANES_MIN_BATCH)
    assert not auto._use_lanes(AUTO_LANES_MIN_BATCH - 1)
    assert NewmarkStepper(s, 0.02, engine="lanes")._use_lanes(1)
    assert not NewmarkStepper(s, 0.02, engine="serial")._use_lanes(4096)
    for kw in (dict(jacobian="full"), dict(predictor="extrapolated"), dict(stop="plain")):
        assert not NewmarkStepper(s, 0.02, engine="lanes", **kw)._use_lanes(4096)
    st = NewmarkStepper(s, 0.02, engine="lanes")
    Q = np.full((9, 3), 0.1)
    V = np.zeros((9, 3))
    A = s.consistent_acceleration(Q, V, 20.0)
    Q0 = Q.copy()
    res = st.advance(Q, V, A, 20.0, 0.0, 0.0, 0)
    assert np.array_equal(Q, Q0) and res.all_ok and np.all(res.steps_done == 0)
    with pytest.raises(SmahcInputError, match="engine"):
        NewmarkStepper(s, 0.02, engine="simd")


# ------------------------------------------------------------------------- lane vectors
@numba.njit
def _lanevec_ops(X, Y, Z, m, out_f, out_b, A3, I2, C):
    x = lv.vld(X, 0)
    y = lv.vld(Y, 0)
    z = lv.vld(Z, 0)
    mb = lv.vldm(m)
    lv.vst(out_f, 0, lv.vadd(x, y))
    lv.vst(out_f, 1, lv.vsub(x, y))
    lv.vst(out_f, 2, lv.vmul(x, y))
    lv.vst(out_f, 3, lv.vmad(z, x, y))
    lv.vst(out_f, 4, lv.vmsub(z, x, y))
    lv.vst(out_f, 5, lv.vneg(x))
    lv.vst(out_f, 6, lv.vabs(x))
    lv.vst(out_f, 7, lv.vrecip(x))
    lv.vst(out_f, 8, lv.vmaxgt(x, y))
    lv.vst(out_f, 9, lv.vsel(mb, x, y))
    lv.vst(out_f, 10, lv.vsplat(2.5))
    lv.vst1(out_f[11], lv.vld1(X[0]))
    lv.vst3(A3, 1, 2, lv.vld3(A3, 0, 1))
    lv.vst3(A3, 2, 0, lv.vcol(C, 3))
    f = lv.vfinite2(mb, x, y)
    g = lv.vgt(x, y)
    for ln in range(lv.LANES):
        out_b[0, ln] = f[ln]
        out_b[1, ln] = g[ln]
    lv.vsti(I2, 0, lv.vsplat(3.0))
    return lv.vany_ne(I2, 1, 7), lv.vall_positive_finite(lv.vabs(x))


def test_lane_vector_intrinsics_are_the_scalar_operations():
    """Each lane of each solver.rom.lanevec intrinsic is the scalar IEEE operation the
    serial kernel performs (exact comparison of the bits, NaN, infinities and signed zeros
    included); loads and stores address a[i, :] and a[i, j, :] of C-contiguous arrays, and
    vcol gathers a[:, j] of an (LANES, .) array."""
    L = lanes.LANES
    assert L == 8
    X = np.array([[1.5, -0.0, np.inf, np.nan, -3.25, 1e-300, 0.0, -np.inf]])
    Y = np.array([[2.0, 0.0, 1.0, 1.0, np.nan, -1e-300, -0.0, -np.inf]])
    Z = np.array([[0.1, -0.0, -np.inf, 2.0, 1.0, 5.0, 0.0, 3.0]])
    m = np.array([1, 0, 1, 0, 1, 1, 0, 0], dtype=np.int64)
    out_f = np.zeros((12, L))
    out_b = np.zeros((2, L), dtype=np.bool_)
    A3 = np.arange(3 * 3 * L, dtype=np.float64).reshape(3, 3, L)
    C = np.arange(L * 5, dtype=np.float64).reshape(L, 5) * 1.5  # (LANES, .): a column gather
    A3_ref = A3.copy()
    A3_ref[1, 2] = A3_ref[0, 1]
    A3_ref[2, 0] = C[:, 3]
    I2 = np.full((2, L), 7, dtype=np.int64)
    I2[1, 5] = 6
    with np.errstate(all="ignore"):
        x, y, z = X[0], Y[0], Z[0]
        ref = [x + y, x - y, x * y, z + x * y, z - x * y, -x, np.abs(x), 1.0 / x,
               np.array([a if a > b else b for a, b in zip(x, y, strict=True)]),
               np.where(m != 0, x, y), np.full(L, 2.5), x]
        any_ne, all_pos = _lanevec_ops(X, Y, Z, m, out_f, out_b, A3, I2, C)
    for k, r in enumerate(ref):
        assert np.array_equal(out_f[k].view(np.int64), np.asarray(r).view(np.int64)), k
    finite = (m != 0) & np.isfinite(x) & np.isfinite(y)
    assert np.array_equal(out_b[0], finite)
    with np.errstate(invalid="ignore"):
        assert np.array_equal(out_b[1], x > y)
    assert np.array_equal(A3, A3_ref)
    assert np.all(I2[0] == 3) and any_ne and not all_pos
