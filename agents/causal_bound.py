r"""A lower bound on the heating of any *causal* controller that is safe on every episode.

The oracle (:mod:`agents.oracle`) knows the whole episode in advance. A causal controller
(an agent, the MPC) knows only the past. This module bounds what that costs, from below,
for the random piecewise scenario of the benchmark
(:class:`smahc_env.scenarios.RandomPiecewiseScenario`).

The argument
------------
Let a causal controller keep ``lambda(t_j) <= lambda_cr(T_j)`` at every control instant of
*every* episode the scenario can draw. At an instant ``t_k`` of an episode, take any other
episode ``c`` that the scenario can draw and that coincides with this one up to ``t_k``
(an *admissible continuation*). Up to ``t_k`` the controller has seen the same thing in
both, so its temperature ``T_k`` is the same in both. In ``c`` it must still be able to
stay safe, even with full heating from ``t_k`` on, so ``T_k >= R_c(t_k)``: the least
temperature from which full heating (``u = T_max``) through the environment's exact lag
``T_{j+1} = max(e T_j + (1 - e) u_j, T_amb,j+1)`` keeps every later ``T_j`` above the
least safe temperature ``T_lo,j`` of ``c`` (the backward pass of
:func:`agents.oracle.least_temperatures`). Hence on the true episode

.. math:: T_k \ge F_k = \max\big(T_{lo,k},\ \max_c R_c(t_k)\big)

at every ``k``, and the controller's heating ``dt sum_k (T_k - T_amb,k)`` is at least
that of the pointwise least trajectory above ``F`` through the lag
(:func:`agents.oracle.least_temperatures`). Any finite set of admissible continuations
gives a valid bound (more continuations, a tighter one); with no uncertainty left (every
range of the scenario of zero width) the bound is the oracle's heating.

Continuations used
------------------
Built from the episode's own knots (:meth:`RandomPiecewiseScenario.knots`, reproduced from
the seed and checked against the environment's trace): the knots before ``t_k`` are kept;
the segment in progress may end at the earliest or the latest time the scenario's ranges
and the past allow (a ramp in progress keeps its rate, so its level follows from its
duration; both must be in their ranges); the next two segments take the shortest or the
longest duration; later ones follow one of two fixed patterns. Every future level is the
top of its range (a higher ``lambda`` never needs less heating: ``T_lo`` rises with
``lambda``, and so does ``T_amb``). Every drawn value is kept ``eps`` inside its range so
that each continuation has neighbours of positive probability (the bound is then one that
holds for a controller safe with probability one). The continuations are looked at for
``span`` seconds after ``t_k`` (dropping later constraints only lowers the bound).

What it assumes (like the oracle): safety means ``lambda <= lambda_cr(T)`` at the control
instants with the environment's damped table, the temperature and the lag are known
exactly, and the controller is safe on *every* episode (a controller that accepts some
flutter, or some time beyond ``lambda_cr``, may heat less). It is not the least causal
heating (that is a stochastic control problem); it is below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.errors import SmahcInputError

from .knots import admissible_continuations
from .oracle import HeatingProblem, least_temperatures, safe_intervals

__all__ = ["CausalBound", "admissible_continuations", "causal_bound", "causal_floor",
           "critical_lag", "earliest_climb", "episode_knots", "evaluate_bound"]


@dataclass(frozen=True, eq=False)
class CausalBound:
    """The bound for one episode.

    Attributes
    ----------
    heating_energy : float
        Least heating of any causal controller safe on every episode (deg C s, a bound;
        inf if no causal controller can be: some admissible continuation is out of reach
        from the start).
    oracle_heating_energy : float
        The oracle's (pointwise least trajectory above ``T_lo``), deg C s.
    T_floor : ndarray, shape (n + 1,)
        ``F_k``: the temperature every such controller has at ``t_k`` at least (deg C).
    T : ndarray, shape (n + 1,)
        The least trajectory above ``T_floor`` through the lag (deg C).
    continuations : int
        Admissible continuations examined (all instants).
    span, eps : float
        Look-ahead (s) and the margin inside the scenario's ranges.
    """

    heating_energy: float
    oracle_heating_energy: float
    T_floor: np.ndarray
    T: np.ndarray
    continuations: int
    span: float
    eps: float

    @property
    def ratio(self) -> float:
        """``heating_energy / oracle_heating_energy``."""
        o = self.oracle_heating_energy
        return self.heating_energy / o if o > 0 else math.nan


def episode_knots(scenario, seed: int, duration: float, lam_trace=None, lambda_ref=None):
    """The knots ``(t, level)`` of the episode the environment draws with ``reset(seed)``.

    The environment draws the scenario first from ``gymnasium``'s seeded generator
    (:meth:`smahc_env.batch.PanelBatch.reset_panel`); this draws them again. With
    ``lam_trace`` (the environment's ``lambda`` at the control instants) and
    ``lambda_ref``, the knots are checked against it (``SmahcInputError`` if they differ).
    """
    from gymnasium.utils import seeding

    rng, _ = seeding.np_random(int(seed))
    kt, kl = scenario.knots(rng, float(duration))
    if lam_trace is not None:
        lam = np.asarray(lam_trace, dtype=float)
        t = np.linspace(0.0, duration, lam.size)
        scale = float(lambda_ref) if scenario.relative else 1.0
        if not np.allclose(np.interp(t, kt, kl) * scale, lam, rtol=1e-12, atol=1e-9):
            raise SmahcInputError("scenario", "the knots drawn again from the seed do not "
                                  "give the environment's trace (another scenario or draw order)")
    return kt, kl


def _requirement(L: np.ndarray, ta: np.ndarray, T_max: float, e: float) -> np.ndarray:
    """Least ``T_0`` per row from which full heating keeps ``T_j >= L_j`` (``j >= 1``) through
    the clipped lag; rows of ``L`` and ``ta`` shape (m, H + 1) (NaN in ``L``: unreachable)."""
    L = np.where(np.isfinite(L), L, np.inf)
    R = L[:, -1].copy()
    c = (1.0 - e) * T_max
    for j in range(L.shape[1] - 2, -1, -1):
        lift = ta[:, j + 1] >= R
        b = (R - c) / e if e > 0 else np.full_like(R, -np.inf)
        Lj = L[:, j] if j > 0 else np.full_like(R, -np.inf)
        R = np.where(lift, Lj, np.maximum(Lj, b))
    return R


def causal_floor(problem: HeatingProblem, scen, kt, kl, lambda_ref: float, *,
                 span: float = 3.0, eps: float = 1e-3, margin: float = 0.0
                 ) -> tuple[np.ndarray, int]:
    """``F_k`` of the module docstring at every control instant, shape (n + 1,), and the
    number of continuations examined.

    ``T_amb`` along a continuation is the scenario's (rising with ``lambda``) plus the
    episode's offset (the difference between the problem's ``T_amb`` and the scenario's
    own, constant over the episode).
    """
    P = problem
    n = P.n
    t = P.dt * np.arange(n + 1)
    scale = float(lambda_ref) if scen.relative else 1.0
    offset = float(np.mean(P.T_amb - scen.ambient(P.lam / scale)))
    H = int(math.ceil(span / P.dt))
    e = P.decay
    floor = np.full(n + 1, -np.inf)
    count = 0
    for k in range(n):
        j = np.arange(k, min(k + H, n) + 1)
        conts = admissible_continuations(scen, kt, kl, float(t[k]), span, eps)
        count += len(conts)
        rel = np.array([np.interp(t[j], a, b) for a, b in conts])
        ta = scen.ambient(rel) + offset
        T_lo = safe_intervals(P.T_grid, P.lcr_grid, (rel * scale).ravel(), ta.ravel(),
                              P.T_max, margin)[0].reshape(rel.shape)
        floor[k] = float(np.max(_requirement(T_lo, ta, P.T_max, e)))
    return floor, count


def causal_bound(problem: HeatingProblem, scen, kt, kl, lambda_ref: float, *,
                 span: float = 3.0, eps: float = 1e-3, margin: float = 0.0) -> CausalBound:
    """The bound of the module docstring for one episode.

    Parameters
    ----------
    problem : HeatingProblem
        The episode (:func:`agents.oracle.episode_problem`).
    scen : RandomPiecewiseScenario
    kt, kl : ndarray
        The episode's knots (:func:`episode_knots`).
    lambda_ref : float
    span, eps : float
        Look-ahead (s) and the margin inside the scenario's ranges.
    margin : float
        Safety is ``lambda_cr(T) >= (1 + margin) lambda`` (default 0; ``-0.05``: a controller
        allowed 5 % beyond the boundary), for the bound and for its oracle alike.

    Raises
    ------
    SmahcInputError
        Not a random piecewise scenario, or full heating cannot keep the episode safe.
    """
    from smahc_env.scenarios import RandomPiecewiseScenario

    if not isinstance(scen, RandomPiecewiseScenario):
        raise SmahcInputError("scenario", "the causal bound needs a 'random' scenario "
                              f"(got {getattr(scen, 'kind', scen)!r})")
    P = problem
    T_lo = safe_intervals(P.T_grid, P.lcr_grid, P.lam, P.T_amb, P.T_max, margin)[0]
    oracle_T = least_temperatures(P.T0, P.T_amb, T_lo, P.T_max, P.decay)
    if oracle_T is None:
        raise SmahcInputError("oracle", "infeasible episode: full heating cannot keep it safe")
    floor, count = causal_floor(P, scen, kt, kl, lambda_ref, span=span, eps=eps, margin=margin)
    F = np.fmax(T_lo, floor)
    F[0] = -np.inf
    T = least_temperatures(P.T0, P.T_amb, F, P.T_max, P.decay)
    if T is None:  # already too cold at the start for some continuation: nobody is safe
        T = np.full(P.n + 1, np.inf)
        T[0] = P.T0
    heat = float(P.dt * np.sum(T[1:] - P.T_amb[1:]))
    oheat = float(P.dt * np.sum(oracle_T[1:] - P.T_amb[1:]))
    return CausalBound(heating_energy=heat, oracle_heating_energy=oheat, T_floor=floor, T=T,
                       continuations=count, span=float(span), eps=float(eps))


def earliest_climb(scen, duration: float, dt: float, lambda_ref: float, start_level: float,
                   eps: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """``lambda`` and the scenario's ``T_amb`` at ``t = 0, dt, ..`` (shape (n + 1,) each)
    along the earliest, steepest first climb of a random piecewise scenario.

    The cruise at ``start_level`` (relative if ``scen.relative``) for ``first_hold[0] +
    eps``, a ramp of ``ramp[0] + eps`` to the top of the first climb's range minus ``eps``,
    held to the end: one of the continuations the bound uses at ``t = 0``
    (:func:`admissible_continuations`), and the one a slow lag fails first.
    """
    t = dt * np.arange(int(round(duration / dt)) + 1)
    t1 = scen.first_hold[0] + eps
    t2 = t1 + scen.ramp[0] + eps
    top = scen.levels[0][1] - eps
    rel = np.interp(t, [0.0, t1, t2, t[-1] + 1.0], [start_level, start_level, top, top])
    return rel * (float(lambda_ref) if scen.relative else 1.0), scen.ambient(rel)


def critical_lag(T_grid, lcr_grid, scen, duration: float, dt: float, lambda_ref: float,
                 T_max: float, start_levels, *, T_amb_offset: float = 0.0, eps: float = 1e-3,
                 tol: float = 1e-3, tau_limit: float = 100.0) -> float:
    """The slowest thermal lag (s) with which full heating from ambient survives the
    :func:`earliest_climb` from every one of ``start_levels``.

    A slower lag makes every episode that starts at such a level *causally infeasible*
    (:func:`causal_bound` is infinite: no causal controller is safe against every
    continuation, whatever the flight does later); a design check of a randomisation's
    lag range against its panels (``scripts/randomization_feasibility.py``). Found by
    bisection to ``tol`` on the lag, with full heating ``u = T_max`` through the
    environment's exact lag and ``lambda <= lambda_cr(T)`` (the table ``T_grid``,
    ``lcr_grid``) at every instant. 0 if no lag above 1 ms survives, ``inf`` if
    ``tau_limit`` does.
    """
    def survives(lam, ta, tau):
        T_lo = safe_intervals(T_grid, lcr_grid, lam, ta, T_max)[0]
        return least_temperatures(float(ta[0]), ta, T_lo, T_max, math.exp(-dt / tau)) \
            is not None

    best = math.inf
    for s0 in np.atleast_1d(np.asarray(start_levels, dtype=float)):
        lam, ta = earliest_climb(scen, duration, dt, lambda_ref, float(s0), eps)
        ta = ta + float(T_amb_offset)
        if survives(lam, ta, tau_limit):
            continue
        a, b = 1e-3, float(tau_limit)
        if not survives(lam, ta, a):
            return 0.0
        while b - a > tol:
            m = 0.5 * (a + b)
            a, b = (m, b) if survives(lam, ta, m) else (a, m)
        best = min(best, a)
    return best


def evaluate_bound(*, episodes: int = 20, seed: int | None = None, env_kwargs=None,
                   env_id: str | None = None, span: float = 3.0, eps: float = 1e-3,
                   margin: float = 0.0, progress: bool = False) -> dict | None:
    """The bound on the episodes of an evaluation (``seed .. seed + episodes - 1``).

    Returns
    -------
    dict or None
        None if the environment's scenario is not a random piecewise one. Otherwise, over
        the episodes the oracle can keep safe (``feasible_episodes``; a weak randomised
        panel may leave none) and some causal controller could (not
        ``causally_infeasible_episodes``: the bound is infinite there, some continuation
        the past allows is out of reach already): the mean ``heating_energy`` (deg C s),
        ``heating_over_oracle`` (mean of the per-episode ratios), its 95 % bootstrap interval
        ``heating_over_oracle_ci95``, the 2.5-97.5 percentiles
        ``heating_over_oracle_range95``, ``oracle_heating_energy`` (mean); and
        ``episodes``, ``span``, ``eps``, ``margin`` and ``per_episode``
        (``[{"seed", "heating_energy", "oracle_heating_energy"}]``).
    """
    from smahc_env import env_version_kwargs
    from smahc_env.scenarios import RandomPiecewiseScenario

    from .evaluate import DEFAULT_EVAL_SEED, make_env, ratio_statistics
    from .oracle import episode_problem

    seed = DEFAULT_EVAL_SEED if seed is None else int(seed)
    env = make_env(env_version_kwargs(env_id, env_kwargs))
    try:
        base = env.unwrapped
        scen = base.core.scenario
        if not isinstance(scen, RandomPiecewiseScenario):
            return None
        duration = base.params.control_dt * base.core.n_episode
        it = range(int(episodes))
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc="causal bound", unit="ep", leave=False)
        rows = []
        for i in it:
            s = seed + i
            env.reset(seed=s)
            P = episode_problem(env)
            kt, kl = episode_knots(scen, s, duration, P.lam, base.lambda_ref)
            try:
                b = causal_bound(P, scen, kt, kl, base.lambda_ref, span=span, eps=eps,
                                 margin=margin)
            except SmahcInputError as err:
                if err.field != "oracle":
                    raise
                # even the oracle cannot keep this episode safe (a weak randomised panel):
                # no bound, the episode is left out of the statistics
                rows.append({"seed": s, "heating_energy": math.nan,
                             "oracle_heating_energy": math.nan})
                continue
            rows.append({"seed": s, "heating_energy": b.heating_energy,
                         "oracle_heating_energy": b.oracle_heating_energy})
    finally:
        env.close()
    h = np.array([r["heating_energy"] for r in rows])
    o = np.array([r["oracle_heating_energy"] for r in rows])
    feasible = np.isfinite(o)
    ok = feasible & np.isfinite(h) & (o > 0)
    mean = (lambda a: float(a.mean()) if a.size else math.nan)  # noqa: E731
    return {"heating_energy": mean(h[ok]), "oracle_heating_energy": mean(o[ok]),
            "feasible_episodes": int(feasible.sum()),
            "causally_infeasible_episodes": int((feasible & ~np.isfinite(h)).sum()),
            **ratio_statistics(h[ok] / o[ok], "heating_over_oracle"),
            "episodes": len(rows), "span": float(span), "eps": float(eps),
            "margin": float(margin), "per_episode": rows}
