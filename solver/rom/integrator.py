r"""Time integration of the exact cubic reduced-order model: validating wrappers and results.

Equation (formulation sec. 7, Eq. 15 in modal coordinates; nondimensional time
:math:`\tau = \omega_0 t`, primes are :math:`d/d\tau`)

.. math::

    M q'' + c M q' + r(q; T) + \lambda (A_q q + p_q) = 0,

    r(q; T) = r_0(T) + K_1(T) q + K_2(T)(q, q) + K_3(T)(q, q, q),

integrated by Newmark's average-acceleration rule (beta = 1/4, gamma = 1/2) with Newton
iterations; the kernels are in :mod:`solver.rom.newmark`.

Symbols
-------
==================  =====================================================================
``q, v, a``         :math:`q, q', q''` modal coordinates and their tau-derivatives (N,)
``M``               :math:`M_q` (N, N) reduced mass, symmetric positive definite
``Aq, pq``          :math:`A_q` (N, N) aerodynamic stiffness (not symmetric), :math:`p_q` (N,)
``K1_grid``         :math:`K_1(T)` (nT, N, N), symmetric
``K2_grid``         :math:`K_2(T)` (nT, N, N, N), fully symmetric
``K3_grid``         :math:`K_3(T)` (nT, N, N, N, N), fully symmetric (PSD quartic if flat)
``r0_grid``         :math:`r_0(T)` (nT, N)
``T_grid``          temperatures (nT,) in deg C, strictly increasing
``lam``             :math:`\lambda`, nondimensional dynamic pressure
``c``               damping, :math:`g_a = \sqrt{\lambda \mu / M}` by default
``mu_over_M``       :math:`\mu / M`, mass ratio over Mach number
``dt``              :math:`\Delta\tau = \omega_0 \Delta t`, nondimensional step
``V``               potential :math:`V(q) = r_0 q + q K_1 q / 2 + K_2(q,q,q) / 3 + K_3(q,q,q,q) / 4`
==================  =====================================================================

Coefficients are interpolated linearly in ``T`` (clamped outside ``T_grid``; the clamp is
reported) and packed once per call per panel, never per step.

Typical use (a vector environment)::

    system = CubicSystem(M, Aq, pq, T_grid, K1_grid, K2_grid, K3_grid, r0_grid,
                         mu_over_M=0.01)
    stepper = NewmarkStepper(system, dt=0.004)
    q, v = np.zeros((B, N)), np.zeros((B, N))
    a = system.consistent_acceleration(q, v, T, lam)
    res = stepper.advance(q, v, a, T, lam, n_steps=50)   # in place
    assert res.all_ok
"""

from __future__ import annotations

import itertools
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np

from solver.errors import SmahcInputError, real_number
from solver.rom import codes as _codes
from solver.rom import interp as _interp
from solver.rom import lanes as _lanes
from solver.rom import newmark as _nm
from solver.rom import packed as _packed

__all__ = [
    "BatchResult",
    "CubicCoefficients",
    "CubicSystem",
    "IntegrationResult",
    "AUTO_JACOBIAN",
    "JACOBIAN_MODES",
    "STOP_RULES",
    "PREDICTORS",
    "NewmarkStepper",
    "STATUS_NAMES",
    "aerodynamic_damping",
    "consistent_acceleration",
    "integrate",
    "integrate_batch",
    "potential_energy",
    "run_chunks",
    "total_energy",
]

#: status code -> name, as reported per panel
STATUS_NAMES = {
    _codes.STATUS_OK: "ok",
    _codes.STATUS_NEWTON: "newton_not_converged",
    _codes.STATUS_NONFINITE: "nonfinite",
}

#: Jacobian policy name -> kernel mode (see :mod:`solver.rom.newmark`)
#: packed columns are zero-padded to a multiple of this (one AVX2 vector): no scalar remainder
_PAD = 4

#: predictor name -> kernel code
PREDICTORS = {
    "linearised": _codes.PREDICTOR_LINEARISED,
    "adaptive": _codes.PREDICTOR_ADAPTIVE,
    "extrapolated": _codes.PREDICTOR_EXTRAPOLATED,
    "constant": _codes.PREDICTOR_CONSTANT,
}

