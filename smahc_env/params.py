"""Parameters of the ``PanelFlutter-v0`` environment (every physics knob of ``gym.make``).

:func:`make_params` turns the keyword arguments of ``gym.make("smahc/PanelFlutter-v0",
**kwargs)`` (or of the vector environment) into one validated, frozen
:class:`EnvParams`; a bad value raises one :class:`solver.errors.SmahcInputError` (a
``ValueError``) naming the field and the reason.

Defaults and why
----------------
==================  ==============  =====================================================
field               default         reason
==================  ==============  =====================================================
``config``          paper-smahc-    clamped flat SMAHC plate, ``V_s = 0.1``, 3 %: its
                    plate           boundary rises with heating, then falls (``spec/
                                    environment.md``), so more heating is not always safer
``n_modes``         8               with ``rom_flutter_shapes_dT = (0, 30)`` (the FE
                                    critical flutter modes at dT = 0 and 30 C, real and
                                    imaginary parts) the ROM has N = 12 coordinates and
                                    its damped boundary is within 0.2 % of the FE one
                                    over dT = 0-40 C (8 x 8); 12 lowest modes alone were
                                    1.3-6.5 % below it at the same cost per step
``dt``              0.2 ms          Newmark average acceleration preserves the imaginary
                                    axis (trapezoidal rule): the time-domain onset equals
                                    the ROM's eigen boundary for any step; at 0.2 ms the
                                    flutter mode (about 1600 rad/s at ``dT = 35 C``) has
                                    20 steps a period, period error about 0.9 %
``control_dt``      10 ms           two flutter periods; the thermal lag (2 s) makes
                                    finer control pointless (``spec/environment.md``)
``thermal_tau``     2 s             embedded SMA fibres heat in seconds (1-5 s realistic)
``T_max``           55 C            the damped boundary peaks near ``dT = 30-35 C``
                                    (about 1000 against 545 unheated); hotter is worse
``episode_time``    4 s             a 1-1.8 s cruise, then climbs and descents
``reward``          motion 10,      full heating costs what a sensor rms of 0.1 h does;
                    heating 0.1     an unheated limit cycle (rms 0.3-0.6 h) 10-35 x more
==================  ==============  =====================================================

Measured on the default panel (8 x 8) and scenario, 40 episodes each: no heating
flutters in 37 (return -92), full heating in none (-22), a constant half command in 5
(-12), an anticipating controller that knows the coming ``lambda`` in none with 45 %
less heating than full (-12).

Symbols
-------
``T``: panel (SMA) temperature, deg C; ``T_cmd``: commanded activation temperature;
``T_amb``: ambient (aerodynamic heating) temperature; ``T_ref``: the configuration's
reference temperature (21 C), the solver's temperatures are rises ``dT = T - T_ref``;
``lambda``: nondimensional dynamic pressure ``2 q a^3 / (beta D110)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

from solver.errors import SmahcInputError, real_number

__all__ = [
    "OBSERVATION_ITEMS",
    "DEFAULT_OBSERVATION",
    "EnvParams",
    "RewardWeights",
    "TableOptions",
    "make_params",
]

#: The largest float32 (``numpy.finfo(numpy.float32).max``): the observation's dtype.
FLOAT32_MAX = 3.4028234663852886e38

#: Observation groups, in the order they appear in the observation vector.
OBSERVATION_ITEMS = ("sensors", "temperature", "lambda", "lambda_rate", "modal")
#: Default observation: sensor deflections and velocities, T and T_amb, lambda.
DEFAULT_OBSERVATION = ("sensors", "temperature", "lambda")


def _real(name: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
          allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    return real_number(name, value, positive=positive, nonnegative=nonnegative)


def _integer(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
        raise SmahcInputError(name, f"must be an integer (got {value!r})")
    n = int(value)
    if n < lo or (hi is not None and n > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise SmahcInputError(name, f"must be {rng} (got {n})")
    return n


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see :mod:`smahc_env.rewards`).

    Attributes
    ----------
    motion : float
        Weight of the motion cost (mean square of the sensor deflections over ``h``
        about the static state, averaged over the control interval), >= 0.
    heating : float
        Weight of the heating cost ``(T - T_amb) / (T_max - T_amb)`` in ``[0, 1]``, >= 0.
    termination : float or None
        Penalty on termination (structural limit or divergence). None (default): the
        motion cost at the structural limit for every remaining step of the episode,
        ``motion * amplitude_limit**2 * remaining_steps``, so that ending an episode
        early never pays.
    """

    motion: float = 10.0
    heating: float = 0.1
    termination: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "motion", _real("reward.motion", self.motion, nonnegative=True))
        object.__setattr__(self, "heating",
                           _real("reward.heating", self.heating, nonnegative=True))
        object.__setattr__(self, "termination",
                           _real("reward.termination", self.termination, nonnegative=True,
                                 allow_none=True))
        from solver.limits import MAX_REWARD_WEIGHT

        for name in ("motion", "heating", "termination"):
            v = getattr(self, name)
            if v is not None and v > MAX_REWARD_WEIGHT:
                raise SmahcInputError(f"reward.{name}", f"must be <= {MAX_REWARD_WEIGHT:g} "
                                      f"(got {v:g}; rewards must stay finite)")


