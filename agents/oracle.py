r"""The oracle: the least heating that safety allows, a linear program per episode.

With the whole episode known in advance (the flight condition ``lambda(t_k)``, ``T_amb(t_k)``
at the control instants ``t_k = k dt``, the initial temperature ``T_0`` and the thermal
lag ``tau``), the temperature trajectory follows the environment's exact lag over each
interval (:mod:`smahc_env.kernel`, step 2), with ``e = exp(-dt/tau)``::

    T_{k+1} = max(e T_k + (1 - e) u_k, T_amb(t_{k+1})),   T_amb(t_k) <= u_k <= T_max,

``u_k`` the commanded temperature of interval ``k``. The LP keeps the lag linear,
``T_{k+1} = e T_k + (1 - e) u_k``, and asks ``T_{k+1} >= T_amb(t_{k+1})`` as a
constraint: each of its trajectories is played exactly by the environment (whose clip at
``T_amb`` is then inactive). The clip could only help where the ambient rises faster
than full heating follows; :func:`least_trajectory`, which models it, agrees with the LP
to 1e-4 C on the default scenario (seeds 777000-777019). Safety at every control instant is
``lambda(t_k) <= lambda_cr(T_k)`` with the environment's damped flutter table
(piecewise linear in ``T``): the safe set of ``T`` at ``t_k`` is an interval
``[T_lo,k, T_hi,k]`` (the table rises, flattens, then falls; a level it cannot reach
makes the episode infeasible). The heating is the benchmark's ``heating_energy``, the
rectangle rule ``dt sum_{k=1}^{n} (T_k - T_amb(t_k))``. Minimising it is the linear
program, in ``u_0..u_{n-1}`` and ``T_1..T_n``::

    min  dt sum_k (T_k - T_amb,k)
    s.t. T_{k+1} - e T_k - (1 - e) u_k = 0,
         max(T_amb,k, T_lo,k) <= T_k <= T_hi,k,   T_amb,k <= u_k <= T_max,

solved by HiGHS (:func:`scipy.optimize.linprog`) in tens of milliseconds (400 intervals).
:func:`play_lag` replays the commands through the environment's exact lag as a check
(``lag_mismatch``); the lower ends are raised by :data:`T_TOL` (1e-4 C) so that round-off
never puts the played trajectory below the boundary.

What the bound assumes: perfect knowledge of the future flight condition and of the
panel's temperature, the table's boundary as the truth (the ROM's damped boundary is
within 0.2 % of the FE one), safety at the control instants (not between them), and
*never* exceeding ``lambda_cr``: a controller that does exceed it for a while (and
relies on the slow growth of flutter just past the boundary) may heat less; the
benchmark table therefore shows every controller's time beyond ``lambda_cr`` beside its
heating ratio. Riding the boundary exactly is also the edge of stability: under the v1
excitation the response there is undamped (riding it, the oracle reached 0.106 h against
the score's 0.1 h on one of 200 nominal episodes). Under v1 the boundary is therefore the
benchmark's safety rule, the excited boundary ``lambda_s(T)`` of :mod:`smahc_env.safety`
(0.1-0.6 % below ``lambda_cr`` on the default panel: the damping that keeps the excited
response below the threshold with 99.9 % confidence), read by :func:`episode_problem`;
``rule=False`` gives the flutter table's ``lambda_cr``.

An independent solution when the upper ends ``T_hi`` never bind (they do not in the
default scenario, whose top level is below ``lambda_cr(T_max)``): the pointwise least
trajectory :func:`least_trajectory` (a backward pass for the latest start of full
heating, then cooling as fast as the lag allows), which the tests compare with the LP.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from solver.errors import SmahcInputError

from .base import action_for_temperature

__all__ = [
    "OracleController",
    "OracleResult",
    "episode_problem",
    "least_temperatures",
    "least_trajectory",
    "play_lag",
    "safe_intervals",
    "solve_heating_lp",
    "solve_oracle",
]

#: the lower ends ``T_lo`` above ``T_amb`` are raised by this much (deg C) so that the
#: solver's feasibility tolerance (1e-7) and the action's round trip never put the played
#: trajectory below the boundary (it costs at most ``n dt`` times this, 4e-4 C s)
T_TOL = 1e-4


@dataclass(frozen=True, eq=False)
class HeatingProblem:
    """One episode's data for the LP.

    Attributes
    ----------
    T0 : float
        Panel temperature at ``t_0`` (deg C).
    T_amb : ndarray, shape (n + 1,)
        Ambient temperature at ``t_0..t_n`` (deg C).
    lam : ndarray, shape (n + 1,)
        ``lambda`` at ``t_0..t_n`` (the constraint uses ``1..n``).
    T_grid, lcr_grid : ndarray, shape (m,)
        The flutter table ``lambda_cr(T)`` (deg C, nondimensional).
    T_max, dt, tau : float
        Largest command (deg C), control interval and thermal lag (s).
    """

    T0: float
    T_amb: np.ndarray
    lam: np.ndarray
    T_grid: np.ndarray
    lcr_grid: np.ndarray
    T_max: float
    dt: float
    tau: float

    @property
    def n(self) -> int:
        return int(self.T_amb.size - 1)

    @property
    def decay(self) -> float:
        """``e = exp(-dt/tau)`` (0 without a lag)."""
        return math.exp(-self.dt / self.tau) if self.tau > 0 else 0.0


@dataclass(frozen=True, eq=False)
class OracleResult:
    """The LP's solution and diagnostics.

    Attributes
    ----------
    feasible : bool
        HiGHS found an optimum (False: no command keeps the episode safe; ``T_cmd`` then
        the least-violation plan, see ``max_violation``).
    status : int
        :func:`scipy.optimize.linprog` status (0 optimal, 2 infeasible, ...).
    message : str
    T_cmd : ndarray, shape (n,)
        Commands ``u'_k`` to play (deg C).
    T : ndarray, shape (n + 1,)
        The LP's temperatures ``T_0..T_n``.
    heating_energy : float
        ``dt sum_{k>=1} (T_k - T_amb,k)`` of the LP (deg C s).
    played_heating_energy : float
        The same for ``T_cmd`` replayed through the exact lag (:func:`play_lag`).
    lag_mismatch : float
        ``max_k |T_k - T_played,k|`` (deg C).
    max_violation : float
        ``max_k (T_lo,k - T_k, T_k - T_hi,k, 0)`` of the replayed trajectory (deg C).
    solve_time : float
        Seconds in HiGHS.
    iterations : int
    """

    feasible: bool
    status: int
    message: str
    T_cmd: np.ndarray
    T: np.ndarray
    heating_energy: float
    played_heating_energy: float
    lag_mismatch: float
    max_violation: float
    solve_time: float
    iterations: int

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "feasible", "status", "message", "heating_energy", "played_heating_energy",
            "lag_mismatch", "max_violation", "solve_time", "iterations")}


def safe_intervals(T_grid, lcr_grid, lam, T_floor, T_max, margin: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``[T_lo, T_hi]`` with ``lambda_cr(T) >= (1 + margin) lambda`` for each ``lambda``.

    The connected part of the safe set that starts at the least safe temperature at or
    above ``T_floor`` (with the table rising then falling, the whole safe set).

    Parameters
    ----------
    T_grid, lcr_grid : array_like, shape (m,)
        The table (linear between nodes; NaN: no boundary, unsafe).
    lam : array_like, shape (n,)
    T_floor : array_like, shape (n,) or float
        Least temperature possible (``T_amb``).
    T_max : float
    margin : float

    Returns
    -------
    T_lo, T_hi : ndarray, shape (n,)
        NaN where no ``T`` in ``[T_floor, T_max]`` is safe.
    """
    Tg = np.asarray(T_grid, dtype=float)
    Lg = np.asarray(lcr_grid, dtype=float)
    lam = np.atleast_1d(np.asarray(lam, dtype=float))
    floor = np.broadcast_to(np.asarray(T_floor, dtype=float), lam.shape)
    fast = _unimodal_intervals(Tg, Lg, lam, floor, float(T_max), margin)
    if fast is not None:
        return fast
    return _walk_intervals(Tg, Lg, lam, floor, float(T_max), margin)


