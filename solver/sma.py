"""Restrained recovery of Nitinol fibres with the martensite fraction as state.

A one-dimensional model after Brinson (1993, *J. Intell. Mater. Syst. Struct.* 4:229-242)
for a fibre held at its prestrain: the recovery stress depends on the temperature history
through the martensite fraction ``xi``. Heating follows the table ``sigma_r(T, prestrain)``
of :mod:`solver.materials` (the heating kinetics are calibrated to it), cooling follows
Brinson's cosine kinetics with the stress-shifted martensite temperatures, and partial
cycles follow inner loops with return-point memory. The equations, the choice of model and
its calibration are in ``docs/numerics.md`` ("SMA fibres with a martensite fraction"); the
parameters and their sources in ``solver/data/nitinol_brinson.csv`` and its README.

Symbols (Brinson 1993)
----------------------
==========  ======================================================  ========
symbol      meaning                                                 unit
==========  ======================================================  ========
xi          martensite volume fraction of the fibre, in [0, 1]      -
xi_S0       detwinned (stress-induced) share at the start, eps_r/eps_L -
eps_r       restrained fibre strain = the prestrain                 -
eps_L       maximum recoverable strain                              -
E(xi)       fibre modulus ``E_A + xi (E_M - E_A)``                  Pa
Theta       thermoelastic coefficient                               Pa/degC
C_M, C_A    slopes of the martensite / austenite lines              Pa/degC
M_s, M_f    martensite start / finish (zero stress)                 degC
T0          stress-free temperature of the restrained fibre         degC
u           ``T - sigma / C_A`` (austenite effective temperature)   degC
v           ``T - sigma / C_M`` (martensite effective temperature)  degC
==========  ======================================================  ========

Constitutive law (strain held at ``eps_r``, ``xi_S = xi_S0 xi``):
``sigma = E(xi) eps_r (1 - xi) + Theta (T - T0)``.

Everything here is a pure function of frozen data; no numba (a path of a few hundred
temperatures takes milliseconds).
"""

from __future__ import annotations

import csv
import functools
import io
import math
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.optimize import brentq

from solver.errors import ConfigError, SmahcInputError
from solver.materials import (
    ModulusTable,
    RecoveryTable,
    builtin_modulus_table,
    builtin_recovery_table,
    check_prestrain_covered,
    recovery_stress,
)

__all__ = [
    "BrinsonParameters",
    "RecoveryModel",
    "Reversal",
    "SmaState",
    "RecoveryPath",
    "builtin_brinson_parameters",
    "calibrate",
    "recovery_model",
    "initial_state",
    "step",
    "recovery_path",
]

#: Root-finding tolerance on ``xi`` (absolute).
XI_TOL = 1e-13
#: Temperature spacing (degC) of the samples of the table the heating kinetics interpolate.
CALIBRATION_SPACING = 0.25
#: A change of ``xi`` below this is no transformation (reversal bookkeeping).
_XI_EPS = 1e-12

_UNITS = {"C_M": 1e6, "C_A": 1e6, "Theta": 1e6, "M_s": 1.0, "M_f": 1.0, "eps_L": 1.0}


@dataclass(frozen=True, slots=True)
class BrinsonParameters:
    """Parameters of the restrained-recovery model (SI, degC).

    Attributes
    ----------
    C_M, C_A : float
        Slopes of the martensite and austenite transformation lines (Pa/degC), positive.
    M_s, M_f : float
        Martensite start and finish temperatures at zero stress (degC), ``M_f < M_s``.
    Theta : float
        Thermoelastic coefficient (Pa/degC), ``0 <= Theta < C_A``.
    eps_L : float
        Maximum recoverable strain (-), positive.
    source : str
        Where the values come from (``"builtin"``: ``solver/data/nitinol_brinson.csv``).
    """

    C_M: float
    C_A: float
    M_s: float
    M_f: float
    Theta: float
    eps_L: float
    source: str = "builtin"

    def __post_init__(self) -> None:
        for name in ("C_M", "C_A", "eps_L"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"sma.model.{name}", f"must be a positive finite number "
                                                       f"(got {v!r})")
        if not (math.isfinite(self.M_s) and math.isfinite(self.M_f) and self.M_f < self.M_s):
            raise ConfigError("sma.model.M_f", f"must be below M_s (got M_f = {self.M_f!r}, "
                                               f"M_s = {self.M_s!r})")
        if not (math.isfinite(self.Theta) and 0.0 <= self.Theta < self.C_A):
            raise ConfigError("sma.model.Theta", f"must be in [0, C_A) (got {self.Theta!r})")


