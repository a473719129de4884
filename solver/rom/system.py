r"""The cubic ROM as the Newmark kernels take it: :class:`CubicSystem`, and input checks.

Contract
--------
:class:`CubicSystem` validates a ROM's arrays on a temperature grid (``M``, ``Aq``, ``pq``,
``K1..K3`` and ``r0`` per node; the tensors symmetrised within a tolerance and rejected
beyond it), packs them once for the kernels (:meth:`CubicSystem.kernel_arrays`: the packed
cubic coefficients and the linear-step bounds per node) and evaluates the model in Python
(dense coefficients at ``(T, lambda)`` as :class:`CubicCoefficients`, residual, Jacobian,
potential and total energy, consistent acceleration), read-only. :func:`aerodynamic_damping`
is ``g_a = sqrt(lambda mu / M)``. The small ``_float_array`` / ``_finite_scalar`` /
``_int_scalar`` / ``_broadcast`` checks raise :class:`solver.errors.SmahcInputError`
naming the field; :mod:`solver.rom.integrator` uses them too. Equation and symbols:
:mod:`solver.rom.integrator`.

Why a module of its own: the system is the data the integrator steps, built once per ROM
(:meth:`solver.rom.model.ReducedModel.cubic_system`) and shared by every stepper, engine
and environment panel; the stepper (time integration, threads, engines) is another concept.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from solver.errors import SmahcInputError, real_number
from solver.rom import interp as _interp
from solver.rom import newmark as _nm
from solver.rom import packed as _packed

__all__ = ["CubicCoefficients", "CubicSystem", "aerodynamic_damping"]

#: packed columns are zero-padded to a multiple of this (one AVX2 vector): no scalar remainder
_PAD = 4


# --------------------------------------------------------------------------- validation
def _all_finite(arr):
    """True when every entry is finite (fast path: a finite sum; exact check otherwise)."""
    return math.isfinite(arr.sum()) or bool(np.isfinite(arr).all())


def _float_array(name, value, shape=None, *, ndim=None):
    """Return ``value`` as a finite float64 C-contiguous array, else raise SmahcInputError."""
    try:
        arr = np.ascontiguousarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SmahcInputError(name, f"cannot convert to a float array ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise SmahcInputError(name, f"expected {ndim} dimensions, got shape {arr.shape}")
    if shape is not None and arr.shape != tuple(shape):
        raise SmahcInputError(name, f"expected shape {tuple(shape)}, got {arr.shape}")
    if not _all_finite(arr):
        raise SmahcInputError(name, "contains NaN or Inf")
    return arr


def _finite_scalar(name, value, *, positive=False, nonnegative=False):
    return real_number(name, value, positive=positive, nonnegative=nonnegative)


def _int_scalar(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise SmahcInputError(name, f"expected an integer, got {value!r}")
    if value < minimum:
        raise SmahcInputError(name, f"must be >= {minimum}, got {value}")
    return int(value)


def _max_asymmetry(K, axes_pairs):
    """Largest |K - K with two axes swapped| over the given axis pairs."""
    worst = 0.0
    for i, j in axes_pairs:
        worst = max(worst, float(np.max(np.abs(K - np.swapaxes(K, i, j)), initial=0.0)))
    return worst


def _symmetrize(name, K, axes, rtol):
    """Check full symmetry of K over ``axes`` (to ``rtol`` of max |K|) and average it exactly."""
    pairs = [(axes[i], axes[i + 1]) for i in range(len(axes) - 1)]  # transpositions generate S_n
    asym = _max_asymmetry(K, pairs)
    if asym == 0.0:
        return K
    scale = float(np.max(np.abs(K)))
    if asym > rtol * scale:
        raise SmahcInputError(
            name, f"not symmetric in its modal indices (max asymmetry {asym:.3e}, "
            f"{asym / scale:.3e} relative > {rtol:.1e})"
        )
    perms = list(itertools.permutations(axes))
    acc = np.zeros_like(K)
    lead = list(range(K.ndim - len(axes)))
    for perm in perms:
        acc += np.transpose(K, lead + list(perm))
    return acc / len(perms)


def _readonly(arr):
    arr.setflags(write=False)
    return arr


def aerodynamic_damping(lam, mu_over_M):
    r"""Aerodynamic damping :math:`g_a = \sqrt{\lambda \mu / M}` (nondimensional).

    Parameters
    ----------
    lam : float or ndarray
        Dynamic pressure :math:`\lambda >= 0`.
    mu_over_M : float
        Mass ratio over Mach number :math:`\mu / M >= 0`.

    Returns
    -------
    float or ndarray
        :math:`g_a`, used as the damping coefficient ``c``.
    """
    lam = np.asarray(lam, dtype=np.float64)
    if np.any(lam < 0.0):
        raise SmahcInputError("lam", "must be >= 0 to compute g_a = sqrt(lam * mu_over_M)")
    out = np.sqrt(lam * float(mu_over_M))
    return float(out) if out.ndim == 0 else out


# --------------------------------------------------------------------------- data classes
@dataclass(frozen=True)
class CubicCoefficients:
    r"""Dense coefficients at one (T, lambda), interpolated from the grid.

    Attributes
    ----------
    T, lam : float
        Temperature (deg C) and :math:`\lambda` requested.
    Kl : ndarray (N, N)
        :math:`K_1(T) + \lambda A_q`.
    f0 : ndarray (N,)
        :math:`r_0(T) + \lambda p_q`.
    K1 : ndarray (N, N)
    r0 : ndarray (N,)
    K2 : ndarray (N, N, N)
    K3 : ndarray (N, N, N, N)
    index : int
        Lower grid node of the interpolation interval.
    theta : float
        Weight of node ``index + 1``.
    clamped : bool
        True when ``T`` was outside the grid and clamped.
    """

    T: float
    lam: float
    Kl: np.ndarray
    f0: np.ndarray
    K1: np.ndarray
    r0: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    index: int
    theta: float
    clamped: bool



# --------------------------------------------------------------------------- the system
class CubicSystem:
    r"""Cubic reduced-order model on a temperature grid, packed once for the kernels.

    Parameters
    ----------
    M : array_like (N, N)
        Reduced mass :math:`M_q`, symmetric positive definite.
    Aq : array_like (N, N) or None
        Aerodynamic stiffness :math:`A_q` (not symmetric); None for zero.
    pq : array_like (N,) or None
        Aerodynamic load :math:`p_q`; None for zero.
    T_grid : array_like (nT,)
        Strictly increasing temperatures (deg C), ``nT >= 1``.
    K1_grid : array_like (nT, N, N)
        :math:`K_1(T)`, symmetric.
    K2_grid : array_like (nT, N, N, N) or None
        :math:`K_2(T)`, fully symmetric; None for zero.
    K3_grid : array_like (nT, N, N, N, N) or None
        :math:`K_3(T)`, fully symmetric; None for zero.
    r0_grid : array_like (nT, N) or None
        :math:`r_0(T)`; None for zero.
    mu_over_M : float, optional
        :math:`\mu/M`; enables ``c=None`` (:math:`c = g_a = \sqrt{\lambda\mu/M}`).
    symmetry_rtol : float
        Allowed asymmetry of ``M``, ``K1``, ``K2``, ``K3`` relative to their largest entry;
        within it they are symmetrized exactly (average over index permutations).

    Notes
    -----
    Packing (see :mod:`solver.rom.newmark`): ``Kst_grid[t]`` (N + P, P) with
    ``P = N (N + 1) / 2`` unique pairs ``(i <= l)`` (``np.triu_indices`` order):
    ``Kst[j, p] = K2[i_p, l_p, j]`` and ``Kst[N + m, p] = w_m K3[i_p, l_p, j_m, k_m]`` with
    ``w_m = 1`` if ``j_m == k_m`` else 2; columns zero-padded to ``n_pairs_padded`` (a
    multiple of 4) so that the vectorized loop has no scalar remainder.
    ``linear_bound_grid[t]`` holds the node's constants ``c2, c3`` of the kernel's
    linear-step bound (:func:`solver.rom.newmark.linear_step_constants`).
    """

    def __init__(self, M, Aq, pq, T_grid, K1_grid, K2_grid, K3_grid, r0_grid, *,
                 mu_over_M=None, symmetry_rtol=1e-9):
        M = _float_array("M", M, ndim=2)
        n = M.shape[0]
        if n < 1 or M.shape != (n, n):
            raise SmahcInputError("M", f"expected a square (N, N) matrix, got {M.shape}")
        T_grid = _float_array("T_grid", T_grid, ndim=1)
        nT = T_grid.shape[0]
        if nT < 1:
            raise SmahcInputError("T_grid", "needs at least one temperature")
        if nT > 1 and not np.all(np.diff(T_grid) > 0.0):
            raise SmahcInputError("T_grid", "must be strictly increasing")
        Aq = np.zeros((n, n)) if Aq is None else _float_array("Aq", Aq, (n, n))
        pq = np.zeros(n) if pq is None else _float_array("pq", pq, (n,))
        K1 = _float_array("K1_grid", K1_grid, (nT, n, n))
        K2 = (np.zeros((nT, n, n, n)) if K2_grid is None
              else _float_array("K2_grid", K2_grid, (nT, n, n, n)))
        K3 = (np.zeros((nT, n, n, n, n)) if K3_grid is None
              else _float_array("K3_grid", K3_grid, (nT, n, n, n, n)))
        r0 = np.zeros((nT, n)) if r0_grid is None else _float_array("r0_grid", r0_grid, (nT, n))
        if mu_over_M is not None:
            mu_over_M = _finite_scalar("mu_over_M", mu_over_M, nonnegative=True)
        rtol = _finite_scalar("symmetry_rtol", symmetry_rtol, nonnegative=True)

        M = _symmetrize("M", M, (0, 1), rtol)
        try:
            self._chol = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            raise SmahcInputError("M", "not positive definite (Cholesky failed)") from None
        K1 = _symmetrize("K1_grid", K1, (1, 2), rtol)
        K2 = _symmetrize("K2_grid", K2, (1, 2, 3), rtol)
        K3 = _symmetrize("K3_grid", K3, (1, 2, 3, 4), rtol)

        pi, pl = np.triu_indices(n)
        npair = pi.shape[0]
        npad = -(-npair // _PAD) * _PAD
        w = np.where(pi == pl, 1.0, 2.0)
        kst = np.zeros((nT, n + npair, npad))
        kst[:, :n, :npair] = np.transpose(K2[:, pi, pl, :], (0, 2, 1))
        k3p = K3[:, pi, pl][:, :, pi, pl]  # [t, p, m] = K3[t, i_p, l_p, j_m, k_m]
        kst[:, n:, :npair] = np.transpose(k3p, (0, 2, 1)) * w[None, :, None]

        self.N = n
        self.n_pairs = npair
        self.n_pairs_padded = npad
        self.mu_over_M = mu_over_M
        self.M = _readonly(M)
        self.Aq = _readonly(Aq)
        self.pq = _readonly(pq)
        self.T_grid = _readonly(T_grid)
        self.K1_grid = _readonly(K1)
        self.K2_grid = _readonly(K2)
        self.K3_grid = _readonly(K3)
        self.r0_grid = _readonly(r0)
        self.Kst_grid = _readonly(np.ascontiguousarray(kst))
        self.linear_bound_grid = _readonly(_nm.linear_step_constants(self.Kst_grid, n))
        self.pair_i = _readonly(pi)
        self.pair_l = _readonly(pl)

    # ---- helpers ---------------------------------------------------------------------
    def kernel_arrays(self):
        """``(T_grid, K1_grid, r0_grid, Kst_grid, linear_bound_grid, M, Aq, pq)`` as passed
        to the Newmark kernels."""
        return (self.T_grid, self.K1_grid, self.r0_grid, self.Kst_grid,
                self.linear_bound_grid, self.M, self.Aq, self.pq)

    def damping(self, lam, c=None):
        """Damping: ``c`` if given, else :math:`g_a = \\sqrt{\\lambda\\mu/M}` (0 at lam = 0)."""
        if c is not None:
            return c
        if self.mu_over_M is None:
            if np.all(np.asarray(lam) == 0.0):
                return 0.0 * np.asarray(lam, dtype=np.float64)
            raise SmahcInputError("c", "not given and the system has no mu_over_M to compute g_a")
        return aerodynamic_damping(lam, self.mu_over_M)

    def _T(self, T):
        return _finite_scalar("T", T)

    def coefficients(self, T, lam=0.0):
        r"""Dense coefficients at temperature ``T`` (deg C) and dynamic pressure ``lam``.

        Linear interpolation in ``T_grid`` (clamped outside it; ``clamped`` says so).

        Returns
        -------
        CubicCoefficients
        """
        T = self._T(T)
        lam = _finite_scalar("lam", lam)
        idx, theta, clamped = _interp.locate(self.T_grid, T)
        j = min(idx + 1, self.T_grid.shape[0] - 1)

        def interp(g):
            if theta == 0.0:
                return g[idx].copy()
            return (1.0 - theta) * g[idx] + theta * g[j]

        K1 = interp(self.K1_grid)
        r0 = interp(self.r0_grid)
        return CubicCoefficients(
            T=T, lam=lam, Kl=K1 + lam * self.Aq, f0=r0 + lam * self.pq, K1=K1, r0=r0,
            K2=interp(self.K2_grid), K3=interp(self.K3_grid), index=int(idx),
            theta=float(theta), clamped=bool(clamped),
        )

    def _q(self, name, q):
        q = _float_array(name, q)
        if q.ndim not in (1, 2) or q.shape[-1] != self.N:
            raise SmahcInputError(name, f"expected shape (N,) or (B, N) with N = {self.N}, "
                                        f"got {q.shape}")
        return q

    def residual(self, q, T, lam=0.0):
        r"""Restoring force :math:`r(q;T) + \lambda(A_q q + p_q)` by the packed kernel path.

        Parameters
        ----------
        q : array_like (N,)
        T, lam : float

        Returns
        -------
        ndarray (N,)
        """
        return self.residual_jacobian(q, T, lam)[0]

    def residual_jacobian(self, q, T, lam=0.0):
        r"""Packed force :math:`r = f_0 + K_l q + E(q) q` and tangent :math:`K_l + 2K_2(q,.) +
        3K_3(q,q,.) = K_l + \mathrm{unpack}(3E(q) - G_2(q))`.

        The coefficients at ``T`` and ``E(q), G_2(q), E(q) q`` come from the Newmark
        kernels' own compiled functions (:func:`~solver.rom.newmark.linear_coefficients`,
        :func:`~solver.rom.newmark.interpolate_packed`,
        :func:`~solver.rom.newmark.nonlinear_force`); the
        last sums are numpy's (the tangent is then the kernel's bit for bit, the force equal
        to round-off: the kernel sums its terms in another order). No numba function of its
        own: one compilation fewer (about 2 s of the serial engine's cold compile).

        Returns
        -------
        r : ndarray (N,)
        J : ndarray (N, N)
        """
        q = self._q("q", q)
        if q.ndim != 1:
            raise SmahcInputError("q", f"expected shape ({self.N},), got {q.shape}")
        T = self._T(T)
        lam = _finite_scalar("lam", lam)
        n = self.N
        q = np.array(q, dtype=np.float64, order="C")  # the kernels' argument types
        A0T = np.empty((n, n))
        KlT = np.empty((n, n))
        vec = np.empty((3, n))  # f0, zero (work), r_nl
        kst = np.empty(self.Kst_grid.shape[1:])
        x = np.empty((3, max(kst.shape)))  # [q; q_j q_k], E, G_2 (as the kernels' vecX)
        # h = inf: a0 = 4/h^2 + 2c/h = 0, so A0T = K_l^T (nonlinear_force multiplies it by
        # zero)
        idx, theta, _ = _interp.linear_coefficients(T, lam, 0.0, np.inf, self.T_grid, self.K1_grid,
                                                self.r0_grid, self.M, self.Aq, self.pq, A0T,
                                                KlT, vec[0])
        _interp.interpolate_packed(idx, theta, self.Kst_grid, kst)
        _packed.nonlinear_force(kst, A0T, q, x[0], x[1], x[2], vec[1], vec[2])
        P = self.n_pairs
        S = np.zeros((n, n))
        S[self.pair_i, self.pair_l] = 3.0 * x[1, :P] - x[2, :P]  # the packed pairs (i <= l)
        S += S.T - np.diag(np.diag(S))  # exact: e + 0 off the diagonal, 2e - e on it
        return vec[0] + q @ KlT + vec[2], KlT.T + S

    def residual_dense(self, q, T, lam=0.0):
        r"""Restoring force from the dense tensors (einsum reference), q (N,) or (B, N)."""
        q = self._q("q", q)
        co = self.coefficients(T, lam)
        return (co.f0 + q @ co.Kl.T + np.einsum("ijk,...j,...k->...i", co.K2, q, q)
                + np.einsum("ijkl,...j,...k,...l->...i", co.K3, q, q, q))

    def potential_energy(self, q, T):
        r"""Structural potential :math:`V(q;T) = r_0 q + \tfrac12 q K_1 q + \tfrac13 K_2(q,q,q)
        + \tfrac14 K_3(q,q,q,q)` (its gradient is :math:`r`), for :math:`\lambda = 0`.

        Parameters
        ----------
        q : array_like (N,) or (B, N)
        T : float
            Temperature (deg C).

        Returns
        -------
        float or ndarray (B,)
            Nondimensional energy (same scaling as ``M q'^2 / 2``).
        """
        q = self._q("q", q)
        co = self.coefficients(T, 0.0)
        n = self.N
        qq = (q[..., :, None] * q[..., None, :]).reshape(q.shape[:-1] + (n * n,))
        k2m = co.K2.reshape(n, n * n)
        k3m = co.K3.reshape(n * n, n * n)
        V = (q @ co.r0 + 0.5 * np.einsum("...i,ij,...j->...", q, co.K1, q)
             + np.einsum("...i,ia,...a->...", q, k2m, qq) / 3.0
             + np.einsum("...a,ab,...b->...", qq, k3m, qq) / 4.0)
        return float(V) if np.ndim(V) == 0 else V

    def total_energy(self, q, v, T):
        r"""Mechanical energy :math:`\tfrac12 q'^T M q' + V(q;T)`, conserved when
        :math:`\lambda = 0` and :math:`c = 0`.

        Parameters
        ----------
        q, v : array_like (N,) or (B, N)
        T : float

        Returns
        -------
        float or ndarray (B,)
        """
        v = self._q("v", v)
        kin = 0.5 * np.einsum("...i,ij,...j->...", v, self.M, v)
        return self.potential_energy(q, T) + (float(kin) if np.ndim(kin) == 0 else kin)

    def consistent_acceleration(self, q, v, T, lam=0.0, c=None):
        r"""Acceleration that satisfies the equation of motion at a given state.

        Solves :math:`M a = -(c M v + r(q;T) + \lambda (A_q q + p_q))`.

        Parameters
        ----------
        q, v : array_like (N,) or (B, N)
        T, lam, c : float or array_like (B,)
            Per state; ``c=None`` uses :math:`g_a = \sqrt{\lambda\mu/M}`.

        Returns
        -------
        ndarray, shape of ``q``
        """
        q = self._q("q", q)
        v = self._q("v", v)
        if v.shape != q.shape:
            raise SmahcInputError("v", f"expected shape {q.shape} (that of q), got {v.shape}")
        qb = np.atleast_2d(q)
        vb = np.atleast_2d(v)
        B = qb.shape[0]
        T = _broadcast("T", T, B)
        lam = _broadcast("lam", lam, B)
        c = _broadcast("c", self.damping(lam, c), B, nonnegative=True)
        out = np.empty_like(qb)
        for b in range(B):
            r = self.residual(qb[b], T[b], lam[b])
            y = np.linalg.solve(self._chol, r)
            out[b] = -c[b] * vb[b] - np.linalg.solve(self._chol.T, y)
        return out[0] if q.ndim == 1 else out


def _broadcast(name, value, B, *, nonnegative=False):
    """Scalar or (B,) -> finite float64 (B,)."""
    if isinstance(value, (float, int)) and not isinstance(value, bool):
        x = float(value)
        if not math.isfinite(x):
            raise SmahcInputError(name, "contains NaN or Inf")
        if nonnegative and x < 0.0:
            raise SmahcInputError(name, "must be >= 0")
        return np.full(B, x)
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(B, float(arr))
    if arr.shape != (B,):
        raise SmahcInputError(name, f"expected a scalar or shape ({B},), got {arr.shape}")
    if not _all_finite(arr):
        raise SmahcInputError(name, "contains NaN or Inf")
    if nonnegative and (arr < 0.0).any():
        raise SmahcInputError(name, "must be >= 0")
    arr = np.ascontiguousarray(arr)
    # the kernels are compiled for writeable arrays (a read-only one is another numba type)
    return arr if arr.flags.writeable else arr.copy()
