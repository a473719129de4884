r"""Excitation, sensor noise and domain randomisation of ``smahc/PanelFlutter-v1``.

Everything here is drawn once per episode at reset, from the environment's own seeded
generator (``env.np_random``), in the order: the scenario trace, the randomisation, the
initial perturbation, the excitation, the noise (:meth:`smahc_env.batch.PanelBatch.
reset_panel`). The same seed gives the same episode, bit for bit.

Excitation (:class:`Excitation`): turbulent-boundary-layer pressure, rain-on-the-roof
-------------------------------------------------------------------------------------
The wall pressure under a supersonic turbulent boundary layer is broadband and short-
correlated in space. The model followed is the *rain-on-the-roof* limit of the Corcos
model (Corcos 1963; e.g. Maury, Gardonio & Elliott, J. Sound Vib. 2002): correlation
lengths short compared with the panel's modal wavelengths, so the pressure is
delta-correlated in space and the modal forces have the covariance

.. math::  E[f_i f_j] \propto \int_A \phi_i \phi_j \, dA = (\Phi^T W \Phi)_{ij},

(``Phi`` the nodal ``w/h`` of the ROM coordinates, ``W`` the trapezoidal area weights of
the FE nodes, summing to 1), and its frequency spectrum is flat ("white") up to a cut-off
of order ``U_c / delta`` (kHz here), far above the panel's modes (100-300 Hz): over the
panel's band the load is band-limited white noise. It is applied as its impulse over
each control interval ``Delta`` (10 ms), a kick of the modal velocity at the interval's
start, ``Delta q'_k = M^{-1} f_k Delta tau``: for white noise this gives every mode the
same energy input per unit time (``E[Delta v^2] / (2 Delta)``), hence the same stationary
variance, as the continuous load. The kicks are

.. math::  \Delta q'_k = L \xi_k, \quad L L^T = \Sigma =
           c \; M^{-1} \Phi^T W \Phi M^{-1},

with ``xi_k`` standard normal vectors, independent between modes, and in time either
independent (``correlation = 0``, the default: a flat one-sided spectrum ``S(f) =
2 sigma^2 Delta`` up to the control Nyquist frequency ``1/(2 Delta)``) or a first-order
autoregression ``xi_{k+1} = rho xi_k + sqrt(1 - rho^2) eps_k`` (``rho = correlation``:
the exact sampling of a first-order low-pass process, ``S(f) = 2 sigma^2 Delta (1 -
rho^2) / (1 - 2 rho cos(2 pi f Delta) + rho^2)``), stationary with unit variance. The
constant ``c`` makes ``rms`` the area-weighted rms of the nodal velocity kick,
``sqrt(E[sum_n W_n (Phi Delta q')_n^2]) = rms``, in ``(dw/dtau)/h`` (``tau = omega0 t``).

Default ``rms = 0.05``: on the default panel fully heated (margin to the boundary >= 1.18)
the sensors then move with an rms of 1-2e-3 ``h`` (1.3-2.6 micrometres on the 1.3 mm
panel; interval peaks about 3e-3 ``h``), measurable next to the 1e-3 ``h`` sensor noise
and far below the 0.1 ``h`` flutter-free threshold; the response grows as the margin
closes (the aerodynamic damping vanishes at the boundary: riding it exactly, the oracle's
trajectory peaks at 0.094 ``h`` over 100 episodes, 0.106 ``h`` over 200), which a
controller can read. The benchmark's safety rule (:mod:`smahc_env.safety`) is the boundary
below which this response stays under the score's threshold with a stated confidence.

Sensor noise (:class:`SensorNoise`)
-----------------------------------
Independent zero-mean Gaussian noise, white in time (one draw per control instant and
component), added to the *observation* (not to the physics or the info): ``w/h`` at the
sensors (``w`` std, units of ``h``; default 1e-3 h, about 1.3 micrometres: a laser or
eddy-current displacement sensor), the sensor velocities (``v`` std, in the
observation's units ``(dw/dtau)/h / velocity_scale``; default 1e-3) and the panel and
ambient temperatures (``T`` std, deg C; default 0.1 C, a thermocouple). The noisy
temperatures are also in ``info["T_measured"]``, ``info["T_amb_measured"]`` (what a
model-based controller should read); ``lambda`` is not noisy (the flight condition comes
from the air-data system, far less noisy than the panel's sensors).

Domain randomisation (:class:`Randomization`)
---------------------------------------------
Per episode, uniform draws of the thermal lag ``thermal_tau`` (s) and an offset added to
the scenario's ambient temperature ``T_amb(t)`` (deg C, >= 0: the flutter table starts at
``T_ref``), and, optionally, of the panel: its SMA volume fraction ``V_s`` and prestrain,
each uniformly from a finite set of values. Each ``(V_s, prestrain)`` pair is another FE
panel with its own ROM and flutter table, a *member* of the panel family
(:mod:`smahc_env.family`), built once and cached like the nominal panel's; the episode
then runs on that member's ROM, table and ``lambda_cr``. Fixed distributions:

=====================  ============  ==========  ========================  =====================
preset                 ``tau`` (s)   offset (C)  ``V_s``                   prestrain
=====================  ============  ==========  ========================  =====================
``"train"``            U[1.2, 1.65]  U[0, 2]     {0.10, 0.105, 0.11}       {0.03, 0.0325}
``"test"`` (held out)  U[1.0, 1.6]   U[0, 3]     {0.1025, 0.1075, 0.1125}  {0.03125, 0.03375}
``"train-actuator"``   U[1.2, 1.65]  U[0, 2]     nominal                   nominal
``"test-actuator"``    U[1.0, 1.6]   U[0, 3]     nominal                   nominal
=====================  ============  ==========  ========================  =====================

The test distribution's panels are none of the training ones: ``V_s`` between the training
values (0.1025, 0.1075) and above them (0.1125), the prestrain between them (3.125 %) and
above them (3.375 %; the built-in recovery table starts at 3 %, the nominal value, so
nothing lies below); its lags reach faster than any training one (1.0 s) and its offsets
warmer. A controller tuned or trained on the first and evaluated on the second shows
whether it generalises.

On the default panel the heated boundary rises with ``V_s`` (its peak about +9 % per
+0.01) and, with more prestrain, rises more slowly with the temperature (the
recovery-stress columns of the built-in table; peak about -4 % per +0.5 %), so a panel
with less SMA or more prestrain must be heated earlier and hotter.

**Why these ranges: every episode admits a safe causal controller.** A controller that
knows only the past must survive, from the first instant, the earliest and steepest climb
the scenario could draw (the shortest first hold, then the shortest ramp to ``1.6
lambda_ref``). Even full heating from ambient cannot follow it through a lag slower than the
panel's *critical lag* (:func:`agents.causal_bound.critical_lag`), and an episode with a
slower lag is causally infeasible: the causal bound (:mod:`agents.causal_bound`) is infinite
there, whatever the flight then does. On the default panel (8 x 8) the nominal lag, 2 s, is
within 2 % of the nominal panel's critical lag (2.046 s), and each +0.25 % of prestrain
costs about 0.33 s of it, each +0.005 of ``V_s`` gives about 0.24 s. Ranges centred on the
nominal panel and lag (the first version: lag 1.5-2.5 s, ``V_s`` 0.095-0.105, prestrain
3-3.5 % for training; 1-3 s, 0.0925-0.1075, 3.375-3.625 % held out) made 58 of the 98
oracle-feasible benchmark episodes of ``"train"`` and 71 of 90 of ``"test"`` causally
infeasible. The presets are therefore on the side of faster lags and more SMA: every
member's critical lag is above the preset's slowest lag (the weakest, by 3.8 % for
``"train"``, ``V_s = 0.10`` at 3.25 %: 1.712 s; by 3.9 % for ``"test"``, 0.1025 at 3.375 %:
1.663 s; ``scripts/randomization_feasibility.py``).

The nominal panel (``V_s = 0.1``, 3 %) is the training set's weakest ``V_s`` and lowest
prestrain. ``"train-actuator"`` and ``"test-actuator"`` (the first two without the panel)
keep every episode on the nominal panel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from solver.errors import SmahcInputError, real_number

__all__ = [
    "RANDOMIZATION_TEST",
    "RANDOMIZATION_TEST_ACTUATOR",
    "RANDOMIZATION_TRAIN",
    "RANDOMIZATION_TRAIN_ACTUATOR",
    "Excitation",
    "Randomization",
    "SensorNoise",
    "area_weights",
    "excitation_factor",
    "make_excitation",
    "make_noise",
    "make_randomization",
    "sample_excitation",
]


@dataclass(frozen=True)
class Excitation:
    """Rain-on-the-roof turbulent-boundary-layer excitation (module docstring).

    Attributes
    ----------
    rms : float
        Area-weighted rms of the nodal velocity kick per control interval,
        ``(dw/dtau)/h``, >= 0 (0: none).
    correlation : float
        Correlation of successive kicks ``rho`` in ``[0, 1)`` (0: white).
    """

    rms: float = 0.05
    correlation: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "rms", real_number("excitation.rms", self.rms,
                                                    nonnegative=True))
        r = real_number("excitation.correlation", self.correlation, nonnegative=True)
        if not r < 1.0:
            raise SmahcInputError("excitation.correlation", f"must be in [0, 1) (got {r:g})")
        object.__setattr__(self, "correlation", r)

    def psd(self, f, control_dt: float) -> np.ndarray:
        """One-sided spectrum of one unit-variance kick component ``xi`` (1/Hz), ``f`` in Hz.

        ``2 Delta (1 - rho^2) / (1 - 2 rho cos(2 pi f Delta) + rho^2)`` for ``0 <= f <=
        1/(2 Delta)``: integrates to 1 over that band.
        """
        r = self.correlation
        w = 2.0 * math.pi * np.asarray(f, dtype=float) * control_dt
        return 2.0 * control_dt * (1.0 - r * r) / (1.0 - 2.0 * r * np.cos(w) + r * r)


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian observation noise (module docstring).

    Attributes
    ----------
    w : float
        Std of the sensor deflections ``w/h`` (units of ``h``).
    v : float
        Std of the sensor velocities in observation units.
    T : float
        Std of the panel and ambient temperatures (deg C).
    """

    w: float = 1e-3
    v: float = 1e-3
    T: float = 0.1

    def __post_init__(self):
        for name in ("w", "v", "T"):
            object.__setattr__(self, name, real_number(f"sensor_noise.{name}",
                                                       getattr(self, name), nonnegative=True))


