r"""``floor``: the controller that tracks the causal bound's floor, and the shield built on it.

The causal bound (:mod:`agents.causal_bound`) shows that at every instant ``t_k`` every
causal controller safe on every episode has ``T_k >= F_k``, the largest over the
admissible continuations ``c`` (the flights the scenario can still draw given the past) of
``R_c(t_k)``, the least temperature from which full heating through the lag keeps ``c``
safe. ``F_k`` uses only the past. With the exact set of continuations, those at
``t_{k+1}`` are among those at ``t_k``, so ``F_{k+1} <= G_{k+1} = max_c R_c(t_{k+1})``
(the same continuations, one interval on), and ``G_{k+1}`` is reachable from any
``T_k >= F_k`` by full heating. The floor controller commands, at each ``t_k``, the least
temperature that brings ``T_{k+1}`` to ``G_{k+1}``:

.. math:: u_k = \max\Big(T_{amb}, \max_{e} \frac{G_{k+1} - e\, \underline T_k}{1 - e}\Big),
          \quad \text{clipped to } T_{max},

``e = exp(-dt/tau)`` over the lags it may face and ``underline T_k = hat T_k - T_margin``
a lower estimate of the temperature: with a known lag, ``hat T_k`` is an observer
(the lag model driven by its own commands, corrected by the measurement with the gain
``1/(k + 1)`` down to ``gain``: the recursive mean of the measurement errors, then an
exponential one) and ``T_margin`` five standard deviations of its error (``sigma_T /
sqrt(k + 1)``, then ``sigma_T sqrt(g / (2 - g))``); with a lag known only to a range,
``hat T_k`` is the measurement and ``T_margin`` five ``sigma_T`` (the model's error over
the range would bias an observer). It knows what an agent may know: the observed
``lambda`` (exact) and the knots of the past inferred from it
(:class:`agents.knots.KnotTracker`), ``T_measured`` / ``T_amb_measured``, ``T_max``, the
control interval, the scenario's documented rules
(:class:`smahc_env.scenarios.RandomPiecewiseScenario`; the ``T_amb`` offset of a
randomised episode is estimated as the running mean of ``T_amb_measured - T_amb(lambda)``),
and the safety rule's boundary (:mod:`smahc_env.safety`). Under domain randomisation it is
*member-robust*: the boundary is the pointwise least ``lambda_s(T)`` over the family's
members and the lag any in the preset's range (the slowest for the backward requirement,
both ends for the next step), since the observations do not say which panel flies. While a
ramp's rate is not known yet (the interval after it starts) it heats fully, and so it does
throughout on a scenario that is not a random piecewise one (no rules: every flight).

Continuations: those of the bound (:func:`agents.knots.admissible_continuations`) with
``eps = 0`` (the extremes of every range, not ``1e-3`` inside: the floor must hold for
every draw, not for one of positive probability), ``span`` 3 s.

The shield (:class:`Shield`): any controller's action is raised to the floor's,
``u = max(u_agent, u_floor)``: the projection of the command onto the temperatures from
which full heating stays safe against every admissible continuation. Its guarantee rests on
the finite family containing each draw's worst case and on ``T_margin`` covering the noise;
``tests/test_floor.py`` checks it on random actions and ``scripts/shield_check.py`` on 1000
episodes (docs/benchmark.md, section 9).
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import SmahcInputError

from .base import action_for_temperature, temperature_for_action
from .knots import KnotTracker, admissible_continuations
from .oracle import safe_intervals

__all__ = ["FloorController", "Shield", "floor_controller", "next_requirement",
           "robust_boundary"]


def next_requirement(T_lo, T_max: float, dt_over_tau: float) -> float:
    r"""``max_c R_c(t_1)``: the least ``T_1`` from which full heating keeps ``T_j >= T_lo[c, j]``
    for every row ``c`` and ``j >= 1``, in closed form.

    Full heating from ``T_1`` gives ``T_j = T_max + (T_1 - T_max) e^{j - 1}``, so
    ``R_c(t_1) = T_max + max_{j >= 1} (T_lo[c, j] - T_max) e^{-(j - 1)}`` (``e = exp(-dt /
    tau)``). It ignores the lag's clip at ``T_amb`` (which only lifts the panel), so it is
    at least :func:`agents.causal_bound._requirement`'s backward pass, and equal to it
    wherever the ambient does not lift a heated panel (``tests/test_floor.py``).

    Parameters
    ----------
    T_lo : ndarray, shape (m, H + 1)
        Least safe temperatures (column 0, the present, ignored; NaN: unreachable).
    T_max : float
    dt_over_tau : float

    Returns
    -------
    float
        deg C; inf if some level is out of reach.
    """
    L = np.asarray(T_lo, dtype=float)[:, 1:]
    L = np.where(np.isfinite(L), L, np.inf)
    f = np.exp(np.minimum(np.arange(L.shape[1]) * float(dt_over_tau), 700.0))
    term = np.where(L > T_max, np.inf, (L - T_max) * f)
    return float(T_max + np.max(term))


def robust_boundary(tables) -> tuple[np.ndarray, np.ndarray]:
    """Pointwise least boundary of several tables (each with ``T``, ``lambda_s``, linear
    between nodes): ``min_i lambda_s,i(T)`` on the union of their nodes and of the points
    where two of them cross (so that it is exact, linear between its nodes; NaN
    propagates), shapes (m,), (m,)."""
    tables = list(tables)
    if not tables:
        raise SmahcInputError("safety", "no safety table (the rule needs the v1 excitation)")
    T = np.unique(np.concatenate([np.asarray(t.T, dtype=float) for t in tables]))
    F = np.array([np.interp(T, t.T, t.lambda_s, left=np.nan, right=np.nan) for t in tables])
    cross = []  # where two tables cross between nodes: the least is not linear there
    for i in range(len(tables)):
        for j in range(i + 1, len(tables)):
            d = F[i] - F[j]
            k = np.flatnonzero(d[:-1] * d[1:] < 0)
            cross.extend(T[k] + (T[k + 1] - T[k]) * d[k] / (d[k] - d[k + 1]))
    if cross:
        T = np.unique(np.concatenate([T, cross]))
        F = np.array([np.interp(T, t.T, t.lambda_s, left=np.nan, right=np.nan)
                      for t in tables])
    return T, np.min(F, axis=0)


class FloorController:
    """The floor-tracking controller (module docstring).

    Parameters
    ----------
    T_grid, lam_grid : array_like, shape (m,)
        The boundary it keeps (deg C, ``lambda``): the safety rule's ``lambda_s``.
    scenario : RandomPiecewiseScenario or None
        None: no rules known, every flight admissible: the floor heats fully.
    T_max, control_dt : float
    tau : (float, float)
        Range of the thermal lag (s); ``(tau, tau)`` for a known lag.
    lambda_ref : float
    T_margin : float or None
        Subtracted from the estimated ``T`` (deg C); None: five standard deviations of the
        estimate's error (module docstring).
    noise_T : float
        Standard deviation of the temperature measurement (deg C; 0: exact).
    gain : float
        The observer's final gain (known lag only), in (0, 1].
    span, eps : float
        Look-ahead (s) and margin inside the scenario's ranges of the continuations.
    name : str
    """

    def __init__(self, T_grid, lam_grid, *, scenario, T_max: float, control_dt: float,
                 tau, lambda_ref: float, T_margin: float | None = None,
                 noise_T: float = 0.0, gain: float = 0.05, span: float = 3.0,
                 eps: float = 0.0, name: str = "floor"):
        from smahc_env.scenarios import RandomPiecewiseScenario

        if scenario is not None and not isinstance(scenario, RandomPiecewiseScenario):
            raise SmahcInputError("scenario", "the floor needs a 'random' scenario or None "
                                  f"(got {getattr(scenario, 'kind', scenario)!r})")
        if not (0.0 < float(gain) <= 1.0):
            raise SmahcInputError("gain", f"must be in (0, 1] (got {gain})")
        for nm, v in (("T_margin", 0.0 if T_margin is None else T_margin), ("eps", eps),
                      ("noise_T", noise_T)):
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise SmahcInputError(nm, f"must be finite and >= 0 (got {v})")
        if not (math.isfinite(float(span)) and float(span) > 0):
            raise SmahcInputError("span", f"must be finite and > 0 (got {span})")
        self.T_grid = np.asarray(T_grid, dtype=float)
        self.lam_grid = np.asarray(lam_grid, dtype=float)
        self.scenario = scenario
        self.T_max = float(T_max)
        self.dt = float(control_dt)
        self.set_lag(tau)
        self.lambda_ref = float(lambda_ref)
        self.T_margin = None if T_margin is None else float(T_margin)
        self.noise_T = float(noise_T)
        self.gain = float(gain)
        self.span = float(span)
        self.eps = float(eps)
        self.H = max(1, int(math.ceil(self.span / self.dt)))
        self.name = name
        self.env_overrides = {}
        self.reset()

    @classmethod
    def from_env(cls, env, **kwargs) -> FloorController:
        """Bound to ``env``: the member-robust boundary under panel randomisation (else the
        nominal panel's rule), the preset's lag range (else the nominal lag),
        the temperature noise's standard deviation."""
        base = env.unwrapped
        core = base.core
        p = base.params
        tables = core.member_safety_tables()
        if not tables:
            tab = base.nominal_flutter_table  # v0: the flutter table itself
            T, lam = np.asarray(tab.T, dtype=float), np.asarray(tab.lambda_cr, dtype=float)
        else:
            T, lam = robust_boundary(tables)
        rnd = p.randomization
        tau = rnd.thermal_tau if (rnd is not None and rnd.thermal_tau is not None) \
            else (p.thermal_tau, p.thermal_tau)
        noise = p.sensor_noise
        kwargs.setdefault("noise_T", noise.T if noise is not None else 0.0)
        kwargs.setdefault("tau", tau)
        from smahc_env.scenarios import RandomPiecewiseScenario

        scen = core.scenario if isinstance(core.scenario, RandomPiecewiseScenario) else None
        return cls(T, lam, scenario=scen, T_max=p.T_max, control_dt=p.control_dt,
                   lambda_ref=base.lambda_ref, **kwargs)

    def set_lag(self, tau) -> None:
        """Set the range ``(low, high)`` of the thermal lag (s) the floor is robust to
        (``(tau, tau)``: a known lag, with the observer of the module docstring)."""
        try:
            t_lo, t_hi = (float(tau[0]), float(tau[1]))
        except (TypeError, ValueError, IndexError):
            raise SmahcInputError("tau", f"must be a (low, high) pair (got {tau!r})") from None
        if not (0 < t_lo <= t_hi and math.isfinite(t_hi)):
            raise SmahcInputError("tau", f"must be a range 0 < low <= high (got {tau!r})")
        self.e_fast = math.exp(-self.dt / t_lo)
        self.e_slow = math.exp(-self.dt / t_hi)
        self.tau_slow = t_hi
        self.observer = t_lo == t_hi

    def _scale(self) -> float:
        return self.lambda_ref if (self.scenario is None or self.scenario.relative) else 1.0

    def reset(self, seed=None, info=None) -> None:
        self._k = 0
        self._memo = {}
        self._tracker = KnotTracker(self.dt)
        self._off_sum = 0.0
        self._off_n = 0
        self.last_target = math.nan
        self._T_hat = math.nan
        self._u_prev = math.nan
        if info is not None:
            self._tracker.reset(float(info["lambda"]) / self._scale())

    def _chains(self, scen, t0, level, ramp_index, t_end, eps):
        """:func:`agents.knots._chains` from a memo: the chains from ``t0`` are those from 0
        shifted by ``t0`` (built once per level and ramp for the whole look-ahead)."""
        from .knots import _chains

        key = (float(level), int(ramp_index))
        rel = self._memo.get(key)
        if rel is None:
            rel = [(np.asarray(ts), list(ls)) for ts, ls in
                   _chains(scen, 0.0, level, ramp_index, self.span + self.dt, eps)]
            self._memo[key] = rel
        return [((ts + t0).tolist(), ls) for ts, ls in rel]

    def target(self, t: float, knots, T_amb_offset: float) -> float:
        """``G_{k+1}``: the largest ``R_c(t + dt)`` over the continuations at ``t`` (deg C;
        inf when one is out of reach even by full heating)."""
        conts = admissible_continuations(self.scenario, *knots, t, self.span, self.eps,
                                         chains=self._chains)[:-1]
        ts = t + self.dt * np.arange(self.H + 1)
        rel = np.array([np.interp(ts, a, b) for a, b in conts])
        ta = self.scenario.ambient(rel) + T_amb_offset
        lo = safe_intervals(self.T_grid, self.lam_grid, (rel * self._scale()).ravel(),
                            ta.ravel(), self.T_max)[0].reshape(rel.shape)
        return next_requirement(lo, self.T_max, self.dt / self.tau_slow)

    def command(self, info) -> float:
        """The floor's command ``u_k`` (deg C) at this instant; updates the controller's
        state (call once per step)."""
        lam = float(info["lambda"]) / self._scale()
        ta = float(info.get("T_amb_measured", info["T_amb"]))
        T = self._estimate(float(info.get("T_measured", info["T"])), ta)
        if self.scenario is None:  # no rules: any flight may come, full heating
            self._k += 1
            return self._heat_fully()
        t = self._k * self.dt
        if self._k > 0:
            self._tracker.update(t, lam)
        self._k += 1
        self._off_sum += ta - float(self.scenario.ambient(lam))
        self._off_n += 1
        off = max(self._off_sum / self._off_n, 0.0)
        knots = self._tracker.knots(t)
        if knots is None:  # a ramp's rate not known yet: full heating
            self.last_target = math.nan
            return self._heat_fully()
        G = self.target(t, knots, off)
        self.last_target = G
        if not math.isfinite(G):
            return self._heat_fully()
        return self._track(G, T, ta)

    def _heat_fully(self) -> float:
        """The command ``T_max`` (the observer told so)."""
        self._u_prev = self.T_max
        return self.T_max

    def _track(self, G: float, T: float, ta: float) -> float:
        """The least command that brings ``T_{k+1}`` to ``G`` from ``T`` over the lag range
        (module docstring), between ``T_amb`` and ``T_max``."""
        u = max((G - e * T) / (1.0 - e) for e in (self.e_fast, self.e_slow))
        u = min(max(u, ta), self.T_max)
        self._u_prev = u
        return u

    def played(self, u: float) -> None:
        """Tell the observer that ``u`` (deg C), not :meth:`command`'s, was commanded."""
        self._u_prev = float(u)

    def _estimate(self, T_meas: float, ta: float) -> float:
        """``underline T_k``: the lower estimate of the temperature (module docstring)."""
        k = self._k
        s = self.noise_T
        if not self.observer or k == 0 or not math.isfinite(self._u_prev) or s == 0.0:
            self._T_hat = T_meas
            sd = s
        else:
            e = self.e_slow
            pred = max(e * self._T_hat + (1.0 - e) * self._u_prev, ta - 5.0 * s)
            g = max(1.0 / (k + 1), self.gain)
            self._T_hat = pred + g * (T_meas - pred)
            sd = s / math.sqrt(k + 1) if g > self.gain else s * math.sqrt(g / (2.0 - g))
        m = 5.0 * sd if self.T_margin is None else self.T_margin
        return self._T_hat - m

    def act(self, obs, info) -> np.ndarray:
        ta = float(info.get("T_amb_measured", info["T_amb"]))
        return np.array([action_for_temperature(self.command(info), ta, self.T_max)],
                        dtype=np.float64)


class Shield:
    """Any controller, its command raised to the floor's: ``max(u_agent, u_floor)``.

    Parameters
    ----------
    inner : Controller
    floor : FloorController
    name : str, optional
        Default ``"<inner>+shield"``.
    """

    def __init__(self, inner, floor: FloorController, name: str | None = None):
        self.inner = inner
        self.floor = floor
        self.name = name or f"{getattr(inner, 'name', 'controller')}+shield"
        self.env_overrides = dict(getattr(inner, "env_overrides", {}))
        self.interventions = 0

    def reset(self, seed=None, info=None) -> None:
        self.inner.reset(seed, info)
        self.floor.reset(seed, info)
        self.interventions = 0

    def act(self, obs, info) -> np.ndarray:
        a = float(np.asarray(self.inner.act(obs, info)).reshape(-1)[0])
        a = min(max(a, -1.0), 1.0) if math.isfinite(a) else 1.0
        observe = getattr(self.floor, "observe", None)  # an identifying floor reads the sensors
        if observe is not None:
            observe(obs)
        u_floor = self.floor.command(info)
        ta = float(info.get("T_amb_measured", info["T_amb"]))
        a_floor = action_for_temperature(u_floor, ta, self.floor.T_max)
        if a_floor > a:
            self.interventions += 1
            a = a_floor
        else:  # the floor's observer follows the command actually played
            self.floor.played(temperature_for_action(a, ta, self.floor.T_max))
        return np.array([a], dtype=np.float64)


def floor_controller(env, **kwargs) -> FloorController:
    """``floor`` bound to ``env`` (:meth:`FloorController.from_env`)."""
    return FloorController.from_env(env, **kwargs)
