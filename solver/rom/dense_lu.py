"""Dense LU with partial pivoting, in place, for the Newmark kernels (numba).

Contract
--------
:func:`lu_factor` factorises an ``(n, n)`` matrix in place (LAPACK ``getrf`` convention:
row swaps in ``piv``, reciprocal pivots in ``dinv``) and returns a status code of
:mod:`solver.rom.codes` (``STATUS_NEWTON`` for an exactly singular matrix,
``STATUS_NONFINITE`` for a non-finite pivot); :func:`lu_solve` (``inline="always"``)
solves in place from its output; :func:`lu_inverse_transposed` forms ``A^{-T}`` and its
row sums with the same operations, in the same order, as :func:`lu_solve` on each column
of the identity. Nothing allocates (the kernels never allocate in their step loops).

Why a module of its own: plain linear algebra, with no knowledge of the ROM; the serial
kernel (:func:`solver.rom.newmark.panels_run`, through its inline twin of
:func:`lu_factor`), the linearised predictor's setup and the environment's kernel share it.
"""

from __future__ import annotations

import math
from pathlib import Path

from numba import njit, uintp

from solver.rom import codes as _codes
from solver.rom.codes import STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK
from solver.rom.kernel_cache import flush_if_stale

__all__ = ["lu_factor", "lu_inverse_transposed", "lu_solve"]


@njit(cache=True)
def lu_factor(A, piv, dinv):
    """In-place LU factorisation with partial pivoting (LAPACK ``getrf`` convention).

    Parameters
    ----------
    A : ndarray (n, n), in/out
        The matrix; on exit L (strict lower, unit diagonal) and U (upper).
    piv : ndarray (n,) int64, out
        Row swapped with row ``k`` at step ``k``.
    dinv : ndarray (n,), out
        ``1 / U[k, k]``.

    Returns
    -------
    status : int
        ``STATUS_OK``, ``STATUS_NEWTON`` (zero pivot: singular) or ``STATUS_NONFINITE``.
    """
    n = A.shape[0]
    for k in range(n):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            t = abs(A[i, k])
            if t > amax:
                amax = t
                p = i
        piv[k] = p
        if not math.isfinite(amax):
            return STATUS_NONFINITE
        if amax == 0.0:
            return STATUS_NEWTON
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
        d = 1.0 / A[k, k]
        dinv[k] = d
        ku = uintp(k)  # unsigned indices: no negative-index wraparound code in the loop
        for i in range(k + 1, n):
            iu = uintp(i)
            lik = A[iu, ku] * d
            A[iu, ku] = lik
            for j in range(k + 1, n):
                ju = uintp(j)
                A[iu, ju] -= lik * A[ku, ju]
    return STATUS_OK


@njit(cache=True, inline="always")
def lu_solve(LU, piv, dinv, b):
    """Solve ``A x = b`` in place from :func:`lu_factor` output.

    Parameters
    ----------
    LU : ndarray (n, n)
    piv : ndarray (n,) int64
    dinv : ndarray (n,)
    b : ndarray (n,), in/out
        Right-hand side; the solution on exit.
    """
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(n):
        iu = uintp(i)
        s = b[iu]
        for j in range(i):
            ju = uintp(j)
            s -= LU[iu, ju] * b[ju]
        b[iu] = s
    for i in range(n - 1, -1, -1):
        iu = uintp(i)
        s = b[iu]
        for j in range(i + 1, n):
            ju = uintp(j)
            s -= LU[iu, ju] * b[ju]
        b[iu] = s * dinv[iu]


@njit(cache=True)
def lu_inverse_transposed(LU, piv, dinv, X, rowsum):
    """``X = (A^-1)^T`` from :func:`lu_factor` output, and the absolute row sums of
    ``A^-1`` (``max(rowsum) = ||A^-1||_inf``).

    All N right-hand sides of ``A X = I`` are carried together, so each substitution step
    is one AXPY over a row of ``X`` (vectorised). Every column of ``X`` sees exactly the
    operations of :func:`lu_solve` on that column of the identity, in the same order: the
    result equals N calls of it bit for bit, at a fraction of the latency.

    Parameters
    ----------
    LU, piv, dinv :
        From :func:`lu_factor` (n, n), (n,), (n,).
    X : ndarray (n, n), out
        ``(A^-1)^T`` (built as ``A^-1``, transposed in place at the end).
    rowsum : ndarray (n,), out
    """
    n = LU.shape[0]
    for i in range(n):
        for j in range(n):
            X[i, j] = 0.0
        X[i, i] = 1.0
    for k in range(n):  # the row swaps of P
        p = piv[k]
        if p != k:
            for j in range(n):
                t = X[k, j]
                X[k, j] = X[p, j]
                X[p, j] = t
    for i in range(n):  # forward: L Y = P I
        iu = uintp(i)
        xi = X[iu]
        for j in range(i):
            ju = uintp(j)
            lij = LU[iu, ju]
            xj = X[ju]
            for c in range(n):
                xi[c] -= lij * xj[c]
    for i in range(n - 1, -1, -1):  # back: U X = Y
        iu = uintp(i)
        xi = X[iu]
        for j in range(i + 1, n):
            ju = uintp(j)
            uij = LU[iu, ju]
            xj = X[ju]
            for c in range(n):
                xi[c] -= uij * xj[c]
        d = dinv[iu]
        s = 0.0
        for c in range(n):
            xi[c] *= d
            s += abs(xi[c])
        rowsum[iu] = s
    for i in range(n):
        for j in range(i + 1, n):
            t = X[i, j]
            X[i, j] = X[j, i]
            X[j, i] = t

# the kernels read the codes of solver.rom.codes, a change of which numba's cache would not
# see (it keys on this file only)
flush_if_stale((lu_factor, lu_solve, lu_inverse_transposed), (Path(_codes.__file__),),
               "solver_rom_dense_lu.deps")