def _parse_parameters(text: str, source: str) -> BrinsonParameters:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    if header[:3] != ["parameter", "value", "unit"]:
        raise ConfigError("sma.model", f"'{source}' must have columns parameter,value,unit,...")
    vals: dict[str, float] = {}
    for r in rows[1:]:
        name = r[0].strip()
        if name not in _UNITS:
            raise ConfigError("sma.model", f"'{source}': unknown parameter {name!r}")
        vals[name] = float(r[1]) * _UNITS[name]
    missing = sorted(set(_UNITS) - set(vals))
    if missing:
        raise ConfigError("sma.model", f"'{source}': missing {', '.join(missing)}")
    return BrinsonParameters(source=source, **vals)


@functools.cache
def builtin_brinson_parameters() -> BrinsonParameters:
    """The built-in parameters (``solver/data/nitinol_brinson.csv``, sources in its README)."""
    text = resources.files("solver").joinpath("data", "nitinol_brinson.csv").read_text(
        encoding="utf-8")
    return _parse_parameters(text, "builtin")


@dataclass(frozen=True, slots=True)
class RecoveryModel:
    """A restrained fibre calibrated to a recovery table at one prestrain.

    Attributes
    ----------
    params : BrinsonParameters
    prestrain : float
        Restrained strain ``eps_r`` (-), ``0 < eps_r <= eps_L``.
    E_M, E_A : float
        Martensite and austenite moduli (Pa).
    T0 : float
        Stress-free temperature = the table's first temperature (degC); heating from below
        it starts in full martensite.
    T_max : float
        The table's last temperature (degC); the model is defined on ``[T0, T_max]``.
    u_knots : tuple of float, shape (n,)
        Strictly increasing ``u = T - sigma_r / C_A`` along the table's heating branch
        (degC).
    xi_knots : tuple of float, shape (n,)
        Non-increasing martensite fraction there: the heating kinetics ``H(u)``.
    """

    params: BrinsonParameters
    prestrain: float
    E_M: float
    E_A: float
    T0: float
    T_max: float
    u_knots: tuple[float, ...]
    xi_knots: tuple[float, ...]

    def modulus(self, xi: float) -> float:
        """Fibre modulus ``E(xi) = E_A + xi (E_M - E_A)`` (Pa), Brinson's phase mix."""
        return self.E_A + xi * (self.E_M - self.E_A)

    def stress(self, xi: float, T: float) -> float:
        """Recovery stress ``sigma = E(xi) eps_r (1 - xi) + Theta (T - T0)`` (Pa)."""
        return self.modulus(xi) * self.prestrain * (1.0 - xi) + self.params.Theta * (T - self.T0)

    def heating_fraction(self, u: float) -> float:
        """``H(u)``: martensite fraction on the major heating branch at ``u`` (1 below the
        first knot, flat beyond the last)."""
        if u <= self.u_knots[0]:
            return 1.0
        if u >= self.u_knots[-1]:
            return self.xi_knots[-1]
        return float(_pchip(self.u_knots, self.xi_knots)(u))

    def cooling_fraction(self, v: float) -> float:
        """Brinson's cooling cosine ``(1 + cos(pi (v - M_f) / (M_s - M_f))) / 2`` in
        ``[M_f, M_s]`` (0 above ``M_s``, 1 below ``M_f``)."""
        p = self.params
        if v >= p.M_s:
            return 0.0
        if v <= p.M_f:
            return 1.0
        return 0.5 * (1.0 + math.cos(math.pi * (v - p.M_f) / (p.M_s - p.M_f)))