#: the policy ``jacobian="auto"`` picks: with the linearised predictor and the predicted
#: stop, modified Newton takes as many iterations as full Newton with one LU a step
#: (faster at N = 6 and 12, scripts/bench_newmark.py), and "adaptive" skips that LU while
#: steps converge at once (near-linear motion: 26 % less time a step on the environment's
#: N = 12 panel), the same as "predictor" in a limit cycle
AUTO_JACOBIAN = "adaptive"

#: stopping-test name -> kernel code
STOP_RULES = {
    "plain": _codes.STOP_PLAIN,
    "contraction": _codes.STOP_CONTRACTION,
    "predicted": _codes.STOP_PREDICTED,
}

#: kernels of :meth:`NewmarkStepper.advance` (see its ``engine`` parameter)
ENGINES = ("auto", "serial", "lanes")
#: ``engine="auto"`` takes the lane kernel from this batch size on: large batches, where its
#: 1.4-2x pays for its one-time compilation (about 17 s, then cached); small ones (sweeps of
#: a few dozen panels, the tests) keep the serial kernel, compiled anyway for one panel
AUTO_LANES_MIN_BATCH = 64

JACOBIAN_MODES = {
    "adaptive": _codes.MODE_ADAPTIVE,
    "full": _codes.MODE_FULL,
    "predictor": _codes.MODE_PREDICTOR,
    "reuse": _codes.MODE_REUSE,
}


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


# --------------------------------------------------------------------------- threads
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def _forget_pool() -> None:
    """In a forked child: the pool's threads were not inherited (and the lock may have
    been held by one of them), so start afresh."""
    global _pool, _pool_lock
    _pool = None
    _pool_lock = threading.Lock()


os.register_at_fork(after_in_child=_forget_pool)


def run_chunks(fn, n_chunks: int) -> None:
    """``fn(s)`` for ``s = 0 .. n_chunks - 1``: chunk 0 in the calling thread, the others in
    a shared pool of threads (the kernels release the GIL), created on first use. Exceptions
    propagate; every chunk has finished when this returns.
    """
    if n_chunks <= 1:
        fn(0)
        return
    global _pool
    with _pool_lock:
        if _pool is None:
            # callers use at most numba.get_num_threads() <= NUMBA_NUM_THREADS chunks (more
            # would queue, still correct)
            _pool = ThreadPoolExecutor(
                max_workers=max(1, int(numba.config.NUMBA_NUM_THREADS) - 1),
                thread_name_prefix="smahc-newmark")
        pool = _pool
    futures = [pool.submit(fn, s) for s in range(1, n_chunks)]
    try:
        fn(0)
    finally:
        for f in futures:
            f.result()


@dataclass(frozen=True)
class IntegrationResult:
    r"""Outcome of :meth:`NewmarkStepper.integrate` (one panel).

    Attributes
    ----------
    q, v, a : ndarray (N,)
        State :math:`q, q', q''` after ``steps_done`` steps (the last accepted step).
    t : float
        Nondimensional time :math:`\tau` of that state.
    t_recorded : ndarray (n_rec,)
        Times of the recorded states (row 0 is the initial state).
    q_recorded, v_recorded : ndarray (n_rec, N)
        Recorded :math:`q, q'` every ``record_every`` steps (empty if not recording);
        truncated to the rows reached when the integration stopped early.
    status : str
        ``"ok"``, ``"newton_not_converged"`` or ``"nonfinite"``.
    steps_done, n_steps : int
        Steps accepted and requested.
    newton_iterations_max : int
        Largest number of Newton iterations in one step.
    newton_iterations_mean : float
        Mean per accepted step (NaN if none).
    jacobian_refreshes : int
        LU factorisations of the iteration matrix.
    T_clamped : bool
        True if ``T`` was outside the temperature grid (coefficients clamped).
    dt : float
        Step :math:`\Delta\tau`.
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    t: float
    t_recorded: np.ndarray
    q_recorded: np.ndarray
    v_recorded: np.ndarray
    status: str
    steps_done: int
    n_steps: int
    newton_iterations_max: int
    newton_iterations_mean: float
    jacobian_refreshes: int
    T_clamped: bool
    dt: float

    @property
    def converged(self) -> bool:
        """True when every requested step converged."""
        return self.status == "ok" and self.steps_done == self.n_steps


@dataclass(frozen=True)
class BatchResult:
    """Per-panel diagnostics of :meth:`NewmarkStepper.advance` (B panels).

    Attributes
    ----------
    status_code : ndarray (B,) int64
        0 ok, 1 Newton not converged, 2 non-finite (see ``STATUS_NAMES``).
    steps_done : ndarray (B,) int64
        Steps accepted per panel (the state arrays hold that step).
    newton_iterations_max : ndarray (B,) int64
    newton_iterations_total : ndarray (B,) int64
    jacobian_refreshes : ndarray (B,) int64
    T_clamped : ndarray (B,) bool
    n_steps : int
        Steps requested.
    """

    status_code: np.ndarray
    steps_done: np.ndarray
    newton_iterations_max: np.ndarray
    newton_iterations_total: np.ndarray
    jacobian_refreshes: np.ndarray
    T_clamped: np.ndarray
    n_steps: int

    @property
    def status(self) -> tuple:
        """Status name per panel."""
        return tuple(STATUS_NAMES[int(s)] for s in self.status_code)

    @property
    def all_ok(self) -> bool:
        """True when every panel completed every step."""
        return bool(np.all(self.status_code == _codes.STATUS_OK))

    @property
    def newton_iterations_mean(self) -> np.ndarray:
        """Mean Newton iterations per accepted step, per panel (NaN if none)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.newton_iterations_total / self.steps_done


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


