r"""Numba kernels: Newmark average acceleration for the exact cubic reduced-order model.

The reduced equation of motion of one panel (formulation sec. 7, Eq. 15 in modal
coordinates), in nondimensional time :math:`\tau = \omega_0 t`, is

.. math::

    M q'' + c M q' + r(q) = 0, \qquad
    r(q) = f_0 + K_l q + K_2(q, q) + K_3(q, q, q),

with :math:`K_l = K_1(T) + \lambda A_q`, :math:`f_0 = r_0(T) + \lambda p_q` and
:math:`c = g_a = \sqrt{\lambda \mu / M}` (or any :math:`c \ge 0`).

Symbols
-------
==============  ===========================================================
``q``           modal coordinates :math:`q` (N,), nondimensional
``v``, ``a``    :math:`q' = dq/d\tau`, :math:`q'' = d^2q/d\tau^2` (N,)
``M``           reduced mass matrix :math:`M_q` (N, N), symmetric positive definite
``Aq``, ``pq``  aerodynamic stiffness :math:`A_q` (N, N, not symmetric) and load :math:`p_q`
``K1``          structural stiffness :math:`K_1(T)` (N, N), symmetric
``K2``, ``K3``  quadratic / cubic stiffness tensors, fully symmetric
``r0``          structural load :math:`r_0(T)` (N,), thermal
``lam``         nondimensional dynamic pressure :math:`\lambda`
``c``           damping coefficient, :math:`g_a` (nondimensional)
``h``           time step :math:`\Delta\tau` (nondimensional; :math:`\Delta t = h/\omega_0`)
``T``           temperature (deg C), interpolated linearly in ``T_grid``
==============  ===========================================================

Packed form (the speed trick)
-----------------------------
Because :math:`K_2` and :math:`K_3` are fully symmetric, both the restoring force and its
Jacobian follow from one symmetric N x N matrix per state,

.. math::

    E(q)_{il} = G_2(q)_{il} + G_3(q)_{il}, \quad
    G_2(q)_{il} = \sum_j K_{2,ilj} q_j, \quad
    G_3(q)_{il} = \sum_{jk} K_{3,iljk} q_j q_k,

    K_2(q,q) + K_3(q,q,q) = E(q) q, \qquad
    \partial r / \partial q = K_l + 2 G_2 + 3 G_3 = K_l + 3 E - G_2 .

Only the :math:`P = N(N+1)/2` unique pairs :math:`(i \le l)` of ``E`` are computed, as one
matrix-vector product ``E = Kst.T @ x`` with ``x = [q_j ; q_j q_k (j <= k)]`` (length
``N + P``) and ``Kst`` (N + P, Pp) the packed, temperature-interpolated coefficients (the
factor 2 of the off-diagonal pairs folded into ``Kst``; columns zero-padded to a multiple of 4,
``Pp``, so the vector loop has no scalar remainder). The product is written as AXPY
loops over contiguous rows, which LLVM vectorizes without reassociation, so results are
bit-reproducible. This is exact algebra (no truncation); cost ``P (N + P)`` multiply-adds
against ``N^4 + N^3`` for the dense tensors.

Newmark average acceleration (beta = 1/4, gamma = 1/2)
------------------------------------------------------
The unknown of a step is the increment ``u = q_{n+1} - q_n``:

.. math::

    a_{n+1} = \frac{4}{h^2}(u - h v_n) - a_n, \qquad v_{n+1} = \frac{2}{h} u - v_n,

    R(u) = a_0 M u + K_l q_n + f_0 - M\Big[(\tfrac{4}{h} + c) v_n + a_n\Big]
           + K_l u + E(q) q = 0, \qquad a_0 = \frac{4}{h^2} + \frac{2c}{h},

solved by Newton iterations ``u <- u + du``, ``du = -J~^{-1} R(u)``, with the Jacobian
``J = a_0 M + K_l + 3 E - G_2``. Writing ``R(u) = d + A_0 u + r_nl(q_n + u)`` with
``A_0 = a_0 M + K_l`` and ``r_nl(q) = E(q) q = K_2(q,q) + K_3(q,q,q)``, the default
predictor is *linearised*: the linear part is solved exactly and the nonlinear force
extrapolated, ``A_0 u = -(d + 2 r_nl(q_n) - r_nl(q_{n-1}))``, with ``r_nl(q_{n+1}) =
-(d + A_0 u)`` read off each accepted step (``R = 0``), ``A_0^{-1}`` formed once a call
(from its LU factors, all N columns at once: :func:`lu_inverse_transposed`) and applied as
N AXPYs, and ``r_nl(q_0)`` evaluated when first needed (constant extrapolation at the first
step). Resolved or not,
high modes then start at their linear response, so the first Newton correction is set by
the smooth nonlinear force alone. The alternatives extrapolate the acceleration, ``u = h v_n
+ h^2 (a_n + a*) / 4`` with ``a* = 2 a_n - a_{n-1}`` (extrapolated), ``a_n`` (constant), or
per coordinate whichever of the two was closer at the last step (adaptive). The predictor
changes the iteration count only (all stop on the same test).

Convergence test (see :func:`panels_run`): ``||du_k||_inf <= tol * (q_scale +
||q_{n+1}||_inf)`` (the residual measured through the iteration matrix), or the same bound
on the contraction estimate of the iterate's remaining error, ``theta/(1-theta) ||du_k||``
(modified Newton, linear convergence) or ``4 theta^2 ||du_k||`` (two Newton steps,
quadratic convergence), ``theta = ||du_k|| / ||du_{k-1}||``, or (``STOP_PREDICTED``)
after the first iteration, on ``4 C ||du_1||^2`` when it was a Newton step (Jacobian
factorised at the predictor), ``4 C (||du_1|| + 2 ||q_1 - q_J||) ||du_1||`` with a matrix
kept from ``q_J``, ``C`` the Newton constant ``||du_2|| / ||du_1||^2`` measured at the last
step that took a second Newton-started iteration (at least every ``REMEASURE_EVERY``
steps; none at the first step of a call). This is the first-iteration test of implicit
Runge-Kutta codes, which reuse the last convergence rate (Hairer & Wanner, *Solving ODEs
II*, sec. IV.8, RADAU5), in its quadratic (Newton) form; where the predictor is good it
saves about one iteration a step.

Linear steps (``STOP_PREDICTED`` with the linearised predictor): where the motion is so
small that the nonlinear force cannot matter, the step is the linear one, ``u = -A_0^{-1}
d = Q w - q_n - A_0^{-1} f_0`` with ``Q = A_0^{-1} M`` and ``w = a_0 q_n + (4/h + c) v_n +
a_n`` (one N x N product a step; ``K_l = A_0 - a_0 M``), taken without any Newton
iteration (no ``d``, no ``E(q)``, no factorisation). It is accepted on a rigorous a-priori
bound of its error, ``||A_0^{-1}|| (c_2 ||q||^2 + c_3 ||q||^3) / (1 - ||A_0^{-1}|| L) <=
tol ||q|| / 2`` (``||r_nl(q)||_inf <= c_2 ||q||^2 + c_3 ||q||^3`` from the column sums of
``|Kst|`` at the grid nodes, interpolated in ``T``: :func:`linear_step_constants`; ``L``
its Lipschitz constant; ``||A_0^{-1}||_inf`` from the inverse), *relative to the motion*:
the neglected force acts coherently over many steps, so it must stay below the tolerance
against the motion itself. On the environment's flat SMAHC plate (quadratic terms at
round-off) at ``tol = 1e-8`` this covers motion below about ``2.6e-5 h`` (the decaying or
controlled panel). The packed cubic coefficients ``Kst`` are interpolated in ``T`` only
when a call first needs ``E(q)``: a call of linear steps never touches them.

Jacobian policy (``mode``):

* ``MODE_FULL`` (0): Newton, Jacobian factorised at every iterate.
* ``MODE_PREDICTOR`` (1): modified Newton, Jacobian factorised at the predictor of each
  step; refreshed at the current iterate whenever the contraction ratio ``theta``
  exceeds ``rho``.
* ``MODE_REUSE`` (2): modified Newton, Jacobian factorised at the first predictor of the
  call and kept across steps; refreshed (same rule) only when convergence slows. Within a
  call T, lambda and c are constant, so the Jacobian changes only through ``q``.
* ``MODE_ADAPTIVE`` (3): as ``MODE_REUSE`` while steps are accepted at their first
  iteration on the plain test or, with a kept matrix, on the predicted one (near-linear
  motion: the linearised predictor leaves a negligible first correction, so no
  factorisation at all); otherwise the next step is factorised at its predictor, like
  ``MODE_PREDICTOR`` (nonlinear motion: one factorisation a step).

All modes stop on the same tolerance, so the converged answers agree to it.

One kernel, :func:`panels_run`, advances a range of panels of a batch serially, with
one work slot; it releases the GIL. A batch is split into contiguous chunks, one per
thread, each with its own work slot (slots spaced so that two threads never write the same
cache line), run in a pool of Python threads
(:meth:`solver.rom.integrator.NewmarkStepper.advance`); a single panel is a batch of one.
Every panel runs the same serial code on its own data, hence batched == single bit for bit
whatever the thread count. Large batches with the default policy go through
:func:`solver.rom.lanes.lanes_run` instead (8 panels in lock-step, one per SIMD lane), which
performs this kernel's operations per panel and gives the same results bit for bit.
One kernel and no ``parallel=True`` region also means one compilation: a numba function
that calls another re-optimises the callee's code in its own library. Not used:
``fastmath`` (reassociation and FMA contraction would tie the results to the vectorisation
and inlining decisions of each call site). What each of these choices gained, measured, is
in ``docs/performance.md``.

Status codes (per panel): ``STATUS_OK`` (0), ``STATUS_NEWTON`` (1: no convergence in
``max_iter`` iterations, or an exactly singular Jacobian), ``STATUS_NONFINITE`` (2: NaN/Inf
in the iterate, the Jacobian or the updated velocity/acceleration). On failure the state
arrays keep the last accepted step; ``steps_done`` says which.

Every kernel takes arrays and scalars, writes into preallocated outputs and work arrays and
never allocates inside the step loop.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from solver.rom import codes as _codes
from solver.rom import dense_lu as _dense_lu
from solver.rom import interp as _interp
from solver.rom import packed as _packed
from solver.rom import unmanaged as _unmanaged
from solver.rom.codes import (
    INFO_CLAMPED,
    INFO_ITER_MAX,
    INFO_ITER_TOTAL,
    INFO_REFRESHES,
    INFO_SIZE,
    INFO_STATUS,
    INFO_STEPS,
    MODE_ADAPTIVE,
    MODE_FULL,
    MODE_PREDICTOR,
    MODE_REUSE,
    N_VEC_N,
    N_VEC_X,
    NOISE_FLOOR,
    PREDICTOR_ADAPTIVE,
    PREDICTOR_CONSTANT,
    PREDICTOR_EXTRAPOLATED,
    PREDICTOR_LINEARISED,
    REMEASURE_EVERY,
    STATUS_NEWTON,
    STATUS_NONFINITE,
    STATUS_OK,
    STOP_CONTRACTION,
    STOP_PLAIN,
    STOP_PREDICTED,
)
from solver.rom.dense_lu import lu_factor, lu_inverse_transposed, lu_solve
from solver.rom.interp import interpolate_packed, linear_coefficients, locate
from solver.rom.kernel_cache import declare_parts, flush_if_stale
from solver.rom.packed import (
    _accumulate_rows,
    _assemble_jacobian,
    _residual,
    nonlinear_force,
    packed_E,
)
from solver.rom.unmanaged import borrowed

# the codes of solver.rom.codes, the LU of solver.rom.dense_lu and solver.rom.interp.locate
# are part of this module's interface too: the environment's kernel (smahc_env.vector_env)
# reads them as ``newmark.X``
__all__ = [
    "INFO_CLAMPED",
    "INFO_ITER_MAX",
    "INFO_ITER_TOTAL",
    "INFO_REFRESHES",
    "INFO_SIZE",
    "INFO_STATUS",
    "INFO_STEPS",
    "MODE_FULL",
    "MODE_PREDICTOR",
    "MODE_REUSE",
    "MODE_ADAPTIVE",
    "PREDICTOR_CONSTANT",
    "PREDICTOR_ADAPTIVE",
    "PREDICTOR_EXTRAPOLATED",
    "PREDICTOR_LINEARISED",
    "STOP_CONTRACTION",
    "STOP_PLAIN",
    "STOP_PREDICTED",
    "REMEASURE_EVERY",
    "N_VEC_N",
    "N_VEC_X",
    "STATUS_NEWTON",
    "STATUS_NONFINITE",
    "STATUS_OK",
    "linearised_setup",
    "linear_step_constants",
    "locate",
    "lu_factor",
    "lu_solve",
    "panels_run",
]


# Inline twins of the functions the Newton loop of panels_run calls every iteration: a call
# passes each array as seven scalars and saves and restores registers (1.08x at N = 6, 1.03x
# at N = 12, about +4 s of cold compile); the plain functions serve the other callers.
# The other way round, the per-call setup (linear_coefficients, interpolate_packed,
# lu_inverse_transposed) and a run of linear steps (_linear_steps) are plain calls: once a
# call or a run, compiled apart (and shared with panel_coefficients) they take 3-4 s off the
# cold compile, at no measured cost (0.99-1.00x, bit-identical).
_packed_E_inline = njit(cache=True, inline="always")(packed_E.py_func)
_assemble_jacobian_inline = njit(cache=True, inline="always")(_assemble_jacobian.py_func)
_lu_factor_inline = njit(cache=True, inline="always")(lu_factor.py_func)


def linear_step_constants(Kstg, n):
    """Per grid node, ``c2, c3`` with ``||r_nl(q)||_inf <= c2 ||q||^2 + c3 ||q||^3``.

    ``|E_p(q)| <= a_p ||q|| + b_p ||q||^2`` with ``a_p, b_p`` the column sums of ``|Kst|``
    over its quadratic and cubic rows, and ``|r_nl,i| <= ||q|| sum over the pairs p holding
    i of |E_p|``: ``c2 = max_i sum_{p holding i} a_p`` and ``c3`` likewise from ``b_p``.
    Linear interpolation of these constants between nodes bounds those of the interpolated
    coefficients (``|w0 K0 + w1 K1| <= w0 |K0| + w1 |K1|``).

    Parameters
    ----------
    Kstg : ndarray (nT, N + P, Pp)
        Packed coefficients per grid node.
    n : int
        Number of modes N.

    Returns
    -------
    Kbg : ndarray (nT, 2)
        ``[c2, c3]`` per node (C-contiguous).
    """
    Kstg = np.asarray(Kstg, dtype=np.float64)
    nT, nr, npad = Kstg.shape
    a_p = np.abs(Kstg[:, :n, :]).sum(axis=1)  # (nT, Pp)
    b_p = np.abs(Kstg[:, n:, :]).sum(axis=1)
    pi, pl = np.triu_indices(n)
    holds = np.zeros((npad, n))  # pair p holds mode i (once for a diagonal pair)
    holds[np.arange(pi.shape[0]), pi] = 1.0
    holds[np.arange(pi.shape[0]), pl] = 1.0
    out = np.empty((nT, 2))
    out[:, 0] = (a_p @ holds).max(axis=1)
    out[:, 1] = (b_p @ holds).max(axis=1)
    return out


@njit(cache=True, inline="always")
def _linear_step(QT, w, q, gneg, u):
    """The linear step ``u = Q w - q - A0^-1 f0`` (``= -A0^-1 d``; ``gneg = -A0^-1 f0``);
    ``Q w`` as :func:`_accumulate_rows` forms it (several columns of ``Q`` per pass)."""
    n = u.shape[0]
    for i in range(n):
        u[i] = gneg[i] - q[i]
    _accumulate_rows(QT, w, 0, n, u)


@njit(cache=True, inline="always")
def _linear_step_ok(q, u, tol, share, ainv, c2, c3):
    """A-priori test of the linear step from ``q`` to ``q^ = q + u``: its error bound
    ``ainv (c2 + c3 ||q^||) ||q^||^2 / (1 - kappa)`` at most ``share tol ||q^||`` (see
    :func:`panels_run`), with ``kappa = ainv L < 1/2`` on the ball of radius ``||q^||`` plus
    the allowance."""
    qh = 0.0
    for i in range(q.shape[0]):
        qh = max(qh, abs(q[i] + u[i]))
    allowed = share * tol * qh
    rho_b = qh + allowed
    kappa = ainv * (2.0 * c2 * rho_b + 3.0 * c3 * rho_b * rho_b)
    if not kappa < 0.5:
        return False
    e_b = ainv * (c2 + c3 * qh) * qh * qh / (1.0 - kappa)
    return e_b <= allowed


@njit(cache=True)
def _linear_steps(q, v, a, QT, gneg, w, u, a0, c4, h, tol, ainv, c2, c3, n_max, steps0,
                  record_every, rec_q, rec_v):
    """Consecutive linear steps of :func:`panels_run` (the same arithmetic as its general
    step takes for a linear step, in a tight loop), at most ``n_max``, stopping before the
    first step that fails :func:`_linear_step_ok` (the general step then takes it) or would
    make the state non-finite (reported).

    Returns
    -------
    done : int
        Steps taken (``q, v, a`` updated in place, recorded per ``record_every`` counting
        from ``steps0``). ``a_{n-1}`` is not kept: only the acceleration predictors use it,
        and linear steps only occur with the linearised one. When ``done < n_max``, ``u``
        and ``w`` hold the refused step's linear step and ``w``.
    nonfinite : bool
        The step after the last one taken would make the state non-finite.
    """
    n = q.shape[0]
    four_h2 = 4.0 / (h * h)
    two_h = 2.0 / h
    for s in range(n_max):
        for j in range(n):
            w[j] = a0 * q[j] + c4 * v[j] + a[j]
        _linear_step(QT, w, q, gneg, u)
        if not _linear_step_ok(q, u, tol, 0.5, ainv, c2, c3):
            return s, False
        for i in range(n):  # w is free: it takes a_{n+1} until all are known finite
            w[i] = four_h2 * (u[i] - h * v[i]) - a[i]
        finite = True
        for i in range(n):
            if not (math.isfinite(w[i]) and math.isfinite(two_h * u[i] - v[i])):
                finite = False
        if not finite:
            return s, True
        for i in range(n):
            v[i] = two_h * u[i] - v[i]
            a[i] = w[i]
            q[i] += u[i]
        step = steps0 + s + 1
        if record_every > 0 and step % record_every == 0:
            row = step // record_every
            for i in range(n):
                rec_q[row, i] = q[i]
                rec_v[row, i] = v[i]
    return n_max, False


@njit(cache=True, inline="always")
def _apply_inverse(A0iT, s, u):
    """``u = -A0^-1 s`` from the stored transposed inverse (one AXPY per column: vectorised,
    fixed order)."""
    n = u.shape[0]
    for i in range(n):
        u[i] = 0.0
    for j in range(n):
        sj = -s[j]
        row = A0iT[j]
        for i in range(n):
            u[i] += row[i] * sj


@njit(cache=True)
def linearised_setup(A0T, M, f0, Kbg, idx, theta, LU, piv0, dinv0, A0iT, rowsum, QT, gneg):
    """Once a call, the constants of the linearised predictor and of the linear-step test
    (see :func:`panels_run`); shared by :func:`solver.rom.lanes.lanes_run`, which must give
    the same results bit for bit.

    Parameters
    ----------
    A0T : ndarray (N, N)
        Transpose of :math:`A_0 = a_0 M + K_l` (:func:`linear_coefficients`).
    M : ndarray (N, N)
    f0 : ndarray (N,)
    Kbg : ndarray (nT, 2)
        :func:`linear_step_constants` per grid node.
    idx, theta :
        From :func:`locate` (the call's temperature).
    LU, piv0, dinv0 : out
        LU factors of :math:`A_0` (N, N), (N,) int64, (N,).
    A0iT : ndarray (N, N), out
        :math:`A_0^{-T}` (:func:`lu_inverse_transposed`).
    rowsum : ndarray (N,), out
        Absolute row sums of :math:`A_0^{-1}`.
    QT : ndarray (N, N), out
        :math:`Q^T = (A_0^{-1} M)^T`.
    gneg : ndarray (N,), out
        :math:`-A_0^{-1} f_0`.

    Returns
    -------
    ok : bool
        :math:`A_0` is invertible (else nothing past ``LU`` is set: no linearised predictor).
    bounds_ok : bool
        ``ainv``, ``c2``, ``c3`` are finite (the linear-step test may be used).
    ainv : float
        ``||A_0^-1||_inf``.
    c2, c3 : float
        ``||r_nl(q)||_inf <= c2 ||q||^2 + c3 ||q||^3`` at the call's temperature: the
        interpolation of the grid nodes' constants bounds those of the interpolated
        coefficients (``|w0 K0 + w1 K1| <= w0 |K0| + w1 |K1|``, ``w0 + w1 = 1``).
    """
    n = A0T.shape[0]
    for i in range(n):
        for j in range(n):
            LU[i, j] = A0T[j, i]
    if lu_factor(LU, piv0, dinv0) != STATUS_OK:
        return False, False, 0.0, 0.0, 0.0
    # the inverse column by column from the LU factors
    lu_inverse_transposed(LU, piv0, dinv0, A0iT, rowsum)
    # Q^T = (A0^-1 M)^T: row k = sum_j M[k, j] A0^-T[j] (M symmetric)
    for k in range(n):
        qk_row = QT[k]
        for i in range(n):
            qk_row[i] = 0.0
        mk = M[k]
        for j in range(n):
            mkj = mk[j]
            row = A0iT[j]
            for i in range(n):
                qk_row[i] += mkj * row[i]
    _apply_inverse(A0iT, f0, gneg)
    ainv = 0.0
    for i in range(n):
        ainv = max(ainv, rowsum[i])
    c2 = Kbg[idx, 0]
    c3 = Kbg[idx, 1]
    if Kbg.shape[0] > 1 and theta != 0.0:
        c2 = (1.0 - theta) * c2 + theta * Kbg[idx + 1, 0]
        c3 = (1.0 - theta) * c3 + theta * Kbg[idx + 1, 1]
    bounds_ok = math.isfinite(ainv) and math.isfinite(c2) and math.isfinite(c3)
    return True, bounds_ok, ainv, c2, c3


@njit(cache=True, nogil=True)
def panels_run(Q, V, A, T, lam, c, h, n_steps,
               T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq,
               tol, q_scale, max_iter, mode, rho, predictor, stop, b0, b1,
               Kst, A0T, QT, LU, piv, A0iT, piv0, vecN, vecX,
               record_every, rec_q, rec_v, info):
    """Advance panels ``b0 .. b1 - 1`` of a batch ``n_steps`` Newmark steps each, in place,
    one after the other with one work slot (serial kernel; it releases the GIL, so chunks
    of a batch can run in parallel threads: :meth:`solver.rom.integrator.NewmarkStepper.advance`).

    Each panel's result depends on its own data only, not on the chunking, the thread or
    the other panels (bit for bit).

    Per step: predictor ``A_0 u = -(d + 2 r_nl(q_n) - r_nl(q_{n-1}))``
    (``PREDICTOR_LINEARISED``, see the module docstring; falls back to the extrapolated one
    if ``A_0`` is singular) or ``u = h v_n + h^2 (a_n + a*) / 4`` with ``a* = 2 a_n -
    a_{n-1}`` (``PREDICTOR_EXTRAPOLATED``; ``a_{n-1} = a_n`` at the first step of a call) or
    ``a* = a_n`` (``PREDICTOR_CONSTANT``), then Newton iterations ``u <- u + du``,
    ``du = -J~^{-1} R(u)``. A step is converged at iteration ``k`` when

    * ``||du_k||_inf <= tol * (q_scale + ||q_k||_inf)``, or (``STOP_CONTRACTION``)
    * ``k >= 2``, ``theta_k = ||du_k|| / ||du_{k-1}||`` and the estimated remaining error
      of the iterate is below the same bound: ``theta_k / (1 - theta_k) ||du_k||`` with
      ``theta_k <= 1/2`` for a linearly converging (modified Newton) iteration (Hairer &
      Wanner, *Solving ODEs II*, sec. IV.8), or ``4 theta_k^2 ||du_k||`` with
      ``theta_k <= 0.1`` when iterations ``k-1`` and ``k`` were both Newton steps with a
      freshly factorised Jacobian (quadratic convergence: ``e_k ~ C e_{k-1}^2``,
      ``C ~ ||du_k|| / ||du_{k-1}||^2``; the factor 4 covers the change of ``C`` between
      iterates, seen up to 2.5x). Either saves the confirming iteration of the plain test.
    * (``STOP_PREDICTED``) ``k == 1`` and ``4 C (||du_1|| + 2 ||q_1 - q_J||) ||du_1||`` is
      below the bound, with ``C = max(||du_2||, 0.01 bound) / ||du_1||^2`` measured at the
      last step of this call that took a second Newton-started iteration, at most
      ``REMEASURE_EVERY - 1`` steps ago (so a step with two iterations at least every
      ``REMEASURE_EVERY`` steps where the test is needed), and ``q_J`` the iterate at which
      the matrix was factorised (the second term is 0 after a Newton step: ``q_J`` is the
      predictor; with a kept matrix it bounds the extra error ``J~^-1 (J~ - J) e_0``).

    The iteration matrix ``J~`` is refactorised per ``mode`` and whenever
    ``theta_k > rho``.

    With ``STOP_PREDICTED`` and the linearised predictor a step may be a *linear step*, taken
    with no iteration (``k = 0``) where the a-priori bound of the module docstring allows;
    runs of them go through :func:`_linear_steps` (the same arithmetic in a tight loop).

    Parameters
    ----------
    Q, V, A : ndarray (B, N), in/out
        Per panel, the state :math:`q, q', q''` at the start; the last accepted step on
        exit.
    T, lam, c : ndarray (B,)
        Per panel, temperature (deg C), :math:`\\lambda` and :math:`c \\ge 0`, held
        constant over the call.
    h : float
        Step :math:`h > 0`.
    n_steps : int
    T_grid, K1g, r0g, Kstg, M, Aq, pq : ndarray
        ROM coefficients, see :func:`panel_coefficients`.
    Kbg : ndarray (nT, 2)
        Per grid node, the constants ``c2, c3`` of ``||r_nl(q)||_inf <= c2 ||q||^2 + c3
        ||q||^3`` (:func:`linear_step_constants`).
    tol, q_scale : float
        Newton tolerance and absolute scale of ``q`` (see above).
    max_iter : int
        Newton iterations allowed per step.
    mode : int
        ``MODE_FULL``, ``MODE_PREDICTOR``, ``MODE_REUSE`` or ``MODE_ADAPTIVE``.
    rho : float
        Refresh threshold on the contraction ratio ``theta_k``.
    predictor : int
        ``PREDICTOR_LINEARISED``, ``PREDICTOR_EXTRAPOLATED``, ``PREDICTOR_CONSTANT`` or
        ``PREDICTOR_ADAPTIVE`` (see the module docstring).
    stop : int
        ``STOP_PREDICTED``, ``STOP_CONTRACTION`` or ``STOP_PLAIN``.
    b0, b1 : int
        The panels advanced, ``0 <= b0 <= b1 <= B``.
    Kst : ndarray (N + P, Pp), work
        The packed coefficients at ``T``, interpolated only if a Newton iteration runs.
    A0T, LU : ndarray (N, N), work
    QT : ndarray (N, N), work
        :math:`K_l^T` while the coefficients are set up; then, with the linearised
        predictor, the transpose of ``Q = A_0^{-1} M`` (the linear step is ``u = Q w - q
        - A_0^{-1} f_0``, ``w = a_0 q + (4/h + c) v + a``).
    piv : ndarray (N,) int64, work
    A0iT : ndarray (N, N), work
        With the linearised predictor, the transposed inverse of ``A_0`` (from its LU
        factors in ``LU``, ``piv0``, before any Newton iteration).
    piv0 : ndarray (N,) int64, work
    vecN : ndarray (N_VEC_N, N), work
    vecX : ndarray (N_VEC_X, max(N + P, Pp)), work
    record_every : int
        If > 0 (one panel only: ``b1 = b0 + 1``), after every ``record_every``-th step
        ``s`` (1-based) store ``q, v`` in row ``s // record_every`` of ``rec_q, rec_v``
        (row 0 is the caller's).
    rec_q, rec_v : ndarray (n_rec, N), out
    info : ndarray (B, INFO_SIZE) int64, out
        Per panel ``[status, steps_done, newton_iter_max, newton_iter_total,
        jacobian_refreshes, T_clamped]``.
    """
    # The arguments outlive the call: work on views of them that hold no reference, so the
    # views and inlined calls below cost no atomic reference counting (solver.rom.unmanaged)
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
    Kst = borrowed(Kst)
    A0T = borrowed(A0T)
    QT = borrowed(QT)
    LU = borrowed(LU)
    piv = borrowed(piv)
    A0iT = borrowed(A0iT)
    piv0 = borrowed(piv0)
    vecN = borrowed(vecN)
    vecX = borrowed(vecX)
    rec_q = borrowed(rec_q)
    rec_v = borrowed(rec_v)
    info = borrowed(info)
    n = Q.shape[1]
    for b in range(b0, b1):  # one panel at a time (the body is the serial kernel)
        q = Q[b]
        v = V[b]
        a = A[b]
        Tb = T[b]
        lamb = lam[b]
        cb = c[b]
        info_b = info[b]

        idx, theta, clamped = linear_coefficients(Tb, lamb, cb, h, T_grid, K1g, r0g, M, Aq, pq,
                                                  A0T, QT, vecN[0])
        kst_ready = False  # Kst interpolated (only when E(q) is first needed)
        f0 = vecN[0]
        u = vecN[1]
        qk = vecN[2]
        R = vecN[3]
        d = vecN[4]
        tmp = vecN[5]
        dinv = vecN[6]
        a_prev = vecN[7]
        beta = vecN[8]
        rnl = vecN[9]  # nonlinear force r_nl = K2(q,q) + K3(q,q,q) at q_n
        rnl_prev = vecN[10]  # ... at q_{n-1}
        dinv0 = vecN[11]
        qJ = vecN[12]  # the iterate at which the iteration matrix was last factorised
        rowsum = vecN[13]
        w = vecN[14]  # a0 q_n + (4/h + c) v_n + a_n
        gneg = vecN[15]  # -A0^-1 f0
        x = vecX[0]
        E = vecX[1]
        g2 = vecX[2]
        c4 = 4.0 / h + cb
        a0 = 4.0 / (h * h) + 2.0 * cb / h  # as in A0 = a0 M + K_l (linear_coefficients)
        four_h2 = 4.0 / (h * h)
        two_h = 2.0 / h
        quarter_h2 = 0.25 * h * h
        ext = 0.0 if predictor == PREDICTOR_CONSTANT else 1.0

        for i in range(n):
            a_prev[i] = a[i]
            beta[i] = ext
        lin_pred = False  # linearised predictor on (A0 invertible)
        n_rnl = 0  # nonlinear forces r_nl known (r_nl(q_0) is computed when first needed)
        lin_test = False  # a-priori bounds for the zero-iteration (linear step) test ready
        ainv = 0.0
        c2 = 0.0
        c3 = 0.0
        if predictor == PREDICTOR_LINEARISED and n_steps > 0:
            # LU is free until the first Newton step; QT holds K_l^T, not needed any more (d
            # is formed from A0 and M)
            lin_pred, ok_bounds, a_b, c2_b, c3_b = linearised_setup(
                A0T, M, f0, Kbg, idx, theta, LU, piv0, dinv0, A0iT, rowsum, QT, gneg)
            if stop == STOP_PREDICTED:
                lin_test = ok_bounds
                ainv = a_b
                c2 = c2_b
                c3 = c3_b
        status = STATUS_OK
        it_max = 0
        it_total = 0
        refreshes = 0
        have_J = False
        steps = np.int64(0)  # not a literal 0: that would type a second _linear_steps
        c_newton = -1.0  # Newton constant C (e_1 ~ C ||du_1||^2) of a recent step; < 0: none
        # MODE_ADAPTIVE: the last step was accepted at once without a new matrix
        keep_J = False
        since = 0  # steps since C was measured
        # the extrapolated nonlinear force is zero (none known or after linear steps)
        rt_zero = True
        while steps < n_steps:
            have_u = False  # u holds the predictor
            if lin_test and rt_zero:
                # Where the extrapolated nonlinear force r~ is zero (none known yet, or after
                # linear steps) the linear step is the linearised predictor: a run of them in
                # a tight loop, which stops before the first step that is not one and leaves
                # that step's linear step in u (the predictor of the Newton step below)
                done, nonfinite = _linear_steps(q, v, a, QT, gneg, w, u, a0, c4, h, tol, ainv,
                                                c2, c3, n_steps - steps, steps, record_every,
                                                rec_q, rec_v)
                if done > 0:
                    if n_rnl != 2:  # r_nl(q_0) was never formed: carry the force as zero
                        for i in range(n):
                            rnl_prev[i] = 0.0
                            rnl[i] = 0.0
                        n_rnl = 2
                    steps += done
                    since += done
                if nonfinite:
                    status = STATUS_NONFINITE
                    break
                if steps >= n_steps:
                    break
                have_u = True
            for j in range(n):
                w[j] = a0 * q[j] + c4 * v[j] + a[j]
            need_J = ((mode == MODE_FULL or mode == MODE_PREDICTOR) or (not have_J)
                      or (mode == MODE_ADAPTIVE and not keep_J))
            converged = False
            linear_step = False
            # Linear step: where the nonlinear force is negligible, u = -A0^-1 d = Q w - q -
            # A0^-1 f0. Its error is at most ||A0^-1|| (c2 ||q^||^2 + c3 ||q^||^3) / (1 -
            # ||A0^-1|| L), ||r_nl(q)|| <= c2 ||q||^2 + c3 ||q||^3 and L = 2 c2 rho + 3 c3 rho^2
            # its Lipschitz constant on the ball ||q|| <= rho = ||q^|| + the allowed error. The
            # allowed error is relative to the motion, tol ||q^|| / 2, not to q_scale: the
            # neglected force acts coherently over many steps, so it must stay small against
            # the motion however small that is (a Newton step's error is incoherent and far
            # below its bound). Where r~ is zero it was tested above (_linear_steps); otherwise
            # the predictor is tested first (half the allowance), which spares computing the
            # linear step where it would fail.
            if not converged:
                # step constants: d = K_l q_n + f0 - M[(4/h + c) v_n + a_n] = f0 + A0 q_n - M w
                for i in range(n):
                    d[i] = f0[i]
                for j in range(n):
                    qj = q[j]
                    wj = w[j]
                    a0r = A0T[j]
                    mj = M[j]  # M symmetric: row j = column j
                    for i in range(n):
                        d[i] += a0r[i] * qj - mj[i] * wj
                if lin_pred:
                    if n_rnl == 0:
                        # the first step of the call is not linear: the predictor needs r_nl(q_0)
                        # (constant extrapolation; no step taken yet, so Kst is not interpolated)
                        interpolate_packed(idx, theta, Kstg, Kst)
                        kst_ready = True
                        nonlinear_force(Kst, A0T, q, x, E, g2, tmp, rnl)
                        n_rnl = 1
                        rt_zero = False
                    if not (rt_zero and have_u):
                        # linearised predictor: A0 u = -(d + r~), r~ ~ r_nl(q_{n+1}) extrapolated
                        if n_rnl >= 2:
                            for i in range(n):
                                R[i] = d[i] + (2.0 * rnl[i] - rnl_prev[i])
                        else:
                            for i in range(n):
                                R[i] = d[i] + rnl[i]
                        _apply_inverse(A0iT, R, u)
                        if (lin_test and not have_u
                                and _linear_step_ok(q, u, tol, 0.25, ainv, c2, c3)):
                            _linear_step(QT, w, q, gneg, qk)  # qk: free until Newton
                            if _linear_step_ok(q, qk, tol, 0.5, ainv, c2, c3):
                                for i in range(n):
                                    u[i] = qk[i]
                                converged = True
                                linear_step = True
                else:
                    # predictor: a_{n+1} ~ a_n + ext (a_n - a_{n-1})
                    for i in range(n):
                        u[i] = h * v[i] + quarter_h2 * ((2.0 + beta[i]) * a[i]
                                                        - beta[i] * a_prev[i])
                if not converged and not kst_ready:
                    interpolate_packed(idx, theta, Kstg, Kst)
                    kst_ready = True
            dq_prev = 0.0
            dq1 = 0.0
            fresh1 = need_J
            k = 0
            fresh_prev = False
            while k < max_iter and not converged:
                fresh = need_J
                for i in range(n):
                    qk[i] = q[i] + u[i]
                _packed_E_inline(Kst, qk, x, E, g2)
                if need_J:
                    _assemble_jacobian_inline(A0T, E, g2, LU)
                    st = _lu_factor_inline(LU, piv, dinv)
                    refreshes += 1
                    if st != STATUS_OK:
                        status = st
                        break
                    have_J = True
                    for i in range(n):
                        qJ[i] = qk[i]
                _residual(A0T, d, E, u, qk, R)
                for i in range(n):
                    R[i] = -R[i]
                lu_solve(LU, piv, dinv, R)
                dqn = 0.0
                qn = 0.0
                for i in range(n):
                    u[i] += R[i]
                    t = abs(R[i])
                    if t > dqn:
                        dqn = t
                    t = abs(q[i] + u[i])
                    if t > qn:
                        qn = t
                k += 1
                if not (math.isfinite(dqn) and math.isfinite(qn)):
                    status = STATUS_NONFINITE
                    break
                bound = tol * (q_scale + qn)
                if k == 1:
                    dq1 = dqn
                elif k == 2 and fresh1 and dq1 > 0.0:  # measure C: e_1 ~ du_2 = C du_1^2
                    c_newton = max(dqn, NOISE_FLOOR * bound) / (dq1 * dq1)
                    since = 0
                if dqn <= bound:
                    converged = True
                    keep_J = k == 1  # linear enough: the first correction was negligible
                    break
                if (k == 1 and stop == STOP_PREDICTED and c_newton >= 0.0
                        and since < REMEASURE_EVERY):
                    # remaining error ~ C ||du_1||^2 after a Newton step; after a step with a
                    # matrix factorised at q_J, up to 2 C ||q_1 - q_J|| ||du_1|| more
                    # (J(q_J) - J(q_1) ~ H (q_J - q_1), ||J^-1 H|| ~ 2 C)
                    lever = dqn
                    if not fresh:
                        dist = 0.0
                        for i in range(n):
                            t = abs(q[i] + u[i] - qJ[i])
                            if t > dist:
                                dist = t
                        lever += 2.0 * dist
                    if 4.0 * c_newton * lever * dqn <= bound:
                        converged = True
                        keep_J = not fresh
                        break
                theta = 1.0
                if k >= 2 and dqn < dq_prev:  # contraction estimate of the remaining error
                    theta = dqn / dq_prev
                    if stop != STOP_PLAIN:
                        if fresh and fresh_prev:  # two Newton steps: quadratic convergence
                            # safety factor 4: the Newton constant C varies between iterates
                            if theta <= 0.1 and 4.0 * theta * theta * dqn <= bound:
                                converged = True
                                break
                        elif theta <= 0.5 and theta * dqn <= (1.0 - theta) * bound:
                            converged = True
                            break
                fresh_prev = fresh
                need_J = (mode == MODE_FULL) or (k >= 2 and theta > rho)
                dq_prev = dqn
            if status != STATUS_OK:
                break
            if not converged:
                status = STATUS_NEWTON
                break
            # accept: a_{n+1}, v_{n+1}, q_{n+1}
            finite = True
            for i in range(n):
                an = four_h2 * (u[i] - h * v[i]) - a[i]
                vn = two_h * u[i] - v[i]
                if not (math.isfinite(an) and math.isfinite(vn)):
                    finite = False
                tmp[i] = an
                R[i] = vn
            if not finite:
                status = STATUS_NONFINITE
                break
            if linear_step:
                # the nonlinear force is below the tolerance: carry it as zero (a linear step
                # is taken here only after the predictor test, i.e. when r~ was not zero; runs
                # from r~ = 0 go through _linear_steps above)
                for i in range(n):
                    rnl_prev[i] = 0.0
                    rnl[i] = 0.0
                rt_zero = True
                n_rnl = 2
            elif n_rnl > 0:
                rt_zero = False
                # r_nl(q_{n+1}) = -(d + A0 u) at the accepted step (R(u) = 0 to the tolerance)
                for i in range(n):
                    rnl_prev[i] = rnl[i]
                    rnl[i] = -d[i]
                for l in range(n):
                    ul = u[l]
                    row = A0T[l]
                    for i in range(n):
                        rnl[i] -= row[i] * ul
                n_rnl = 2
            if predictor == PREDICTOR_ADAPTIVE:
                for i in range(n):
                    e_ext = abs(tmp[i] - (2.0 * a[i] - a_prev[i]))
                    e_const = abs(tmp[i] - a[i])
                    beta[i] = 1.0 if e_ext < e_const else 0.0
            for i in range(n):
                a_prev[i] = a[i]
                a[i] = tmp[i]
                v[i] = R[i]
                q[i] += u[i]
            steps += 1
            since += 1
            if k > 1:
                keep_J = False
            it_total += k
            if k > it_max:
                it_max = k
            if record_every > 0 and steps % record_every == 0:
                row = steps // record_every
                for i in range(n):
                    rec_q[row, i] = q[i]
                    rec_v[row, i] = v[i]
        info_b[INFO_STATUS] = status
        info_b[INFO_STEPS] = steps
        info_b[INFO_ITER_MAX] = it_max
        info_b[INFO_ITER_TOTAL] = it_total
        info_b[INFO_REFRESHES] = refreshes
        info_b[INFO_CLAMPED] = clamped


# panels_run calls solver.rom.unmanaged.borrowed, solver.rom.dense_lu, solver.rom.interp and
# solver.rom.packed and reads the codes of solver.rom.codes, a change of which numba's cache
# would not see (it keys on this file only); callers that list this file as a dependency
# depend on its parts too (declare_parts)
_PARTS = (Path(_codes.__file__), Path(_dense_lu.__file__), Path(_interp.__file__),
          Path(_packed.__file__))
declare_parts(__file__, _PARTS)
flush_if_stale((panels_run,), (Path(_unmanaged.__file__), *_PARTS), "solver_rom_newmark.deps")
