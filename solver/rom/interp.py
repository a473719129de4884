"""Temperature interpolation of the ROM's coefficients for the Newmark kernels (numba).

Contract
--------
:func:`locate` finds the grid interval and weight of a temperature (clamped to the grid's
ends, with a flag); :func:`linear_coefficients` interpolates one panel's linear terms for
one call (the transposed iteration matrix ``A_0^T`` of ``a0 M + K_l``, ``K_l^T`` and
``f_0``); :func:`interpolate_packed` interpolates the packed cubic coefficients ``Kst``;
:func:`panel_coefficients` does both. Linear in ``T`` between grid nodes (formulation
sec. 7); outputs are written into preallocated arrays.

Why a module of its own: this is the per-call setup, once a call and not per step, shared
by the serial kernel (:func:`solver.rom.newmark.panels_run`), the lane kernel
(:func:`solver.rom.lanes.lanes_run`), the wrappers (:mod:`solver.rom.integrator`) and the
environment's kernel (:func:`locate`); the kernels call it as plain (not inlined)
functions, compiled once.
"""

from __future__ import annotations

from numba import njit

__all__ = ["interpolate_packed", "linear_coefficients", "locate", "panel_coefficients"]


@njit(cache=True)
def locate(T_grid, T):
    """Interval and weight for linear interpolation in a temperature grid, clamped.

    Parameters
    ----------
    T_grid : ndarray, shape (nT,)
        Strictly increasing temperatures (deg C).
    T : float
        Temperature (deg C).

    Returns
    -------
    idx : int
        Lower node, ``0 <= idx <= nT - 2`` (0 when ``nT == 1``).
    theta : float
        Weight of node ``idx + 1`` in ``[0, 1]``: coefficient ``= (1 - theta) C[idx] +
        theta C[idx + 1]`` (exactly ``C[idx]`` when ``theta == 0``).
    clamped : int
        1 when ``T`` lies outside ``[T_grid[0], T_grid[-1]]`` and was clamped, else 0.
    """
    nT = T_grid.shape[0]
    if nT == 1:
        return 0, 0.0, 0 if T == T_grid[0] else 1
    if T <= T_grid[0]:
        return 0, 0.0, 0 if T == T_grid[0] else 1
    if T >= T_grid[nT - 1]:
        return nT - 2, 1.0, 0 if T == T_grid[nT - 1] else 1
    lo = 0
    hi = nT - 1
    while hi - lo > 1:  # bisection: T_grid[lo] <= T < T_grid[hi]
        mid = (lo + hi) // 2
        if T_grid[mid] <= T:
            lo = mid
        else:
            hi = mid
    theta = (T - T_grid[lo]) / (T_grid[lo + 1] - T_grid[lo])
    return lo, theta, 0


@njit(cache=True)
def linear_coefficients(T, lam, c, h, T_grid, K1g, r0g, M, Aq, pq, A0T, KlT, f0):
    """Interpolate the linear coefficients of one panel for one call (not per step).

    Parameters
    ----------
    T, lam, c, h : float
        Temperature (deg C), dynamic pressure :math:`\\lambda`, damping :math:`c`, step
        :math:`h = \\Delta\\tau` (``h > 0``; ``h`` and ``c`` only enter ``A0T``).
    T_grid : ndarray (nT,)
    K1g : ndarray (nT, N, N)
    r0g : ndarray (nT, N)
    M, Aq : ndarray (N, N)
    pq : ndarray (N,)
    A0T : ndarray (N, N), out
        Transpose of the linear iteration matrix ``a0 M + K_l``, ``a0 = 4/h^2 + 2c/h``.
    KlT : ndarray (N, N), out
        Transpose of :math:`K_l = K_1(T) + \\lambda A_q`.
    f0 : ndarray (N,), out
        :math:`r_0(T) + \\lambda p_q`.

    Returns
    -------
    idx, theta, clamped :
        As :func:`locate` returns them (for :func:`interpolate_packed`).
    """
    idx, theta, clamped = locate(T_grid, T)
    n = M.shape[0]
    # K1 and M are exactly symmetric (CubicSystem symmetrizes them): row j of K1^T and M^T
    # is row j of K1 and M, read contiguously; only A_q (not symmetric) is read by columns
    a0 = 4.0 / (h * h) + 2.0 * c / h
    if T_grid.shape[0] == 1 or theta == 0.0:
        for i in range(n):
            f0[i] = r0g[idx, i] + lam * pq[i]
        for j in range(n):
            k1 = K1g[idx, j]
            kl = KlT[j]
            for i in range(n):
                kl[i] = k1[i] + lam * Aq[i, j]
    else:
        w0 = 1.0 - theta
        w1 = theta
        for i in range(n):
            f0[i] = (w0 * r0g[idx, i] + w1 * r0g[idx + 1, i]) + lam * pq[i]
        for j in range(n):
            k0 = K1g[idx, j]
            k1 = K1g[idx + 1, j]
            kl = KlT[j]
            for i in range(n):
                kl[i] = (w0 * k0[i] + w1 * k1[i]) + lam * Aq[i, j]
    for j in range(n):
        mj = M[j]
        kl = KlT[j]
        a0r = A0T[j]
        for i in range(n):
            a0r[i] = a0 * mj[i] + kl[i]
    return idx, theta, clamped


@njit(cache=True)
def interpolate_packed(idx, theta, Kstg, Kst):
    """``Kst = (1 - theta) Kstg[idx] + theta Kstg[idx + 1]`` (exactly ``Kstg[idx]`` when
    ``theta == 0``): the packed quadratic and cubic coefficients at one temperature.

    Parameters
    ----------
    idx, theta :
        From :func:`locate`.
    Kstg : ndarray (nT, N + P, Pp)
    Kst : ndarray (N + P, Pp), out
    """
    nr = Kst.shape[0]
    npair = Kst.shape[1]
    if Kstg.shape[0] == 1 or theta == 0.0:
        for r in range(nr):
            for p in range(npair):
                Kst[r, p] = Kstg[idx, r, p]
    else:
        w0 = 1.0 - theta
        w1 = theta
        for r in range(nr):
            for p in range(npair):
                Kst[r, p] = w0 * Kstg[idx, r, p] + w1 * Kstg[idx + 1, r, p]


@njit(cache=True)
def panel_coefficients(T, lam, c, h, T_grid, K1g, r0g, Kstg, M, Aq, pq, Kst, A0T, KlT, f0):
    """Interpolate and pack all the coefficients of one panel at once
    (:func:`linear_coefficients` and :func:`interpolate_packed`).

    Parameters
    ----------
    T, lam, c, h, T_grid, K1g, r0g, M, Aq, pq, A0T, KlT, f0 :
        See :func:`linear_coefficients`.
    Kstg : ndarray (nT, N + P, Pp)
        Packed quadratic (rows ``0..N-1``) and cubic (rows ``N..``) coefficients, columns
        zero-padded to ``Pp >= P``.
    Kst : ndarray (N + P, Pp), out
        Interpolated packed coefficients.

    Returns
    -------
    clamped : int
        1 if ``T`` was outside the grid (clamped to the nearest end).
    """
    idx, theta, clamped = linear_coefficients(T, lam, c, h, T_grid, K1g, r0g, M, Aq, pq,
                                              A0T, KlT, f0)
    interpolate_packed(idx, theta, Kstg, Kst)
    return clamped