def _unimodal_intervals(Tg, Lg, lam, floor, T_max, margin):
    """:func:`safe_intervals` for a table that strictly rises to its peak node, then strictly
    falls (vectorised inverse of each branch); None for any other table."""
    if not np.all(np.isfinite(Lg)) or Tg.size < 2:
        return None
    d = np.diff(Lg)
    ip = int(np.argmax(Lg))
    if not (np.all(d[:ip] > 0) and np.all(d[ip:] < 0)):
        return None
    req = (1.0 + margin) * lam
    t_lo = np.interp(req, Lg[:ip + 1], Tg[:ip + 1], left=-np.inf, right=np.nan)
    t_hi = np.interp(-req, -Lg[ip:], Tg[ip:], left=np.nan, right=np.inf) if ip < Tg.size - 1 \
        else np.where(req <= Lg[ip], np.inf, np.nan)
    top = np.maximum(T_max, floor)
    lo = np.maximum(floor, t_lo)
    hi = np.minimum(np.minimum(top, t_hi), Tg[-1])
    lo = np.where(lo <= Tg[0], np.where(np.interp(lo, Tg, Lg) >= req, lo, np.nan), lo)
    bad = ~(lo <= hi)
    lo[bad] = np.nan
    hi[bad] = np.nan
    return lo, hi


