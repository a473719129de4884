r"""The SMA actuator of ``smahc/PanelFlutter-v2`` as pure functions: heater, fibres, host.

The plant of one panel over one control interval: the activation temperature command
becomes the heater's electrical power (:func:`solver.sma_thermal.power_for_target`, the
deadbeat, saturated rule), the two-node lumped thermal model advances the fibre and host
temperatures exactly (:func:`solver.sma_thermal.thermal_step`), and the fibres' phase
state follows their temperature through Brinson's restrained-recovery model
(:func:`solver.sma.step`). The flutter boundary of the resulting state is read from the
2-D table ``lambda_cr(T, sigma_r)`` (:class:`smahc_env.flutter_table.RecoveryFlutterTable`)
by :func:`plant_lambda_cr`.

Choices (and their sources)
---------------------------
* **Power law.** The heater delivers the constant power over the interval that brings the
  fibres to the commanded temperature at the interval's end, clipped to ``[0, P_max]``
  (no active cooling, the supply's limit): ``solver.sma_thermal.power_for_target``
  (docs/numerics.md, "Lumped thermal model of the fibres"). A command at or below the
  ambient temperature switches the heater off (v1's ``a = -1``, "no heating beyond
  ambient", costs nothing; the fibres then follow the air by conduction and convection,
  even when the air warms faster than they do). Joule heating
  ``P = rho_e J^2 V_s h`` sets the current (:meth:`LumpedThermal.current`).
* **P_max.** Default :data:`DEFAULT_P_MAX` = 30 kW/m^2 (3.5 kW on the 0.116 m^2 SMAHC
  plate): about twice the 15.3 kW/m^2 that hold the fibres at 55 C (the v1 ``T_max``) in
  21 C air with the built-in thermal parameters, so that a full step is reached in about
  ``ln 2`` host time constants (3.5 s). An assumption, not a datum.
* **Which temperature the laminate's load sees.** The host's, ``T_h``: above ``A_s`` only
  the host composite expands (:mod:`solver.laminate`, austenite regime: ``N_T`` is the
  host's, ``V_m`` times the composite integral), and the fibres' contribution is their
  recovery stress ``sigma_r``, which is the plant's state. So the laminate is at
  ``(T_lam, sigma_r) = (T_h, sigma_r)``; the fibre temperature ``T_f`` drives only the
  phase state. (The fibre-host time constant is 0.11 s on the default panel: ``T_f`` and
  ``T_h`` differ by ``P / G``, 3.4 C at 15.3 kW/m^2.)
* **Phase state.** :func:`solver.sma.step` from the fibre temperature at the start of the
  interval to the one at its end, taken as one monotone change (an assumption: the
  interval, 10 ms, is a tenth of the fibres' fast time constant, 0.11 s, so an extremum of
  ``T_f`` inside it moves little). The fibre modulus of the laminate stays the table's
  ``E_s(T)`` on every path (docs/numerics.md: the tables and the model's ``E(xi)`` are not
  mutually consistent).

Every function here is pure: frozen data in, frozen data out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from solver.errors import SmahcInputError

__all__ = [
    "DEFAULT_P_MAX",
    "PlantParams",
    "PlantState",
    "plant_params",
    "plant_initial_state",
    "plant_step",
    "interval_command",
    "plant_lambda_cr",
]

#: Default heater power limit per unit panel area (W/m^2); see the module docstring.
DEFAULT_P_MAX = 30_000.0


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Parameters of the SMA actuator of one panel.

    Attributes
    ----------
    thermal : solver.sma_thermal.LumpedThermal
        Two-node thermal model per unit area (``C_f``, ``C_h``, ``G``, ``H``, ``area``).
    model : solver.sma.RecoveryModel
        Restrained-recovery model calibrated to the panel's table and prestrain; its
        ``[T0, T_max]`` is the plant's temperature range (degC).
    P_max : float
        Heater power limit per unit panel area (W/m^2), positive.
    T_ref : float
        Reference (stress-free) temperature of the laminate (degC): ``dT = T_lam - T_ref``.
    """

    thermal: object
    model: object
    P_max: float
    T_ref: float

    def __post_init__(self) -> None:
        if not (isinstance(self.P_max, float) and math.isfinite(self.P_max) and self.P_max > 0):
            raise SmahcInputError("P_max", f"must be a positive finite power in W/m^2 (got "
                                           f"{self.P_max!r})")

    @property
    def T_range(self) -> tuple[float, float]:
        """Temperatures the plant is defined on (degC): the recovery table's range."""
        return float(self.model.T0), float(self.model.T_max)