@dataclass(frozen=True)
class TableOptions:
    """How the cached ``lambda_cr(T)`` table is computed (:mod:`smahc_env.flutter_table`).

    Attributes
    ----------
    dT : tuple of float or None
        Temperature rises (deg C) of the table; None: :func:`smahc_env.flutter_table.
        default_table_grid` over the temperatures the environment can reach.
    criterion : {"damped", "coalescence"}
        Boundary criterion (formulation sec. 6: damped is the robust one).
    tol : float
        Bisection tolerance in ``lambda``.
    lam_step, lam_max : float
        Bracketing grid of the boundary search.
    n_modes : int
        Lowest eigenvalues the criteria look at.
    """

    dT: tuple | None = None
    criterion: str = "damped"
    tol: float = 0.5
    lam_step: float = 50.0
    lam_max: float = 3000.0
    n_modes: int = 6

    def __post_init__(self):
        if self.dT is not None:
            try:
                vals = tuple(float(x) for x in self.dT)
            except (TypeError, ValueError):
                raise SmahcInputError("table.dT", "must be a sequence of numbers") from None
            if not vals or not all(math.isfinite(x) for x in vals):
                raise SmahcInputError("table.dT", "must be a non-empty sequence of finite numbers")
            if any(b <= a for a, b in zip(vals, vals[1:], strict=False)):
                raise SmahcInputError("table.dT", "must be strictly increasing")
            object.__setattr__(self, "dT", vals)
        if self.criterion not in ("damped", "coalescence"):
            raise SmahcInputError("table.criterion",
                                  f"must be 'damped' or 'coalescence' (got {self.criterion!r})")
        object.__setattr__(self, "tol", _real("table.tol", self.tol, positive=True))
        object.__setattr__(self, "lam_step", _real("table.lam_step", self.lam_step, positive=True))
        object.__setattr__(self, "lam_max", _real("table.lam_max", self.lam_max, positive=True))
        object.__setattr__(self, "n_modes", _integer("table.n_modes", self.n_modes, 2))


