r"""The packed cubic product of the Newmark kernels (numba): ``E(q)``, Jacobian, residual.

Contract
--------
With the interpolated packed coefficients ``Kst`` (``(N + P, Pp)``, the layout of
:mod:`solver.rom.newmark`, "Packed form"), :func:`packed_E` forms the packed
:math:`E(q) = G_2(q) + G_3(q)` and :math:`G_2(q)` in one pass; :func:`_assemble_jacobian`
the Newton iteration matrix ``A_0 + unpack(3 E - G_2)``; :func:`_residual`
(``inline="always"``) ``R = d + A_0 u + unpack(E) q``; :func:`nonlinear_force` the
restoring force :math:`r_{nl}(q) = K_2(q, q) + K_3(q, q, q)`. :func:`_accumulate_rows`
(``inline="always"``) is their row kernel, with a fixed summation order (deterministic).
All write into preallocated outputs. The serial kernel calls inline twins of
:func:`packed_E` and :func:`_assemble_jacobian` (made in :mod:`solver.rom.newmark` from
these functions' Python source); the wrappers (:mod:`solver.rom.integrator`) call
:func:`nonlinear_force`.

Why a module of its own: this is the cubic term's arithmetic, the hot loop of every
nonlinear step, separate from the time stepping that calls it (the Newton iteration and the
step acceptance in :func:`solver.rom.newmark.panels_run`).
"""

from __future__ import annotations

from numba import njit, uintp

__all__ = ["nonlinear_force", "packed_E"]


@njit(cache=True, inline="always")
def _accumulate_rows(K, x, r0, r1, y):
    """``y += K[r0:r1].T @ x[r0:r1]``, eight then four rows per pass (one load and store of
    ``y`` per pass; fixed summation order: deterministic)."""
    npair = K.shape[1]
    r = r0
    while r + 8 <= r1:
        x0 = x[r]
        x1 = x[r + 1]
        x2 = x[r + 2]
        x3 = x[r + 3]
        x4 = x[r + 4]
        x5 = x[r + 5]
        x6 = x[r + 6]
        x7 = x[r + 7]
        k0 = K[r]
        k1 = K[r + 1]
        k2 = K[r + 2]
        k3 = K[r + 3]
        k4 = K[r + 4]
        k5 = K[r + 5]
        k6 = K[r + 6]
        k7 = K[r + 7]
        for p in range(npair):
            y[p] += (((k0[p] * x0 + k1[p] * x1) + (k2[p] * x2 + k3[p] * x3))
                     + ((k4[p] * x4 + k5[p] * x5) + (k6[p] * x6 + k7[p] * x7)))
        r += 8
    while r + 4 <= r1:
        x0 = x[r]
        x1 = x[r + 1]
        x2 = x[r + 2]
        x3 = x[r + 3]
        k0 = K[r]
        k1 = K[r + 1]
        k2 = K[r + 2]
        k3 = K[r + 3]
        for p in range(npair):
            y[p] += (k0[p] * x0 + k1[p] * x1) + (k2[p] * x2 + k3[p] * x3)
        r += 4
    while r < r1:
        xr = x[r]
        kr = K[r]
        for p in range(npair):
            y[p] += kr[p] * xr
        r += 1


@njit(cache=True)
def packed_E(Kst, q, x, E, g2):
    """Packed :math:`E(q) = G_2(q) + G_3(q)` and :math:`G_2(q)`, one pass.

    ``G_2`` is always kept (a copy of ``Pp`` values): a flag for it, passed as a constant by
    some callers, made numba compile one specialisation per literal value (4-5 s each).

    Parameters
    ----------
    Kst : ndarray (N + P, Pp)
        Interpolated packed coefficients (``Pp >= P`` padded columns).
    q : ndarray (N,)
    x : ndarray (>= N + P,), work
        ``[q ; q_j q_k (j <= k)]``.
    E : ndarray (>= Pp,), out
        Unique entries ``(i <= l)`` of :math:`E(q)` (then zeros in the padding).
    g2 : ndarray (>= Pp,), out
        Unique entries of :math:`G_2(q) = K_2(q, .)`.
    """
    n = q.shape[0]
    nr = Kst.shape[0]
    npair = Kst.shape[1]
    for j in range(n):
        x[j] = q[j]
    m = n
    for j in range(n):
        qj = q[j]
        for k in range(j, n):
            x[m] = qj * q[k]
            m += 1
    for p in range(npair):
        E[p] = 0.0
    _accumulate_rows(Kst, x, 0, n, E)
    for p in range(npair):
        g2[p] = E[p]
    _accumulate_rows(Kst, x, n, nr, E)


@njit(cache=True)
def _assemble_jacobian(A0T, E, g2, J):
    """``J = A0T.T + unpack(3 E - G2)`` (N, N): the Newton iteration matrix."""
    n = A0T.shape[0]
    for i in range(n):
        for j in range(n):
            J[i, j] = A0T[j, i]
    p = 0
    for i in range(n):
        for l in range(i, n):
            e = 3.0 * E[p] - g2[p]
            J[i, l] += e
            if l != i:
                J[l, i] += e
            p += 1


@njit(cache=True, inline="always")
def _residual(A0T, d, E, u, q, R):
    """``R = d + A0T.T u + unpack(E) q`` (N,)."""
    n = A0T.shape[0]
    for i in range(n):
        R[i] = d[i]
    for l in range(n):
        ul = u[l]
        row = A0T[l]
        for i in range(n):
            R[i] += row[i] * ul
    p0 = 0
    for i in range(n):
        qi = q[i]
        s = E[p0] * qi
        for l in range(i + 1, n):
            lu = uintp(l)
            e = E[uintp(p0 + l - i)]
            s += e * q[lu]
            R[lu] += e * qi
        R[i] += s
        p0 += n - i


@njit(cache=True)
def nonlinear_force(Kst, A0T, q, x, E, g2, zero, out):
    """Nonlinear restoring force :math:`r_{nl}(q) = E(q) q = K_2(q, q) + K_3(q, q, q)`.

    Parameters
    ----------
    Kst : ndarray (N + P, Pp)
        Interpolated packed coefficients (:func:`interpolate_packed`).
    A0T : ndarray (N, N)
        Any finite matrix: the kernels' residual adds ``A0T.T @ zero`` (zero).
    q : ndarray (N,)
    x, E, g2 : ndarray (>= max(N + P, Pp),), work and out
        As :func:`packed_E`: on exit ``E`` and ``g2`` hold :math:`E(q)` and :math:`G_2(q)`.
    zero : ndarray (N,), work
        Zeroed.
    out : ndarray (N,), out
        :math:`r_{nl}(q)`.
    """
    packed_E(Kst, q, x, E, g2)
    for i in range(zero.shape[0]):
        zero[i] = 0.0
    _residual(A0T, zero, E, zero, q, out)