@dataclass(frozen=True, slots=True)
class PlantState:
    """State of the actuator: temperatures and the fibres' phase state.

    Attributes
    ----------
    T_f : float
        Fibre temperature (degC).
    T_h : float
        Host (laminate) temperature (degC): the temperature of the laminate's thermal load.
    sma : solver.sma.SmaState
        Fibres' phase state (martensite fraction, reversals of the inner loops) at ``T_f``.
    """

    T_f: float
    T_h: float
    sma: object

    @property
    def sigma_r(self) -> float:
        """Recovery stress of the fibres (Pa)."""
        return float(self.sma.sigma)

    @property
    def xi(self) -> float:
        """Martensite fraction of the fibres (-)."""
        return float(self.sma.xi)

    @property
    def T_lam(self) -> float:
        """The laminate's temperature for its thermal load (degC): ``T_h``."""
        return self.T_h


def plant_params(config, *, P_max: float = DEFAULT_P_MAX, thermal_params=None) -> PlantParams:
    """The :class:`PlantParams` of an SMA configuration (built-in Brinson and thermal data).

    Parameters
    ----------
    config : PanelConfig or str or Mapping
        Needs an ``[sma]`` section with ``V_s > 0``; its recovery and modulus tables and
        prestrain calibrate the recovery model (:func:`solver.sma.recovery_model`).
    P_max : float
        Heater limit (W/m^2).
    thermal_params : solver.sma_thermal.ThermalParameters, optional
        Built-in values by default.

    Raises
    ------
    SmahcInputError
        No SMA fibres, or a bad ``P_max``.
    ConfigError
        A prestrain outside the model's range.
    """
    from solver.config import load_config
    from solver.sma import recovery_model
    from solver.sma_thermal import lumped_thermal

    cfg = load_config(config)
    if cfg.sma is None:
        raise SmahcInputError("config", "the SMA plant needs a configuration with [sma] fibres")
    thermal = lumped_thermal(cfg, thermal_params)
    model = recovery_model(cfg.sma.recovery, cfg.sma.modulus, cfg.sma.prestrain)
    return PlantParams(thermal=thermal, model=model, P_max=float(P_max), T_ref=float(cfg.T_ref))


def _temperature(params: PlantParams, T, name: str) -> float:
    if isinstance(T, bool) or not isinstance(T, int | float) and not hasattr(T, "__float__"):
        raise SmahcInputError(name, f"must be a temperature in degC (got {T!r})")
    Tf = float(T)
    lo, hi = params.T_range
    if not math.isfinite(Tf):
        raise SmahcInputError(name, f"must be finite (got {Tf})")
    if not (lo <= Tf <= hi):
        raise SmahcInputError(name, f"{Tf:g} C is outside the SMA tables [{lo:g}, {hi:g}] C")
    return Tf


def plant_initial_state(params: PlantParams, T: float) -> PlantState:
    """Fibres and host at `T` (degC), the fibres on the major heating branch there
    (heated monotonically from ``T0``; full martensite at ``T0``).

    Raises
    ------
    SmahcInputError
        `T` outside the plant's range (field ``T_init``).
    """
    from solver.sma import initial_state

    Tf = _temperature(params, T, "T_init")
    return PlantState(T_f=Tf, T_h=Tf, sma=initial_state(params.model, Tf))