@dataclass(frozen=True)
class Randomization:
    """Per-episode domain randomisation ranges (module docstring).

    Attributes
    ----------
    thermal_tau : (float, float) or None
        Range of the thermal lag (s, > 0); None: the environment's ``thermal_tau``.
    T_amb_offset : (float, float) or None
        Range of the ambient-temperature offset (deg C, >= 0); None: 0.
    volume_fraction : tuple of float or None
        Values of the SMA volume fraction ``V_s`` (each in ``[0, 1)``), drawn uniformly;
        None: the configuration's.
    prestrain : tuple of float or None
        Values of the SMA prestrain (-, >= 0, inside the recovery table's columns: checked
        when the family is built), drawn uniformly; None: the configuration's.
    """

    thermal_tau: tuple | None = (1.2, 1.65)
    T_amb_offset: tuple | None = (0.0, 2.0)
    volume_fraction: tuple | None = None
    prestrain: tuple | None = None

    def __post_init__(self):
        for name, positive in (("thermal_tau", True), ("T_amb_offset", False)):
            v = getattr(self, name)
            if v is None:
                continue
            try:
                lo, hi = v
            except (TypeError, ValueError):
                raise SmahcInputError(f"randomization.{name}", f"must be a (low, high) pair "
                                      f"(got {v!r})") from None
            lo = real_number(f"randomization.{name}", lo, positive=positive, nonnegative=True)
            hi = real_number(f"randomization.{name}", hi, positive=positive, nonnegative=True)
            if hi < lo:
                raise SmahcInputError(f"randomization.{name}", f"high < low ({hi:g} < {lo:g})")
            object.__setattr__(self, name, (lo, hi))
        for name in ("volume_fraction", "prestrain"):
            v = getattr(self, name)
            if v is None:
                continue
            key = f"randomization.{name}"
            if isinstance(v, str) or not hasattr(v, "__len__") or len(v) == 0:
                raise SmahcInputError(key, f"must be a non-empty sequence of values (got {v!r})")
            vals = tuple(real_number(key, x, nonnegative=True) for x in v)
            if name == "volume_fraction" and any(x >= 1.0 for x in vals):
                raise SmahcInputError(key, f"every V_s must be in [0, 1) (got {max(vals):g})")
            if len(set(vals)) != len(vals):
                raise SmahcInputError(key, f"values must be distinct (got {vals})")
            object.__setattr__(self, name, vals)

    @property
    def max_T_amb_offset(self) -> float:
        return 0.0 if self.T_amb_offset is None else self.T_amb_offset[1]

    @property
    def randomizes_panel(self) -> bool:
        """Whether episodes draw a panel member (``V_s`` or prestrain given)."""
        return self.volume_fraction is not None or self.prestrain is not None

    def sample(self, rng: np.random.Generator, thermal_tau: float) -> tuple[float, float]:
        """``(thermal_tau, T_amb_offset)`` of one episode (two uniform draws, always both)."""
        u = rng.uniform(size=2)
        tau = thermal_tau if self.thermal_tau is None else \
            self.thermal_tau[0] + u[0] * (self.thermal_tau[1] - self.thermal_tau[0])
        off = 0.0 if self.T_amb_offset is None else \
            self.T_amb_offset[0] + u[1] * (self.T_amb_offset[1] - self.T_amb_offset[0])
        return float(tau), float(off)

    def sample_member(self, rng: np.random.Generator, n_members: int) -> int:
        """Index of the episode's panel member in ``0 .. n_members - 1`` (one uniform integer
        draw; the members are the ``(V_s, prestrain)`` pairs, ``V_s`` major, so ``V_s`` and
        the prestrain are independent and uniform over their values)."""
        return int(rng.integers(n_members))