def _walk_intervals(Tg, Lg, lam, floor, T_max, margin):
    """:func:`safe_intervals` by walking the table up from ``T_floor`` (any table)."""
    lo = np.full(lam.shape, np.nan)
    hi = np.full(lam.shape, np.nan)
    for k in range(lam.size):
        req = (1.0 + margin) * lam[k]
        a, b = float(floor[k]), float(max(T_max, floor[k]))
        inner = Tg[(Tg > a) & (Tg < b)]
        Ts = np.concatenate([[a], inner, [b]])
        ls = np.interp(Ts, Tg, Lg, left=np.nan, right=np.nan)
        ok = ls >= req
        if ok[0]:
            t_lo, j0 = a, 0
        else:
            t_lo = math.nan
            for j in range(1, Ts.size):
                if ok[j] and math.isfinite(ls[j - 1]):
                    s = (req - ls[j - 1]) / (ls[j] - ls[j - 1])
                    t_lo, j0 = Ts[j - 1] + s * (Ts[j] - Ts[j - 1]), j
                    break
        if math.isnan(t_lo):
            continue
        t_hi = Ts[-1]
        for j in range(j0 + 1, Ts.size):
            if not ok[j]:
                if math.isfinite(ls[j]) and ls[j - 1] > ls[j]:
                    s = (ls[j - 1] - req) / (ls[j - 1] - ls[j])
                    t_hi = Ts[j - 1] + s * (Ts[j] - Ts[j - 1])
                else:
                    t_hi = Ts[j - 1]
                break
        lo[k], hi[k] = t_lo, t_hi
    return lo, hi


def play_lag(T0: float, T_cmd, T_amb, dt: float, tau: float) -> np.ndarray:
    """The environment's lag (``T_{k+1} = max(T_cmd + (T_k - T_cmd) e, T_amb,k+1)``), (n + 1,)."""
    u = np.asarray(T_cmd, dtype=float)
    ta = np.asarray(T_amb, dtype=float)
    e = math.exp(-dt / tau) if tau > 0 else 0.0
    T = np.empty(u.size + 1)
    T[0] = T0
    for k in range(u.size):
        t = u[k] + (T[k] - u[k]) * e
        T[k + 1] = t if t >= ta[k + 1] else ta[k + 1]
    return T


def episode_problem(env, rule: bool = True) -> HeatingProblem:
    """The :class:`HeatingProblem` of the episode ``env`` was just reset to (``env.unwrapped``).

    Reads the scenario trace (with any randomised ``T_amb`` offset), the initial
    temperature, the episode's lag and the episode's boundary (under panel
    randomisation the drawn member's, :mod:`smahc_env.family`: the oracle knows the
    panel) from the environment's panel batch (panel 0). The boundary is the benchmark's
    safety rule: under the v1 excitation the excited boundary ``lambda_s(T)``
    (:attr:`PanelFlutterEnv.safety_table`, :mod:`smahc_env.safety`), else (v0, or
    ``rule=False``) the flutter table's ``lambda_cr(T)``.
    """
    from smahc_env.layout import P_T, P_TAU

    base = env.unwrapped
    core = base.core
    tab = base.flutter_table
    T_grid, lcr = tab.T, tab.lambda_cr
    st = base.safety_table if rule else None
    if st is not None:  # v1: the safety rule, the excited boundary (smahc_env.safety)
        T_grid, lcr = st.T, st.lambda_s
    p = base.params
    return HeatingProblem(T0=float(core.pan[0, P_T]), T_amb=np.array(core.SC[0, 1]),
                          lam=np.array(core.SC[0, 0]), T_grid=np.asarray(T_grid, dtype=float),
                          lcr_grid=np.asarray(lcr, dtype=float), T_max=float(p.T_max),
                          dt=float(p.control_dt), tau=float(core.pan[0, P_TAU]))


