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

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np

from solver.errors import SmahcInputError
from solver.rom import codes as _codes
from solver.rom import lanes as _lanes
from solver.rom import newmark as _nm
from solver.rom.system import (
    CubicSystem,
    _all_finite,
    _broadcast,
    _finite_scalar,
    _float_array,
    _int_scalar,
)

__all__ = [
    "BatchResult",
    "IntegrationResult",
    "AUTO_JACOBIAN",
    "JACOBIAN_MODES",
    "STOP_RULES",
    "PREDICTORS",
    "NewmarkStepper",
    "STATUS_NAMES",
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

#: Jacobian policy name -> kernel mode (see :mod:`solver.rom.newmark`)
JACOBIAN_MODES = {
    "adaptive": _codes.MODE_ADAPTIVE,
    "full": _codes.MODE_FULL,
    "predictor": _codes.MODE_PREDICTOR,
    "reuse": _codes.MODE_REUSE,
}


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