#: training distribution of the randomisation (actuator and panel)
RANDOMIZATION_TRAIN = Randomization(thermal_tau=(1.2, 1.65), T_amb_offset=(0.0, 2.0),
                                    volume_fraction=(0.10, 0.105, 0.11),
                                    prestrain=(0.03, 0.0325))
#: held-out test distribution (none of its panels is a training one)
RANDOMIZATION_TEST = Randomization(thermal_tau=(1.0, 1.6), T_amb_offset=(0.0, 3.0),
                                   volume_fraction=(0.1025, 0.1075, 0.1125),
                                   prestrain=(0.03125, 0.03375))
#: the two without the panel (every episode on the nominal panel)
RANDOMIZATION_TRAIN_ACTUATOR = Randomization(thermal_tau=RANDOMIZATION_TRAIN.thermal_tau,
                                             T_amb_offset=RANDOMIZATION_TRAIN.T_amb_offset)
RANDOMIZATION_TEST_ACTUATOR = Randomization(thermal_tau=RANDOMIZATION_TEST.thermal_tau,
                                            T_amb_offset=RANDOMIZATION_TEST.T_amb_offset)
_RANDOMIZATIONS = {"train": RANDOMIZATION_TRAIN, "test": RANDOMIZATION_TEST,
                   "train-actuator": RANDOMIZATION_TRAIN_ACTUATOR,
                   "test-actuator": RANDOMIZATION_TEST_ACTUATOR}