def solve_heating_lp(T0: float, T_amb, T_lo, T_hi, T_max: float, dt: float, tau: float, *,
                     soft: bool = False):
    """Solve the module's LP over ``n = len(T_amb) - 1`` intervals (HiGHS).

    Parameters
    ----------
    T0 : float
    T_amb : ndarray (n + 1,)
    T_lo, T_hi : ndarray (n + 1,)
        Safe interval at each instant (index 0 ignored; NaN: no safe ``T``).
    T_max, dt, tau : float
    soft : bool
        Allow violations of ``T_lo`` at a large cost (the least-violation plan).

    Returns
    -------
    res : scipy.optimize.OptimizeResult or None
        None when the bounds alone are contradictory (no safe ``T`` at some instant).
    u, T : ndarray or None
        Commands (n,) and temperatures ``T_0..T_n`` (n + 1,).
    """
    import scipy.sparse as sp
    from scipy.optimize import linprog

    ta = np.asarray(T_amb, dtype=float)
    n = ta.size - 1
    e = math.exp(-dt / tau) if tau > 0 else 0.0
    nv = 3 * n if soft else 2 * n  # u (n), T_1..T_n (n), [violations v (n)]
    c = np.zeros(nv)
    c[n:2 * n] = dt
    if soft:
        c[2 * n:] = 1e4 * dt
    r = np.arange(n)
    rows = [r, r, r[1:]]
    cols = [n + r, r, n + r[:-1]]
    vals = [np.ones(n), np.full(n, -(1.0 - e)), np.full(n - 1, -e)]
    A_eq = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n, nv))
    b_eq = np.zeros(n)
    b_eq[0] = e * T0
    lo = np.asarray(T_lo, dtype=float)[1:]
    hi = np.asarray(T_hi, dtype=float)[1:]
    lo_b = np.where(np.isfinite(lo), np.maximum(lo, ta[1:]), ta[1:] if soft else np.inf)
    top = max(T_max, float(ta.max()))
    hi_b = np.maximum(np.where(np.isfinite(hi), hi, top), ta[1:])
    bounds = np.empty((nv, 2))
    bounds[:n, 0] = ta[:-1]
    bounds[:n, 1] = np.maximum(T_max, ta[:-1])
    bounds[n:2 * n, 0] = ta[1:]
    bounds[n:2 * n, 1] = hi_b
    A_ub = b_ub = None
    if soft:  # T_k + v_k >= lo_k
        bounds[2 * n:, 0] = 0.0
        bounds[2 * n:, 1] = np.inf
        A_ub = sp.hstack([sp.csr_matrix((n, n)), -sp.eye(n), -sp.eye(n)]).tocsr()
        b_ub = -lo_b
    else:
        if not np.all(np.isfinite(lo_b)) or np.any(lo_b > hi_b):
            return None, None, None
        bounds[n:2 * n, 0] = lo_b
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds,
                  method="highs")
    if res.x is None:
        return res, None, None
    return res, res.x[:n], np.concatenate([[T0], res.x[n:2 * n]])


def solve_oracle(problem: HeatingProblem, *, margin: float = 0.0) -> OracleResult:
    """The least-heating safe trajectory of one episode (module docstring).

    Parameters
    ----------
    problem : HeatingProblem
    margin : float
        Relative margin on the boundary (0: the bound itself).
    """
    P = problem
    lo, hi = safe_intervals(P.T_grid, P.lcr_grid, P.lam, P.T_amb, P.T_max, margin)
    lo_lp = np.where(lo > P.T_amb, lo + T_TOL, lo)
    t0 = time.perf_counter()
    res, u, T = solve_heating_lp(P.T0, P.T_amb, lo_lp, hi, P.T_max, P.dt, P.tau)
    feasible = u is not None and res.status == 0
    if not feasible:
        res, u, T = solve_heating_lp(P.T0, P.T_amb, lo_lp, hi, P.T_max, P.dt, P.tau, soft=True)
        if u is None:
            raise RuntimeError(f"oracle LP failed even with soft constraints: "
                               f"{getattr(res, 'message', '')}")
    dt_solve = time.perf_counter() - t0
    u_play = np.minimum(np.maximum(u, P.T_amb[:-1]), np.maximum(P.T_max, P.T_amb[:-1]))
    Tp = play_lag(P.T0, u_play, P.T_amb, P.dt, P.tau)
    lo_v = np.where(np.isfinite(lo[1:]), lo[1:] - Tp[1:], np.inf)
    hi_v = np.where(np.isfinite(hi[1:]), Tp[1:] - hi[1:], np.inf)
    viol = float(max(0.0, np.max(lo_v), np.max(hi_v)))
    heat = float(P.dt * np.sum(T[1:] - P.T_amb[1:]))
    heat_p = float(P.dt * np.sum(Tp[1:] - P.T_amb[1:]))
    it = int(getattr(res, "nit", 0) or 0)
    return OracleResult(feasible=bool(feasible), status=int(res.status),
                        message=str(res.message), T_cmd=u_play, T=T, heating_energy=heat,
                        played_heating_energy=heat_p,
                        lag_mismatch=float(np.max(np.abs(T - Tp))), max_violation=viol,
                        solve_time=dt_solve, iterations=it)


