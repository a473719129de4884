"""Lumped thermal model of resistively heated SMA fibres in a host laminate.

Two nodes per unit panel area: the fibres (temperature ``T_f``, heated by the electrical
power ``P``) and the host (``T_h``, cooled by convection on both faces). A building block
for an environment whose action is the fibres' activation temperature and whose cost is
the electrical energy (issue 34, items 4-5); the equations, the conductance's derivation
and the parameters' status are in ``docs/numerics.md`` ("Lumped thermal model of the
fibres"), the values and sources in ``solver/data/sma_thermal.csv`` and its README.

Equations (per unit panel area)
-------------------------------
``C_f dT_f/dt = P - G (T_f - T_h)``,
``C_h dT_h/dt = G (T_f - T_h) - H (T_h - T_amb)``, with

=======  ===============================================================  ===========
symbol   meaning                                                          unit
=======  ===============================================================  ===========
C_f      fibre heat capacity ``rho_s c_s V_s h``                          J/(m^2 K)
C_h      host heat capacity ``rho_m c_m (1 - V_s) h``                     J/(m^2 K)
G        fibre-host conductance ``4 V_s h k_m / (r_s^2 ln(1 / V_s))``     W/(m^2 K)
H        convection of both faces ``2 h_conv``                            W/(m^2 K)
P        electrical power ``rho_e J^2 V_s h`` (``J`` current density)     W/m^2
=======  ===============================================================  ===========

Over a step of constant ``P`` and ``T_amb`` the linear system is advanced exactly (matrix
exponential of the 2 x 2 system), so the result does not depend on the step size.
"""

from __future__ import annotations

import csv
import functools
import io
import math
from dataclasses import dataclass
from importlib import resources

import numpy as np
from scipy.linalg import expm

from solver.errors import ConfigError, SmahcInputError
from solver.materials import NITINOL

__all__ = [
    "ThermalParameters",
    "LumpedThermal",
    "ThermalRun",
    "builtin_thermal_parameters",
    "lumped_thermal",
    "thermal_step",
    "power_for_target",
    "steady_power",
    "run_activation",
]

_KEYS = ("c_s", "c_m", "k_m", "d_s", "h_conv", "rho_e")


@dataclass(frozen=True, slots=True)
class ThermalParameters:
    """Thermal and electrical constants (SI).

    Attributes
    ----------
    c_s, c_m : float
        Specific heats of Nitinol and of the host (J/(kg K)).
    k_m : float
        Matrix conductivity (W/(m K)).
    d_s : float
        Fibre diameter (m).
    h_conv : float
        Film coefficient of each face (W/(m^2 K)).
    rho_e : float
        Nitinol resistivity (ohm m).
    source : str
    """

    c_s: float
    c_m: float
    k_m: float
    d_s: float
    h_conv: float
    rho_e: float
    source: str = "builtin"

    def __post_init__(self) -> None:
        for k in _KEYS:
            v = getattr(self, k)
            if not (isinstance(v, float) and math.isfinite(v) and v > 0.0):
                raise ConfigError(f"sma.thermal.{k}", f"must be a positive finite number "
                                                      f"(got {v!r})")


@functools.cache
def builtin_thermal_parameters() -> ThermalParameters:
    """The built-in values (``solver/data/sma_thermal.csv``; sources in its README)."""
    text = resources.files("solver").joinpath("data", "sma_thermal.csv").read_text(
        encoding="utf-8")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(io.StringIO("\n".join(lines))))[1:]
    vals = {r[0].strip(): float(r[1]) for r in rows}
    return ThermalParameters(**{k: vals[k] for k in _KEYS})


@dataclass(frozen=True, slots=True)
class LumpedThermal:
    """The two-node model of one panel (per unit area, SI).

    Attributes
    ----------
    C_f, C_h : float
        Heat capacities (J/(m^2 K)).
    G, H : float
        Fibre-host and host-air conductances (W/(m^2 K)).
    area : float
        Panel area ``a b`` (m^2), for energies of the whole panel.
    V_s, h : float
        Fibre volume fraction and thickness (m).
    params : ThermalParameters
    """

    C_f: float
    C_h: float
    G: float
    H: float
    area: float
    V_s: float
    h: float
    params: ThermalParameters

    @property
    def matrix(self) -> np.ndarray:
        """``A`` of ``d(T_f, T_h)/dt = A (T_f, T_h) + b``, shape (2, 2) (1/s)."""
        return np.array([[-self.G / self.C_f, self.G / self.C_f],
                         [self.G / self.C_h, -(self.G + self.H) / self.C_h]])

    @property
    def time_constants(self) -> tuple[float, float]:
        """The two time constants ``-1 / eig(A)`` (s), fast first."""
        ev = np.sort(-np.linalg.eigvals(self.matrix).real)[::-1]
        return float(1.0 / ev[0]), float(1.0 / ev[1])

    def current(self, P: float) -> float:
        """Current per fibre (A) that dissipates ``P`` (W/m^2): ``J pi r_s^2`` with
        ``P = rho_e J^2 V_s h``."""
        J = math.sqrt(max(P, 0.0) / (self.params.rho_e * self.V_s * self.h))
        return J * math.pi * (0.5 * self.params.d_s) ** 2