@functools.lru_cache(maxsize=64)
def _pchip(x: tuple[float, ...], y: tuple[float, ...]) -> PchipInterpolator:
    return PchipInterpolator(np.asarray(x), np.asarray(y), extrapolate=False)


def _austenite_fraction(q: float, E_M: float, E_A: float) -> float:
    """``y = 1 - xi`` solving ``(E_M + y (E_A - E_M)) y = q`` (q = stress / eps_r, Pa)."""
    d = E_A - E_M
    if d == 0.0:
        return q / E_M
    return 2.0 * q / (E_M + math.sqrt(E_M * E_M + 4.0 * d * q))


def calibrate(recovery: RecoveryTable, modulus: ModulusTable, prestrain: float,
              params: BrinsonParameters | None = None) -> RecoveryModel:
    """Calibrate the heating kinetics so that heating from ``T0`` reproduces `recovery`.

    The table is sampled at its knots and every :data:`CALIBRATION_SPACING` degC; at each
    sample the constitutive law is inverted for ``xi`` (explicit: a quadratic in
    ``1 - xi``) and ``u = T - sigma_r / C_A`` is recorded. ``H(u)`` is the monotone (PCHIP)
    interpolant of those pairs.

    Parameters
    ----------
    recovery : RecoveryTable
        ``sigma_r(T, prestrain)`` table (heating).
    modulus : ModulusTable
        ``E_s(T)``; its first and last values are ``E_M`` and ``E_A``.
    prestrain : float
        Restrained strain (-), covered by the table and ``<= eps_L``.
    params : BrinsonParameters, optional
        Built-in parameters by default.

    Returns
    -------
    RecoveryModel

    Raises
    ------
    ConfigError
        ``sma.prestrain`` outside the table's columns or above ``eps_L`` (or not positive);
        ``sma.recovery_table`` if the table rises faster than ``C_A`` or slower than
        ``Theta`` (the calibration would need ``u`` or ``xi`` to run backward), or is not
        zero at its first temperature.
    """
    p = builtin_brinson_parameters() if params is None else params
    check_prestrain_covered(recovery, prestrain)
    if not (prestrain > 0.0 and prestrain <= p.eps_L * (1.0 + 1e-12)):
        raise ConfigError("sma.prestrain", f"must be in (0, eps_L = {p.eps_L:g}] for the "
                                           f"restrained-recovery model (got {prestrain:g})")
    E_M, E_A = float(modulus.E[0]), float(modulus.E[-1])
    T0, T1 = float(recovery.T[0]), float(recovery.T[-1])
    n = int(math.ceil((T1 - T0) / CALIBRATION_SPACING))
    T = np.union1d(np.linspace(T0, T1, n + 1), np.asarray(recovery.T, dtype=float))
    sig = np.asarray(recovery_stress(T, prestrain, recovery), dtype=float)
    if abs(sig[0]) > 1e-9 * max(1.0, float(np.max(np.abs(sig)))):
        raise ConfigError("sma.recovery_table", f"the model needs sigma_r = 0 at the table's "
                                                f"first temperature {T0:g} C")
    s = sig - p.Theta * (T - T0)
    if np.any(np.diff(s) < -1e-9 * max(1.0, float(np.max(sig)))):
        i = int(np.argmin(np.diff(s)))
        raise ConfigError("sma.recovery_table", f"rises slower than Theta = {p.Theta / 1e6:g} "
                                                f"MPa/C near {T[i]:g} C (xi would grow on "
                                                f"heating)")
    q = np.maximum(s, 0.0) / prestrain
    if np.any(q > E_A):
        raise ConfigError("sma.recovery_table", "recovery stress above E_A * prestrain")
    xi = np.array([1.0 - _austenite_fraction(float(x), E_M, E_A) for x in q])
    xi = np.minimum.accumulate(np.clip(xi, 0.0, 1.0))
    u = T - sig / p.C_A
    if np.any(np.diff(u) <= 0.0):
        i = int(np.argmin(np.diff(u)))
        raise ConfigError("sma.recovery_table", f"rises faster than C_A = {p.C_A / 1e6:g} "
                                                f"MPa/C near {T[i]:g} C")
    return RecoveryModel(params=p, prestrain=float(prestrain), E_M=E_M, E_A=E_A, T0=T0,
                         T_max=T1, u_knots=tuple(u.tolist()), xi_knots=tuple(xi.tolist()))


