"""Static aerothermal state of the reduced-order model (formulation secs. 5 and 7).

The ROM's static equations are the cubic system

    R(q) = r(q; dT) + lam (Aq q + pq) = 0,    J(q) = dr/dq + lam Aq,

(:class:`~solver.rom.model.ReducedModel`), solved by Newton-Raphson. Contract as
:mod:`solver.static`: every result carries ``converged``, ``iterations``, ``residual``,
``step`` and ``status``; a state that did not converge has ``q`` all NaN (the last
iterate is kept in ``last_iterate``), so a failure is never mistaken for a number.

* :func:`rom_static_state`: Newton at one ``(dT, lam)``; converged when the step
  ``max|dq_i| <= tol`` (``q`` is in units of ``h``, so ``tol`` is a deflection over
  ``h``) and the scaled residual ``max|R_i| / max_i K1_ii <= rtol`` (a force over a
  stiffness: again a deflection over ``h``).
* :func:`rom_static_path`: continuation in ``dT`` or ``lam`` from the previous state
  (secant predictor, step bisection), with the seed onto the postbuckled branch of a
  flat panel when the trivial state is unstable: if ``max|w|/h < 1e-6`` and the lowest
  eigenvalue of ``J`` (symmetrised, against ``Mq``) is negative, add
  ``seed_sign * seed_amplitude`` (default ``+0.5``) ``h`` of that eigenvector
  (scaled so that its largest nodal ``|w|`` is ``h``, that node positive: the FE
  seed's convention) and re-solve.
* :class:`StaticBranch`: the states along ``lam`` at one ``dT`` on one branch (jumps to
  a remote branch past a fold refused: the branch ends there).
* :func:`rom_static_state_at`: the state at ``(dT, lam)`` by continuation from
  ``dT = 0`` (or the grid's nearest temperature; steps <= 5 C, then ``lam`` steps <= 50), like
  :func:`smahc.commands.fe.static_state_at`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from solver.errors import SmahcInputError
from solver.static import StaticPath, continuation

__all__ = [
    "RomStaticPath",
    "StaticBranch",
    "RomStaticState",
    "lowest_mode",
    "rom_static_path",
    "rom_static_state",
    "rom_static_state_at",
]

DEFAULT_TOL = 1e-10
DEFAULT_RTOL = 1e-9


@dataclass(frozen=True)
class RomStaticState:
    """One ROM static equilibrium (or a failed attempt at one).

    Attributes
    ----------
    q : ndarray, shape (N,)
        Modal amplitudes (``w/h`` per unit ``q_i``); all NaN when not converged.
    dT, lam : float
        Temperature rise (deg C) and nondimensional dynamic pressure.
    converged : bool
    iterations : int
    residual : float
        ``max|R_i| / max_i K1_ii`` at the last iterate.
    step : float
        Last Newton step ``max|dq_i|``.
    status : str
        ``"converged"``, ``"max_iterations"``, ``"nonfinite"`` or ``"singular"``.
    wmax_over_h : float
        Signed largest nodal ``|w|/h`` (NaN when not converged).
    w_center_over_h : float
        ``w/h`` at the panel centre (NaN when not converged).
    last_iterate : ndarray, shape (N,)
        For diagnosis only.
    """

    q: np.ndarray
    dT: float
    lam: float
    converged: bool
    iterations: int
    residual: float
    step: float
    status: str
    wmax_over_h: float
    w_center_over_h: float
    last_iterate: np.ndarray = field(repr=False)


def _make_state(rom, q, dT, lam, converged, it, res, step, status) -> RomStaticState:
    q = np.asarray(q, dtype=float)
    if converged:
        qo = q.copy()
        wmax, wc = rom.wmax_over_h(q), float(rom.w_center_over_h(q))
    else:
        qo = np.full_like(q, np.nan)
        wmax = wc = float("nan")
    qo.setflags(write=False)
    last = q.copy()
    last.setflags(write=False)
    return RomStaticState(qo, float(dT), float(lam), bool(converged), int(it), float(res),
                          float(step), status, float(wmax), float(wc), last)


def _residual_scale(rom, dT) -> float:
    K1 = rom.coefficients(dT).K1
    s = float(np.max(np.abs(np.diag(K1))))
    return s if s > 0 else 1.0


def rom_static_state(rom, dT: float, lam: float = 0.0, q0=None, tol: float = DEFAULT_TOL, *,
                     rtol: float = DEFAULT_RTOL, max_iter: int = 50,
                     max_step: float = 2.0) -> RomStaticState:
    """Newton-Raphson for the ROM's static state at ``(dT, lam)``.

    Parameters
    ----------
    rom : ReducedModel
    dT : float
        Temperature rise (deg C), inside ``rom.dT_grid``.
    lam : float
        Nondimensional dynamic pressure.
    q0 : array_like (N,), optional
        Initial guess (default zero: the undeformed initial shape).
    tol : float
        Step tolerance on ``max|dq_i|`` (``q`` in units of ``h``).
    rtol : float
        Tolerance on ``max|R_i| / max_i K1_ii``.
    max_iter : int
    max_step : float
        Largest accepted Newton step ``max|dq_i|`` (longer steps are shortened to it:
        a cubic's Newton iteration can otherwise overshoot far from the solution).

    Returns
    -------
    RomStaticState
    """
    rom.locate(dT)  # validates dT
    lam = float(lam)
    if not np.isfinite(lam):
        raise SmahcInputError("lam", f"must be finite (got {lam})")
    q = np.zeros(rom.N) if q0 is None else np.array(q0, dtype=float)
    if q.shape != (rom.N,) or not np.all(np.isfinite(q)):
        raise SmahcInputError("q0", f"must be a finite vector of shape ({rom.N},) "
                              f"(got shape {q.shape})")
    scale = _residual_scale(rom, dT)
    step, res = np.inf, np.inf
    for it in range(1, max_iter + 1):
        R = rom.force(q, dT, lam)
        res = float(np.max(np.abs(R))) / scale
        if not np.isfinite(res):
            return _make_state(rom, q, dT, lam, False, it, res, step, "nonfinite")
        J = rom.tangent(q, dT, lam)
        try:
            dq = sla.solve(J, -R, check_finite=False)
        except (sla.LinAlgError, ValueError):
            return _make_state(rom, q, dT, lam, False, it, res, step, "singular")
        if not np.all(np.isfinite(dq)):
            return _make_state(rom, q, dT, lam, False, it, res, step, "singular")
        step = float(np.max(np.abs(dq)))
        if step > max_step:
            dq *= max_step / step
        q = q + dq
        if step <= tol:
            res = float(np.max(np.abs(rom.force(q, dT, lam)))) / scale
            if res <= rtol:
                return _make_state(rom, q, dT, lam, True, it, res, step, "converged")
    return _make_state(rom, q, dT, lam, False, max_iter, res, step, "max_iterations")


def lowest_mode(rom, q, dT: float, lam: float = 0.0):
    """Lowest eigenpair of the symmetrised tangent against ``Mq``.

    Returns
    -------
    k : float
        Lowest eigenvalue of ``sym(J) phi = k Mq phi`` (``(omega/omega0)^2``); negative
        means the state is unstable.
    phi : ndarray (N,)
        Eigenvector scaled so that its largest nodal ``|w|/h`` is 1, that node positive.
    """
    J = rom.tangent(q, dT, lam)
    J = 0.5 * (J + J.T)
    k, v = sla.eigh(J, rom.Mq, subset_by_index=[0, 0], check_finite=False)
    phi = v[:, 0]
    w = rom.deflection_over_h(phi).ravel()
    phi = phi / w[np.argmax(np.abs(w))]
    return float(k[0]), phi


@dataclass(frozen=True)
class RomStaticPath(StaticPath):
    """ROM static states along a continuation parameter.

    Attributes
    ----------
    parameter : str
        ``"dT"`` or ``"lam"``.
    values : ndarray (m,)
    states : tuple of RomStaticState
    log : tuple of str
        What the continuation did (seeds, bisections, failures).
    """

    @property
    def q(self) -> np.ndarray:
        """States, shape (m, N) (NaN rows where not converged)."""
        return np.array([s.q for s in self.states])


def _seed(rom, st, log, amplitude, sign, tol):
    if not (rom.is_flat and st.converged):
        return st
    if np.max(np.abs(rom.deflection_over_h(st.q))) > 1e-6:
        return st
    k, phi = lowest_mode(rom, st.q, st.dT, st.lam)
    if k >= 0:
        return st
    trial = rom_static_state(rom, st.dT, st.lam, st.q + sign * amplitude * phi, tol)
    if trial.converged and np.max(np.abs(rom.deflection_over_h(trial.q))) > 1e-3:
        log.append(f"dT={st.dT:g}: trivial state unstable (k_min={k:.3g}); seeded the "
                   f"postbuckled branch with {sign * amplitude:+g} h of the lowest mode")
        return trial
    log.append(f"dT={st.dT:g}: trivial state unstable but the buckled-branch seed did not "
               "converge")
    return st


def rom_static_path(rom, values, parameter: str = "dT", *, dT: float = 0.0, lam: float = 0.0,
                    seed: bool = True, seed_amplitude: float = 0.5, seed_sign: float = 1.0,
                    q0=None, max_bisections: int = 6, tol: float = DEFAULT_TOL) -> RomStaticPath:
    """Continuation of the ROM's static state over ``dT`` or ``lam``.

    Parameters
    ----------
    rom : ReducedModel
    values : array_like (m,)
        Parameter values in path order.
    parameter : {"dT", "lam"}
    dT, lam : float
        The fixed value of the other parameter.
    seed : bool
        Seed the postbuckled branch of a flat panel (``dT`` paths only).
    seed_amplitude, seed_sign : float
        Amplitude (in ``h``) and sign of the seed.
    q0 : array_like (N,), optional
        Starting guess for the first value.
    max_bisections : int
        Halvings of a failed increment before the point is reported failed.
    tol : float

    Returns
    -------
    RomStaticPath
    """
    if parameter not in ("dT", "lam"):
        raise SmahcInputError("parameter", f"must be 'dT' or 'lam' (got {parameter!r})")
    values = np.asarray(values, dtype=float).ravel()
    if not np.all(np.isfinite(values)):
        raise SmahcInputError("values", "must be finite")

    def solve_at(p, guess):
        args = {"dT": dT, "lam": lam, parameter: p}
        return rom_static_state(rom, args["dT"], args["lam"], guess, tol)

    def seed_fn(st, log):
        return _seed(rom, st, log, seed_amplitude, seed_sign, tol)

    states, log = continuation(
        solve_at, values, np.zeros(rom.N) if q0 is None else np.asarray(q0, dtype=float),
        vector=lambda st: st.q, parameter=parameter, max_bisections=max_bisections,
        seed=seed_fn if (seed and parameter == "dT") else None)
    return RomStaticPath(parameter, values, states, log)


def rom_static_state_at(rom, dT: float, lam: float = 0.0, max_step: float = 5.0):
    """ROM static state at ``(dT, lam)`` by continuation from the unloaded panel.

    ``dT`` in steps of at most ``max_step`` (deg C) with the postbuckled seed, from
    ``dT = 0`` (from the grid temperature nearest to it when ``0`` lies outside
    ``rom.dT_grid``: a ROM built on ``[10, 10]`` starts at ``dT = 10`` from ``q = 0``),
    then ``lam`` in steps of at most 50 (no seed): the ROM twin of
    :func:`smahc.commands.fe.static_state_at`.

    Returns
    -------
    state : RomStaticState
    log : tuple of str
    """
    rom.locate(dT)
    start = float(np.clip(0.0, rom.dT_grid[0], rom.dT_grid[-1]))
    n = max(1, int(np.ceil(abs(dT - start) / max_step)))
    path = rom_static_path(rom, np.linspace(start, dT, n + 1), "dT")
    st = path.states[-1]
    if lam != 0.0 and st.converged:
        n_l = max(1, int(np.ceil(abs(lam) / 50.0)))
        pl = rom_static_path(rom, np.linspace(0.0, lam, n_l + 1), "lam", dT=dT, q0=st.q,
                             seed=False)
        return pl.states[-1], path.log + pl.log
    return st, path.log


class StaticBranch:
    """ROM static states along ``lambda`` at one ``dT``, on one branch (memoised).

    The state at ``lambda = 0`` is Newton's from ``q0`` when given (the certificate passes
    the FE static state projected on the basis), else :func:`rom_static_state_at`'s
    continuation from the unloaded panel. :meth:`at` continues it in ``lambda`` (secant
    predictor, steps <= ``STEP``, halved down to ``MIN_STEP``) and refuses a state that
    leaves the branch (:meth:`_jumped`: past a fold Newton can land on a remote branch),
    so that the branch ends where the FE tracker's does (:class:`solver.flutter.
    aerostatic._StaticTracker`). ``ok`` says whether the state at ``lambda = 0``
    converged; ``pts`` holds the ``(lambda, q)`` reached.
    """

    STEP = 10.0  # largest continuation step in lambda
    MIN_STEP = 0.01  # halved steps end the branch below this
    JUMP_TOL = 0.05  # in h

    def __init__(self, rom, dT: float, q0=None):
        self.rom, self.dT = rom, float(dT)
        st = None
        if q0 is not None and np.all(np.isfinite(q0)):
            st = rom_static_state(rom, self.dT, 0.0, q0)
        if st is None or not st.converged:
            st, _ = rom_static_state_at(rom, self.dT, 0.0)
        self.ok = bool(st.converged)
        self.pts = [(0.0, np.array(st.q))] if self.ok else []
        # a state with Aq q + pq = 0 balances every lambda (flat panel, unloaded by the
        # flow): no continuation needed
        self.fixed = self.ok and not np.any(rom.Aq @ st.q + rom.pq)
        self.eigs_memo: dict = {}

    def at(self, lam: float):
        """The ROM static state at ``lam`` on the branch (None past its end)."""
        if not self.pts:
            return None
        if self.fixed:
            return self.pts[0][1]
        lam = float(lam)
        lams = np.array([p[0] for p in self.pts])
        i = int(np.argmin(np.abs(lams - lam)))
        l_cur, q_cur = self.pts[i]
        if l_cur == lam:
            return q_cur
        sgn = 1.0 if lam > l_cur else -1.0
        step = min(self.STEP, abs(lam - l_cur))
        while sgn * (lam - l_cur) > 1e-12:
            step = min(step, abs(lam - l_cur))
            l_new = lam if step >= abs(lam - l_cur) - 1e-12 else l_cur + sgn * step
            pred = self._predict(l_new, l_cur, q_cur)
            st = rom_static_state(self.rom, self.dT, l_new, pred)
            if st.converged and not self._jumped(q_cur, pred, st.q):
                self.pts.append((l_new, np.array(st.q)))
                l_cur, q_cur = l_new, self.pts[-1][1]
                step = min(self.STEP, 2 * step)
                continue
            step *= 0.5
            if step < self.MIN_STEP:
                return None
        return q_cur

    def _predict(self, lam, l1, q1):
        """Secant prediction from the two points of the branch nearest ``l1``."""
        others = [p for p in self.pts if p[0] != l1]
        if not others:
            return q1
        l2, q2 = min(others, key=lambda p: abs(p[0] - l1))
        if abs(lam - l1) > 2.0 * abs(l1 - l2):
            return q1
        return q1 + (q1 - q2) * (lam - l1) / (l1 - l2)

    def last_below(self, lam: float):
        """``(lambda, q)`` of the branch's point reached nearest below ``lam`` (None)."""
        below = [p for p in self.pts if p[0] <= lam]
        return max(below, key=lambda p: p[0]) if below else None

    def _jumped(self, q_from, pred, q) -> bool:
        """Whether ``q`` left the branch: farther from the secant prediction ``pred`` than
        ``JUMP_TOL h + 0.5 |pred - q_from|`` (largest nodal ``w``), the FE tracker's rule
        (:class:`solver.flutter.aerostatic._StaticTracker`): past a fold Newton can land
        on a remote branch."""
        w = self.rom.deflection_over_h
        inc = np.max(np.abs(w(pred) - w(q_from)))
        return bool(np.max(np.abs(w(q) - w(pred))) > self.JUMP_TOL + 0.5 * inc)