# --------------------------------------------------------------------------- the stepper
class NewmarkStepper:
    r"""Newmark average-acceleration integrator bound to one :class:`CubicSystem`.

    Create once per ROM (it holds the work arrays); call :meth:`advance` every control
    interval (batched, in place) or :meth:`integrate` (one panel, with recording). Not
    safe for concurrent calls from several Python threads (shared work arrays).

    Parameters
    ----------
    system : CubicSystem
    dt : float
        Step :math:`\Delta\tau = \omega_0 \Delta t > 0` (nondimensional).
    tol : float
        Newton test ``||du||_inf <= tol * (q_scale + ||q_{n+1}||_inf)`` with
        ``du = -J^{-1} R`` the Newton correction (a residual test in the norm of the
        iteration matrix).
    q_scale : float
        Absolute scale of ``q`` in the test (> 0).
    max_iter : int
        Newton iterations per step before ``"newton_not_converged"``.
    jacobian : {"auto", "adaptive", "predictor", "full", "reuse"}
        Jacobian policy: factorise the iteration matrix at each step's predictor and keep it
        for that step's iterations (``"predictor"``: modified Newton), refactorise it at
        every iterate (``"full"``: Newton), keep it across steps (``"reuse"``: pays off only
        when the matrix is dominated by ``4 M / dt^2``), or keep it across steps but
        refactorise at the predictor of every step that follows one needing two or more
        iterations (``"adaptive"``). ``"auto"`` (default) picks :data:`AUTO_JACOBIAN`
        (``"adaptive"``, the fastest in scripts/bench_newmark.py). All refresh the matrix
        when the contraction ratio exceeds ``rho``; all stop on the same tolerance.
    rho : float
        Refresh threshold on ``||du_k|| / ||du_{k-1}||``, in (0, 1).
    predictor : {"linearised", "extrapolated", "constant", "adaptive"}
        Initial guess of each step: the linear part solved exactly and the nonlinear force
        extrapolated (``"linearised"``, default: ``A_0 u = -(d + 2 r_nl(q_n) -
        r_nl(q_{n-1}))``, see :mod:`solver.rom.newmark`), or from ``a_{n+1} ~ 2 a_n -
        a_{n-1}``, ``a_{n+1} ~ a_n``, or per coordinate whichever of the two was closer at
        the last step. Affects the iteration count only.
    stop : {"predicted", "contraction", "plain"}
        Stopping test of the Newton iterations. ``"plain"``: ``||du_k||`` below the bound.
        ``"contraction"``: also when the contraction estimate of the remaining error is
        below it, ``theta / (1 - theta) ||du||`` (``theta = ||du_k|| / ||du_{k-1}|| <=
        1/2``) after a modified-Newton iteration, ``4 theta^2 ||du||`` (``theta <= 0.1``)
        after two Newton steps (saves the confirming iteration). ``"predicted"`` (default):
        also after the first iteration, when it was a Newton step, if ``4 C ||du_1||^2`` is
        below the bound, ``C = ||du_2|| / ||du_1||^2`` being the Newton constant measured
        at a recent step (re-measured at least every ``REMEASURE_EVERY`` = 8 steps; see
        :func:`solver.rom.newmark.panels_run`). Mostly one iteration a step; with the
        linearised predictor, none where an a-priori bound shows the nonlinear force
        below ``tol`` relative to the motion (linear steps, see :mod:`solver.rom.newmark`).
    n_slots : int, optional
        Parallel chunks (threads) provided for (default ``numba.config.NUMBA_NUM_THREADS``).
    engine : {"auto", "serial", "lanes"}
        Kernel of :meth:`advance`. ``"serial"``: :func:`solver.rom.newmark.panels_run`, one
        panel after another. ``"lanes"``: :func:`solver.rom.lanes.lanes_run`, groups of
        :data:`solver.rom.lanes.LANES` panels in lock-step, one per SIMD lane (default
        policy only: ``jacobian="adaptive"``, ``predictor="linearised"``,
        ``stop="predicted"``; else serial). ``"auto"`` (default): lanes for batches of at
        least :data:`AUTO_LANES_MIN_BATCH` (64) panels with the default policy. Every
        engine gives the same results bit for bit; the lane kernel is compiled on its
        first use (about 17 s once, then cached).

    Notes
    -----
    With ``"reuse"`` the Jacobian is refreshed at the first step of each call, so splitting
    ``n`` steps into several calls changes the result within the tolerance only.
    """

    def __init__(self, system, dt, *, tol=1e-10, q_scale=1.0, max_iter=20,
                 jacobian="auto", rho=0.25, predictor="linearised",
                 stop="predicted", n_slots=None, engine="auto"):
        if not isinstance(system, CubicSystem):
            raise SmahcInputError("system", f"expected a CubicSystem, got {type(system).__name__}")
        self.system = system
        self.dt = _finite_scalar("dt", dt, positive=True)
        self.tol = _finite_scalar("tol", tol, positive=True)
        self.q_scale = _finite_scalar("q_scale", q_scale, positive=True)
        self.max_iter = _int_scalar("max_iter", max_iter, 1)
        if jacobian != "auto" and jacobian not in JACOBIAN_MODES:
            raise SmahcInputError("jacobian", f"expected 'auto' or one of "
                                  f"{sorted(JACOBIAN_MODES)}, got {jacobian!r}")
        if jacobian == "auto":
            jacobian = AUTO_JACOBIAN
        self.jacobian = jacobian
        self._mode = JACOBIAN_MODES[jacobian]
        self.rho = _finite_scalar("rho", rho, positive=True)
        if not self.rho < 1.0:
            raise SmahcInputError("rho", f"must be < 1, got {self.rho}")
        if n_slots is None:
            n_slots = int(numba.config.NUMBA_NUM_THREADS)
        self.n_slots = _int_scalar("n_slots", n_slots, 1)
        if predictor not in PREDICTORS:
            raise SmahcInputError("predictor", f"expected one of {sorted(PREDICTORS)}, "
                                  f"got {predictor!r}")
        self.predictor = predictor
        self._predictor = PREDICTORS[predictor]
        if stop not in STOP_RULES:
            raise SmahcInputError("stop", f"expected one of {sorted(STOP_RULES)}, got {stop!r}")
        self.stop = stop
        self._stop = STOP_RULES[stop]
        if engine not in ENGINES:
            raise SmahcInputError("engine", f"expected one of {list(ENGINES)}, got {engine!r}")
        self.engine = engine
        self._lanes_ok = (self._mode == _codes.MODE_ADAPTIVE
                          and self._predictor == _codes.PREDICTOR_LINEARISED
                          and self._stop == _codes.STOP_PREDICTED)
        self._lane_work = {}
        n = system.N
        npair = system.n_pairs
        npad = system.n_pairs_padded
        # chunk s works in slot s * stride: >= 64 bytes between the smallest per-slot arrays
        # (piv: N int64) of different threads, so they never share a cache line
        self._slot_stride = 1 + -(-64 // (8 * n))
        S = self.n_slots * self._slot_stride
        self._wKst = np.zeros((S, n + npair, npad))
        self._wA0T = np.zeros((S, n, n))
        self._wQT = np.zeros((S, n, n))
        self._wLU = np.zeros((S, n, n))
        self._wpiv = np.zeros((S, n), dtype=np.int64)
        self._wA0iT = np.zeros((S, n, n))
        self._wpiv0 = np.zeros((S, n), dtype=np.int64)
        self._wvecN = np.zeros((S, _codes.N_VEC_N, n))
        self._wvecX = np.zeros((S, _codes.N_VEC_X, max(n + npair, npad)))
        self._rec_dummy = np.zeros((1, n))
        self._info1 = np.zeros((1, _codes.INFO_SIZE), dtype=np.int64)

    def _work(self, w):
        """Work slot ``w``: ``(Kst, A0T, QT, LU, piv, A0iT, piv0, vecN, vecX)`` as
        :func:`solver.rom.newmark.panels_run` takes them."""
        return (self._wKst[w], self._wA0T[w], self._wQT[w], self._wLU[w], self._wpiv[w],
                self._wA0iT[w], self._wpiv0[w], self._wvecN[w], self._wvecX[w])

    def _settings(self):
        """The ROM arrays and solver settings, ``(T_grid, ..., pq, tol, q_scale, max_iter,
        mode, rho, predictor, stop)``, as :func:`solver.rom.newmark.panels_run` takes them
        after ``n_steps``."""
        return (*self.system.kernel_arrays(), self.tol, self.q_scale, self.max_iter,
                self._mode, self.rho, self._predictor, self._stop)

    def make_info(self, B):
        """Preallocated ``info`` (B, INFO_SIZE) int64 array for :meth:`advance`."""
        return np.zeros((B, _codes.INFO_SIZE), dtype=np.int64)

    def _state(self, name, arr, B=None):
        n = self.system.N
        if not isinstance(arr, np.ndarray) or arr.dtype != np.float64 or arr.ndim != 2 \
                or not arr.flags.c_contiguous or not arr.flags.writeable:
            raise SmahcInputError(name, f"expected a writeable C-contiguous float64 array of "
                                        f"shape (B, {n}) (advanced in place)")
        if arr.shape[1] != n or (B is not None and arr.shape[0] != B):
            raise SmahcInputError(name, f"expected shape ({'B' if B is None else B}, {n}), "
                                        f"got {arr.shape}")
        if not _all_finite(arr):
            raise SmahcInputError(name, "contains NaN or Inf")
        return arr

    def _use_lanes(self, B):
        if not self._lanes_ok or self.engine == "serial":
            return False
        return self.engine == "lanes" or B >= AUTO_LANES_MIN_BATCH

    def _lanes_work(self, slot):
        """The lane kernel's group work arrays of chunk ``slot`` (allocated on first use)."""
        w = self._lane_work.get(slot)
        if w is None:
            shapes = _lanes.lane_work_shapes(self.system.N, self.system.n_pairs,
                                             self.system.n_pairs_padded)
            w = tuple(np.zeros(sh, dtype=dt) for sh, dt in zip(shapes, _lanes.LANE_WORK_DTYPES,
                                                               strict=True))
            self._lane_work[slot] = w
        return w

    def _advance_lanes(self, q, v, a, T, lam, c, n_steps, info):
        """:meth:`advance` with the lane kernel: chunks of whole groups of ``LANES``
        panels, then the panels it left (``STATUS_FALLBACK``) with the serial kernel."""
        B = q.shape[0]
        L = _lanes.LANES
        groups = -(-B // L)
        n_chunks = max(1, min(groups, self.n_slots, numba.get_num_threads()))
        head = (q, v, a, T, lam, c, self.dt, n_steps, *self.system.kernel_arrays(),
                self.tol, self.q_scale, self.max_iter, self.rho)
        st = self._slot_stride
        works = [self._lanes_work(s) for s in range(n_chunks)]

        def chunk(s):
            w = self._work(s * st)  # (Kst, A0T, QT, LU, piv, A0iT, piv0, vecN, vecX)
            b0 = min(B, (s * groups) // n_chunks * L)
            b1 = min(B, ((s + 1) * groups) // n_chunks * L)
            _lanes.lanes_run(*head, b0, b1, w[1], w[2], w[3], w[6], w[5], w[7],
                             *works[s], info)

        run_chunks(chunk, n_chunks)
        left = np.flatnonzero(info[:, _codes.INFO_STATUS] == _lanes.STATUS_FALLBACK)
        if left.size:
            full = (self.dt, n_steps, *self._settings())
            for b in left:
                _nm.panels_run(q, v, a, T, lam, c, *full, int(b), int(b) + 1, *self._work(0),
                               0, self._rec_dummy, self._rec_dummy, info)

    def advance(self, q, v, a, T, lam, c=None, n_steps=1, *, info=None):
        r"""Advance B independent panels ``n_steps`` steps in place (parallel over panels).

        The panels are split into ``min(B, n_slots, numba.get_num_threads())`` contiguous
        chunks (so ``numba.set_num_threads`` sets the thread count), one per thread of a
        pool of Python threads, each in its own work slot; the kernel releases the GIL.
        With the lane kernel (``engine``, see the class) the chunks are whole groups of
        :data:`solver.rom.lanes.LANES` panels. Each panel's result is independent of the
        chunking and of the engine, bit for bit.

        Parameters
        ----------
        q, v, a : ndarray (B, N) float64, C-contiguous, in/out
            States :math:`q, q', q''`; on exit each panel's last accepted step.
        T : float or array_like (B,)
            Temperature per panel (deg C), held over the call.
        lam : float or array_like (B,)
            :math:`\lambda` per panel.
        c : float or array_like (B,), optional
            Damping per panel (>= 0); None uses :math:`g_a = \sqrt{\lambda\mu/M}`.
        n_steps : int
        info : ndarray (B, INFO_SIZE) int64, optional
            Preallocated diagnostics output (see :meth:`make_info`).

        Returns
        -------
        BatchResult
            Views into ``info``.
        """
        q = self._state("q", q)
        B = q.shape[0]
        v = self._state("v", v, B)
        a = self._state("a", a, B)
        T = _broadcast("T", T, B)
        lam = _broadcast("lam", lam, B)
        c = _broadcast("c", self.system.damping(lam, c), B, nonnegative=True)
        n_steps = _int_scalar("n_steps", n_steps, 0)
        if info is None:
            info = self.make_info(B)
        elif (not isinstance(info, np.ndarray) or info.dtype != np.int64
              or info.shape != (B, _codes.INFO_SIZE) or not info.flags.c_contiguous):
            raise SmahcInputError("info", f"expected a C-contiguous int64 array of shape "
                                          f"({B}, {_codes.INFO_SIZE})")
        if B > 0 and n_steps > 0 and self._use_lanes(B):
            self._advance_lanes(q, v, a, T, lam, c, n_steps, info)
        elif B > 0:
            n_chunks = max(1, min(B, self.n_slots, numba.get_num_threads()))
            head = (q, v, a, T, lam, c, self.dt, n_steps, *self._settings())
            st = self._slot_stride

            def chunk(s):
                _nm.panels_run(*head, (s * B) // n_chunks, ((s + 1) * B) // n_chunks,
                               *self._work(s * st), 0, self._rec_dummy, self._rec_dummy, info)

            run_chunks(chunk, n_chunks)
        return BatchResult(
            status_code=info[:, _codes.INFO_STATUS],
            steps_done=info[:, _codes.INFO_STEPS],
            newton_iterations_max=info[:, _codes.INFO_ITER_MAX],
            newton_iterations_total=info[:, _codes.INFO_ITER_TOTAL],
            jacobian_refreshes=info[:, _codes.INFO_REFRESHES],
            T_clamped=info[:, _codes.INFO_CLAMPED].astype(bool),
            n_steps=n_steps,
        )

    def integrate(self, q0, v0, T, lam=0.0, c=None, n_steps=1, *, a0=None,
                  record_every=0, t0=0.0):
        r"""Integrate one panel ``n_steps`` steps, optionally recording ``(q, v)``.

        Parameters
        ----------
        q0, v0 : array_like (N,)
            Initial :math:`q, q'` (not modified).
        T, lam : float
            Temperature (deg C) and :math:`\lambda`, constant over the call.
        c : float, optional
            Damping >= 0; None uses :math:`g_a = \sqrt{\lambda\mu/M}`.
        n_steps : int
        a0 : array_like (N,), optional
            Initial :math:`q''`; default :meth:`CubicSystem.consistent_acceleration`.
        record_every : int
            Record every that many steps (0: no recording). Row 0 is the initial state.
        t0 : float
            Nondimensional time of the initial state.

        Returns
        -------
        IntegrationResult
        """
        sysm = self.system
        n = sysm.N
        q = _float_array("q0", q0, (n,)).copy()
        v = _float_array("v0", v0, (n,)).copy()
        T = _finite_scalar("T", T)
        lam = _finite_scalar("lam", lam)
        c = _finite_scalar("c", sysm.damping(lam, c), nonnegative=True)
        n_steps = _int_scalar("n_steps", n_steps, 0)
        record_every = _int_scalar("record_every", record_every, 0)
        t0 = _finite_scalar("t0", t0)
        if a0 is None:
            a = sysm.consistent_acceleration(q, v, T, lam, c)
        else:
            a = _float_array("a0", a0, (n,)).copy()
        if record_every > 0:
            n_rec = n_steps // record_every + 1
            rec_q = np.empty((n_rec, n))
            rec_v = np.empty((n_rec, n))
            rec_q[0] = q
            rec_v[0] = v
        else:
            rec_q = rec_v = self._rec_dummy
        info = self._info1
        _nm.panels_run(q.reshape(1, n), v.reshape(1, n), a.reshape(1, n), np.array([T]),
                       np.array([lam]), np.array([c]), self.dt, n_steps, *self._settings(),
                       0, 1, *self._work(0),
                       record_every, rec_q, rec_v, info)
        info = info[0]
        steps = int(info[_codes.INFO_STEPS])
        if record_every > 0:
            n_fill = steps // record_every + 1
            rec_q = rec_q[:n_fill]
            rec_v = rec_v[:n_fill]
            t_rec = t0 + self.dt * record_every * np.arange(n_fill)
        else:
            rec_q = np.empty((0, n))
            rec_v = np.empty((0, n))
            t_rec = np.empty(0)
        return IntegrationResult(
            q=q, v=v, a=a, t=t0 + steps * self.dt, t_recorded=t_rec, q_recorded=rec_q,
            v_recorded=rec_v, status=STATUS_NAMES[int(info[_codes.INFO_STATUS])],
            steps_done=steps, n_steps=n_steps,
            newton_iterations_max=int(info[_codes.INFO_ITER_MAX]),
            newton_iterations_mean=(float(info[_codes.INFO_ITER_TOTAL]) / steps if steps
                                    else float("nan")),
            jacobian_refreshes=int(info[_codes.INFO_REFRESHES]),
            T_clamped=bool(info[_codes.INFO_CLAMPED]), dt=self.dt,
        )


# --------------------------------------------------------------------------- functions
def integrate(system, q0, v0, *, T, dt, n_steps, lam=0.0, c=None, a0=None,
              record_every=0, t0=0.0, **stepper_options):
    """One panel: ``NewmarkStepper(system, dt, **stepper_options).integrate(...)``.

    See :meth:`NewmarkStepper.integrate` for the arguments and :class:`NewmarkStepper` for
    ``tol``, ``q_scale``, ``max_iter``, ``jacobian``, ``rho``.

    Returns
    -------
    IntegrationResult
    """
    stepper = NewmarkStepper(system, dt, n_slots=1, **stepper_options)
    return stepper.integrate(q0, v0, T, lam, c, n_steps, a0=a0, record_every=record_every,
                             t0=t0)


def integrate_batch(system, q, v, a, *, T, dt, n_steps, lam=0.0, c=None, info=None,
                    stepper=None, **stepper_options):
    """B panels in place: ``NewmarkStepper(system, dt, ...).advance(q, v, a, ...)``.

    Pass a ``stepper`` (created once) to avoid re-allocating the work arrays per call;
    then ``dt`` must equal ``stepper.dt`` and ``stepper_options`` must be empty.

    Returns
    -------
    BatchResult
    """
    if stepper is None:
        stepper = NewmarkStepper(system, dt, **stepper_options)
    else:
        if stepper.system is not system:
            raise SmahcInputError("stepper", "bound to a different CubicSystem")
        if stepper_options or float(dt) != stepper.dt:
            raise SmahcInputError("stepper", "dt/options differ from the given stepper's")
    return stepper.advance(q, v, a, T, lam, c, n_steps, info=info)


def potential_energy(system, q, T):
    """Module-level alias of :meth:`CubicSystem.potential_energy`."""
    return system.potential_energy(q, T)


def total_energy(system, q, v, T):
    """Module-level alias of :meth:`CubicSystem.total_energy`."""
    return system.total_energy(q, v, T)


def consistent_acceleration(system, q, v, T, lam=0.0, c=None):
    """Module-level alias of :meth:`CubicSystem.consistent_acceleration`."""
    return system.consistent_acceleration(q, v, T, lam, c)