@functools.lru_cache(maxsize=32)
def _recovery_model_cached(recovery: RecoveryTable, modulus: ModulusTable,
                           prestrain: float) -> RecoveryModel:
    return calibrate(recovery, modulus, prestrain)


def recovery_model(recovery: RecoveryTable | None = None, modulus: ModulusTable | None = None,
                   prestrain: float = 0.03) -> RecoveryModel:
    """:func:`calibrate` with the built-in parameters, cached (built-in tables by default)."""
    rec = builtin_recovery_table() if recovery is None else recovery
    mod = builtin_modulus_table() if modulus is None else modulus
    return _recovery_model_cached(rec, mod, float(prestrain))


# --------------------------------------------------------------------------------------
# State and its evolution
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Reversal:
    """A point where the temperature reversed, remembered for return-point memory.

    Attributes
    ----------
    xi : float
        Martensite fraction there.
    h, m : float
        ``H(u)`` and the cooling cosine at ``v`` there (the branch coordinates).
    u, v : float
        Effective temperatures ``T - sigma / C_A`` and ``T - sigma / C_M`` (degC).
    """

    xi: float
    h: float
    m: float
    u: float
    v: float


#: The end of every heating branch (full austenite) and of every cooling branch.
_TOP = Reversal(xi=0.0, h=0.0, m=0.0, u=math.inf, v=math.inf)
_BOTTOM = Reversal(xi=1.0, h=1.0, m=1.0, u=-math.inf, v=-math.inf)


@dataclass(frozen=True, slots=True)
class SmaState:
    """State of a restrained fibre after a temperature history.

    Attributes
    ----------
    T : float
        Temperature (degC).
    xi : float
        Martensite fraction (-).
    sigma : float
        Recovery stress (Pa, tension positive).
    E_s : float
        Fibre modulus ``E(xi)`` (Pa).
    direction : int
        +1 heating (also the initial state, reached by heating), -1 cooling.
    maxima, minima : tuple of Reversal
        Open heating reversals (temperature maxima) and cooling reversals (minima), oldest
        first: the inner loops not yet closed.
    iterations : int
        Root-finding iterations of the last step.
    residual : float
        ``|xi - branch(xi)|`` at the solution of the last step.
    """

    T: float
    xi: float
    sigma: float
    E_s: float
    direction: int = 1
    maxima: tuple[Reversal, ...] = field(default=())
    minima: tuple[Reversal, ...] = field(default=())
    iterations: int = 0
    residual: float = 0.0


def _check_T(model: RecoveryModel, T, name: str = "T") -> float:
    if isinstance(T, bool) or not isinstance(T, int | float | np.floating | np.integer):
        raise SmahcInputError(name, f"must be a number in degC (got {T!r})")
    Tf = float(T)
    if not math.isfinite(Tf):
        raise SmahcInputError(name, f"must be finite (got {Tf})")
    if not (model.T0 <= Tf <= model.T_max):
        raise SmahcInputError(name, f"{Tf:g} C is outside the recovery table "
                                    f"[{model.T0:g}, {model.T_max:g}] C")
    return Tf


def _uv(model: RecoveryModel, xi: float, T: float) -> tuple[float, float, float]:
    s = model.stress(xi, T)
    return s, T - s / model.params.C_A, T - s / model.params.C_M