@dataclass(frozen=True)
class EnvParams:
    """All parameters of one panel-flutter environment (validated, frozen).

    Attributes
    ----------
    config : str or PanelConfig or Mapping
        Panel configuration: a preset name, a TOML path, a mapping, or a
        :class:`solver.config.PanelConfig`.
    config_overrides : tuple of (str, value)
        Dotted-key overrides applied to ``config`` (``{"mesh.nx": 4}`` is accepted
        and stored sorted as pairs).
    n_modes : int
        In-vacuo modes of the reduced-order model.
    rom_flutter_shapes_dT : tuple of float
        Temperature rises (deg C) at which the real and imaginary parts of the FE
        critical flutter mode are added to the ROM basis
        (``static_shapes=[("flutter", dT), ...]`` of :func:`solver.rom.reduce.reduce_model`);
        empty for in-vacuo modes only.
    rom_basis_dT : float
        Temperature rise (deg C) of the modal analysis that gives the ROM basis
        (:func:`solver.rom.reduce.reduce_model` ``basis_dT``). 0 (default) is safe for
        every panel and shares the ROM cache; for the SMAHC plate 30 C brings the 12-mode
        boundary from 6.5 % to 4.3 % below the FE one (8 x 8, dT = 0-35 C).
    control_dt : float
        Control interval (s); the action is held over it.
    dt : float
        Newmark time step (s); ``control_dt / dt`` must be an integer (to 1e-9).
    episode_time : float
        Episode duration (s); the episode is truncated after
        ``round(episode_time / control_dt)`` steps.
    thermal_tau : float
        Time constant of the first-order thermal lag of the panel (s); 0: the panel
        temperature follows the command at once.
    T_max : float
        Highest commanded activation temperature (deg C); the action ``+1``.
    T_init : float or None
        Panel temperature at reset (deg C), at least ``T_amb(0)``; None: ``T_amb(0)``.
    amplitude_limit : float
        Structural limit on ``|w|/h`` (terminates the episode).
    scenario : object
        A scenario name (``"default"``, ``"constant"``, ``"ramp"``, ``"random"``,
        ``"table"``), a mapping ``{"kind": ..., **fields}``, or a scenario object of
        :mod:`smahc_env.scenarios`.
    lambda_ref : float or None
        Reference dynamic pressure: scales the relative scenarios and the observed
        ``lambda``; None: the table's ``lambda_cr`` at ``T_ref`` (the unheated boundary).
    reward : RewardWeights
    observation : tuple of str
        Groups of the observation vector, a subset of :data:`OBSERVATION_ITEMS`
        (kept in that order).
    sensors : tuple of (float, float)
        Sensor points as fractions ``(x/a, y/b)``; each is moved to the nearest FE node
        (the environment reports the actual positions).
    velocity_scale : float
        Nondimensional frequency ``omega / omega0`` that normalises sensor and modal
        velocities (``dw/dtau / h / velocity_scale``); about the flutter frequency.
    obs_clip : float
        Observation bound: every component is clipped to ``[-obs_clip, obs_clip]``.
    perturbation : float
        Largest nodal ``|w|/h`` of the random initial perturbation about the static state.
    disturbance : float
        Persistent random excitation (default 0: none): at the start of every control
        interval the modal velocity receives a random kick (standard normal over the
        modes) scaled so that its largest nodal ``(dw/dtau)/h`` is ``disturbance``
        (``tau = omega0 t``): an impulsive gust. A stable panel then keeps moving at a
        level set by ``disturbance`` instead of decaying to round-off.
    excitation : Excitation or None
        Persistent random pressure load of ``PanelFlutter-v1`` (rain-on-the-roof turbulent
        boundary layer, :class:`smahc_env.disturbance.Excitation`; a preset name
        ``"default"``, a mapping of its fields, or None: off, the v0 default). Not together
        with ``disturbance``.
    sensor_noise : SensorNoise or None
        Observation noise (:class:`smahc_env.disturbance.SensorNoise`; ``"default"``, a
        mapping, or None: off, the v0 default).
    randomization : Randomization or None
        Per-episode domain randomisation of the thermal lag, ``T_amb`` and the panel's
        ``V_s`` and prestrain (:class:`smahc_env.disturbance.Randomization`; ``"train"``,
        ``"test"``, ``"train-actuator"``, ``"test-actuator"``, a mapping, or None: off,
        the default of v0 and v1; the panel family: :mod:`smahc_env.family`).
    newton_tol : float
        Newmark Newton tolerance on the increment, relative to ``1 + max|q|`` (see
        :class:`solver.rom.integrator.NewmarkStepper`). Default 1e-8: five orders below
        the rule's own error per step at the flutter frequency (``(omega dt)^3 / 12`` about
        3e-3); 1e-10 changes the limit-cycle mean square in the 8th digit and costs 10-20 %
        more iterations.
    newton_max_iter : int
        Newton iterations allowed per Newmark step before the step counts as failed.
    table : TableOptions
    cache : bool or str
        ROM and table cache: True (default directories), a directory, or False.
    allow_uncertified_rom : bool
        The environment refuses (:class:`smahc_env.flutter_table.RomCertificateError`) a
        ROM whose linear damped flutter boundary differs from the FE table by more than
        ``ENV_ROM_TOLERANCE`` (2 %) at some table temperature
        (:func:`smahc_env.flutter_table.check_env_rom`); True only warns on stderr.
    """

    config: Any = "paper-smahc-plate"
    config_overrides: tuple = ()
    n_modes: int = 8
    rom_flutter_shapes_dT: tuple = (0.0, 30.0)
    rom_basis_dT: float = 0.0
    control_dt: float = 0.01
    dt: float = 2e-4
    episode_time: float = 4.0
    thermal_tau: float = 2.0
    T_max: float = 55.0
    T_init: float | None = None
    amplitude_limit: float = 3.0
    scenario: Any = "default"
    lambda_ref: float | None = None
    reward: RewardWeights = field(default_factory=RewardWeights)
    observation: tuple = DEFAULT_OBSERVATION
    sensors: tuple = ((0.25, 0.5), (0.5, 0.5), (0.75, 0.5))
    velocity_scale: float = 50.0
    obs_clip: float = 10.0
    perturbation: float = 0.01
    disturbance: float = 0.0
    excitation: Any = None
    sensor_noise: Any = None
    randomization: Any = None
    newton_tol: float = 1e-8
    newton_max_iter: int = 20
    table: TableOptions = field(default_factory=TableOptions)
    cache: Any = True
    allow_uncertified_rom: bool = False

    def __post_init__(self):
        s = object.__setattr__
        ov = self.config_overrides
        if isinstance(ov, Mapping):
            ov = tuple(sorted(ov.items()))
        try:
            ov = tuple((str(k), v) for k, v in ov)
        except (TypeError, ValueError):
            raise SmahcInputError("config_overrides",
                                  "must be a mapping of dotted keys to values") from None
        s(self, "config_overrides", ov)
        s(self, "n_modes", _integer("n_modes", self.n_modes, 1))
        if not isinstance(self.allow_uncertified_rom, bool):
            raise SmahcInputError("allow_uncertified_rom", "must be true or false")
        s(self, "rom_basis_dT", _real("rom_basis_dT", self.rom_basis_dT))
        try:
            shapes = tuple(float(x) for x in self.rom_flutter_shapes_dT)
        except (TypeError, ValueError):
            raise SmahcInputError("rom_flutter_shapes_dT",
                                  "must be a sequence of temperature rises (deg C)") from None
        if not all(math.isfinite(x) for x in shapes):
            raise SmahcInputError("rom_flutter_shapes_dT", "must be finite")
        s(self, "rom_flutter_shapes_dT", shapes)
        s(self, "control_dt", _real("control_dt", self.control_dt, positive=True))
        s(self, "dt", _real("dt", self.dt, positive=True))
        ratio = self.control_dt / self.dt
        if not ratio <= 1e9:  # inf or absurd: no integer ratio to round
            raise SmahcInputError("dt", f"control_dt / dt = {ratio:.3g} is above the limit "
                                  f"of 1e9")
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise SmahcInputError("dt", f"control_dt / dt must be a positive integer (got "
                                  f"{self.control_dt:g} / {self.dt:g} = {ratio:.6g})")
        s(self, "episode_time", _real("episode_time", self.episode_time, positive=True))
        if self.episode_time < self.control_dt * (1 - 1e-9):
            raise SmahcInputError("episode_time", "must be at least one control interval")
        s(self, "thermal_tau", _real("thermal_tau", self.thermal_tau, nonnegative=True))
        s(self, "T_max", _real("T_max", self.T_max))
        s(self, "T_init", _real("T_init", self.T_init, allow_none=True))
        s(self, "amplitude_limit", _real("amplitude_limit", self.amplitude_limit, positive=True))
        _env_limits(self)
        s(self, "lambda_ref", _real("lambda_ref", self.lambda_ref, positive=True, allow_none=True))
        rw = self.reward
        if isinstance(rw, Mapping):
            unknown = set(rw) - {f.name for f in fields(RewardWeights)}
            if unknown:
                raise SmahcInputError("reward", f"unknown weight(s) {sorted(unknown)}; known: "
                                      "motion, heating, termination")
            rw = RewardWeights(**rw)
        if not isinstance(rw, RewardWeights):
            raise SmahcInputError("reward", f"must be a RewardWeights or a mapping (got {rw!r})")
        s(self, "reward", rw)
        obs = self.observation
        if isinstance(obs, str):
            obs = (obs,)
        try:
            obs = tuple(str(x) for x in obs)
        except TypeError:
            raise SmahcInputError("observation", "must be a sequence of group names") from None
        bad = [x for x in obs if x not in OBSERVATION_ITEMS]
        if bad or not obs:
            raise SmahcInputError("observation", f"unknown or empty groups {bad}; choose from "
                                  f"{OBSERVATION_ITEMS}")
        s(self, "observation", tuple(x for x in OBSERVATION_ITEMS if x in obs))
        try:
            sens = tuple((float(x), float(y)) for x, y in self.sensors)
        except (TypeError, ValueError):
            raise SmahcInputError("sensors", "must be a sequence of (x/a, y/b) pairs") from None
        if not sens:
            raise SmahcInputError("sensors", "needs at least one sensor point")
        for k, (x, y) in enumerate(sens):
            if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
                raise SmahcInputError("sensors", f"point {k} ({x:g}, {y:g}) is not in [0, 1]^2 "
                                      "(fractions of a and b)")
        s(self, "sensors", sens)
        s(self, "velocity_scale", _real("velocity_scale", self.velocity_scale, positive=True))
        clip = _real("obs_clip", self.obs_clip, positive=True)
        if clip > FLOAT32_MAX:
            raise SmahcInputError("obs_clip", f"must be at most {FLOAT32_MAX:.4g} (the "
                                  f"observation is float32; got {clip:g})")
        s(self, "obs_clip", clip)
        s(self, "perturbation", _real("perturbation", self.perturbation, nonnegative=True))
        s(self, "disturbance", _real("disturbance", self.disturbance, nonnegative=True))
        from .disturbance import make_excitation, make_noise, make_randomization

        s(self, "excitation", make_excitation(self.excitation))
        s(self, "sensor_noise", make_noise(self.sensor_noise))
        s(self, "randomization", make_randomization(self.randomization))
        if getattr(self.randomization, "thermal_tau", None) is not None:
            _lag_limit("randomization.thermal_tau", max(self.randomization.thermal_tau))
        if self.excitation is not None and self.disturbance > 0:
            raise SmahcInputError("excitation", "give either the v0 'disturbance' kicks or the "
                                  "v1 'excitation', not both")
        _env_amplitudes(self)
        s(self, "newton_tol", _real("newton_tol", self.newton_tol, positive=True))
        s(self, "newton_max_iter", _integer("newton_max_iter", self.newton_max_iter, 1))
        tb = self.table
        if isinstance(tb, Mapping):
            unknown = set(tb) - {f.name for f in fields(TableOptions)}
            if unknown:
                raise SmahcInputError("table", f"unknown option(s) {sorted(unknown)}")
            tb = TableOptions(**tb)
        if not isinstance(tb, TableOptions):
            raise SmahcInputError("table", f"must be a TableOptions or a mapping (got {tb!r})")
        s(self, "table", tb)

    # ---- derived sizes -------------------------------------------------------------
    @property
    def substeps(self) -> int:
        """Newmark steps per control interval."""
        return int(round(self.control_dt / self.dt))

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return max(1, int(round(self.episode_time / self.control_dt)))

    def replace(self, **changes) -> EnvParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


