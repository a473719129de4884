r"""``mpc``: receding-horizon control on the oracle's linear program, with a causal forecast.

Every ``replan`` control intervals the controller solves the oracle's LP
(:func:`agents.oracle.solve_heating_lp`: least heating subject to ``lambda_hat(t_j) <=
lambda_cr(T_j) / (1 + margin)`` through the exact linear lag) over the next ``H =
horizon / dt`` intervals from the *measured* state, and plays the first ``replan``
commands of the plan. It knows only what an agent may know:

* the observed ``lambda`` and its rate ``lambda_dot`` (backward difference over the last
  interval), ``T`` and ``T_amb`` (``info["T_measured"]`` / ``info["T_amb_measured"]``
  when the environment adds sensor noise, v1; else ``info["T"]``, ``info["T_amb"]``);
* the flutter table ``lambda_cr(T)``, ``T_max``, the control interval and the lag model
  (``thermal_tau``: the environment's nominal one, also under domain randomisation; the
  table likewise: the nominal panel's, read when the controller is built, also when the
  episodes draw another panel, ``V_s`` and prestrain, :mod:`smahc_env.family`. An agent
  does not know which panel it flies; ``mpc-perfect`` has the perfect forecast of the
  flight only, not of the panel).

Forecast (causal): ``T_amb`` stays at its measured value; ``lambda`` follows the
envelope

.. math:: \hat\lambda(t + s) = \max\big(\lambda + \max(\dot\lambda, 0)\, s,\;
          \min(\lambda + r\, s,\; \lambda_{env})\big),

the larger of the measured climb extrapolated and a *prior* climb at rate ``r``
(``climb_rate``, in ``lambda_ref`` per s) to the envelope's top ``lambda_env``
(``climb_level`` times ``lambda_ref``): it always holds the temperature from which such
a climb, started now, could be met through the lag. ``climb_rate = 0`` is the pure
extrapolation (a reactive controller). The defaults (``climb_rate = 3.67``,
``climb_level = 1.6``, ``margin = 0.03``, ``horizon = 1.5`` s) are the default
scenario's own envelope (its steepest climb, from the lowest descent level 0.5 to the top
level 1.6 in the shortest ramp, 0.3 s; :mod:`smahc_env.scenarios`): a robust MPC, not
tuned on episodes. Cheaper priors were tried on the validation seeds 5000-5029
(docs/benchmark.md): rate 2 to level 1.45 was flutter-free there at two thirds of the
heating, but only in 95 of the 100 held-out benchmark episodes, worse than ``max``.

``mpc-perfect`` is the same controller given a perfect forecast of ``lambda`` and
``T_amb`` over its horizon (read from the episode): the gap between ``mpc`` and
``mpc-perfect`` is what the causal forecast costs, the gap between ``mpc-perfect`` and
the oracle what the finite horizon, the margin and the noise cost.

``mpc-structure`` (:class:`StructuredMPC`) forecasts with what the scenario can still draw
given the past (the admissible continuations of :mod:`agents.causal_bound`, from knots
inferred causally by :mod:`agents.knots`) instead of the envelope: the causal controller
closest to the causal lower bound measured here (docs/benchmark.md, section 7).
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import SmahcInputError

from .base import action_for_temperature
from .oracle import (
    T_TOL,
    episode_problem,
    least_temperatures,
    safe_intervals,
    solve_heating_lp,
)

__all__ = ["MPCController", "StructuredMPC"]


class MPCController:
    """Receding-horizon LP controller (module docstring).

    Parameters
    ----------
    T_grid, lcr_grid : array_like
        The flutter table ``lambda_cr(T)``.
    T_max, control_dt, thermal_tau : float
    lambda_ref : float
        Scale of ``climb_rate`` and ``climb_level``.
    horizon : float
        Prediction horizon (s), default 1.5 (heating for the top level starts about 1.2 s
        ahead through the 2 s lag; with a perfect forecast 3 s gives the same heating).
    replan : int
        Control intervals between solutions (default 5: 50 ms, the agents' decision
        interval).
    margin : float
        Relative margin on the boundary.
    climb_rate, climb_level : float
        The forecast's prior climb (``lambda_ref`` per s) and its top (``lambda_ref``).
    perfect : bool
        Use the episode's true future (``env`` required): ``mpc-perfect``.
    fast : bool
        Solve the LP by its closed form when it applies (default): the pointwise least
        trajectory (:func:`agents.oracle.least_temperatures`) is the optimum whenever it
        also stays below the upper ends of the safe intervals (then it is optimal for the
        relaxation without them); HiGHS otherwise. ``False``: always HiGHS.
    env : gymnasium.Env, optional
        For ``perfect``.
    name : str
    """

    def __init__(self, T_grid, lcr_grid, *, T_max: float, control_dt: float,
                 thermal_tau: float, lambda_ref: float, horizon: float = 1.5,
                 replan: int = 5, margin: float = 0.03, climb_rate: float = 3.67,
                 climb_level: float = 1.6, perfect: bool = False, env=None,
                 fast: bool = True, name: str = "mpc"):
        for nm, v in (("horizon", horizon), ("control_dt", control_dt),
                      ("lambda_ref", lambda_ref)):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise SmahcInputError(nm, f"must be finite and > 0 (got {v})")
        for nm, v in (("margin", margin), ("climb_rate", climb_rate),
                      ("climb_level", climb_level), ("thermal_tau", thermal_tau)):
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise SmahcInputError(nm, f"must be finite and >= 0 (got {v})")
        if isinstance(replan, bool) or not isinstance(replan, int) or replan < 1:
            raise SmahcInputError("replan", f"must be an integer >= 1 (got {replan!r})")
        if perfect and env is None:
            raise SmahcInputError("perfect", "a perfect forecast needs the environment")
        self.T_grid = np.asarray(T_grid, dtype=float)
        self.lcr_grid = np.asarray(lcr_grid, dtype=float)
        self.T_max = float(T_max)
        self.dt = float(control_dt)
        self.tau = float(thermal_tau)
        self.lambda_ref = float(lambda_ref)
        self.H = max(1, int(round(float(horizon) / self.dt)))
        self.replan = int(replan)
        self.margin = float(margin)
        self.climb_rate = float(climb_rate)
        self.climb_level = float(climb_level)
        self.perfect = bool(perfect)
        self.fast = bool(fast)
        self.env = env
        self.name = name
        self.env_overrides = {}
        self.failures = 0
        self.reset()

    @classmethod
    def from_env(cls, env, **kwargs) -> MPCController:
        """Table, ``T_max``, ``control_dt``, ``thermal_tau`` and ``lambda_ref`` of ``env``."""
        base = env.unwrapped
        tab = base.nominal_flutter_table  # what an agent may know, also under randomisation
        p = base.params
        if kwargs.get("perfect"):
            kwargs.setdefault("env", env)
        return cls(tab.T, tab.lambda_cr, T_max=p.T_max, control_dt=p.control_dt,
                   thermal_tau=p.thermal_tau, lambda_ref=base.lambda_ref, **kwargs)

    def reset(self, seed=None, info=None) -> None:
        self._lam_prev = None if info is None else float(info["lambda"])
        self._k = 0
        self._plan: np.ndarray | None = None
        self._plan_at = 0
        self._problem = episode_problem(self.env) if (self.perfect and info is not None) \
            else None

    # ---- forecast -------------------------------------------------------------------
    def forecast(self, lam: float, rate: float, T_amb: float) -> tuple[np.ndarray, np.ndarray]:
        """``(lambda_hat, T_amb_hat)`` at ``t + j dt``, ``j = 0..H`` (shape (H + 1,))."""
        H = self.H
        if self._problem is not None:  # perfect: the episode's future, held past its end
            P = self._problem
            idx = np.minimum(self._k + np.arange(H + 1), P.n)
            return P.lam[idx], P.T_amb[idx]
        s = self.dt * np.arange(H + 1)
        ext = lam + max(rate, 0.0) * s
        top = self.climb_level * self.lambda_ref
        prior = np.minimum(lam + self.climb_rate * self.lambda_ref * s, max(top, lam))
        return np.maximum(ext, prior), np.full(H + 1, T_amb)

    def plan(self, T: float, lam_hat: np.ndarray, ta_hat: np.ndarray) -> np.ndarray:
        """Commands (deg C) of the LP from ``T`` over the forecast (least violation if none
        is safe)."""
        lo, hi = safe_intervals(self.T_grid, self.lcr_grid, lam_hat, ta_hat, self.T_max,
                                self.margin)
        lo = np.where(lo > ta_hat, lo + T_TOL, lo)  # as the oracle: round-off stays safe
        T0 = max(float(T), float(ta_hat[0]))
        if self.fast:
            # the pointwise least trajectory is the LP's optimum whenever it also keeps
            # below the upper ends (tests/test_oracle.py checks it against HiGHS)
            e = math.exp(-self.dt / self.tau) if self.tau > 0 else 0.0
            Tg = least_temperatures(T0, ta_hat, lo, self.T_max, e)
            if Tg is not None and np.all(Tg[1:] <= np.where(np.isfinite(hi[1:]), hi[1:],
                                                             np.inf) + 1e-12):
                if e >= 1.0 or e == 0.0:
                    return np.clip(Tg[1:], ta_hat[:-1], self.T_max)
                u = (Tg[1:] - e * Tg[:-1]) / (1.0 - e)
                return np.clip(u, ta_hat[:-1], max(self.T_max, float(ta_hat.max())))
        res, u, _ = solve_heating_lp(T0, ta_hat, lo, hi, self.T_max, self.dt, self.tau)
        if u is None or res.status != 0:
            self.failures += 1
            res, u, _ = solve_heating_lp(T0, ta_hat, lo, hi, self.T_max, self.dt, self.tau,
                                         soft=True)
            if u is None:  # nothing solved: full heating is the safe fallback
                return np.full(self.H, self.T_max)
        return u

    def act(self, obs, info) -> np.ndarray:
        lam = float(info["lambda"])
        T = float(info.get("T_measured", info["T"]))
        ta = float(info.get("T_amb_measured", info["T_amb"]))
        rate = 0.0 if self._lam_prev is None else (lam - self._lam_prev) / self.dt
        self._lam_prev = lam
        j = self._k - self._plan_at
        if self._plan is None or j >= self.replan:
            lam_hat, ta_hat = self.forecast(lam, rate, ta)
            if self._problem is None:
                ta_hat = np.full_like(ta_hat, ta)
            self._plan = self.plan(T, lam_hat, ta_hat)
            self._plan_at = self._k
            j = 0
        self._k += 1
        T_cmd = float(self._plan[min(j, self._plan.size - 1)])
        a = action_for_temperature(T_cmd, ta, self.T_max)
        return np.array([a], dtype=np.float64)


def mpc_controller(env, **kwargs) -> MPCController:
    """``mpc`` (causal forecast) bound to ``env``."""
    return MPCController.from_env(env, **kwargs)


def mpc_perfect_controller(env, **kwargs) -> MPCController:
    """``mpc-perfect`` (the episode's true future over the horizon) bound to ``env``."""
    kwargs.setdefault("name", "mpc-perfect")
    return MPCController.from_env(env, perfect=True, **kwargs)


class StructuredMPC(MPCController):
    """``mpc-structure``: the MPC whose forecast knows the scenario's structure.

    The forecast over the horizon is the pointwise largest ``lambda`` of the admissible
    continuations of :mod:`agents.causal_bound` (what the random scenario can still draw
    given the past: the segment in progress ends at its earliest or latest, the next
    ramps and holds at their extremes, every level at the top of its range), built from
    the knots of the past that :class:`agents.knots.KnotTracker` infers from the observed
    ``lambda`` alone. While a ramp has just started and its rate is not known yet (one
    control interval) the forecast is :class:`MPCController`'s envelope. It knows what
    ``mpc`` knows plus the scenario's documented ranges (``mpc`` knows their envelope).
    For a scenario that is not a random piecewise one it forecasts as ``mpc`` does.

    Margin 1 % by default (``mpc``: 3 %): the sensor noise of v1 (0.1 C on ``T``) moves
    ``lambda_cr`` by about 2 (the table's slope, 10-20 per C) in 600-1000, 0.3 %; 1 % is
    three of those. On the validation seeds 5000-5049: margin 0 was 0.014 s beyond
    ``lambda_cr`` (still flutter-free), 1 % and 2 % never beyond, at 34.7 and 36.6 C s.
    Riding that close to the damped boundary, where the aerodynamic damping vanishes, lets
    the excitation's response grow: on the default panel the largest amplitude of the 100
    held-out episodes was 0.038 h (threshold 0.1 h), but on the 4 x 4 test panel of
    ``tests/test_causal_bound.py`` one episode at 1 % passed the threshold without ever
    being beyond ``lambda_cr``.

    Robust only to the continuations it looks at (a finite set, not every draw): its
    safety is measured, not guaranteed (docs/benchmark.md, section 7). It rides the
    *nominal* table: on a randomised panel whose boundary rises more slowly with ``T``
    (more prestrain) it is late, 80 % flutter-free under the held-out ``"test"``
    randomisation (docs/benchmark.md, section 6).
    """

    def __init__(self, *args, scenario=None, **kwargs):
        from smahc_env.scenarios import RandomPiecewiseScenario

        self.scenario = scenario if isinstance(scenario, RandomPiecewiseScenario) else None
        kwargs.setdefault("name", "mpc-structure")
        kwargs.setdefault("margin", 0.01)
        super().__init__(*args, **kwargs)

    @classmethod
    def from_env(cls, env, **kwargs) -> StructuredMPC:
        kwargs.setdefault("scenario", env.unwrapped.core.scenario)
        return super().from_env(env, **kwargs)

    def _scale(self) -> float:
        return self.lambda_ref if self.scenario.relative else 1.0

    def reset(self, seed=None, info=None) -> None:
        from .knots import KnotTracker

        super().reset(seed, info)
        self._tracker = None
        if self.scenario is not None and info is not None:
            self._tracker = KnotTracker(self.dt)
            self._tracker.reset(float(info["lambda"]) / self._scale())

    def act(self, obs, info) -> np.ndarray:
        if self._tracker is not None and self._k > 0:
            self._tracker.update(self._k * self.dt, float(info["lambda"]) / self._scale())
        return super().act(obs, info)

    def forecast(self, lam: float, rate: float, T_amb: float) -> tuple[np.ndarray, np.ndarray]:
        knots = None if self._tracker is None else self._tracker.knots(self._k * self.dt)
        if knots is None:
            return super().forecast(lam, rate, T_amb)
        from .knots import admissible_continuations

        t = self._k * self.dt
        ts = t + self.dt * np.arange(self.H + 1)
        conts = admissible_continuations(self.scenario, *knots, t, span=self.H * self.dt
                                         + 0.5)[:-1]  # the last: the tracker's own guess
        if not conts:
            return super().forecast(lam, rate, T_amb)
        rel = np.max([np.interp(ts, a, b) for a, b in conts], axis=0)
        return np.maximum(rel * self._scale(), lam), np.full(self.H + 1, T_amb)


def mpc_structure_controller(env, **kwargs) -> StructuredMPC:
    """``mpc-structure`` bound to ``env``."""
    return StructuredMPC.from_env(env, **kwargs)