def _branch(model: RecoveryModel, heating: bool, start: Reversal, target: Reversal,
            xi: float, T: float) -> tuple[float, float]:
    """Branch value at state ``(xi, T)`` and the effective temperature used."""
    _, u, v = _uv(model, xi, T)
    if heating:
        den = start.h - target.h
        if den <= _XI_EPS:
            return start.xi, u
        w = (model.heating_fraction(u) - target.h) / den
        return target.xi + (start.xi - target.xi) * min(max(w, 0.0), 1.0), u
    den = start.m - target.m
    if den >= -_XI_EPS:
        return start.xi, v
    w = (model.cooling_fraction(v) - target.m) / den
    return target.xi + (start.xi - target.xi) * min(max(w, 0.0), 1.0), v


def _reversal(model: RecoveryModel, xi: float, T: float) -> Reversal:
    _, u, v = _uv(model, xi, T)
    return Reversal(xi=xi, h=model.heating_fraction(u), m=model.cooling_fraction(v), u=u, v=v)


def _solve(model: RecoveryModel, heating: bool, start: Reversal, target: Reversal,
           xi_prev: float, T: float) -> tuple[float, int, float]:
    """Solve ``xi = branch(xi, T)`` with ``xi <= xi_prev`` heating (``>=`` cooling)."""

    def g(x: float) -> float:
        return x - _branch(model, heating, start, target, x, T)[0]

    g0 = g(xi_prev)
    if (heating and g0 <= 0.0) or (not heating and g0 >= 0.0):
        return xi_prev, 0, 0.0  # no transformation (dead zone)
    lo, hi = (target.xi, xi_prev) if heating else (xi_prev, target.xi)
    lo, hi = (min(lo, hi), max(lo, hi))
    glo, ghi = g(lo), g(hi)
    if glo == 0.0:
        return lo, 0, 0.0
    if ghi == 0.0:
        return hi, 0, 0.0
    x, r = brentq(g, lo, hi, xtol=XI_TOL, rtol=4 * np.finfo(float).eps, full_output=True,
                  disp=False)
    return float(x), int(r.iterations), abs(g(float(x)))


def initial_state(model: RecoveryModel, T: float) -> SmaState:
    """State at `T` after monotonic heating from full martensite at ``T0``.

    Parameters
    ----------
    model : RecoveryModel
    T : float
        Temperature (degC) in ``[T0, T_max]``.

    Returns
    -------
    SmaState
        On the major heating branch: ``sigma`` is the table's ``sigma_r(T)`` to
        interpolation error.

    Raises
    ------
    SmahcInputError
        `T` outside the table.
    """
    Tf = _check_T(model, T)
    xi, it, res = _solve(model, True, _BOTTOM, _TOP, 1.0, Tf)
    return SmaState(T=Tf, xi=xi, sigma=model.stress(xi, Tf), E_s=model.modulus(xi),
                    direction=1, iterations=it, residual=res)