def _make(cls, name: str, spec, presets: Mapping):
    if spec is None or spec is False:
        return None
    if isinstance(spec, cls):
        return spec
    if spec is True:
        spec = "default"
    if isinstance(spec, str):
        if spec not in presets:
            raise SmahcInputError(name, f"unknown preset {spec!r}; choose from "
                                  f"{sorted(presets)} or give a mapping")
        return presets[spec]
    if isinstance(spec, Mapping):
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(spec) - known)
        if unknown:
            raise SmahcInputError(f"{name}.{unknown[0]}", f"unknown field; known: {sorted(known)}")
        d = {k: (tuple(v) if isinstance(v, list) else v) for k, v in spec.items()}
        return cls(**d)
    raise SmahcInputError(name, f"must be None, a preset name, a mapping or a {cls.__name__} "
                          f"(got {spec!r})")


def make_excitation(spec) -> Excitation | None:
    """None (off), ``"default"``, a mapping of :class:`Excitation` fields or an instance."""
    e = _make(Excitation, "excitation", spec, {"default": Excitation()})
    return None if e is None or e.rms == 0.0 else e


def make_noise(spec) -> SensorNoise | None:
    """None (off), ``"default"``, a mapping of :class:`SensorNoise` fields or an instance."""
    n = _make(SensorNoise, "sensor_noise", spec, {"default": SensorNoise()})
    return None if n is None or (n.w == 0.0 and n.v == 0.0 and n.T == 0.0) else n


