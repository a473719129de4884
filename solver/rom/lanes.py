r"""Lock-step Newmark kernel: ``LANES`` panels of a batch advanced together, one per SIMD lane.

:func:`solver.rom.newmark.panels_run` advances one panel at a time. At N = 6 its loops run
over 6 modes or 24 packed pairs, so most of a step goes into loop control, remainders and
reloads rather than arithmetic. Here every per-panel array gets a last axis of ``LANES`` = 8
panels (``q[i, l]``, ``Kst[r, p, l]``, ``LU[i, j, l]``), and each scalar operation of the
serial kernel becomes one operation on a vector of 8 doubles, one per panel: an LLVM vector
instruction (:mod:`solver.rom.lanevec`; one 512-bit register on these machines). The
per-panel decisions stay scalar loops over the lanes.

It is worth its extra compilation on large batches only (about 2x at N = 6); the measured
gains, and what was tried and left out, are in ``docs/performance.md``
(``scripts/bench_newmark.py`` re-measures them).

Same results, bit for bit
-------------------------
Each lane performs exactly the serial kernel's floating-point operations on its own panel,
in the same order (the same row grouping of the packed product, the same pivoting and
substitution order, the same tests). Decisions that differ between panels (linear step or
Newton step, a new matrix or the kept one, convergence after one iteration or two, a
failure) are per-lane masks: a lane's state is written only where the serial kernel would
write it, and the group iterates until its last lane has converged. So every panel's
result equals :func:`~solver.rom.newmark.panels_run`'s bit for bit, whatever the other
panels of its group, and batched == single still holds (tested).

The per-lane loops run to a count read at run time, not to the constant ``LANES``, so
that LLVM does not unroll them.

Scope
-----
Only the default policy: ``MODE_ADAPTIVE``, ``PREDICTOR_LINEARISED``, ``STOP_PREDICTED``,
``n_steps > 0``, no recording. A panel whose linear iteration matrix ``A_0`` is exactly
singular (the serial kernel then falls back to another predictor) is left untouched and
reported with ``info[b, INFO_STATUS] = STATUS_FALLBACK``; the caller runs it with the
serial kernel (:meth:`solver.rom.integrator.NewmarkStepper.advance`).

Work arrays (per thread; :func:`lane_work_shapes`)
--------------------------------------------------
``LV`` (N_LV, N, LANES), ``LM`` (N_LM, N, N, LANES), ``LP`` (N_LP, N, LANES) int64,
``LX`` (N_LX, max(N + P, Pp), LANES), ``LK`` (N + P, Pp, LANES), ``LS`` (N_LS, LANES),
``LI`` (N_LI, LANES) int64, ``LR`` (LANES, Pp).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from solver.rom import lanevec as _lanevec
from solver.rom import newmark as _nm
from solver.rom import unmanaged as _unmanaged
from solver.rom.codes import (
    INFO_CLAMPED,
    INFO_ITER_MAX,
    INFO_ITER_TOTAL,
    INFO_REFRESHES,
    INFO_STATUS,
    INFO_STEPS,
    NOISE_FLOOR,
    REMEASURE_EVERY,
    STATUS_NEWTON,
    STATUS_NONFINITE,
    STATUS_OK,
)
from solver.rom.interp import linear_coefficients
from solver.rom.kernel_cache import flush_if_stale
from solver.rom.lanevec import (
    vabs,
    vadd,
    vall_positive_finite,
    vany_ne,
    vcol,
    vfinite2,
    vgt,
    vld,
    vld1,
    vld3,
    vldm,
    vmad,
    vmaxgt,
    vmsub,
    vmul,
    vneg,
    vrecip,
    vsel,
    vsplat,
    vst,
    vst1,
    vst3,
    vsti,
    vsub,
)
from solver.rom.newmark import linearised_setup
from solver.rom.unmanaged import borrowed

__all__ = ["LANES", "LANE_WORK_DTYPES", "STATUS_FALLBACK", "lane_work_shapes", "lanes_run"]

#: panels per group (:data:`solver.rom.lanevec.LANES`: one 512-bit register of doubles
#: per lane vector; 8 ran 1.2-1.3x faster than 4 at N = 6, measured with the earlier
#: tuple form of the kernel)
LANES = _lanevec.LANES
#: ``info`` status of a panel this kernel did not advance (``A_0`` singular)
STATUS_FALLBACK = -1

# rows of the (N, LANES) vectors
_Q, _V, _A, _F0, _U, _QK, _R, _D, _DINV, _RNL, _RNLP, _QJ, _W, _GNEG, _ZERO, _DINVT = range(16)
N_LV = 16
# (N, N, LANES) matrices
_A0T, _QT, _A0IT, _LU, _JT = range(5)
N_LM = 5
# (N, LANES) int64
_PIV, _PIVT = range(2)
N_LP = 2
# (NX, LANES) vectors
_X, _E, _G2 = range(3)
N_LX = 3
# per-lane floats (LANES,)
(_S_A0, _S_C4, _S_AINV, _S_C2, _S_C3, _S_CN, _S_DQP, _S_DQ1, _S_TH, _S_AMAX, _S_DQN,
 _S_QN) = range(12)
N_LS = 12
# per-lane ints (LANES,)
(_I_LIVE, _I_ST, _I_STEPS, _I_ITMAX, _I_ITTOT, _I_REF, _I_HAVEJ, _I_KEEPJ, _I_SINCE,
 _I_RTZERO, _I_NRNL, _I_LINTEST, _I_CLAMP, _I_IDX, _I_GEN, _I_HAVEU, _I_CONV, _I_LINSTEP,
 _I_NEEDJ, _I_FRESH, _I_FRESH1, _I_FRESHP, _I_K, _I_NEWT, _I_MASK, _I_TRYLIN, _I_LUST,
 _I_DONE, _I_MR, _I_MZ) = range(30)
N_LI = 30


#: dtypes of the work arrays, in the order of :func:`lane_work_shapes`
LANE_WORK_DTYPES = (np.float64, np.float64, np.int64, np.float64, np.float64, np.float64,
                    np.int64, np.float64)


def lane_work_shapes(n, npair, npad):
    """Shapes of the work arrays ``(LV, LM, LP, LX, LK, LS, LI, LR)`` of one thread.

    Parameters
    ----------
    n, npair, npad : int
        Modes N, packed pairs P = N (N + 1) / 2 and padded pairs Pp >= P.
    """
    L = LANES
    return ((N_LV, n, L), (N_LM, n, n, L), (N_LP, n, L), (N_LX, max(n + npair, npad), L),
            (n + npair, npad, L), (N_LS, L), (N_LI, L), (L, npad))


@njit(cache=True)
def _accumulate_rows_lanes(K, x, r0, r1, y):
    """Per lane, ``y += K[r0:r1].T @ x[r0:r1]`` with the row grouping (8, then 4, then 1)
    and the summation order of :func:`solver.rom.newmark._accumulate_rows`."""
    npair = K.shape[1]
    r = r0
    while r + 8 <= r1:
        x0 = vld(x, r)
        x1 = vld(x, r + 1)
        x2 = vld(x, r + 2)
        x3 = vld(x, r + 3)
        x4 = vld(x, r + 4)
        x5 = vld(x, r + 5)
        x6 = vld(x, r + 6)
        x7 = vld(x, r + 7)
        for p in range(npair):
            blk = vadd(vadd(vadd(vmul(vld3(K, r, p), x0), vmul(vld3(K, r + 1, p), x1)),
                            vadd(vmul(vld3(K, r + 2, p), x2), vmul(vld3(K, r + 3, p), x3))),
                       vadd(vadd(vmul(vld3(K, r + 4, p), x4), vmul(vld3(K, r + 5, p), x5)),
                            vadd(vmul(vld3(K, r + 6, p), x6), vmul(vld3(K, r + 7, p), x7))))
            vst(y, p, vadd(vld(y, p), blk))
        r += 8
    while r + 4 <= r1:
        x0 = vld(x, r)
        x1 = vld(x, r + 1)
        x2 = vld(x, r + 2)
        x3 = vld(x, r + 3)
        for p in range(npair):
            blk = vadd(vadd(vmul(vld3(K, r, p), x0), vmul(vld3(K, r + 1, p), x1)),
                       vadd(vmul(vld3(K, r + 2, p), x2), vmul(vld3(K, r + 3, p), x3)))
            vst(y, p, vadd(vld(y, p), blk))
        r += 4
    while r < r1:
        xr = vld(x, r)
        for p in range(npair):
            vst(y, p, vmad(vld(y, p), vld3(K, r, p), xr))
        r += 1


@njit(cache=True)
def _packed_E_lanes(Kst, q, x, E, g2):
    """Per lane, :func:`solver.rom.newmark.packed_E` (``E``, ``G_2`` at ``q``)."""
    n = q.shape[0]
    nr = Kst.shape[0]
    npair = Kst.shape[1]
    for j in range(n):
        vst(x, j, vld(q, j))
    m = n
    for j in range(n):
        qj = vld(q, j)
        for k in range(j, n):
            vst(x, m, vmul(qj, vld(q, k)))
            m += 1
    z = vsplat(0.0)
    for p in range(npair):
        vst(E, p, z)
    _accumulate_rows_lanes(Kst, x, np.int64(0), n, E)  # a literal 0 would type a 2nd copy
    for p in range(npair):
        vst(g2, p, vld(E, p))
    _accumulate_rows_lanes(Kst, x, n, nr, E)


@njit(cache=True)
def _residual_lanes(A0T, d, E, u, q, R):
    """Per lane, :func:`solver.rom.newmark._residual`: ``R = d + A0T.T u + unpack(E) q``."""
    n = A0T.shape[0]
    for i in range(n):
        vst(R, i, vld(d, i))
    for col in range(n):
        uc = vld(u, col)
        for i in range(n):
            vst(R, i, vmad(vld(R, i), vld3(A0T, col, i), uc))
    p0 = 0
    for i in range(n):
        qi = vld(q, i)
        s = vmul(vld(E, p0), qi)
        for col in range(i + 1, n):
            e = vld(E, p0 + col - i)
            s = vmad(s, e, vld(q, col))
            vst(R, col, vmad(vld(R, col), e, qi))
        vst(R, i, vadd(vld(R, i), s))
        p0 += n - i


@njit(cache=True)
def _factor_lanes(A0T, E, g2, J, piv, dinv, st, amax):
    """Per lane, :func:`solver.rom.newmark._assemble_jacobian` then
    :func:`solver.rom.newmark.lu_factor` on ``J`` (all lanes; ``st`` gets each lane's
    status, the first failure kept). ``amax`` (LANES,) float work."""
    n = A0T.shape[0]
    nl = st.shape[0]  # LANES, as a runtime count: the per-lane loops are not unrolled
    for i in range(n):
        for j in range(n):
            vst3(J, i, j, vld3(A0T, j, i))
    three = vsplat(3.0)
    p = 0
    for i in range(n):
        for col in range(i, n):
            e = vsub(vmul(three, vld(E, p)), vld(g2, p))
            vst3(J, i, col, vadd(vld3(J, i, col), e))
            if col != i:
                vst3(J, col, i, vadd(vld3(J, col, i), e))
            p += 1
    for ln in range(nl):
        st[ln] = STATUS_OK
    for k in range(n):
        # pivot search, per lane: the first row of largest |J[i, k]| (strict >, as lu_factor)
        amax_t = vabs(vld3(J, k, k))
        pv_t = vsplat(float(k))
        for i in range(k + 1, n):
            t = vabs(vld3(J, i, k))
            gt = vgt(t, amax_t)
            amax_t = vsel(gt, t, amax_t)
            pv_t = vsel(gt, vsplat(float(i)), pv_t)
        vsti(piv, k, pv_t)
        # per lane only where a lane has no usable pivot or swaps rows (rare)
        if not vall_positive_finite(amax_t) or vany_ne(piv, k, k):
            vst1(amax, amax_t)
            for ln in range(nl):
                pk = piv[k, ln]
                if st[ln] == STATUS_OK:
                    if not math.isfinite(amax[ln]):
                        st[ln] = STATUS_NONFINITE
                    elif amax[ln] == 0.0:
                        st[ln] = STATUS_NEWTON
                if pk != k:
                    for j in range(n):
                        t = J[k, j, ln]
                        J[k, j, ln] = J[pk, j, ln]
                        J[pk, j, ln] = t
        jk = vld3(J, k, k)
        dk = vrecip(jk)
        vst(dinv, k, dk)
        for i in range(k + 1, n):
            lik = vmul(vld3(J, i, k), dk)
            vst3(J, i, k, lik)
            for j in range(k + 1, n):
                vst3(J, i, j, vmsub(vld3(J, i, j), lik, vld3(J, k, j)))


@njit(cache=True)
def _solve_lanes(LU, piv, dinv, b):
    """Per lane, :func:`solver.rom.newmark.lu_solve` (``b`` in place)."""
    n = LU.shape[0]
    nl = piv.shape[1]
    for k in range(n):
        if vany_ne(piv, k, k):  # a lane swaps rows at step k (rare: J is diagonal-heavy)
            for ln in range(nl):
                p = piv[k, ln]
                if p != k:
                    t = b[k, ln]
                    b[k, ln] = b[p, ln]
                    b[p, ln] = t
    for i in range(n):
        s = vld(b, i)
        for j in range(i):
            s = vmsub(s, vld3(LU, i, j), vld(b, j))
        vst(b, i, s)
    for i in range(n - 1, -1, -1):
        s = vld(b, i)
        for j in range(i + 1, n):
            s = vmsub(s, vld3(LU, i, j), vld(b, j))
        vst(b, i, vmul(s, vld(dinv, i)))


@njit(cache=True)
def _linear_step_lanes(QT, w, q, gneg, u):
    """Per lane, :func:`solver.rom.newmark._linear_step`: ``u = Q w - q - A0^-1 f0``."""
    n = u.shape[0]
    for i in range(n):
        vst(u, i, vsub(vld(gneg, i), vld(q, i)))
    _accumulate_rows_lanes(QT, w, np.int64(0), n, u)


@njit(cache=True, inline="always")
def _linear_ok_lane(q, u, ln, tol, share, ainv, c2, c3):
    """:func:`solver.rom.newmark._linear_step_ok` for lane ``ln``."""
    qh = 0.0
    for i in range(q.shape[0]):
        qh = max(qh, abs(q[i, ln] + u[i, ln]))
    allowed = share * tol * qh
    rho_b = qh + allowed
    kappa = ainv * (2.0 * c2 * rho_b + 3.0 * c3 * rho_b * rho_b)
    if not kappa < 0.5:
        return False
    e_b = ainv * (c2 + c3 * qh) * qh * qh / (1.0 - kappa)
    return e_b <= allowed


@njit(cache=True)
def _interpolate_lanes(idx, theta, Kstg, Kst, rows):
    """``Kst[:, :, l]`` = :func:`solver.rom.newmark.interpolate_packed` at lane ``l``'s
    temperature (the same expression per coefficient): row ``r`` of every lane into
    ``rows`` (LANES, Pp) (contiguous, vectorised), then transposed into ``Kst[r]``."""
    single = Kstg.shape[0] == 1
    npair = Kst.shape[1]
    for r in range(Kst.shape[0]):
        for ln in range(rows.shape[0]):
            row = rows[ln]
            i0 = idx[ln]
            th = theta[ln]
            k0 = Kstg[i0, r]
            if single or th == 0.0:
                for p in range(npair):
                    row[p] = k0[p]
            else:
                k1 = Kstg[i0 + 1, r]
                w0 = 1.0 - th
                for p in range(npair):
                    row[p] = w0 * k0[p] + th * k1[p]
        for p in range(npair):
            vst3(Kst, r, p, vcol(rows, p))


@njit(cache=True, nogil=True)
def lanes_run(Q, V, A, T, lam, c, h, n_steps,
              T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq,
              tol, q_scale, max_iter, rho, b0, b1,
              A0T1, QT1, LU1, piv1, A0iT1, vecN,
              LV, LM, LP, LX, LK, LS, LI, LR, info):
    """Advance panels ``b0 .. b1 - 1`` of a batch ``n_steps`` steps each, ``LANES`` at a
    time, with the default policy of :func:`solver.rom.newmark.panels_run` and its results
    bit for bit (see the module docstring).

    Parameters
    ----------
    Q, V, A, T, lam, c, h, n_steps, T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq, tol, q_scale,
    max_iter, rho, b0, b1, info :
        As :func:`solver.rom.newmark.panels_run` (``n_steps > 0``). A panel with a singular
        ``A_0`` is not advanced: ``info[b, INFO_STATUS] = STATUS_FALLBACK``.
    A0T1, QT1, LU1, piv1, A0iT1, vecN :
        One panel's work arrays, as ``panels_run``'s ``A0T, QT, LU, piv0, A0iT, vecN``
        (the per-panel setup).
    LV, LM, LP, LX, LK, LS, LI, LR :
        The group's work arrays (:func:`lane_work_shapes`).
    """
    Q = borrowed(Q)
    V = borrowed(V)
    A = borrowed(A)
    T = borrowed(T)
    lam = borrowed(lam)
    c = borrowed(c)
    T_grid = borrowed(T_grid)
    K1g = borrowed(K1g)
    r0g = borrowed(r0g)
    Kstg = borrowed(Kstg)
    Kbg = borrowed(Kbg)
    M = borrowed(M)
    Aq = borrowed(Aq)
    pq = borrowed(pq)
    A0T1 = borrowed(A0T1)
    QT1 = borrowed(QT1)
    LU1 = borrowed(LU1)
    piv1 = borrowed(piv1)
    A0iT1 = borrowed(A0iT1)
    vecN = borrowed(vecN)
    LV = borrowed(LV)
    LM = borrowed(LM)
    LP = borrowed(LP)
    LX = borrowed(LX)
    LK = borrowed(LK)
    LS = borrowed(LS)
    LI = borrowed(LI)
    LR = borrowed(LR)
    info = borrowed(info)
    n = Q.shape[1]
    # LANES as a runtime count: the per-lane (scalar) loops stay loops; unrolled 8 times
    # they made LLVM's optimisation of this kernel several times slower
    nl = LI.shape[1]
    four_h2 = 4.0 / (h * h)
    two_h = 2.0 / h
    q = LV[_Q]
    v = LV[_V]
    a = LV[_A]
    f0 = LV[_F0]
    u = LV[_U]
    qk = LV[_QK]
    R = LV[_R]
    d = LV[_D]
    dinv = LV[_DINV]
    rnl = LV[_RNL]
    rnl_prev = LV[_RNLP]
    qJ = LV[_QJ]
    w = LV[_W]
    gneg = LV[_GNEG]
    zero = LV[_ZERO]
    dinvt = LV[_DINVT]
    A0T = LM[_A0T]
    QT = LM[_QT]
    A0iT = LM[_A0IT]
    LU = LM[_LU]
    Jt = LM[_JT]
    piv = LP[_PIV]
    pivt = LP[_PIVT]
    x = LX[_X]
    E = LX[_E]
    g2 = LX[_G2]
    a0 = LS[_S_A0]
    c4 = LS[_S_C4]
    ainv = LS[_S_AINV]
    c2 = LS[_S_C2]
    c3 = LS[_S_C3]
    c_newton = LS[_S_CN]
    dq_prev = LS[_S_DQP]
    dq1 = LS[_S_DQ1]
    theta_T = LS[_S_TH]
    amax = LS[_S_AMAX]
    dqn = LS[_S_DQN]
    qn = LS[_S_QN]
    live = LI[_I_LIVE]
    status = LI[_I_ST]
    steps_l = LI[_I_STEPS]
    it_max = LI[_I_ITMAX]
    it_total = LI[_I_ITTOT]
    refreshes = LI[_I_REF]
    have_J = LI[_I_HAVEJ]
    keep_J = LI[_I_KEEPJ]
    since = LI[_I_SINCE]
    rt_zero = LI[_I_RTZERO]
    n_rnl = LI[_I_NRNL]
    lin_test = LI[_I_LINTEST]
    clamped = LI[_I_CLAMP]
    idx_T = LI[_I_IDX]
    gen = LI[_I_GEN]
    have_u = LI[_I_HAVEU]
    converged = LI[_I_CONV]
    linear_step = LI[_I_LINSTEP]
    need_J = LI[_I_NEEDJ]
    fresh = LI[_I_FRESH]
    fresh1 = LI[_I_FRESH1]
    fresh_prev = LI[_I_FRESHP]
    kit = LI[_I_K]
    newt = LI[_I_NEWT]
    mask = LI[_I_MASK]
    try_lin = LI[_I_TRYLIN]  # the predictor passed the first linear-step test
    lust = LI[_I_LUST]
    handled = LI[_I_DONE]
    mr = LI[_I_MR]
    mz = LI[_I_MZ]
    f01 = vecN[0]
    dinv01 = vecN[1]
    rowsum1 = vecN[2]
    gneg1 = vecN[3]
    for i in range(n):
        for ln in range(nl):
            zero[i, ln] = 0.0

    g = b0
    while g < b1:
        # ---- per-panel setup, panels_run's own functions (one panel's work arrays), then
        # copied into the panel's lane; lanes past b1 copy the group's first panel, not live
        for ln in range(nl):
            b = g + ln
            live[ln] = 0
            handled[ln] = 0
            src = b if b < b1 else g
            cb = c[src]
            idx, th, cl = linear_coefficients(T[src], lam[src], cb, h, T_grid, K1g, r0g, M,
                                              Aq, pq, A0T1, QT1, f01)
            idx_T[ln] = idx
            theta_T[ln] = th
            clamped[ln] = cl
            c4[ln] = 4.0 / h + cb
            a0[ln] = 4.0 / (h * h) + 2.0 * cb / h
            ok, bounds_ok, ai, k2, k3 = linearised_setup(A0T1, M, f01, Kbg, idx, th, LU1, piv1,
                                                         dinv01, A0iT1, rowsum1, QT1, gneg1)
            if not ok:
                if b < b1:
                    info[b, INFO_STATUS] = STATUS_FALLBACK
                continue  # not advanced here (another predictor): the caller's serial kernel
            ainv[ln] = ai
            c2[ln] = k2
            c3[ln] = k3
            lin_test[ln] = 1 if bounds_ok else 0
            for i in range(n):
                q[i, ln] = Q[src, i]
                v[i, ln] = V[src, i]
                a[i, ln] = A[src, i]
                f0[i, ln] = f01[i]
                gneg[i, ln] = gneg1[i]
                for j in range(n):
                    A0T[i, j, ln] = A0T1[i, j]
                    QT[i, j, ln] = QT1[i, j]
                    A0iT[i, j, ln] = A0iT1[i, j]
            if b < b1:
                live[ln] = 1
                handled[ln] = 1
            status[ln] = STATUS_OK
            steps_l[ln] = 0
            it_max[ln] = 0
            it_total[ln] = 0
            refreshes[ln] = 0
            have_J[ln] = 0
            keep_J[ln] = 0
            since[ln] = 0
            rt_zero[ln] = 1
            n_rnl[ln] = 0
            c_newton[ln] = -1.0
        # dead lanes (past b1 or left to the caller) keep finite copies of a panel
        for ln in range(nl):
            if not handled[ln]:
                for i in range(n):
                    q[i, ln] = 0.0
                    v[i, ln] = 0.0
                    a[i, ln] = 0.0
                    f0[i, ln] = 0.0
                    gneg[i, ln] = 0.0
                    for j in range(n):
                        A0T[i, j, ln] = 1.0 if i == j else 0.0
                        QT[i, j, ln] = 0.0
                        A0iT[i, j, ln] = 1.0 if i == j else 0.0
                lin_test[ln] = 0
                rt_zero[ln] = 1
                n_rnl[ln] = 2
                idx_T[ln] = 0
                theta_T[ln] = 0.0
        kst_ready = False

        steps = 0
        while steps < n_steps:
            n_live = 0
            for ln in range(nl):
                n_live += live[ln]
            if n_live == 0:
                break
            # ---- linear steps (lin_test and r~ = 0): _linear_steps' arithmetic
            n_lin = 0
            for ln in range(nl):
                gen[ln] = live[ln]
                have_u[ln] = 0
                mask[ln] = 1 if (live[ln] and lin_test[ln] and rt_zero[ln]) else 0
                n_lin += mask[ln]
            a0v = vld1(a0)
            c4v = vld1(c4)
            for j in range(n):
                vst(w, j, vadd(vadd(vmul(a0v, vld(q, j)), vmul(c4v, vld(v, j))), vld(a, j)))
            if n_lin > 0:
                _linear_step_lanes(QT, w, q, gneg, u)
                for ln in range(nl):
                    if not mask[ln]:
                        continue
                    if not _linear_ok_lane(q, u, ln, tol, 0.5, ainv[ln], c2[ln], c3[ln]):
                        have_u[ln] = 1  # u holds the refused linear step: the predictor
                        continue
                    finite = True
                    for i in range(n):
                        an = four_h2 * (u[i, ln] - h * v[i, ln]) - a[i, ln]
                        if not (math.isfinite(an) and math.isfinite(two_h * u[i, ln]
                                                                    - v[i, ln])):
                            finite = False
                    gen[ln] = 0
                    if not finite:
                        status[ln] = STATUS_NONFINITE
                        live[ln] = 0
                        continue
                    for i in range(n):
                        an = four_h2 * (u[i, ln] - h * v[i, ln]) - a[i, ln]
                        v[i, ln] = two_h * u[i, ln] - v[i, ln]
                        a[i, ln] = an
                        q[i, ln] += u[i, ln]
                    if n_rnl[ln] != 2:
                        for i in range(n):
                            rnl_prev[i, ln] = 0.0
                            rnl[i, ln] = 0.0
                        n_rnl[ln] = 2
                    steps_l[ln] += 1
                    since[ln] += 1
            n_gen = 0
            for ln in range(nl):
                n_gen += gen[ln]
            if n_gen > 0:
                # ---- the general step
                for i in range(n):
                    vst(d, i, vld(f0, i))
                for j in range(n):
                    qj = vld(q, j)
                    wj = vld(w, j)
                    for i in range(n):
                        vst(d, i, vadd(vld(d, i), vsub(vmul(vld3(A0T, j, i), qj),
                                                       vmul(vsplat(M[j, i]), wj))))
                n_first = 0
                for ln in range(nl):
                    need_J[ln] = 1 if (not have_J[ln] or not keep_J[ln]) else 0
                    converged[ln] = 0
                    linear_step[ln] = 0
                    mask[ln] = 1 if (gen[ln] and n_rnl[ln] == 0) else 0
                    n_first += mask[ln]
                if n_first > 0:  # r_nl(q_0) of the call's first step
                    if not kst_ready:
                        _interpolate_lanes(idx_T, theta_T, Kstg, LK, LR)
                        kst_ready = True
                    _packed_E_lanes(LK, q, x, E, g2)
                    _residual_lanes(A0T, zero, E, zero, q, R)
                    for ln in range(nl):
                        if mask[ln]:
                            for i in range(n):
                                rnl[i, ln] = R[i, ln]
                            n_rnl[ln] = 1
                            rt_zero[ln] = 0
                # linearised predictor A0 u = -(d + r~), where u is not the refused linear step
                n_pred = 0
                for ln in range(nl):
                    mask[ln] = 1 if (gen[ln] and not (rt_zero[ln] and have_u[ln])) else 0
                    n_pred += mask[ln]
                if n_pred > 0:
                    for i in range(n):
                        for ln in range(nl):
                            if n_rnl[ln] >= 2:
                                R[i, ln] = d[i, ln] + (2.0 * rnl[i, ln] - rnl_prev[i, ln])
                            else:
                                R[i, ln] = d[i, ln] + rnl[i, ln]
                    # qk = -A0^-1 R (the predictor), then u where the lane takes it
                    z = vsplat(0.0)
                    for i in range(n):
                        vst(qk, i, z)
                    for j in range(n):
                        rj = vld(R, j)
                        sj = vneg(rj)
                        for i in range(n):
                            vst(qk, i, vmad(vld(qk, i), vld3(A0iT, j, i), sj))
                    for i in range(n):
                        for ln in range(nl):
                            u[i, ln] = qk[i, ln] if mask[ln] else u[i, ln]
                    n_test = 0
                    for ln in range(nl):
                        t_ok = 0
                        if mask[ln] and lin_test[ln] and not have_u[ln]:
                            if _linear_ok_lane(q, u, ln, tol, 0.25, ainv[ln], c2[ln], c3[ln]):
                                t_ok = 1
                        try_lin[ln] = t_ok
                        n_test += t_ok
                    if n_test > 0:
                        _linear_step_lanes(QT, w, q, gneg, qk)
                        for ln in range(nl):
                            if try_lin[ln] and _linear_ok_lane(q, qk, ln, tol, 0.5, ainv[ln],
                                                               c2[ln], c3[ln]):
                                for i in range(n):
                                    u[i, ln] = qk[i, ln]
                                converged[ln] = 1
                                linear_step[ln] = 1
                # ---- Newton iterations, in lock-step over the lanes still iterating
                n_newt = 0
                for ln in range(nl):
                    newt[ln] = 1 if (gen[ln] and not converged[ln]) else 0
                    n_newt += newt[ln]
                    dq_prev[ln] = 0.0
                    dq1[ln] = 0.0
                    fresh1[ln] = need_J[ln]
                    kit[ln] = 0
                    fresh_prev[ln] = 0
                if n_newt > 0 and not kst_ready:
                    _interpolate_lanes(idx_T, theta_T, Kstg, LK, LR)
                    kst_ready = True
                while n_newt > 0:
                    n_fac = 0
                    for ln in range(nl):
                        fresh[ln] = need_J[ln]
                        if newt[ln] and need_J[ln]:
                            n_fac += 1
                    for i in range(n):
                        vst(qk, i, vadd(vld(q, i), vld(u, i)))
                    _packed_E_lanes(LK, qk, x, E, g2)
                    if n_fac > 0:
                        _factor_lanes(A0T, E, g2, Jt, pivt, dinvt, lust, amax)
                        n_ok = 0
                        for ln in range(nl):
                            mask[ln] = 0
                            if not (newt[ln] and need_J[ln]):
                                continue
                            refreshes[ln] += 1
                            if lust[ln] != STATUS_OK:
                                status[ln] = lust[ln]
                                live[ln] = 0
                                newt[ln] = 0
                                n_newt -= 1
                                continue
                            have_J[ln] = 1
                            mask[ln] = 1
                            n_ok += 1
                            for i in range(n):
                                piv[i, ln] = pivt[i, ln]
                        if n_ok > 0:  # the new matrices of those lanes (a blend: exact)
                            m_t = vldm(mask)
                            for i in range(n):
                                vst(qJ, i, vsel(m_t, vld(qk, i), vld(qJ, i)))
                                vst(dinv, i, vsel(m_t, vld(dinvt, i), vld(dinv, i)))
                                for j in range(n):
                                    vst3(LU, i, j, vsel(m_t, vld3(Jt, i, j), vld3(LU, i, j)))
                        if n_newt == 0:
                            break
                    _residual_lanes(A0T, d, E, u, qk, R)
                    for i in range(n):
                        ri = vld(R, i)
                        vst(R, i, vneg(ri))
                    _solve_lanes(LU, piv, dinv, R)
                    m_t = vldm(newt)
                    dq_t = vsplat(0.0)
                    qn_t = vsplat(0.0)
                    for i in range(n):
                        ui = vld(u, i)
                        ri = vld(R, i)
                        un = vadd(ui, ri)
                        vst(u, i, vsel(m_t, un, ui))
                        dq_t = vmaxgt(vabs(ri), dq_t)
                        qn_t = vmaxgt(vabs(vadd(vld(q, i), un)), qn_t)
                    vst1(dqn, dq_t)
                    vst1(qn, qn_t)
                    for ln in range(nl):
                        if not newt[ln]:
                            continue
                        kit[ln] += 1
                        k = kit[ln]
                        dqnl = dqn[ln]
                        qnl = qn[ln]
                        stop_l = False
                        if not (math.isfinite(dqnl) and math.isfinite(qnl)):
                            status[ln] = STATUS_NONFINITE
                            live[ln] = 0
                            newt[ln] = 0
                            n_newt -= 1
                            continue
                        bound = tol * (q_scale + qnl)
                        if k == 1:
                            dq1[ln] = dqnl
                        elif k == 2 and fresh1[ln] and dq1[ln] > 0.0:
                            c_newton[ln] = max(dqnl, NOISE_FLOOR * bound) / (dq1[ln] * dq1[ln])
                            since[ln] = 0
                        if dqnl <= bound:
                            converged[ln] = 1
                            keep_J[ln] = 1 if k == 1 else 0
                            stop_l = True
                        elif (k == 1 and c_newton[ln] >= 0.0
                              and since[ln] < REMEASURE_EVERY):
                            lever = dqnl
                            if not fresh[ln]:
                                dist = 0.0
                                for i in range(n):
                                    t = abs(q[i, ln] + u[i, ln] - qJ[i, ln])
                                    if t > dist:
                                        dist = t
                                lever += 2.0 * dist
                            if 4.0 * c_newton[ln] * lever * dqnl <= bound:
                                converged[ln] = 1
                                keep_J[ln] = 0 if fresh[ln] else 1
                                stop_l = True
                        if not stop_l:
                            th = 1.0
                            if k >= 2 and dqnl < dq_prev[ln]:
                                th = dqnl / dq_prev[ln]
                                if fresh[ln] and fresh_prev[ln]:
                                    if th <= 0.1 and 4.0 * th * th * dqnl <= bound:
                                        converged[ln] = 1
                                        stop_l = True
                                elif th <= 0.5 and th * dqnl <= (1.0 - th) * bound:
                                    converged[ln] = 1
                                    stop_l = True
                            if not stop_l:
                                fresh_prev[ln] = fresh[ln]
                                need_J[ln] = 1 if (k >= 2 and th > rho) else 0
                                dq_prev[ln] = dqnl
                                if k >= max_iter:
                                    status[ln] = STATUS_NEWTON
                                    live[ln] = 0
                                    stop_l = True
                        if stop_l:
                            newt[ln] = 0
                            n_newt -= 1
                # ---- accept: a_{n+1}, v_{n+1}, q_{n+1} (vector over the lanes, masked)
                n_acc = 0
                for ln in range(nl):
                    mask[ln] = 1 if (gen[ln] and live[ln] and converged[ln]) else 0
                    n_acc += mask[ln]
                if n_acc > 0:
                    h_t = vsplat(h)
                    f_t = vsplat(four_h2)
                    t_t = vsplat(two_h)
                    fin = vldm(mask)
                    for i in range(n):
                        ui = vld(u, i)
                        vi = vld(v, i)
                        an = vsub(vmul(f_t, vsub(ui, vmul(h_t, vi))), vld(a, i))
                        vn = vsub(vmul(t_t, ui), vi)
                        fin = vfinite2(fin, an, vn)
                    n_r = 0
                    n_z = 0
                    for ln in range(nl):
                        mr[ln] = 0
                        mz[ln] = 0
                        if not mask[ln]:
                            continue
                        if not fin[ln]:
                            status[ln] = STATUS_NONFINITE
                            live[ln] = 0
                            mask[ln] = 0
                            continue
                        if linear_step[ln]:  # the nonlinear force is below tol: zero
                            mz[ln] = 1
                            n_z += 1
                            rt_zero[ln] = 1
                            n_rnl[ln] = 2
                        elif n_rnl[ln] > 0:  # r_nl(q_{n+1}) = -(d + A0 u) (R(u) = 0)
                            mr[ln] = 1
                            n_r += 1
                            rt_zero[ln] = 0
                            n_rnl[ln] = 2
                    if n_r > 0:
                        for i in range(n):
                            vst(qk, i, vneg(vld(d, i)))
                        for col in range(n):
                            uc = vld(u, col)
                            for i in range(n):
                                vst(qk, i, vmsub(vld(qk, i), vld3(A0T, col, i), uc))
                        m_t = vldm(mr)
                        for i in range(n):
                            ri = vld(rnl, i)
                            vst(rnl_prev, i, vsel(m_t, ri, vld(rnl_prev, i)))
                            vst(rnl, i, vsel(m_t, vld(qk, i), ri))
                    if n_z > 0:
                        m_t = vldm(mz)
                        z = vsplat(0.0)
                        for i in range(n):
                            vst(rnl_prev, i, vsel(m_t, z, vld(rnl_prev, i)))
                            vst(rnl, i, vsel(m_t, z, vld(rnl, i)))
                    m_t = vldm(mask)
                    for i in range(n):
                        ui = vld(u, i)
                        vi = vld(v, i)
                        ai = vld(a, i)
                        qi = vld(q, i)
                        an = vsub(vmul(f_t, vsub(ui, vmul(h_t, vi))), ai)
                        vn = vsub(vmul(t_t, ui), vi)
                        vst(v, i, vsel(m_t, vn, vi))
                        vst(a, i, vsel(m_t, an, ai))
                        vst(q, i, vsel(m_t, vadd(qi, ui), qi))
                    for ln in range(nl):
                        if not mask[ln]:
                            continue
                        steps_l[ln] += 1
                        since[ln] += 1
                        k = kit[ln]
                        if k > 1:
                            keep_J[ln] = 0
                        it_total[ln] += k
                        if k > it_max[ln]:
                            it_max[ln] = k
            steps += 1
        # ---- write back the panels advanced here
        for ln in range(nl):
            b = g + ln
            if b >= b1 or not handled[ln]:
                continue
            for i in range(n):
                Q[b, i] = q[i, ln]
                V[b, i] = v[i, ln]
                A[b, i] = a[i, ln]
            info[b, INFO_STATUS] = status[ln]
            info[b, INFO_STEPS] = steps_l[ln]
            info[b, INFO_ITER_MAX] = it_max[ln]
            info[b, INFO_ITER_TOTAL] = it_total[ln]
            info[b, INFO_REFRESHES] = refreshes[ln]
            info[b, INFO_CLAMPED] = clamped[ln]
        g += LANES




# lanes_run calls solver.rom.newmark's setup functions, solver.rom.unmanaged.borrowed and
# the intrinsics of solver.rom.lanevec;
# numba's cache keys on this file only
flush_if_stale((lanes_run,), (Path(_nm.__file__), Path(_unmanaged.__file__),
                              Path(_lanevec.__file__)),  # newmark's parts included
               "solver_rom_lanes.deps")