_FIELDS = {f.name for f in fields(EnvParams)}


def _env_limits(p) -> None:
    """:mod:`solver.limits` bounds on the temperatures, the episode length, the amplitude
    limit and the thermal lag (so that every array, observation and reward stays finite)."""
    from solver.limits import MAX_ABS_DT, MAX_AMPLITUDE_OVER_H, MAX_STEPS

    for name in ("T_max", "T_init"):
        v = getattr(p, name)
        if v is not None and abs(v) > MAX_ABS_DT:
            raise SmahcInputError(name, f"must be within +-{MAX_ABS_DT:g} C (got {v:g})")
    if p.episode_time / p.dt > MAX_STEPS:
        raise SmahcInputError("episode_time", f"episode_time / dt = {p.episode_time / p.dt:.3g} "
                              f"time steps, above the limit of {MAX_STEPS}")
    if p.amplitude_limit > MAX_AMPLITUDE_OVER_H:
        raise SmahcInputError("amplitude_limit", f"must be <= {MAX_AMPLITUDE_OVER_H:g} "
                              f"(units of h; got {p.amplitude_limit:g})")
    _lag_limit("thermal_tau", p.thermal_tau)


def _lag_limit(name: str, tau: float) -> None:
    """A thermal lag within :data:`solver.limits.MAX_THERMAL_TAU`."""
    from solver.limits import MAX_THERMAL_TAU

    if tau > MAX_THERMAL_TAU:
        raise SmahcInputError(name, f"must be <= {MAX_THERMAL_TAU:g} s (got {tau:g}): a lag "
                              "that long makes the interval's mean temperature overflow")