def step(model: RecoveryModel, state: SmaState, T: float) -> SmaState:
    """Advance `state` to temperature `T` (one monotone change of temperature).

    The step follows the current branch: the heating branch from the last minimum toward
    the last open maximum (full austenite if none), or the cooling branch from the last
    maximum toward the last open minimum (full martensite if none). A reversal of the
    temperature opens an inner loop (if the segment it ends transformed anything); reaching
    the open reversal point closes it (both points are forgotten) and the state continues
    on the branch it left: return-point memory and wiping-out.

    Parameters
    ----------
    model : RecoveryModel
    state : SmaState
    T : float
        New temperature (degC) in ``[T0, T_max]``; equal to ``state.T`` returns `state`.

    Returns
    -------
    SmaState

    Raises
    ------
    SmahcInputError
        `T` outside the table.
    """
    Tf = _check_T(model, T)
    if Tf == state.T:
        return state
    d = 1 if Tf > state.T else -1
    maxima, minima = list(state.maxima), list(state.minima)
    if state.direction != 0 and d != state.direction:
        if d == -1:  # heating -> cooling at the current point
            start = minima[-1] if minima else _BOTTOM
            if state.xi < start.xi - _XI_EPS:
                maxima.append(_reversal(model, state.xi, state.T))
            elif minima:
                minima.pop()
        else:  # cooling -> heating
            start = maxima[-1] if maxima else _TOP
            if state.xi > start.xi + _XI_EPS:
                minima.append(_reversal(model, state.xi, state.T))
            elif maxima:
                maxima.pop()
    heating = d == 1
    total_it = 0
    while True:
        if heating:
            start = minima[-1] if minima else _BOTTOM
            target = maxima[-1] if maxima else _TOP
        else:
            start = maxima[-1] if maxima else _TOP
            target = minima[-1] if minima else _BOTTOM
        xi, it, res = _solve(model, heating, start, target, state.xi, Tf)
        total_it += it
        _, u, v = _uv(model, xi, Tf)
        closed = (heating and maxima and u >= target.u) or (
            not heating and minima and v <= target.v)
        if not closed:
            break
        (maxima if heating else minima).pop()  # the target reversal
        if heating and minima:
            minima.pop()  # the start of this branch
        elif not heating and maxima:
            maxima.pop()
    return SmaState(T=Tf, xi=xi, sigma=model.stress(xi, Tf), E_s=model.modulus(xi),
                    direction=d, maxima=tuple(maxima), minima=tuple(minima),
                    iterations=total_it, residual=res)


@dataclass(frozen=True, slots=True)
class RecoveryPath:
    """The fibre along a temperature path.

    Attributes
    ----------
    T : ndarray, shape (n,)
        Temperatures of the path (degC).
    sigma_r : ndarray, shape (n,)
        Recovery stress (Pa).
    xi : ndarray, shape (n,)
        Martensite fraction (-).
    E_s : ndarray, shape (n,)
        Fibre modulus ``E(xi)`` (Pa).
    converged : bool
        Every step's root was found (residual below ``1e-9``).
    status : str
        ``"converged"`` or what failed.
    iterations : int
        Total root-finding iterations.
    max_residual : float
        Largest ``|xi - branch(xi)|`` of the steps.
    final : SmaState
        State after the last temperature (to continue the path).
    """

    T: np.ndarray
    sigma_r: np.ndarray
    xi: np.ndarray
    E_s: np.ndarray
    converged: bool
    status: str
    iterations: int
    max_residual: float
    final: SmaState


def recovery_path(model: RecoveryModel, T_path, state: SmaState | None = None) -> RecoveryPath:
    """Follow the fibre along `T_path` (each step one monotone temperature change).

    Parameters
    ----------
    model : RecoveryModel
    T_path : array_like, shape (n,)
        Temperatures (degC), each in ``[T0, T_max]``. Between two entries the temperature
        changes monotonically; the result at an entry does not depend on how finely a
        monotone stretch is sampled.
    state : SmaState, optional
        Starting state; by default :func:`initial_state` at ``T_path[0]`` (monotonic
        heating from ``T0``).

    Returns
    -------
    RecoveryPath

    Raises
    ------
    SmahcInputError
        Empty path, or a temperature outside the table (named by its index).
    """
    Ts = np.asarray(T_path, dtype=float).ravel()
    if Ts.size == 0:
        raise SmahcInputError("T_path", "is empty")
    for i, t in enumerate(Ts):
        _check_T(model, float(t), f"T_path[{i}]")
    st = initial_state(model, float(Ts[0])) if state is None else step(model, state,
                                                                        float(Ts[0]))
    out = [st]
    it, res = st.iterations, st.residual
    for t in Ts[1:]:
        st = step(model, st, float(t))
        out.append(st)
        it += st.iterations
        res = max(res, st.residual)
    ok = res <= 1e-9
    return RecoveryPath(
        T=Ts,
        sigma_r=np.array([s.sigma for s in out]),
        xi=np.array([s.xi for s in out]),
        E_s=np.array([s.E_s for s in out]),
        converged=ok,
        status="converged" if ok else f"root residual {res:.3g} above 1e-9",
        iterations=it,
        max_residual=res,
        final=st,
    )