def least_trajectory(problem: HeatingProblem, *, margin: float = 0.0) -> np.ndarray:
    """Pointwise least safe trajectory ``T_0..T_n`` with the lower ends ``T_lo`` only.

    Backward: ``R_n = L_n``, ``R_k = max(L_k, (R_{k+1} - (1 - e) T_max) / e)`` (the
    least temperature from which full heating still meets every later ``L``); forward:
    ``T_{k+1} = max(e T_k + (1 - e) T_amb,k, T_amb,k+1, R_{k+1})`` (cool as fast as
    allowed, heat when the backward bound requires). Independent of the LP; it equals the
    LP's optimum when the upper ends never bind. Raises if ``T_0 < R_0`` (infeasible).
    """
    P = problem
    lo, _ = safe_intervals(P.T_grid, P.lcr_grid, P.lam, P.T_amb, P.T_max, margin)
    T = least_temperatures(P.T0, P.T_amb, lo, P.T_max, P.decay)
    if T is None:
        raise SmahcInputError("oracle", "infeasible episode: full heating cannot keep it safe")
    return T


def least_temperatures(T0: float, T_amb, T_lo, T_max: float, e: float):
    """The pointwise least ``T_0..T_n`` above ``T_lo`` (index 0 ignored; NaN: unreachable)
    through the lag ``T_{k+1} = max(e T_k + (1 - e) u_k, T_amb,k+1)``, or None if even full
    heating from ``T0`` cannot stay above ``T_lo`` (see :func:`least_trajectory`)."""
    ta = np.asarray(T_amb, dtype=float).tolist()
    L = np.where(np.isfinite(T_lo), T_lo, np.inf).tolist()
    n = len(ta) - 1
    L[0] = -math.inf
    R = [0.0] * (n + 1)
    R[n] = L[n]
    c = (1.0 - e) * T_max
    for k in range(n - 1, -1, -1):
        r1 = R[k + 1]
        if ta[k + 1] >= r1:  # the ambient alone lifts the panel there
            R[k] = L[k]
        else:
            b = (r1 - c) / e if e > 0 else -math.inf
            R[k] = L[k] if L[k] > b else b
    if not T0 >= R[0] - 1e-9:  # also R[0] = inf: a level no temperature is safe at
        return None
    T = [0.0] * (n + 1)
    T[0] = float(T0)
    for k in range(n):
        t = e * T[k] + (1.0 - e) * ta[k]
        if ta[k + 1] > t:
            t = ta[k + 1]
        if R[k + 1] > t:
            t = R[k + 1]
        T[k + 1] = t
    return np.array(T)


class OracleController:
    """Plays the oracle's command open-loop (it reads the episode from the environment).

    Parameters
    ----------
    env : gymnasium.Env
        The environment it will be run on; at each ``reset`` the controller reads the
        episode just drawn (:func:`episode_problem`) and solves the LP.
    margin : float
    rule : bool
        Ride the benchmark's safety rule (default; :func:`episode_problem`); False: the
        flutter table's ``lambda_cr`` itself (the oracle before the rule).
    name : str
    """

    def __init__(self, env, *, margin: float = 0.0, rule: bool = True, name: str = "oracle"):
        self.env = env
        self.margin = float(margin)
        self.rule = bool(rule)
        self.name = name
        self.env_overrides = {}
        self.result: OracleResult | None = None
        self._k = 0

    def reset(self, seed=None, info=None) -> None:
        self._problem = episode_problem(self.env, self.rule)
        self.result = solve_oracle(self._problem, margin=self.margin)
        self._k = 0

    def act(self, obs, info) -> np.ndarray:
        P = self._problem
        k = min(self._k, P.n - 1)
        self._k += 1
        ta = float(P.T_amb[k])
        # float64: the env maps it back to T_cmd without float32 rounding
        a = action_for_temperature(float(self.result.T_cmd[k]), ta, P.T_max)
        return np.array([a], dtype=np.float64)