def lumped_thermal(config, params: ThermalParameters | None = None) -> LumpedThermal:
    """:class:`LumpedThermal` of a configuration with SMA fibres.

    Parameters
    ----------
    config : PanelConfig
        Needs ``sma`` with ``0 < V_s < 1``; host density from the host material.
    params : ThermalParameters, optional
        Built-in values by default.

    Raises
    ------
    SmahcInputError
        No SMA fibres (or ``V_s = 0``).
    """
    p = builtin_thermal_parameters() if params is None else params
    if config.sma is None or config.sma.volume_fraction <= 0.0:
        raise SmahcInputError("sma", "the lumped thermal model needs SMA fibres (V_s > 0)")
    Vs, h = config.sma.volume_fraction, config.panel.h
    r = 0.5 * p.d_s
    C_f = NITINOL.rho * p.c_s * Vs * h
    C_h = config.host_material.rho * p.c_m * (1.0 - Vs) * h
    G = 4.0 * Vs * h * p.k_m / (r * r * math.log(1.0 / Vs))
    return LumpedThermal(C_f=C_f, C_h=C_h, G=G, H=2.0 * p.h_conv,
                         area=config.panel.a * config.panel.b, V_s=Vs, h=h, params=p)


@functools.lru_cache(maxsize=256)
def _propagator(C_f: float, C_h: float, G: float, H: float, dt: float) -> np.ndarray:
    A = np.array([[-G / C_f, G / C_f], [G / C_h, -(G + H) / C_h]])
    return expm(A * dt)


def _steady(m: LumpedThermal, P: float, T_amb: float) -> tuple[float, float]:
    Th = T_amb + P / m.H
    return Th + P / m.G, Th


def thermal_step(m: LumpedThermal, T_f: float, T_h: float, P: float, T_amb: float,
                 dt: float) -> tuple[float, float]:
    """``(T_f, T_h)`` after `dt` seconds of constant power `P` (W/m^2) and ambient
    `T_amb` (degC), exact for the linear model."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise SmahcInputError("dt", f"must be a positive finite time step (got {dt!r})")
    sf, sh = _steady(m, P, T_amb)
    E = _propagator(m.C_f, m.C_h, m.G, m.H, float(dt))
    df, dh = T_f - sf, T_h - sh
    return sf + E[0, 0] * df + E[0, 1] * dh, sh + E[1, 0] * df + E[1, 1] * dh


def power_for_target(m: LumpedThermal, T_f: float, T_h: float, T_target: float,
                     T_amb: float, dt: float, P_max: float) -> float:
    """The constant power (W/m^2) that takes the fibres to `T_target` at the end of the
    step, clipped to ``[0, P_max]`` (no active cooling; the supply's limit).

    The step is linear in ``P``: ``T_f(dt) = T_f0(dt) + P s(dt)``, so the unclipped power
    is ``(T_target - T_f0(dt)) / s(dt)``.
    """
    f0, _ = thermal_step(m, T_f, T_h, 0.0, T_amb, dt)
    f1, _ = thermal_step(m, T_f, T_h, 1.0, T_amb, dt)
    P = (T_target - f0) / (f1 - f0)
    return float(min(max(P, 0.0), P_max))


def steady_power(m: LumpedThermal, T_f: float, T_amb: float) -> float:
    """Power (W/m^2) that holds the fibres at `T_f` in steady state:
    ``(T_f - T_amb) / (1/G + 1/H)``."""
    return max(T_f - T_amb, 0.0) / (1.0 / m.G + 1.0 / m.H)


@dataclass(frozen=True, slots=True)
class ThermalRun:
    """Temperatures and power along a run (arrays of the step ends, shape (n + 1,);
    ``P`` per step, shape (n,)).

    Attributes
    ----------
    t, T_f, T_h : ndarray
        Time (s) and temperatures (degC).
    P : ndarray, shape (n,)
        Power per step (W/m^2).
    energy_J : float
        Electrical energy over the whole panel ``area sum P dt`` (J).
    """

    t: np.ndarray
    T_f: np.ndarray
    T_h: np.ndarray
    P: np.ndarray
    energy_J: float


def run_activation(m: LumpedThermal, targets, dt: float, T_amb: float, P_max: float,
                   T0: float | None = None) -> ThermalRun:
    """Follow activation temperatures (one per step) with the deadbeat, saturated power of
    :func:`power_for_target`.

    Parameters
    ----------
    m : LumpedThermal
    targets : array_like, shape (n,)
        Fibre temperature asked for at the end of each step (degC).
    dt : float
        Step (s).
    T_amb : float
        Ambient temperature (degC); both nodes start there unless `T0` is given.
    P_max : float
        Power limit (W/m^2).
    T0 : float, optional
        Initial temperature of both nodes (degC).
    """
    tg = np.asarray(targets, dtype=float).ravel()
    n = tg.size
    Tf = np.empty(n + 1)
    Th = np.empty(n + 1)
    P = np.empty(n)
    Tf[0] = Th[0] = T_amb if T0 is None else T0
    for k in range(n):
        P[k] = power_for_target(m, Tf[k], Th[k], tg[k], T_amb, dt, P_max)
        Tf[k + 1], Th[k + 1] = thermal_step(m, Tf[k], Th[k], P[k], T_amb, dt)
    return ThermalRun(t=dt * np.arange(n + 1), T_f=Tf, T_h=Th, P=P,
                      energy_J=float(m.area * dt * P.sum()))
