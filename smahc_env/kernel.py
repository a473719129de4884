r"""The numba kernels of the panel batch: one control interval of ``B`` panels.

Contract
--------
:func:`_step` advances panels ``s*size .. `` of a batch (the arrays of
:class:`smahc_env.batch.PanelBatch`, laid out as :mod:`smahc_env.layout` says) by one
control interval each, in place, through the per-panel :func:`_panel_step`; one thread
calls it for every panel, or several threads take chunks of panels from its atomic
counter (:func:`_fetch_add`). Beside it: the ROM's static Newton
(:func:`static_residual_jacobian`, :func:`static_newton`), the work-array carving
(:func:`work_sizes`, :func:`_carve`), the observation at reset (:func:`_observe`) and
the check of the Newmark engine's signature (:func:`check_engine`).

Why a module of its own: this is the arithmetic the single and the vector environments
share, bit for bit; the Python around it (the batch's construction and resets, the
Gymnasium API) changes for other reasons, and numba caches compiled code per file.

One control interval, per panel (formulation secs. 5-7; ``dT = T - T_ref``)
---------------------------------------------------------------------------
1. Action ``x`` clipped to ``[-1, 1]``; ``T_cmd = T_amb(t_k) + (x + 1)/2 (T_max -
   T_amb(t_k))``.
2. Thermal lag (``tau`` per panel: the episode's, drawn at reset under randomisation;
   exact exponential over ``Delta = control_dt``): ``T(t_k+1) = T_cmd +
   (T(t_k) - T_cmd) e^{-Delta/tau}``; the integration holds its interval mean
   ``T_cmd + (T(t_k) - T_cmd) (tau/Delta) (1 - e^{-Delta/tau})``; neither falls below
   ``T_amb``.
3. ``lambda`` and ``T_amb`` are held at their interval means (zero-order hold).
4. Static state ``q_s(dT, lambda)``: Newton on ``r(q; dT) + lambda (Aq q + pq) = 0``
   continued from the previous interval's ``q_s`` (skipped when ``dT`` and ``lambda``
   did not change); at reset :func:`solver.rom.static.rom_static_state` from a memoised
   anchor state (:meth:`smahc_env.physics.PanelPhysics.static_state`).
5. Optional disturbance (``disturbance > 0``, v0) or excitation (``excitation``, v1:
   :mod:`smahc_env.disturbance`): the modal velocity receives the interval's
   kick ``Delta q'`` (drawn at reset, see :meth:`smahc_env.batch.PanelBatch.reset_panel`)
   and the acceleration ``-g_a Delta q'`` (the damping term stays consistent).
6. Newmark average acceleration over the interval (:func:`solver.rom.newmark.panels_run`,
   ``substeps`` steps of ``Delta tau = omega0 dt``) on the total ``q``; damping
   ``g_a = sqrt(lambda mu/M)``.
7. Reward (:mod:`smahc_env.rewards`), termination (``|w|/h`` above the limit at a sensor
   during the interval or at a node at its end, or a failed Newmark step),
   truncation (the episode's last step), ``lambda_cr(T)`` from the table, observation
   (:mod:`smahc_env.observations`).

Kernel caching
--------------
The kernels are ``cache=True`` and call numba functions of other modules
(:mod:`solver.rom.newmark` and the :mod:`solver.rom.unmanaged` it uses,
:mod:`smahc_env.rewards`, :mod:`smahc_env.observations`) and read the constants of
:mod:`smahc_env.layout` as globals, frozen at compile time. Numba keys a cache entry on the
source of the calling file only, so on import the sha256 of those files is compared with a
stamp next to the cache and, when it differs, the kernels' cache index is flushed
(recompiled once): :func:`solver.rom.kernel_cache.flush_if_stale`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from solver.rom import newmark as _nm
from solver.rom import unmanaged as _unmanaged
from solver.rom.kernel_cache import flush_if_stale

from .layout import (
    O_AMPLITUDE,
    O_HEATING,
    O_LAM,
    O_LAMCR,
    O_MARGIN,
    O_MOTION,
    O_MOTION_PEAK,
    O_NEWTON,
    O_R_HEAT,
    O_R_MOTION,
    O_R_TERM,
    O_REWARD,
    O_STATIC,
    O_STATUS,
    O_T,
    O_TAMB,
    O_TCMD,
    O_TERMINATED,
    O_TIME,
    O_TRUNCATED,
    P_DONE,
    P_K,
    P_QS_DT,
    P_QS_LAM,
    P_SKIP,
    P_T,
    P_TAU,
    P_TCMD,
    PRM_CDT,
    PRM_DIST,
    PRM_H,
    PRM_LIMIT,
    PRM_MAXIT,
    PRM_MODE,
    PRM_MU,
    PRM_NEP,
    PRM_NS,
    PRM_NSUB,
    PRM_OFLAGS,
    PRM_OSCALES,
    PRM_PRED,
    PRM_QSCALE,
    PRM_RHO,
    PRM_SMAXIT,
    PRM_STOL,
    PRM_STOP,
    PRM_TMAX,
    PRM_TOL,
    PRM_TREF,
    PRM_WH,
    PRM_WM,
    PRM_WTERM,
)
from .observations import fill_observation
from .rewards import heating_fraction, interval_motion, step_reward, termination_penalty

__all__ = [
    "check_engine",
    "static_newton",
    "static_residual_jacobian",
    "work_sizes",
]


@njit(cache=True)
def _nodal_peak(W, r0, q):
    """``max_r |W[r] . q|`` over rows ``r0..`` (four independent dot products per pass; each
    summed in the order of ``j``; a NaN row is skipped, as by ``>``)."""
    n = q.shape[0]
    nr = W.shape[0]
    amp = 0.0
    r = r0
    while r + 4 <= nr:
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        w3 = 0.0
        k0 = W[r]
        k1 = W[r + 1]
        k2 = W[r + 2]
        k3 = W[r + 3]
        for j in range(n):
            qj = q[j]
            w0 += k0[j] * qj
            w1 += k1[j] * qj
            w2 += k2[j] * qj
            w3 += k3[j] * qj
        for t in (abs(w0), abs(w1), abs(w2), abs(w3)):
            if t > amp:
                amp = t
        r += 4
    while r < nr:
        w = 0.0
        kr = W[r]
        for j in range(n):
            w += kr[j] * q[j]
        t = abs(w)
        if t > amp:
            amp = t
        r += 1
    return amp


@njit(cache=True)
def _table_interp(tab, dT):
    """Linear interpolation of ``tab[1](tab[0])`` at ``dT``; NaN off the grid or next to NaN."""
    n = tab.shape[1]
    x = tab[0]
    y = tab[1]
    if n == 1:
        return y[0] if dT == x[0] else np.nan
    if not (dT >= x[0] and dT <= x[n - 1]):
        return np.nan
    lo, t, _ = _nm.locate(x, dT)
    if t == 0.0:
        return y[lo]
    if t == 1.0:
        return y[lo + 1]
    return (1.0 - t) * y[lo] + t * y[lo + 1]


@njit(cache=True)
def static_residual_jacobian(q, dT, lam, dT_grid, K1g, K2g, K3g, r0g, Aq, pq, r, J):
    """Static residual ``R = r(q; dT) + lam (Aq q + pq)`` and ``J = dR/dq`` (dense tensors).

    ``r(q; dT) = r0 + K1 q + K2(q, q) + K3(q, q, q)`` with the coefficients linear in
    ``dT`` between grid nodes (formulation sec. 7; :class:`ReducedModel`),
    ``J = K1 + 2 K2(q, .) + 3 K3(q, q, .) + lam Aq``.

    Parameters
    ----------
    q : ndarray (N,)
    dT, lam : float
    dT_grid, K1g, K2g, K3g, r0g : ndarray
        :class:`solver.rom.model.ReducedModel` arrays (nT,), (nT, N, N), (nT, N, N, N),
        (nT, N, N, N, N), (nT, N).
    Aq : ndarray (N, N)
    pq : ndarray (N,)
    r : ndarray (N,), out
    J : ndarray (N, N), out
    """
    n = q.shape[0]
    i0, th, _ = _nm.locate(dT_grid, dT)
    qmax = 0.0
    for i in range(n):
        qmax = max(qmax, abs(q[i]))
    for i in range(n):
        r[i] = lam * pq[i]
        for j in range(n):
            r[i] += lam * Aq[i, j] * q[j]
            J[i, j] = lam * Aq[i, j]
    for node in range(2):
        t = i0 + node
        w = (1.0 - th) if node == 0 else th
        if w == 0.0 or t >= dT_grid.shape[0]:
            continue
        if qmax == 0.0:  # q = 0: r = r0, J = K1 (the tensors would multiply zeros)
            for i in range(n):
                r[i] += w * r0g[t, i]
                for j in range(n):
                    J[i, j] += w * K1g[t, i, j]
            continue
        for i in range(n):
            ri = r0g[t, i]
            for j in range(n):
                t2 = 0.0
                t3 = 0.0
                for k in range(n):
                    t2 += K2g[t, i, j, k] * q[k]
                    s3 = 0.0
                    for m in range(n):
                        s3 += K3g[t, i, j, k, m] * q[m]
                    t3 += s3 * q[k]
                J[i, j] += w * (K1g[t, i, j] + 2.0 * t2 + 3.0 * t3)
                ri += (K1g[t, i, j] + t2 + t3) * q[j]
            r[i] += w * ri


@njit(cache=True)
def _static_zero_converged(dT, lam, dT_grid, K1g, r0g, Aq, pq):
    """:func:`static_newton`'s convergence test at ``q = 0`` (``max|R| <= 1e-14 max|J_ii|``)
    with the values :func:`static_residual_jacobian` gives there, bit for bit, but only
    ``R`` and the diagonal of ``J`` formed (the flat panel's ``q_s = 0`` at every interval)."""
    n = pq.shape[0]
    i0, th, _ = _nm.locate(dT_grid, dT)
    rmax = 0.0
    jmax = 0.0
    for i in range(n):
        ri = lam * pq[i]
        jii = lam * Aq[i, i]
        for node in range(2):
            t = i0 + node
            w = (1.0 - th) if node == 0 else th
            if w == 0.0 or t >= dT_grid.shape[0]:
                continue
            ri += w * r0g[t, i]
            jii += w * K1g[t, i, i]
        rmax = max(rmax, abs(ri))
        jmax = max(jmax, abs(jii))
    return rmax <= 1e-14 * jmax


#: static Newton status codes
STATIC_OK, STATIC_MAX_ITER, STATIC_SINGULAR = 0, 1, 2


@njit(cache=True)
def static_newton(q, dT, lam, dT_grid, K1g, K2g, K3g, r0g, Aq, pq, tol, max_iter, r, J,
                  piv, dinv):
    """Newton on ``r(q; dT) + lam (Aq q + pq) = 0`` from ``q`` (in place).

    Converged when ``max|dq| <= tol (1 + max|q|)`` (``q`` in units of ``h``), or at once,
    without a step, when ``max|R| <= 1e-14 max|J_ii|`` (round-off: e.g. the flat panel's
    ``q_s = 0``, kept exactly zero); steps longer than 2 are shortened to 2 (a cubic's
    Newton step can overshoot far).

    Returns
    -------
    status : int
        ``STATIC_OK``, ``STATIC_MAX_ITER`` or ``STATIC_SINGULAR`` (singular or non-finite).
    iterations : int

    ``r`` (N,), ``J`` (N, N), ``piv`` (N,) int64 and ``dinv`` (N,) are work arrays (the
    Newton system is solved by :func:`solver.rom.newmark.lu_factor` / ``lu_solve``).
    """
    n = q.shape[0]
    qmax = 0.0
    for i in range(n):
        qmax = max(qmax, abs(q[i]))
    if qmax == 0.0 and _static_zero_converged(dT, lam, dT_grid, K1g, r0g, Aq, pq):
        return STATIC_OK, 1  # the first iteration's test, without forming J off its diagonal
    for it in range(1, max_iter + 1):
        static_residual_jacobian(q, dT, lam, dT_grid, K1g, K2g, K3g, r0g, Aq, pq, r, J)
        rmax = 0.0
        jmax = 0.0
        for i in range(n):
            rmax = max(rmax, abs(r[i]))
            jmax = max(jmax, abs(J[i, i]))
        if rmax <= 1e-14 * jmax:
            return STATIC_OK, it
        for i in range(n):
            r[i] = -r[i]
        if _nm.lu_factor(J, piv, dinv) != _nm.STATUS_OK:
            return STATIC_SINGULAR, it
        _nm.lu_solve(J, piv, dinv, r)
        dmax = 0.0
        for i in range(n):
            dmax = max(dmax, abs(r[i]))
        if not math.isfinite(dmax):
            return STATIC_SINGULAR, it
        s = 2.0 / dmax if dmax > 2.0 else 1.0
        qmax = 0.0
        for i in range(n):
            q[i] += s * r[i]
            qmax = max(qmax, abs(q[i]))
        if dmax <= tol * (1.0 + qmax):
            return STATIC_OK, it
    return STATIC_MAX_ITER, max_iter


def work_sizes(N, nr, ncol, nsub, dim) -> tuple[int, int]:
    """Lengths of one thread's float64 and int64 work buffers (see :func:`_carve`)."""
    nf = (nr * ncol + 4 * N * N + _nm.N_VEC_N * N + _nm.N_VEC_X * max(nr, ncol)
          + 2 * (nsub + 1) * N + N + N * N + N + 3 + max(dim, 1))
    return nf, 2 * N + _nm.INFO_SIZE


@njit(cache=True)
def _carve(wf, wi, N, nr, ncol, nsub, dim):
    """Views of one thread's work arrays in its flat buffers (no allocation per call).

    ``nr, ncol``: shape of one packed coefficient block ``Kstg[t]`` (``N + P`` rows,
    padded pair columns).
    """
    o = 0
    Kst = wf[o:o + nr * ncol].reshape(nr, ncol)
    o += nr * ncol
    A0T = wf[o:o + N * N].reshape(N, N)
    o += N * N
    QT = wf[o:o + N * N].reshape(N, N)
    o += N * N
    LU = wf[o:o + N * N].reshape(N, N)
    o += N * N
    A0iT = wf[o:o + N * N].reshape(N, N)
    o += N * N
    vecN = wf[o:o + _nm.N_VEC_N * N].reshape(_nm.N_VEC_N, N)
    o += _nm.N_VEC_N * N
    nx = max(nr, ncol)
    vecX = wf[o:o + _nm.N_VEC_X * nx].reshape(_nm.N_VEC_X, nx)
    o += _nm.N_VEC_X * nx
    rec_q = wf[o:o + (nsub + 1) * N].reshape(nsub + 1, N)
    o += (nsub + 1) * N
    rec_v = wf[o:o + (nsub + 1) * N].reshape(nsub + 1, N)
    o += (nsub + 1) * N
    qtry = wf[o:o + N]
    o += N
    Js = wf[o:o + N * N].reshape(N, N)
    o += N * N
    dinv = wf[o:o + N]
    o += N
    tlc = wf[o:o + 3]
    o += 3
    buf = wf[o:o + max(dim, 1)]
    piv = wi[0:N]
    piv0 = wi[N:2 * N]
    info = wi[2 * N:2 * N + _nm.INFO_SIZE].reshape(1, _nm.INFO_SIZE)
    return (Kst, A0T, QT, LU, piv, A0iT, piv0, vecN, vecX, rec_q, rec_v, info, qtry, Js, dinv,
            buf, tlc)


@njit(cache=True, inline="always")
def _panel_step(b, act, X, SC, pan, out, obs, T_grid, K1g, r0g, Kstg, Kbg, K2d, K3d, MA, pq, W,
                tab, prm, wk):
    """One control interval of panel ``b`` (see the module docstring); ``wk``: the work
    arrays of one slot (:func:`_carve`)."""
    (Kst, A0T, QT, LU, piv, A0iT, piv0, vecN, vecX, rec_q, rec_v, info, qtry, Js, dinv, buf,
     tlc) = wk
    if pan[b, P_SKIP] != 0.0:
        return
    n = X.shape[2]
    q = X[b, 0]
    v = X[b, 1]
    a = X[b, 2]
    qs = X[b, 3]
    M = MA[0]
    Aq = MA[1]
    ns = int(prm[PRM_NS])
    S = W[:ns]
    nep = int(prm[PRM_NEP])
    k = int(pan[b, P_K])
    kk = min(k, SC.shape[2] - 2)
    x = act[b]
    if x > 1.0:
        x = 1.0
    elif x < -1.0:
        x = -1.0
    lam0 = SC[b, 0, kk]
    lam1 = SC[b, 0, kk + 1]
    ta0 = SC[b, 1, kk]
    ta1 = SC[b, 1, kk + 1]
    lam_h = 0.5 * (lam0 + lam1)
    ta_h = 0.5 * (ta0 + ta1)
    Tmax = prm[PRM_TMAX]
    T_cmd = ta0
    if Tmax > ta0:
        T_cmd = ta0 + 0.5 * (x + 1.0) * (Tmax - ta0)
    T0 = pan[b, P_T]
    tau = pan[b, P_TAU]  # the episode's thermal lag (prm[PRM_TAU] unless randomised)
    cdt = prm[PRM_CDT]
    if tau > 0.0:
        e = math.exp(-cdt / tau)
        T1 = T_cmd + (T0 - T_cmd) * e
        Th = T_cmd + (T0 - T_cmd) * (tau / cdt) * (1.0 - e)
    else:
        T1 = T_cmd
        Th = T_cmd
    if Th < ta_h:
        Th = ta_h
    if T1 < ta1:
        T1 = ta1
    Tref = prm[PRM_TREF]
    dTh = Th - Tref

    # static state, continued from the previous interval's
    sstat = 0
    if dTh != pan[b, P_QS_DT] or lam_h != pan[b, P_QS_LAM]:
        for i in range(n):
            qtry[i] = qs[i]
        # piv and vecN are panels_run's work, free until it runs below
        st, _ = static_newton(qtry, dTh, lam_h, T_grid, K1g, K2d, K3d, r0g, Aq, pq,
                              prm[PRM_STOL], int(prm[PRM_SMAXIT]), dinv, Js, piv, vecN[0])
        if st == STATIC_OK:
            for i in range(n):
                qs[i] = qtry[i]
            pan[b, P_QS_DT] = dTh
            pan[b, P_QS_LAM] = lam_h
        else:
            sstat = st

    # Newmark over the interval (zero-order hold of dT, lambda)
    c = math.sqrt(max(lam_h, 0.0) * prm[PRM_MU])
    if prm[PRM_DIST] > 0.0:  # velocity kick; M a + c M v + r = 0 keeps holding
        for j in range(n):
            dv = SC[b, 2 + j, kk]
            v[j] += dv
            a[j] -= c * dv
    for j in range(n):
        rec_q[0, j] = q[j]
        rec_v[0, j] = v[j]
    tlc[0] = dTh
    tlc[1] = lam_h
    tlc[2] = c
    # int64 variables, not the literals 0 and 1: numba would type a specialisation of the
    # engine for them; so the engine has the serial engine's argument types exactly and
    # compiles (and caches) once for both (NewmarkStepper.integrate's call)
    i0 = np.int64(0)
    i1 = np.int64(1)
    _nm.panels_run(X[b, 0:1], X[b, 1:2], X[b, 2:3], tlc[0:1], tlc[1:2], tlc[2:3], prm[PRM_H],
                   int(prm[PRM_NSUB]), T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq,
                   prm[PRM_TOL], prm[PRM_QSCALE], int(prm[PRM_MAXIT]), int(prm[PRM_MODE]),
                   prm[PRM_RHO], int(prm[PRM_PRED]), int(prm[PRM_STOP]), i0, i1,
                   Kst, A0T, QT, LU, piv, A0iT, piv0, vecN, vecX, i1, rec_q, rec_v, info)
    status = info[0, _nm.INFO_STATUS]
    steps = info[0, _nm.INFO_STEPS]
    motion, peak, motion_peak = interval_motion(rec_q, steps, qs, S, buf)
    amp = peak
    t = _nodal_peak(W, ns, q)
    if t > amp:
        amp = t
    if not math.isfinite(amp):
        amp = np.inf
    limit = prm[PRM_LIMIT]
    terminated = status != _nm.STATUS_OK or amp > limit
    truncated = (not terminated) and (k + 1 >= nep)
    heat = heating_fraction(Th, ta_h, Tmax)
    wm = prm[PRM_WM]
    wh = prm[PRM_WH]
    pen = termination_penalty(terminated, wm, limit, nep - (k + 1), prm[PRM_WTERM])
    rew = step_reward(motion, heat, wm, wh, pen)

    lcr = _table_interp(tab, T1 - Tref)
    if lam1 > 0.0:
        margin = lcr / lam1
    else:
        margin = np.inf if lcr == lcr else np.nan
    rate = (lam1 - lam0) / cdt
    fill_observation(obs[b], buf, q, v, S, T1, ta1, lam1, rate,
                     prm[PRM_OFLAGS:PRM_OFLAGS + 5], prm[PRM_OSCALES:PRM_OSCALES + 5])

    pan[b, P_T] = T1
    pan[b, P_K] = k + 1
    pan[b, P_TCMD] = T_cmd
    pan[b, P_DONE] = 1.0 if (terminated or truncated) else 0.0
    o = out[b]
    o[O_REWARD] = rew
    o[O_R_MOTION] = -wm * motion if math.isfinite(motion) else 0.0
    o[O_R_HEAT] = -wh * heat
    o[O_R_TERM] = -pen
    o[O_MOTION] = motion if math.isfinite(motion) else np.inf
    o[O_HEATING] = heat
    o[O_AMPLITUDE] = amp
    o[O_MOTION_PEAK] = motion_peak if math.isfinite(motion_peak) else np.inf
    o[O_T] = T1
    o[O_TCMD] = T_cmd
    o[O_TAMB] = ta1
    o[O_LAM] = lam1
    o[O_LAMCR] = lcr
    o[O_MARGIN] = margin
    o[O_TIME] = (k + 1) * cdt
    o[O_STATUS] = status
    o[O_TERMINATED] = 1.0 if terminated else 0.0
    o[O_TRUNCATED] = 1.0 if truncated else 0.0
    o[O_NEWTON] = info[0, _nm.INFO_ITER_TOTAL] / steps if steps > 0 else 0.0
    o[O_STATIC] = sstat


@intrinsic
def _fetch_add(typingctx, counter, value):
    """Atomic ``counter[0] += value`` on an int64 array; returns the value before."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64
            and isinstance(value, types.Integer)):
        return None
    sig = types.int64(counter, types.int64)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", ary.data, args[1], "monotonic")

    return sig, codegen


#: chunks of panels per thread in a threaded step (taken dynamically, see :func:`_step`)
CHUNKS_PER_THREAD = 8
#: element of the counter array used (its own cache line whatever the alignment)
_COUNTER_AT = 16


@njit(cache=True, nogil=True)
def _step(act, X, SC, pan, out, obs, T_grid, K1g, r0g, Kstg, Kbg, K2d, K3d, MA, pq, W, tab,
          prm, wf, wi, counter, slot, size):
    """Advance panels one control interval in work slot ``slot``, ``size`` panels at a time.

    With one chunk (``size >= B``) this advances every panel, in order. Otherwise the
    panels form ``ceil(B / size)`` contiguous chunks, which the calling thread takes one at a
    time from an atomic counter (``counter[_COUNTER_AT]``, int64, zeroed by the caller)
    until none is left; :meth:`smahc_env.batch.PanelBatch.step` runs it in several Python
    threads at once (it releases the GIL), one work slot each, about
    :data:`CHUNKS_PER_THREAD` chunks per thread, so that a thread slowed by other work on
    its core takes fewer. Each panel's arithmetic is :func:`_panel_step`, independent of
    the chunk, slot and thread: the results do not depend on the threading, bit for bit.

    One kernel for both, not a ``parallel=True`` one beside a serial one: numba
    re-optimises a callee in every caller's library, so a second kernel around the
    per-panel step (and the Newmark engine inside it) cost its whole compile again (34-36 s
    of an 87-97 s cold start, measured with numba's compile events). For the same reason
    :func:`_panel_step` is inlined here (``inline="always"``), not compiled in a library of
    its own (9 s).

    Parameters
    ----------
    act : ndarray (B,)
        Actions.
    X, SC, pan, out, obs, T_grid, K1g, r0g, Kstg, Kbg, K2d, K3d, MA, pq, W, tab, prm
        The batch's arrays (:class:`smahc_env.batch.PanelBatch`).
    wf, wi : ndarray (n_slots, nf), (n_slots, ni)
        Flat float64 and int64 work buffers, one row per slot (:func:`work_sizes`).
    counter : ndarray (2 * _COUNTER_AT,) int64
    slot : int
        Work slot, ``0 <= slot < n_slots``; one thread per slot at a time.
    size : int
        Panels per chunk, ``>= 1``.
    """
    B, _, n = X.shape
    wk = _carve(wf[slot], wi[slot], n, Kstg.shape[1], Kstg.shape[2], int(prm[PRM_NSUB]),
                max(obs.shape[1], int(prm[PRM_NS])))
    n_chunks = (B + size - 1) // size
    cnt = counter[_COUNTER_AT:]
    ch = 0 if n_chunks == 1 else _fetch_add(cnt, 1)
    while ch < n_chunks:
        b1 = min(B, (ch + 1) * size)
        for b in range(ch * size, b1):
            _panel_step(b, act, X, SC, pan, out, obs, T_grid, K1g, r0g, Kstg, Kbg, K2d, K3d, MA,
                        pq, W, tab, prm, wk)
        if n_chunks == 1:
            break
        ch = _fetch_add(cnt, 1)


@njit(cache=True)
def _observe(row, q, v, S, T, T_amb, lam, lam_rate, prm):
    """Observation of one panel (reset), see :func:`smahc_env.observations.fill_observation`."""
    buf = np.zeros(max(row.shape[0], 1))
    return fill_observation(row, buf, q, v, S, T, T_amb, lam, lam_rate,
                            prm[PRM_OFLAGS:PRM_OFLAGS + 5], prm[PRM_OSCALES:PRM_OSCALES + 5])


_KERNELS = (_table_interp, static_residual_jacobian, _static_zero_converged, static_newton,
            _carve, _panel_step, _step, _observe)

#: The engine kernel this module calls, and the parameters it passes (checked at run time
#: so that a change of the engine's signature gives a clear error, not a numba typing one).
PANELS_RUN_PARAMETERS = (
    "Q", "V", "A", "T", "lam", "c", "h", "n_steps", "T_grid", "K1g", "r0g", "Kstg", "Kbg", "M",
    "Aq", "pq", "tol", "q_scale", "max_iter", "mode", "rho", "predictor", "stop", "b0", "b1",
    "Kst", "A0T", "QT", "LU", "piv", "A0iT", "piv0", "vecN", "vecX", "record_every", "rec_q",
    "rec_v", "info")


def check_engine() -> None:
    """Raise RuntimeError if :func:`solver.rom.newmark.panels_run` no longer takes
    :data:`PANELS_RUN_PARAMETERS`."""
    import inspect

    got = tuple(inspect.signature(_nm.panels_run.py_func).parameters)
    if got != PANELS_RUN_PARAMETERS:
        raise RuntimeError("solver.rom.newmark.panels_run changed its parameters: smahc_env."
                           f"kernel passes {PANELS_RUN_PARAMETERS}, the engine takes {got}")
_DEPENDENCIES = (Path(_nm.__file__),
                 Path(_unmanaged.__file__),
                 Path(__file__).with_name("layout.py"),
                 Path(__file__).with_name("rewards.py"),
                 Path(__file__).with_name("observations.py"))

flush_if_stale(_KERNELS, _DEPENDENCIES, "smahc_env_kernel.deps")