def make_randomization(spec) -> Randomization | None:
    """None (off), ``"train"`` / ``"default"``, ``"test"``, ``"train-actuator"``,
    ``"test-actuator"``, a mapping or an instance."""
    return _make(Randomization, "randomization", spec,
                 {**_RANDOMIZATIONS, "default": RANDOMIZATION_TRAIN})


# ----------------------------------------------------------------------------- excitation
def area_weights(ny1: int, nx1: int) -> np.ndarray:
    """Trapezoidal area weights of a uniform ``ny1 x nx1`` node grid, summing to 1 (flat)."""
    wy = np.ones(ny1)
    wx = np.ones(nx1)
    wy[[0, -1]] = 0.5
    wx[[0, -1]] = 0.5
    w = np.outer(wy, wx).ravel()
    return w / w.sum()


def excitation_factor(w_nodes: np.ndarray, M: np.ndarray, rms: float) -> np.ndarray:
    """``L`` with ``L L^T = Sigma`` (module docstring), shape (N, N).

    Parameters
    ----------
    w_nodes : ndarray, shape (ny + 1, nx + 1, N)
        ``w/h`` at the FE nodes per unit ROM coordinate.
    M : ndarray, shape (N, N)
        Modal mass matrix ``Mq``.
    rms : float
        Area-weighted rms of the nodal velocity kick.
    """
    ny1, nx1, n = w_nodes.shape
    Phi = w_nodes.reshape(-1, n)
    W = area_weights(ny1, nx1)
    C = Phi.T @ (W[:, None] * Phi)
    Mi = np.linalg.inv(M)
    G = Mi @ C @ Mi.T
    G = 0.5 * (G + G.T)
    scale = float(np.trace(Phi.T @ (W[:, None] * Phi) @ G))  # E sum_n W_n (Phi dq')_n^2
    lam, V = np.linalg.eigh(G * (rms * rms / scale))
    return V * np.sqrt(np.clip(lam, 0.0, None))


def sample_excitation(rng: np.random.Generator, L: np.ndarray, n_steps: int,
                      correlation: float) -> np.ndarray:
    """Velocity kicks of one episode, shape (n_steps, N): ``xi_k L^T``.

    ``xi`` standard normal of shape (n_steps, N) (one draw), made a stationary AR(1) in
    time when ``correlation > 0`` (``xi_0`` unchanged, then ``xi_{k+1} = rho xi_k +
    sqrt(1 - rho^2) eps_{k+1}``).
    """
    xi = rng.standard_normal((n_steps, L.shape[0]))
    if correlation > 0.0:
        from scipy.signal import lfilter

        r = float(correlation)
        s = math.sqrt(1.0 - r * r)
        x0 = xi[0].copy()
        xi[0] = 0.0
        xi = lfilter([s], [1.0, -r], xi, axis=0)
        xi += x0[None, :] * (r ** np.arange(n_steps))[:, None]
    return xi @ L.T