def interval_command(x: float, T_amb0: float, T_amb1: float, T_max: float
                     ) -> tuple[float, float, float]:
    """The v2 environment's command for one control interval.

    Parameters
    ----------
    x : float
        The action, in [-1, 1].
    T_amb0, T_amb1 : float
        Ambient temperature at the interval's start and end (deg C).
    T_max : float
        Temperature of the full command ``x = 1`` (deg C).

    Returns
    -------
    T_cmd : float
        The activation temperature commanded, ``T_amb0 + (x + 1)/2 (T_max - T_amb0)``.
    command : float
        What :func:`plant_step` is given: ``T_cmd``, or at most the interval's mean ambient
        when ``x = -1`` (the heater off: the plant's rule for a command at or below it).
    T_amb : float
        The interval's mean ambient ``(T_amb0 + T_amb1)/2``, the plant's ``T_amb``.
    """
    T_cmd = T_amb0 + 0.5 * (x + 1.0) * (T_max - T_amb0) if T_max > T_amb0 else T_amb0
    T_amb = 0.5 * (T_amb0 + T_amb1)
    return T_cmd, (min(T_cmd, T_amb) if x <= -1.0 else T_cmd), T_amb


def plant_step(params: PlantParams, state: PlantState, action: float, T_amb: float,
               dt: float) -> tuple[PlantState, float]:
    """Advance the actuator over one control interval.

    Parameters
    ----------
    params : PlantParams
    state : PlantState
    action : float
        Activation temperature command ``T_cmd`` (degC): the fibre temperature asked for at
        the interval's end; within the plant's range. At or below `T_amb`: no power.
    T_amb : float
        Ambient temperature held over the interval (degC), within the plant's range.
    dt : float
        Interval (s), positive.

    Returns
    -------
    state : PlantState
        At the interval's end.
    power : float
        Electrical power of the heater over the interval (W, the whole panel: ``area P``
        with ``P`` in ``[0, P_max]`` W/m^2); the interval's energy is ``power dt`` (J).

    Raises
    ------
    SmahcInputError
        ``action`` or ``T_amb`` not finite or outside the tables, ``dt`` not positive, or
        the fibres leaving the tables' range (named ``T_f``).
    """
    from solver.sma import step as sma_step
    from solver.sma_thermal import power_for_target, thermal_step

    T_cmd = _temperature(params, action, "action")
    Ta = _temperature(params, T_amb, "T_amb")
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
        raise SmahcInputError("dt", f"must be a positive finite time step in s (got {dt!r})")
    m = params.thermal
    P = (power_for_target(m, state.T_f, state.T_h, T_cmd, Ta, float(dt), params.P_max)
         if T_cmd > Ta else 0.0)  # a command at or below the ambient: the heater is off
    T_f, T_h = thermal_step(m, state.T_f, state.T_h, P, Ta, float(dt))
    lo, hi = params.T_range
    # round-off of the exact step at the range's ends (e.g. cooling onto T_amb = T0)
    tol = 1e-9 * max(1.0, abs(hi))
    if lo - tol <= T_f < lo:
        T_f = lo
    elif hi < T_f <= hi + tol:
        T_f = hi
    T_f = _temperature(params, T_f, "T_f")
    sma = sma_step(params.model, state.sma, T_f)
    return PlantState(T_f=float(T_f), T_h=float(T_h), sma=sma), float(P * m.area)


def plant_lambda_cr(table, params: PlantParams, state: PlantState) -> float:
    """``lambda_cr`` of the laminate at ``(T_h, sigma_r)`` from the 2-D table.

    Parameters
    ----------
    table : smahc_env.flutter_table.RecoveryFlutterTable
        ``lambda_cr(dT, sigma_r)`` of the panel.
    params : PlantParams
    state : PlantState

    Returns
    -------
    float
        NaN outside the table's grids (never extrapolated).
    """
    return float(table.at(state.T_lam - params.T_ref, state.sigma_r))