def _env_amplitudes(p) -> None:
    """The initial perturbation within the amplitude limit; kicks below the global bound."""
    from solver.limits import MAX_AMPLITUDE_OVER_H

    if p.perturbation > p.amplitude_limit:
        raise SmahcInputError("perturbation", f"must be <= amplitude_limit = "
                              f"{p.amplitude_limit:g} (got {p.perturbation:g})")
    if p.disturbance > MAX_AMPLITUDE_OVER_H:
        raise SmahcInputError("disturbance", f"must be <= {MAX_AMPLITUDE_OVER_H:g} (got "
                              f"{p.disturbance:g})")


def make_params(params: EnvParams | None = None, **kwargs) -> EnvParams:
    """Validated :class:`EnvParams` from keyword arguments.

    Parameters
    ----------
    params : EnvParams, optional
        A base set; ``kwargs`` override its fields.
    **kwargs
        Any field of :class:`EnvParams`. Shorthands: ``reward_weights`` (alias of
        ``reward``), ``w_motion`` / ``w_heating`` / ``termination_penalty`` (single reward
        weights).

    Raises
    ------
    SmahcInputError
        An unknown keyword or an invalid value (the message names it).
    """
    kw = dict(kwargs)
    if "reward_weights" in kw:
        kw["reward"] = kw.pop("reward_weights")
    single = {"w_motion": "motion", "w_heating": "heating", "termination_penalty": "termination"}
    rw_changes = {single[k]: kw.pop(k) for k in list(kw) if k in single}
    unknown = sorted(set(kw) - _FIELDS)
    if unknown:
        raise SmahcInputError(unknown[0], f"unknown environment parameter; known: "
                              f"{sorted(_FIELDS)}")
    base = params if params is not None else EnvParams()
    if not isinstance(base, EnvParams):
        raise SmahcInputError("params", f"must be an EnvParams (got {type(base).__name__})")
    out = replace(base, **kw) if kw else base
    if rw_changes:
        rw = out.reward
        out = replace(out, reward=replace(rw, **rw_changes))
    return out


def as_pairs(seq: Sequence) -> tuple:
    """``((x, y), ...)`` of floats (helper for sensors given as arrays)."""
    return tuple((float(x), float(y)) for x, y in seq)
