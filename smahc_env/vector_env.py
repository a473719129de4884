r"""The batched panel core and the native vector environment of ``PanelFlutter-v0``.

:class:`PanelBatch` holds ``B`` independent panels of one configuration as arrays and
advances them by one control interval with one numba kernel, :func:`_step` (called once,
or for many panels in several threads at once); the single environment
(:class:`smahc_env.env.PanelFlutterEnv`) is a batch of one, so both run the same
arithmetic per panel and give bit-identical results.

:class:`PanelFlutterVectorEnv` is a :class:`gymnasium.vector.VectorEnv` over a batch,
with next-step (default), same-step or disabled autoreset
(``metadata["autoreset_mode"]``). Sub-environment ``i`` owns its own generator, seeded
``seed + i`` by ``reset(seed=seed)``, so the vector environment equals ``N`` single
environments reset with those seeds, step for step.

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
   anchor state (:meth:`PanelPhysics.static_state`).
5. Optional disturbance (``disturbance > 0``, v0) or excitation (``excitation``, v1:
   :mod:`smahc_env.disturbance`): the modal velocity receives the interval's
   kick ``Delta q'`` (drawn at reset, see :meth:`PanelBatch.reset_panel`) and the
   acceleration ``-g_a Delta q'`` (the damping term stays consistent).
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
:mod:`smahc_env.rewards`, :mod:`smahc_env.observations`). Numba keys a cache entry on the
source of the calling file only, so on import the sha256 of those files is compared with a
stamp next to the cache and, when it differs, the kernels' cache index is flushed
(recompiled once): :func:`solver.rom.kernel_cache.flush_if_stale`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from solver.errors import SmahcInputError, real_number
from solver.limits import MAX_ABS_DT
from solver.rom import newmark as _nm
from solver.rom import unmanaged as _unmanaged
from solver.rom.integrator import run_chunks
from solver.rom.kernel_cache import flush_if_stale

from .layout import (
    _INFO_BATCH_KEYS,
    _REGIMES,
    _STATUS_OBJ,
    N_INFO,
    N_OUT,
    N_PAN,
    N_PRM,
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
    PRM_TAU,
    PRM_TMAX,
    PRM_TOL,
    PRM_TREF,
    PRM_WH,
    PRM_WM,
    PRM_WTERM,
    info_dict,
)
from .observations import fill_observation
from .rewards import heating_fraction, interval_motion, step_reward, termination_penalty

__all__ = [
    "PanelBatch",
    "PanelFlutterVectorEnv",
    "PanelPhysics",
    "warm_kernels",
    "load_physics",
]

# ----------------------------------------------------------------------------- kernels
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
        :class:`solver.rom.reduce.ReducedModel` arrays (nT,), (nT, N, N), (nT, N, N, N),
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
    until none is left; :meth:`PanelBatch.step` runs it in several Python threads at once
    (it releases the GIL), one work slot each, about :data:`CHUNKS_PER_THREAD` chunks per
    thread, so that a thread slowed by other work on its core takes fewer. Each panel's
    arithmetic is :func:`_panel_step`, independent of the chunk, slot and thread: the
    results do not depend on the threading, bit for bit.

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
        The batch's arrays (:class:`PanelBatch`).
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
                           f"vector_env passes {PANELS_RUN_PARAMETERS}, the engine takes {got}")
_DEPENDENCIES = (Path(_nm.__file__),
                 Path(_unmanaged.__file__),
                 Path(__file__).with_name("layout.py"),
                 Path(__file__).with_name("rewards.py"),
                 Path(__file__).with_name("observations.py"))

flush_if_stale(_KERNELS, _DEPENDENCIES, "smahc_env_vector_env.deps")


# ----------------------------------------------------------------------------- physics
_PHYSICS: dict = {}


@dataclass(frozen=True, eq=False)
class PanelPhysics:
    """The reduced-order model, its kernel arrays and the flutter table of one panel.

    Shared (read-only) by every environment of the same configuration in a process.

    Attributes
    ----------
    config : PanelConfig
    rom : ReducedModel
    system : CubicSystem
    table : FlutterTable
    T_ref : float
        Reference temperature (deg C).
    T_grid, K1g, r0g, Kstg, Kbg, pq : ndarray
        Kernel arrays (:meth:`CubicSystem.kernel_arrays`; ``T_grid`` holds ``dT``).
    MA : ndarray, shape (2, N, N)
        ``[Mq, Aq]``.
    W_nodes : ndarray, shape (n_nodes, N)
        ``w/h`` at every FE node per unit ``q``.
    tab : ndarray, shape (2, n_tab)
        Table ``(dT, lambda_cr)`` for the kernels.
    """

    config: object
    rom: object
    system: object
    table: object
    T_ref: float
    T_grid: np.ndarray
    K1g: np.ndarray
    r0g: np.ndarray
    Kstg: np.ndarray
    Kbg: np.ndarray
    pq: np.ndarray
    MA: np.ndarray
    W_nodes: np.ndarray
    tab: np.ndarray
    _anchors: dict

    @property
    def N(self) -> int:
        return int(self.MA.shape[1])

    def static_state(self, dT: float, lam: float) -> tuple[np.ndarray, bool]:
        """ROM static state at ``(dT, lam)`` and whether it converged.

        ``q = 0`` when the residual there is round-off (:func:`static_newton`'s test: the
        flat panel below buckling, kept exactly zero). Otherwise
        :func:`solver.rom.static.rom_static_state` from an anchor state at
        ``(round(dT), 25 * round(lam / 25))``, itself computed once by
        :func:`solver.rom.static.rom_static_state_at` (continuation from ``dT = 0`` with
        the postbuckled seed) and memoised.
        """
        from solver.rom.static import rom_static_state, rom_static_state_at

        n = self.N
        q = np.zeros(n)
        r, J = np.zeros(n), np.zeros((n, n))
        st, it = static_newton(q, float(dT), float(lam), self.T_grid, self.K1g, self.rom.K2,
                               self.rom.K3, self.r0g, self.MA[1], self.pq, 1e-10, 1, r, J,
                               np.zeros(n, dtype=np.int64), np.zeros(n))
        if st == STATIC_OK and not np.any(q):
            return q, True
        key = (float(np.round(dT)), float(25.0 * np.round(lam / 25.0)))
        q0 = self._anchors.get(key)
        if q0 is None:
            st, _ = rom_static_state_at(self.rom, key[0], key[1])
            q0 = np.array(st.q) if st.converged else np.zeros(n)
            self._anchors[key] = q0
        st = rom_static_state(self.rom, float(dT), float(lam), q0=q0)
        if st.converged:
            return np.array(st.q, dtype=np.float64), True
        st = rom_static_state(self.rom, float(dT), float(lam))
        if st.converged:
            return np.array(st.q, dtype=np.float64), True
        return np.zeros(n), False


def _resolve_config(params):
    from solver.config import load_config, with_overrides

    cfg = load_config(params.config)
    if params.config_overrides:
        cfg = with_overrides(cfg, dict(params.config_overrides))
    return cfg


def table_grid_for(params, T_ref: float) -> np.ndarray:
    """Temperature rises of the flutter table the environment needs (deg C)."""
    from .flutter_table import default_table_grid
    from .scenarios import make_scenario

    if params.table.dT is not None:
        return np.asarray(params.table.dT, dtype=float)
    lo, hi = make_scenario(params.scenario).T_amb_bounds()
    if params.randomization is not None:
        hi += params.randomization.max_T_amb_offset
    T_lo = min(lo, T_ref)
    T_hi = max(hi, params.T_max)
    if params.T_init is not None:
        T_lo, T_hi = min(T_lo, params.T_init), max(T_hi, params.T_init)
    return default_table_grid(T_lo, T_hi, T_ref)


def load_physics(params) -> PanelPhysics:
    """The :class:`PanelPhysics` of ``params`` (memoised in the process; disk caches below).

    Builds (or loads) the ROM (:func:`solver.rom.reduce.reduce_model`, ``n_modes``, the
    default temperature grid) and the flutter table (:func:`smahc_env.flutter_table.
    flutter_table`).
    """
    from solver.config import config_hash
    from solver.rom.reduce import reduce_model

    from .flutter_table import check_env_rom, flutter_table

    cfg = _resolve_config(params)
    T_ref = float(cfg.T_ref)
    grid = table_grid_for(params, T_ref)
    tb = params.table
    key = (config_hash(cfg), params.n_modes, params.rom_basis_dT, params.rom_flutter_shapes_dT,
           tuple(float(x).hex() for x in grid), tb.criterion, tb.tol, tb.lam_step, tb.lam_max,
           tb.n_modes, str(params.cache), params.allow_uncertified_rom)
    ph = _PHYSICS.get(key)
    if ph is not None:
        return ph
    rom = reduce_model(cfg, n_modes=params.n_modes, basis_dT=params.rom_basis_dT,
                       static_shapes=[("flutter", d) for d in params.rom_flutter_shapes_dT],
                       cache=params.cache)
    system = rom.cubic_system()
    table = flutter_table(cfg, grid, criterion=tb.criterion, tol=tb.tol, lam_step=tb.lam_step,
                          lam_max=tb.lam_max, n_modes=tb.n_modes, cache=params.cache)
    check_env_rom(rom, table, allow_uncertified=params.allow_uncertified_rom,  # issue 21
                  cache=params.cache)
    T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq = system.kernel_arrays()
    MA = np.ascontiguousarray(np.stack([M, Aq]))
    MA.setflags(write=False)
    Wn = np.ascontiguousarray(rom.w_nodes.reshape(-1, rom.N))
    tab = np.ascontiguousarray(np.stack([table.dT, table.lambda_cr]))
    tab.setflags(write=False)
    ph = PanelPhysics(cfg, rom, system, table, T_ref, T_grid, K1g, r0g, Kstg, Kbg, pq, MA, Wn,
                      tab, {})
    _PHYSICS[key] = ph
    return ph


# ----------------------------------------------------------------------------- the batch
class PanelBatch:
    """``B`` panels of one configuration as arrays, stepped by one kernel call.

    Parameters
    ----------
    params : EnvParams
    num_envs : int
    parallel : bool, optional
        Step the panels in several threads (default: when ``num_envs > 1``; at most
        ``numba.get_num_threads()``, see :meth:`step`).

    Attributes
    ----------
    X : ndarray, shape (B, 4, N)
        ``q, q', q'', q_s`` per panel.
    SC : ndarray, shape (B, 2 [+ N], n_ep + 1)
        Scenario ``lambda`` and ``T_amb`` at the control instants, then (``disturbance >
        0``) the velocity kick of each interval.
    pan : ndarray, shape (B, N_PAN)
        Temperature, step count, last command, flags, cached static-state key.
    out : ndarray, shape (B, N_OUT)
        Last step's reward, terms and diagnostics (see :data:`INFO_KEYS`).
    obs : ndarray, shape (B, dim), float32
        Last observation.
    """

    def __init__(self, params, num_envs: int, parallel: bool | None = None):
        from .observations import observation_spec
        from .scenarios import make_scenario

        check_engine()
        self.params = params
        self.num_envs = B = int(num_envs)
        if B < 1:
            raise SmahcInputError("num_envs", f"must be >= 1 (got {num_envs})")
        self.physics = ph = load_physics(params)
        self.rom = ph.rom
        self.scenario = make_scenario(params.scenario)
        self.T_ref = ph.T_ref
        if params.lambda_ref is not None:
            self.lambda_ref = float(params.lambda_ref)
        else:
            self.lambda_ref = float(ph.table.at_dT(0.0))
            if not (math.isfinite(self.lambda_ref) and self.lambda_ref > 0):
                raise SmahcInputError("lambda_ref", "the flutter table has no boundary at T_ref; "
                                      "give lambda_ref explicitly")
        if not params.T_max > self.T_ref:
            raise SmahcInputError("T_max", f"must exceed T_ref = {self.T_ref:g} C "
                                  f"(got {params.T_max:g})")
        g = ph.rom.dT_grid
        lo, hi = self.scenario.T_amb_bounds()
        if params.randomization is not None:
            hi += params.randomization.max_T_amb_offset
        for name, T in (("T_max", params.T_max), ("scenario T_amb", lo), ("scenario T_amb", hi),
                        ("T_init", params.T_init)):
            if T is not None and not (g[0] <= T - self.T_ref <= g[-1]):
                raise SmahcInputError(name, f"{T:g} C is outside the ROM's temperature range "
                                      f"[{self.T_ref + g[0]:g}, {self.T_ref + g[-1]:g}] C")
        self.spec = observation_spec(
            ph.rom, params.observation, params.sensors, T_ref=self.T_ref, T_max=params.T_max,
            lambda_ref=self.lambda_ref, velocity_scale=params.velocity_scale,
            obs_clip=params.obs_clip)
        n = ph.N
        self.n_episode = params.episode_steps
        self.W = np.ascontiguousarray(np.vstack([self.spec.S, ph.W_nodes]))
        self.parallel = (B > 1) if parallel is None else bool(parallel)
        self.X = np.zeros((B, 4, n))
        # exogenous inputs per control instant: lambda, T_amb, then the disturbance kicks
        kicks = params.disturbance > 0 or params.excitation is not None
        self.SC = np.zeros((B, 2 + (n if kicks else 0), self.n_episode + 1))
        # v1: the excitation's kick factor and the observation noise (drawn at reset)
        self._exc_L = None
        if params.excitation is not None:
            from .disturbance import excitation_factor

            self._exc_L = excitation_factor(ph.rom.w_nodes, ph.MA[0], params.excitation.rms)
        self.noise = None  # (B, n_episode + 1, dim) float32, added to the observations
        self._noise_std = None
        if params.sensor_noise is not None:
            self.noise = np.zeros((B, self.n_episode + 1, self.spec.dim), dtype=np.float32)
            self._noise_std = self._noise_scales(params.sensor_noise)
        self.pan = np.zeros((B, N_PAN))
        self.out = np.zeros((B, N_OUT))
        self.obs = np.zeros((B, self.spec.dim), dtype=np.float32)
        self.act = np.zeros(B)
        self.prm = self._kernel_params(params, ph)
        n_slots = int(numba.config.NUMBA_NUM_THREADS) if self.parallel else 1
        nf, ni = work_sizes(n, ph.Kstg.shape[1], ph.Kstg.shape[2], params.substeps,
                            max(self.spec.dim, self.spec.n_sensors))
        self._wf = np.zeros((n_slots, nf))
        self._wi = np.zeros((n_slots, ni), dtype=np.int64)
        self._counter = np.zeros(2 * _COUNTER_AT, dtype=np.int64)  # _step's chunk counter
        self._args = (self.X, self.SC, self.pan, self.out, self.obs, ph.T_grid, ph.K1g, ph.r0g,
                      ph.Kstg, ph.Kbg, ph.rom.K2, ph.rom.K3, ph.MA, ph.pq, self.W, ph.tab, self.prm,
                      self._wf, self._wi, self._counter)
        # the whole call of one thread advancing every panel in order (slot 0, one chunk):
        # the unthreaded step, and the single environment's (bound once, no tuple per step)
        self._kernel = _step
        self._serial_args = self._args + (0, B)
        self._Wn_q = ph.W_nodes

    @staticmethod
    def _stepper_defaults(ph) -> dict:
        """Kernel codes of :class:`NewmarkStepper`'s default Newton policy (followed)."""
        from solver.rom import integrator as _it

        st = _it.NewmarkStepper(ph.system, 1.0, n_slots=1)
        return {"mode": _it.JACOBIAN_MODES[st.jacobian], "rho": st.rho,
                "predictor": _it.PREDICTORS[st.predictor],
                "stop": _it.STOP_RULES[st.stop]}

    def _kernel_params(self, p, ph) -> np.ndarray:
        prm = np.zeros(N_PRM)
        prm[PRM_H] = ph.rom.omega0 * p.dt
        prm[PRM_NSUB] = p.substeps
        prm[PRM_TAU] = p.thermal_tau
        prm[PRM_CDT] = p.control_dt
        prm[PRM_TMAX] = p.T_max
        prm[PRM_LIMIT] = p.amplitude_limit
        prm[PRM_WM] = p.reward.motion
        prm[PRM_WH] = p.reward.heating
        prm[PRM_WTERM] = -1.0 if p.reward.termination is None else p.reward.termination
        prm[PRM_NEP] = self.n_episode
        prm[PRM_TREF] = ph.T_ref
        prm[PRM_TOL] = p.newton_tol
        prm[PRM_QSCALE] = 1.0
        prm[PRM_MAXIT] = p.newton_max_iter
        stepper = self._stepper_defaults(ph)
        prm[PRM_MODE] = stepper["mode"]
        prm[PRM_RHO] = stepper["rho"]
        prm[PRM_PRED] = stepper["predictor"]
        prm[PRM_STOP] = stepper["stop"]
        prm[PRM_MU] = ph.rom.mu_over_M
        prm[PRM_STOL] = 1e-10
        prm[PRM_SMAXIT] = 30
        prm[PRM_NS] = self.spec.n_sensors
        prm[PRM_OFLAGS:PRM_OFLAGS + 5] = self.spec.flags
        prm[PRM_OSCALES:PRM_OSCALES + 5] = self.spec.scales
        prm[PRM_DIST] = 1.0 if p.excitation is not None else p.disturbance
        return prm

    def _noise_scales(self, sn) -> np.ndarray:
        """Std of each observation component (observation units), shape (dim,)."""
        from .observations import SC_TSPAN

        sp = self.spec
        std = np.zeros(sp.dim)
        k = 0
        if sp.flags[0]:
            std[:sp.n_sensors] = sn.w
            std[sp.n_sensors:2 * sp.n_sensors] = sn.v
            k = 2 * sp.n_sensors
        self._iT = None
        if sp.flags[1]:
            std[k:k + 2] = sn.T / sp.scales[SC_TSPAN]
            self._iT = k
        return std

    # ---- observation noise (v1) --------------------------------------------------------
    def observed(self, rows=None) -> np.ndarray:
        """The observations the agents see: ``obs`` plus this instant's noise, clipped (a copy).

        ``rows``: panel indices (default all). Without sensor noise, ``obs[rows]`` copied.
        """
        idx = np.arange(self.num_envs) if rows is None else np.asarray(rows, dtype=np.int64)
        o = self.obs[idx]
        if self.noise is None:
            return o.copy()
        k = np.minimum(self.pan[idx, P_K].astype(np.int64), self.n_episode)
        o = o + self.noise[idx, k]
        c = np.float32(self.params.obs_clip)
        return np.clip(o, -c, c, out=o)

    def measured(self, b: int) -> dict:
        """``{"T_measured", "T_amb_measured"}`` of panel ``b`` (deg C; empty without noise)."""
        if self.noise is None or self._iT is None:
            return {}
        from .observations import SC_TSPAN

        k = min(int(self.pan[b, P_K]), self.n_episode)
        span = float(self.spec.scales[SC_TSPAN])
        o = self.out[b]
        return {"T_measured": float(o[O_T]) + float(self.noise[b, k, self._iT]) * span,
                "T_amb_measured": float(o[O_TAMB]) + float(self.noise[b, k, self._iT + 1]) * span}

    # ---- reset ---------------------------------------------------------------------
    def reset_panel(self, b: int, rng: np.random.Generator, options: dict | None = None) -> None:
        """Start a new episode of panel ``b`` from the generator ``rng``.

        Draws, in this order: the scenario trace, then (``randomization``, v1) the episode's
        thermal lag and ``T_amb`` offset, then the perturbation direction
        (standard normal over the modes, scaled so its largest nodal ``|w|/h`` is
        ``perturbation``), then, if ``disturbance > 0``, one velocity kick per control
        interval (standard normal over the modes, scaled so its largest nodal
        ``(dw/dtau)/h`` is ``disturbance``), then (v1) the excitation's kicks and the
        observation noise of every instant (:mod:`smahc_env.disturbance`). ``options`` may
        hold ``scenario``, ``T_init``, ``perturbation`` for this episode.
        """
        from .scenarios import make_scenario

        p = self.params
        opts = options or {}
        unknown = set(opts) - {"scenario", "T_init", "perturbation", "reset_mask"}
        if unknown:
            raise SmahcInputError("options", f"unknown reset option(s) {sorted(unknown)}; known: "
                                  "scenario, T_init, perturbation")
        scen = make_scenario(opts["scenario"]) if "scenario" in opts else self.scenario
        trace = scen.sample(rng, self.n_episode, p.control_dt, self.lambda_ref)
        self.SC[b, 0] = trace.lam
        self.SC[b, 1] = trace.T_amb
        tau = p.thermal_tau
        if p.randomization is not None:  # v1: the episode's lag and T_amb offset
            tau, offset = p.randomization.sample(rng, p.thermal_tau)
            self.SC[b, 1] += offset
        ta0, lam0 = float(self.SC[b, 1, 0]), float(trace.lam[0])
        T_init = opts.get("T_init", p.T_init)
        T0 = ta0 if T_init is None else max(real_number("T_init", T_init), ta0)
        dT0 = T0 - self.T_ref
        qs, ok = self.physics.static_state(dT0, lam0)
        pert = real_number("perturbation", opts.get("perturbation", p.perturbation),
                           nonnegative=True)
        if pert > p.amplitude_limit:
            raise SmahcInputError("perturbation", f"must be <= amplitude_limit = "
                                  f"{p.amplitude_limit:g} (got {pert:g})")
        if abs(T0) > MAX_ABS_DT:
            raise SmahcInputError("T_init", f"must be within +-{MAX_ABS_DT:g} C (got {T0:g})")
        n = self.physics.N
        u = rng.standard_normal(n)
        wmax = float(np.max(np.abs(self._Wn_q @ u)))
        q = qs + (pert / wmax) * u if (pert > 0 and wmax > 0) else qs.copy()
        v = np.zeros(n)
        if p.disturbance > 0:
            # kick k: standard normal over the modes, scaled to a largest nodal
            # (dw/dtau)/h of `disturbance`
            U = rng.standard_normal((self.n_episode, n))
            vmax = np.max(np.abs(U @ self._Wn_q.T), axis=1)
            vmax[vmax == 0.0] = 1.0
            self.SC[b, 2:, :self.n_episode] = (U * (p.disturbance / vmax)[:, None]).T
        if p.excitation is not None:
            from .disturbance import sample_excitation

            self.SC[b, 2:, :self.n_episode] = sample_excitation(
                rng, self._exc_L, self.n_episode, p.excitation.correlation).T
        if self.noise is not None:
            self.noise[b] = (rng.standard_normal((self.n_episode + 1, self.spec.dim))
                             * self._noise_std).astype(np.float32)
        R = self.rom.force(q, dT0, lam0)
        acc = -np.linalg.solve(self.physics.MA[0], R)
        self.X[b, 0] = q
        self.X[b, 1] = v
        self.X[b, 2] = acc
        self.X[b, 3] = qs
        self.pan[b] = (T0, 0.0, T0, 0.0, 0.0, dT0, lam0, tau)
        lcr = float(self.physics.table.at_dT(dT0))
        margin = lcr / lam0 if lam0 > 0 else (math.inf if lcr == lcr else math.nan)
        o = self.out[b]
        o[:] = 0.0
        o[O_T] = T0
        o[O_TCMD] = T0
        o[O_TAMB] = ta0
        o[O_LAM] = lam0
        o[O_LAMCR] = lcr
        o[O_MARGIN] = margin
        o[O_AMPLITUDE] = float(np.max(np.abs(self._Wn_q @ q)))
        o[O_STATIC] = 0.0 if ok else 1.0
        if not _observe(self.obs[b], q, v, self.W[:self.spec.n_sensors], T0, ta0, lam0, 0.0,
                        self.prm):
            raise SmahcInputError("reset", "the initial state is not finite")

    # ---- step ----------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> None:
        """Advance every panel (``pan[:, P_SKIP] == 0``) one control interval.

        Threaded (``parallel``): ``numba.get_num_threads()`` threads at most (one per work
        slot, the calling one and a shared pool's, :func:`solver.rom.integrator.run_chunks`),
        taking about :data:`CHUNKS_PER_THREAD` chunks of panels each from :func:`_step`'s
        counter.
        """
        B = self.num_envs
        nth = max(1, min(B, numba.get_num_threads(), self._wf.shape[0])) if self.parallel else 1
        if nth == 1:
            _step(actions, *self._serial_args)
            return
        size = max(1, B // (CHUNKS_PER_THREAD * nth))
        args = self._args
        self._counter[_COUNTER_AT] = 0

        def chunk(s):
            _step(actions, *args, s, size)

        run_chunks(chunk, nth)

    # ---- info ----------------------------------------------------------------------
    def info(self, b: int) -> dict:
        """The info dict of panel ``b`` (new objects every call)."""
        d = info_dict(self.out[b].tolist())
        if self.noise is not None:
            d.update(self.measured(b))
        return d

    def info_batch(self) -> dict:
        """Vector info: ``{key: array (B,)}`` and Gymnasium's ``_key`` masks (new arrays)."""
        out = self.out
        B = out.shape[0]
        cols = out[:, :N_INFO].T.copy()
        masks = np.ones((N_INFO + 3, B), dtype=bool)
        d = dict(zip(_INFO_BATCH_KEYS, (*cols, *masks[:N_INFO]), strict=True))
        st = out[:, O_STATUS]
        mg = out[:, O_MARGIN]
        # regime code: 0 stable, 1 flutter, 2 unknown (NaN margin), 3 diverged
        code = (mg < 1.0).view(np.int8)
        code[np.isnan(mg)] = 2
        bad = st != 0.0
        code[bad] = 3
        d["regime"] = _REGIMES[code]
        d["_regime"] = masks[N_INFO]
        if bad.any():
            d["integration_status"] = _STATUS_OBJ[st.astype(np.int64)]
        else:
            d["integration_status"] = np.full(B, "ok", dtype=object)
        d["_integration_status"] = masks[N_INFO + 1]
        d["static_converged"] = out[:, O_STATIC] == 0.0
        d["_static_converged"] = masks[N_INFO + 2]
        if self.noise is not None and self._iT is not None:
            from .observations import SC_TSPAN

            k = np.minimum(self.pan[:, P_K].astype(np.int64), self.n_episode)
            span = float(self.spec.scales[SC_TSPAN])
            nz = self.noise[np.arange(B), k]
            d["T_measured"] = out[:, O_T] + nz[:, self._iT].astype(np.float64) * span
            d["T_amb_measured"] = out[:, O_TAMB] + nz[:, self._iT + 1].astype(np.float64) * span
            d["_T_measured"] = masks[N_INFO]
            d["_T_amb_measured"] = masks[N_INFO]
        return d

    def deflection(self, b: int) -> np.ndarray:
        """``w/h`` at the FE nodes of panel ``b``, shape (ny + 1, nx + 1)."""
        return self.rom.deflection_over_h(self.X[b, 0])


#: the small panel :func:`warm_kernels` builds (the kernels' argument types do not depend on
#: the mesh, the number of modes or the scenario)
WARM_UP_PARAMS = {"config_overrides": {"mesh.nx": 4, "mesh.ny": 4},
                  "table": {"dT": (0.0, 10.0, 20.0)}, "T_max": 41.0, "episode_time": 0.05,
                  "cache": False}


def warm_kernels() -> None:
    """Compile (or load from numba's cache) the environments' kernels.

    Builds a 4 x 4 panel in memory (:data:`WARM_UP_PARAMS`; no ROM or table written to
    disk), then resets and steps a batch of one (the single environment's call) and a
    threaded batch of 4; the same kernel, :func:`_step`, serves both, and
    :meth:`PanelPhysics.static_state`'s static Newton runs at reset. ``smahc compile``
    runs this after the Newmark engines (:func:`solver.rom.precompile.precompile`), whose
    serial kernel the step calls.
    """
    from .params import make_params

    params = make_params(**WARM_UP_PARAMS)
    rng = np.random.default_rng(0)
    for B, parallel in ((1, False), (4, True)):
        batch = PanelBatch(params, B, parallel=parallel)
        for b in range(B):
            batch.reset_panel(b, rng)
        batch.step(np.zeros(B))


# ----------------------------------------------------------------------------- vector env
def _vector_env_base():
    import gymnasium as gym  # noqa: F401  (keeps the import local to the env classes)
    from gymnasium.vector import VectorEnv

    return VectorEnv


class PanelFlutterVectorEnv(_vector_env_base()):
    """Native vector environment of ``smahc/PanelFlutter-v0`` (batched Newmark kernel).

    Created by ``gym.make_vec("smahc/PanelFlutter-v0", num_envs=N,
    vectorization_mode="vector_entry_point", **kwargs)`` or directly. Sub-environment
    ``i`` is :class:`smahc_env.env.PanelFlutterEnv` with the same keyword arguments,
    reset with seed ``seed + i``: observations, rewards, terminations, truncations and
    infos agree bit for bit (the same kernel arithmetic per panel).

    Parameters
    ----------
    num_envs : int
    render_mode : {None, "rgb_array"}
        ``render()`` returns a tuple of ``num_envs`` images.
    autoreset_mode : gymnasium.vector.AutoresetMode or str
        ``NEXT_STEP`` (default, Gymnasium's convention: the step after an episode ends
        resets that sub-environment, with reward 0), ``SAME_STEP`` (reset at once; the
        final observation and info are in ``info["final_obs"]`` / ``info["final_info"]``),
        or ``DISABLED`` (reset with ``options={"reset_mask": mask}``).
    max_episode_steps : int, optional
        Truncate episodes after that many steps (at most the scenario's length,
        ``episode_time / control_dt``); ``gym.make_vec`` passes the registered value.
    parallel : bool, optional
        Step in several threads (default when ``num_envs > 1``; see
        :meth:`PanelBatch.step`).
    **kwargs
        Environment parameters (:func:`smahc_env.params.make_params`).

    Attributes
    ----------
    num_envs, single_observation_space, single_action_space, observation_space,
    action_space, metadata (``autoreset_mode``, ``render_modes``, ``render_fps``)
    step_time : float
        Wall time spent in :meth:`step` (s), for benchmarks.
    """

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode=None, max_episode_steps: int | None = None,
                 parallel: bool | None = None, **kwargs):
        from gymnasium import spaces
        from gymnasium.vector import AutoresetMode
        from gymnasium.vector.utils import batch_space

        from .params import make_params

        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) \
                or num_envs < 1:
            raise SmahcInputError("num_envs", f"must be a positive integer (got {num_envs!r})")
        self._autoreset_modes = AutoresetMode  # the enum, for step() (no import per step)
        mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else autoreset_mode
        if isinstance(mode, str):
            try:
                mode = AutoresetMode(mode)
            except ValueError:
                try:
                    mode = AutoresetMode[mode.upper()]
                except KeyError:
                    raise SmahcInputError("autoreset_mode", f"unknown mode {autoreset_mode!r}; "
                                          "use NEXT_STEP, SAME_STEP or DISABLED") from None
        if not isinstance(mode, AutoresetMode):
            raise SmahcInputError("autoreset_mode", f"unknown mode {autoreset_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise SmahcInputError("render_mode", f"must be None or 'rgb_array' (got "
                                  f"{render_mode!r})")
        self.params = make_params(**kwargs)
        self.core = PanelBatch(self.params, int(num_envs), parallel)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {"render_modes": ["rgb_array"], "autoreset_mode": mode,
                         "render_fps": int(round(1.0 / self.params.control_dt))}
        self.max_episode_steps = self.core.n_episode
        if max_episode_steps is not None:
            m = int(max_episode_steps)
            if m < 1:
                raise SmahcInputError("max_episode_steps",
                                      f"must be >= 1 (got {max_episode_steps})")
            self.max_episode_steps = min(m, self.core.n_episode)
        self.core.prm[PRM_NEP] = self.max_episode_steps
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.single_observation_space = self.core.spec.space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list = [None] * self.num_envs
        self._seeds: list = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._act = np.zeros(self.num_envs)
        self._renderer = None
        self._reset_called = False
        self.step_time = 0.0

    # ---- seeding -------------------------------------------------------------------
    @property
    def np_random(self) -> tuple:
        """Generators of the sub-environments."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple:
        return tuple(self._seeds)

    def _rng(self, i):
        if self._rngs[i] is None:
            from gymnasium.utils import seeding

            self._rngs[i], self._seeds[i] = seeding.np_random()
        return self._rngs[i]

    def _seed(self, i, seed):
        from gymnasium.utils import seeding

        self._rngs[i], self._seeds[i] = seeding.np_random(seed)

    # ---- API -----------------------------------------------------------------------
    def reset(self, *, seed=None, options: dict | None = None):
        """Reset sub-environments; ``seed`` an int (``seed + i``), a list, or None.

        ``options["reset_mask"]`` (bool array) resets only those sub-environments; the
        other options (``scenario``, ``T_init``, ``perturbation``) apply to each reset.
        """
        B = self.num_envs
        if seed is None:
            seeds = [None] * B
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise SmahcInputError("seed", f"a list of seeds needs {B} entries (got "
                                      f"{len(seeds)})")
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(B, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (B,) or mask.dtype != np.bool_ or not mask.any():
                raise SmahcInputError("options.reset_mask", f"must be a bool array of shape "
                                      f"({B},) with at least one True")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._seed(i, seeds[i])
            self.core.reset_panel(int(i), self._rng(int(i)), opts)
            self.core.pan[i, P_SKIP] = 0.0
        self._autoreset[mask] = False
        self._reset_called = True
        info = self.core.info_batch()
        if not mask.all():
            for k in list(info):
                if k.startswith("_"):
                    info[k] = mask.copy()
        return self.core.observed(), info

    def _actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        if a.size != self.num_envs:
            raise SmahcInputError("actions", f"expected shape ({self.num_envs}, 1), got "
                                  f"{np.shape(actions)}")
        a = a.reshape(self.num_envs)
        if not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise SmahcInputError("action", f"must be finite (sub-environment {i} got {a[i]})")
        return np.clip(a, -1.0, 1.0, out=self._act)

    def step(self, actions):
        """Step every sub-environment (autoreset per ``metadata["autoreset_mode"]``)."""
        AutoresetMode = self._autoreset_modes
        t0 = time.perf_counter()
        if not self._reset_called:
            raise SmahcInputError("step", "call reset() before step()")
        act = self._actions(actions)
        core = self.core
        mode = self.autoreset_mode
        reset_now = None
        if mode == AutoresetMode.NEXT_STEP and self._autoreset.any():
            reset_now = np.flatnonzero(self._autoreset)
            for i in reset_now:
                core.reset_panel(int(i), self._rng(int(i)))
                core.pan[i, P_SKIP] = 1.0
        elif mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise SmahcInputError("step", "autoreset is disabled and some sub-environments "
                                  "have ended: reset them with options={'reset_mask': mask}")
        core.step(act)
        if reset_now is not None:
            core.pan[reset_now, P_SKIP] = 0.0
        out = core.out
        rewards = out[:, O_REWARD].copy()
        terminated = out[:, O_TERMINATED] != 0.0
        truncated = out[:, O_TRUNCATED] != 0.0
        if reset_now is not None:
            rewards[reset_now] = 0.0
            terminated[reset_now] = False
            truncated[reset_now] = False
        done = terminated | truncated
        obs = core.observed()
        if mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = obs[i].copy()
            final_info = core.info_batch()
            for k in list(final_info):
                if k.startswith("_"):
                    final_info[k] = done.copy()
            for i in idx:
                core.reset_panel(int(i), self._rng(int(i)))
            obs[idx] = core.observed(idx)
            info = core.info_batch()
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
            self._autoreset[:] = False
        else:
            info = core.info_batch()
            self._autoreset = done.copy()
        self.step_time += time.perf_counter() - t0
        return obs, rewards, terminated, truncated, info

    def render(self):
        """A tuple of ``num_envs`` images (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from .render import PanelRenderer

        if self._renderer is None:
            self._renderer = PanelRenderer.for_rom(self.core.rom)
        return tuple(self._renderer.draw_panel(self.core, i) for i in range(self.num_envs))

    def close_extras(self, **kwargs):
        self._renderer = None
