r"""Baseline controllers: ``none``, ``max``, ``scheduled`` (model-based, also with a stand-by
temperature), ``feedback``; registered here too: ``oracle`` (:mod:`agents.oracle`), ``mpc``,
``mpc-perfect`` and ``mpc-structure`` (:mod:`agents.mpc`).

Symbols: ``T`` panel (SMA) temperature, ``T_amb`` ambient, ``T_cmd`` commanded
temperature, ``T_max`` the largest command (deg C); ``lambda`` the nondimensional dynamic
pressure; ``lambda_cr(T)`` the frequency-domain flutter boundary (FE, damped criterion,
the environment's cached table); ``tau`` the thermal lag time constant and ``dt`` the
control interval (s). The panel follows the command through
``T(t + dt) = T_cmd + (T(t) - T_cmd) e^{-dt/tau}`` (never below ``T_amb``).

``none``
    ``a = -1`` (no heating beyond ambient).
``max``
    ``a = +1`` (``T_cmd = T_max``).
``scheduled`` (:class:`ScheduledController`)
    Gain scheduling on the boundary table. The measured rate ``lambda_dot`` (backward
    difference of ``info["lambda"]``, zero at the first step) predicts the dynamic
    pressure one lag ahead, ``lambda_p = lambda + max(lambda_dot, 0) * horizon``
    (``horizon = tau`` by default; a falling ``lambda`` is not extrapolated, so the
    controller does not cool ahead of a descent); the target is the least temperature
    ``T*`` in ``[T_amb, T_max]`` on the rising branch of the table with
    ``lambda_cr(T*) >= (1 + margin) max(lambda, lambda_p)`` (``T_max`` or the table's best
    temperature if none reaches it). The command that reaches ``T*`` in one interval is
    ``T_cmd = T + (T* - T) / (1 - e^{-dt/tau})`` (inverting the lag), clipped to
    ``[T_amb, T_max]``: a full-power step while far below the target, an exact hold at it.
``scheduled-standby``
    ``scheduled`` with a stand-by temperature ``T* >= T_sb = 28 C`` whatever ``lambda``:
    the least whole degree with which ``scheduled`` is flutter-free in all 100 validation
    episodes (seeds 5000-5099) of the default environment (27 C: 99 %, 25 C: 97 %). Pure
    ``scheduled`` cannot heat ahead of a climb it has not seen begin, and with the 2 s lag a
    0.3 s climb to 1.6 ``lambda_ref`` outruns it; the stand-by is the simplest anticipation
    (tuned for the default scenario only).
``feedback`` (:class:`FeedbackController`)
    Bang-bang with hysteresis on the measured sensor amplitude about its running mean
    (no model): ``m`` is an exponential running mean of the sensor deflections
    ``w_i/h`` (time constant ``mean_tau``), ``A = max_i |w_i/h - m_i|``; heating switches
    on (``T_cmd = T_max``) when ``A > on_threshold`` and off (``T_cmd = T_amb``) once
    ``A < off_threshold`` has held for ``hold`` seconds. It can only react to flutter that
    has already grown, which is what the benchmark is meant to show.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from solver.errors import SmahcInputError

from .base import action_for_temperature, as_action

__all__ = [
    "BASELINES",
    "ConstantController",
    "FeedbackController",
    "ScheduledController",
    "least_sufficient_temperature",
    "make_baseline",
    "overcommand",
]


class ConstantController:
    """A constant action (``none``: -1, ``max``: +1).

    Parameters
    ----------
    action : float
        In ``[-1, 1]``.
    name : str
    """

    env_overrides: Mapping = {}

    def __init__(self, action: float, name: str = "constant"):
        a = float(action)
        if not (math.isfinite(a) and -1.0 <= a <= 1.0):
            raise SmahcInputError("action", f"must be in [-1, 1] (got {action!r})")
        self._a = as_action(a)
        self.name = name
        self.env_overrides = {}

    def reset(self, seed=None, info=None) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return self._a.copy()


# ----------------------------------------------------------------------------- scheduled
def least_sufficient_temperature(T_grid: np.ndarray, lcr_grid: np.ndarray, lam_req: float,
                                 T_lo: float, T_hi: float) -> tuple[float, bool]:
    """Least ``T`` in ``[T_lo, T_hi]`` with ``lambda_cr(T) >= lam_req`` (linear table).

    Only the rising branch counts: the search walks up from ``T_lo`` and stops at the
    first grid interval where the (piecewise linear) boundary reaches ``lam_req``.

    Parameters
    ----------
    T_grid : ndarray, shape (n,)
        Temperatures (deg C), increasing.
    lcr_grid : ndarray, shape (n,)
        ``lambda_cr`` there (NaN: no boundary; such intervals are skipped).
    lam_req : float
        Required boundary.
    T_lo, T_hi : float
        Admissible range (deg C).

    Returns
    -------
    T : float
        The temperature; if none reaches ``lam_req``, the admissible temperature with the
        largest boundary.
    found : bool
    """
    lo, hi = float(T_lo), float(T_hi)
    if hi < lo:
        hi = lo
    # admissible grid: T_lo, interior nodes, T_hi
    inner = T_grid[(T_grid > lo) & (T_grid < hi)]
    Ts = np.concatenate([[lo], inner, [hi]])
    ls = np.interp(Ts, T_grid, lcr_grid, left=np.nan, right=np.nan)
    if ls[0] >= lam_req:
        return lo, True
    for j in range(1, Ts.size):
        a, b = ls[j - 1], ls[j]
        if not (math.isfinite(a) and math.isfinite(b)):
            continue
        if b >= lam_req:
            s = (lam_req - a) / (b - a) if b > a else 1.0
            return float(Ts[j - 1] + s * (Ts[j] - Ts[j - 1])), True
    finite = np.isfinite(ls)
    if not finite.any():
        return hi, False
    k = int(np.argmax(np.where(finite, ls, -np.inf)))
    return float(Ts[k]), False


def overcommand(T: float, T_target: float, dt: float, tau: float) -> float:
    """Command bringing ``T`` to ``T_target`` in one interval.

    ``T_cmd = T + (T* - T) / (1 - e^{-dt/tau})``; ``tau = 0`` (no lag) returns
    ``T_target``. Not clipped.
    """
    if tau <= 0.0:
        return float(T_target)
    return float(T + (T_target - T) / (-math.expm1(-dt / tau)))


class ScheduledController:
    """Model-based gain scheduling on ``lambda_cr(T)`` with lag anticipation (module doc).

    Parameters
    ----------
    T_grid, lcr_grid : array_like, shape (n,)
        Boundary table ``lambda_cr(T)`` (deg C, nondimensional).
    T_max : float
        Largest command (deg C).
    control_dt : float
        Control interval ``dt`` (s).
    thermal_tau : float
        Thermal lag ``tau`` (s).
    margin : float
        Relative safety margin on the boundary (default 0.05).
    horizon : float, optional
        Prediction horizon (s); default ``thermal_tau``.
    standby : float, optional
        Least target temperature (deg C) whatever ``lambda``: a stand-by heating that
        shortens the lag-limited rise when a climb starts (default None: ``T_amb``).
    name : str
    """

    def __init__(self, T_grid, lcr_grid, *, T_max: float, control_dt: float,
                 thermal_tau: float, margin: float = 0.05, horizon: float | None = None,
                 standby: float | None = None, name: str = "scheduled"):
        self.T_grid = np.asarray(T_grid, dtype=float).ravel()
        self.lcr_grid = np.asarray(lcr_grid, dtype=float).ravel()
        if self.T_grid.size != self.lcr_grid.size or self.T_grid.size < 2:
            raise SmahcInputError("table", "T_grid and lcr_grid need the same length >= 2")
        if np.any(np.diff(self.T_grid) <= 0):
            raise SmahcInputError("table", "T_grid must be strictly increasing")
        for nm, v, pos in (("T_max", T_max, False), ("control_dt", control_dt, True),
                           ("thermal_tau", thermal_tau, False), ("margin", margin, False)):
            if not math.isfinite(float(v)) or (pos and not float(v) > 0):
                raise SmahcInputError(nm, f"must be finite{' and > 0' if pos else ''} (got {v})")
        if margin < 0 or thermal_tau < 0:
            raise SmahcInputError("margin", "margin and thermal_tau must be >= 0")
        self.T_max = float(T_max)
        self.dt = float(control_dt)
        self.tau = float(thermal_tau)
        self.margin = float(margin)
        self.horizon = self.tau if horizon is None else float(horizon)
        if not (math.isfinite(self.horizon) and self.horizon >= 0):
            raise SmahcInputError("horizon", f"must be finite and >= 0 (got {horizon})")
        if standby is not None and not math.isfinite(float(standby)):
            raise SmahcInputError("standby", f"must be finite or None (got {standby})")
        self.standby = None if standby is None else float(standby)
        self.name = name
        self.env_overrides = {}
        self._lam_prev: float | None = None
        self.last_target = math.nan

    @classmethod
    def from_env(cls, env, **kwargs) -> ScheduledController:
        """Read the table, ``T_max``, ``control_dt`` and ``thermal_tau`` of ``env.unwrapped``."""
        base = env.unwrapped
        tab = base.nominal_flutter_table  # the nominal panel's, also under randomisation
        p = base.params
        return cls(tab.T, tab.lambda_cr, T_max=p.T_max, control_dt=p.control_dt,
                   thermal_tau=p.thermal_tau, **kwargs)

    def reset(self, seed=None, info=None) -> None:
        self._lam_prev = None if info is None else float(info["lambda"])

    def target(self, lam: float, lam_rate: float, T_amb: float) -> float:
        """``T*``: least sufficient temperature for the predicted ``lambda`` (deg C)."""
        lam_p = lam + max(lam_rate, 0.0) * self.horizon
        req = (1.0 + self.margin) * max(lam, lam_p)
        T, _ = least_sufficient_temperature(self.T_grid, self.lcr_grid, req, T_amb,
                                            max(self.T_max, T_amb))
        if self.standby is not None:
            T = max(T, min(self.standby, self.T_max))
        return T

    def act(self, obs, info) -> np.ndarray:
        lam = float(info["lambda"])
        # the measured (noisy, v1) temperatures where the environment reports them
        T = float(info.get("T_measured", info["T"]))
        Ta = float(info.get("T_amb_measured", info["T_amb"]))
        rate = 0.0 if self._lam_prev is None else (lam - self._lam_prev) / self.dt
        self._lam_prev = lam
        Ts = self.target(lam, rate, Ta)
        self.last_target = Ts
        T_cmd = min(max(overcommand(T, Ts, self.dt, self.tau), Ta), self.T_max)
        return as_action(action_for_temperature(T_cmd, Ta, self.T_max))


# ----------------------------------------------------------------------------- feedback
class FeedbackController:
    """Bang-bang with hysteresis on the sensor amplitude about its running mean (module doc).

    Parameters
    ----------
    n_sensors : int
        The first ``n_sensors`` observation components are ``w_i/h`` (the env's
        ``sensors`` group).
    control_dt : float
        Control interval (s).
    on_threshold, off_threshold : float
        Amplitudes (units of ``h``) that switch heating on / allow it off (default 0.02,
        0.005).
    hold : float
        Time (s) the amplitude must stay below ``off_threshold`` before heating stops
        (default 2.0, about the thermal lag).
    mean_tau : float
        Time constant (s) of the running mean (default 0.1: twenty flutter periods).
    name : str
    """

    def __init__(self, n_sensors: int, control_dt: float, *, on_threshold: float = 0.02,
                 off_threshold: float = 0.005, hold: float = 2.0, mean_tau: float = 0.1,
                 name: str = "feedback"):
        if isinstance(n_sensors, bool) or not isinstance(n_sensors, int) or n_sensors < 1:
            raise SmahcInputError("n_sensors", f"must be an integer >= 1 (got {n_sensors!r})")
        for nm, v in (("control_dt", control_dt), ("on_threshold", on_threshold),
                      ("off_threshold", off_threshold), ("mean_tau", mean_tau)):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise SmahcInputError(nm, f"must be finite and > 0 (got {v})")
        if off_threshold > on_threshold:
            raise SmahcInputError("off_threshold", "must not exceed on_threshold")
        if not (math.isfinite(float(hold)) and hold >= 0):
            raise SmahcInputError("hold", f"must be finite and >= 0 (got {hold})")
        self.n = int(n_sensors)
        self.dt = float(control_dt)
        self.on, self.off, self.hold = float(on_threshold), float(off_threshold), float(hold)
        self.alpha = -math.expm1(-self.dt / float(mean_tau))
        self.name = name
        self.env_overrides = {}
        self.reset()

    @classmethod
    def from_env(cls, env, **kwargs) -> FeedbackController:
        base = env.unwrapped
        if "sensors" not in base.params.observation:
            raise SmahcInputError("observation", "the feedback controller needs the 'sensors' "
                                  "observation group")
        return cls(len(base.sensor_positions), base.params.control_dt, **kwargs)

    def reset(self, seed=None, info=None) -> None:
        self._mean: np.ndarray | None = None
        self._heating = False
        self._quiet = 0.0
        self.amplitude = 0.0

    def act(self, obs, info) -> np.ndarray:
        w = np.asarray(obs, dtype=float)[: self.n]
        if self._mean is None:
            self._mean = w.copy()
        else:
            self._mean += self.alpha * (w - self._mean)
        A = float(np.max(np.abs(w - self._mean)))
        self.amplitude = A
        if A > self.on:
            self._heating = True
            self._quiet = 0.0
        elif self._heating:
            self._quiet = self._quiet + self.dt if A < self.off else 0.0
            if self._quiet >= self.hold:
                self._heating = False
        return as_action(1.0 if self._heating else -1.0)


# ----------------------------------------------------------------------------- registry
def _none(env):
    return ConstantController(-1.0, "none")


def _max(env):
    return ConstantController(1.0, "max")


#: Stand-by temperature of ``scheduled-standby`` (deg C, see the module docstring).
STANDBY_T = 28.0


def _scheduled_standby(env):
    return ScheduledController.from_env(env, standby=STANDBY_T, name="scheduled-standby")


def _oracle(env):
    """v1's LP oracle (:class:`agents.oracle.OracleController`); on
    ``smahc/PanelFlutter-v2`` the dynamic program over the SMA plant
    (:class:`agents.oracle_v2.OracleV2Controller`: the LP does not hold there)."""
    from smahc_env.env_v2 import PanelFlutterV2Env

    if isinstance(getattr(env, "unwrapped", env), PanelFlutterV2Env):
        from .oracle_v2 import OracleV2Controller

        return OracleV2Controller(env)
    from .oracle import OracleController

    return OracleController(env)


def _mpc(env):
    from .mpc import mpc_controller

    return mpc_controller(env)


def _mpc_perfect(env):
    from .mpc import mpc_perfect_controller

    return mpc_perfect_controller(env)


def _mpc_structure(env):
    from .mpc import mpc_structure_controller

    return mpc_structure_controller(env)


def _floor(env):
    from .floor import floor_controller

    return floor_controller(env)


def _floor_adaptive(env):
    from .identifying import AdaptiveFloor

    return AdaptiveFloor.from_env(env, member_level=1e-6)


#: Baseline name -> ``env -> Controller`` (``oracle``: :mod:`agents.oracle`, it reads the
#: whole episode; ``mpc``, ``mpc-perfect``, ``mpc-structure``: :mod:`agents.mpc`; ``floor``:
#: :mod:`agents.floor`; ``floor-adaptive``: :class:`agents.identifying.AdaptiveFloor`, the lag,
#: offset and member identified in flight, the member test at ``p = 1e-6``).
BASELINES = {
    "none": _none,
    "max": _max,
    "scheduled": ScheduledController.from_env,
    "scheduled-standby": _scheduled_standby,
    "feedback": FeedbackController.from_env,
    "oracle": _oracle,
    "mpc": _mpc,
    "mpc-perfect": _mpc_perfect,
    "mpc-structure": _mpc_structure,
    "floor": _floor,
    "floor-adaptive": _floor_adaptive,
}


def make_baseline(name: str, env):
    """The baseline ``name`` bound to ``env`` (see :data:`BASELINES`)."""
    try:
        f = BASELINES[name]
    except KeyError:
        raise SmahcInputError("controller", f"unknown baseline {name!r}; choose from "
                              f"{list(BASELINES)}") from None
    return f(env)
