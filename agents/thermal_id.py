r"""Identification of the thermal lag and the ambient offset from the temperature channel.

The model (exact, :mod:`smahc_env.kernel` step 2)
-------------------------------------------------
Under domain randomisation an episode draws its thermal lag ``tau`` and an offset ``d``
added to the scenario's ambient, ``T_amb,k = a(lambda_k) + d`` (``a`` the scenario's
documented ambient law, :meth:`smahc_env.scenarios.RandomPiecewiseScenario.ambient`). The
panel starts at the ambient, ``T_0 = T_amb,0``, and with the command fraction ``s_k = (x_k
+ 1)/2`` of the action ``x_k`` (which the controller knows: it played it)

.. math::  T_{cmd,k} = T_{amb,k} + s_k (T_{max} - T_{amb,k}), \qquad
           T_{k+1} = \max\big(T_{cmd,k} + (T_k - T_{cmd,k})\, e^{-\Delta/\tau},\;
           T_{amb,k+1}\big).

So the whole temperature trajectory ``T_k(theta)`` is a deterministic function of
``theta = (tau, d)``, and the controller measures ``T^m_k = T_k + v_k`` and ``T^m_{amb,k} =
T_{amb,k} + w_k`` with ``v, w`` white Gaussian of the documented standard deviation
``sigma`` (0.1 C, :class:`smahc_env.disturbance.SensorNoise`).

The estimate (output-error maximum likelihood on a grid)
--------------------------------------------------------
:class:`LagIdentifier` simulates the model for every ``theta`` of a grid over the
preset's ranges (the randomisation's ``thermal_tau`` x ``T_amb_offset``) and accumulates
the Gaussian log-likelihood of both channels,

.. math::  \ell_k(\theta) = -\frac{1}{2\sigma^2} \sum_{j \le k}
           \big[(T^m_j - T_j(\theta))^2 + (T^m_{amb,j} - a(\lambda_j) - d)^2\big],

the output-error prediction-error criterion with a known noise variance (Ljung,
*System Identification*, 2nd ed. 1999, secs. 4.3 and 7.3: for white Gaussian output noise
the output-error model's prediction errors are the noise itself, and minimising their
squares is maximum likelihood). Its confidence set is the likelihood-ratio region

.. math::  \Theta_k = \{\theta:\ 2(\max \ell_k - \ell_k(\theta)) \le \chi^2_{2}(1 - p)\},

(Wilks; for nonlinear least squares e.g. Bates & Watts, *Nonlinear Regression Analysis*,
1988, sec. 6.1; Ljung sec. 9.2), and the interval reported is its projection on each
parameter, with the region's neighbours on the grid (the true ``theta`` lies between grid
points). The
grid is also a *set-membership* description (Milanese & Vicino, Automatica 27(6), 1991):
``Theta_k`` is the set of parameters consistent with the data at the level ``p``, and the
controller acts robustly over it (every member's predicted ``T_k`` and lag), not on the
point estimate.

What the guarantee is: **statistical**, not deterministic. The noise is Gaussian, hence
unbounded, so no interval computed from the data contains ``theta`` with certainty; the
region holds the true value with probability about ``1 - p`` at each instant (Wilks'
approximation: the model is smooth in ``theta`` and nearly linear over the region), and
the neighbours cover the grid. A deterministic set-membership interval would need a hard
noise bound (``|v| <= 5 sigma``, say, which the Gaussian noise exceeds with probability
``5.7e-7`` per sample) and would shrink far more slowly (as the bound over the largest
sensitivity, not as ``1 / sqrt(n)``). The floor's own margin on ``T`` (five standard
deviations) is statistical in the same sense. The coverage was measured on the held-out
episodes (docs/benchmark.md, section 13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["LagEstimate", "LagIdentifier", "chi2_2_quantile"]


def chi2_2_quantile(p: float) -> float:
    """The ``1 - p`` quantile of the chi-squared law with 2 degrees of freedom, ``-2 ln p``
    (its survival function is ``exp(-x / 2)``)."""
    p = float(p)
    if not (0.0 < p < 1.0):
        raise SmahcInputError("level", f"must be in (0, 1) (got {p})")
    return -2.0 * math.log(p)


@dataclass(frozen=True)
class LagEstimate:
    """The identifier's state after an instant.

    Attributes
    ----------
    n : int
        Instants of measurements so far (the reset's included).
    tau, offset : float
        Maximum-likelihood lag (s) and ambient offset (deg C) on the grid.
    tau_interval, offset_interval : (float, float)
        Projections of the confidence region with its neighbours on the grid
        (:meth:`LagIdentifier.region`).
    T_low, T_high : float
        Least and largest model temperature ``T_k(theta)`` over the region (deg C).
    n_region : int
        Grid points in the region.
    """

    n: int
    tau: float
    offset: float
    tau_interval: tuple
    offset_interval: tuple
    T_low: float
    T_high: float
    n_region: int


class LagIdentifier:
    """Output-error maximum likelihood of ``(tau, d)`` on a grid, with its likelihood-ratio
    confidence region (module docstring).

    Parameters
    ----------
    tau_range : (float, float)
        Range of the lag (s), ``0 < low <= high``.
    offset_range : (float, float)
        Range of the ambient offset (deg C), ``low <= high``.
    T_max : float
        Highest commanded temperature (deg C).
    control_dt : float
        Control interval ``Delta`` (s), > 0.
    noise_T : float
        Standard deviation of the temperature measurements (deg C), > 0.
    level : float
        ``p`` of the region (module docstring), in (0, 1).
    n_tau, n_offset : int
        Grid points (>= 2; 1 for a range of zero width).
    """

    def __init__(self, tau_range, offset_range, *, T_max: float, control_dt: float,
                 noise_T: float, level: float = 1e-6, n_tau: int = 121, n_offset: int = 121):
        try:
            t_lo, t_hi = (float(tau_range[0]), float(tau_range[1]))
            d_lo, d_hi = (float(offset_range[0]), float(offset_range[1]))
        except (TypeError, ValueError, IndexError):
            raise SmahcInputError("tau_range", "tau_range and offset_range must be (low, high) "
                                  f"pairs (got {tau_range!r}, {offset_range!r})") from None
        if not (0.0 < t_lo <= t_hi and math.isfinite(t_hi)):
            raise SmahcInputError("tau_range", f"must be 0 < low <= high (got {tau_range!r})")
        if not (math.isfinite(d_lo) and math.isfinite(d_hi) and d_lo <= d_hi):
            raise SmahcInputError("offset_range", f"must be finite, low <= high (got "
                                  f"{offset_range!r})")
        for nm, v in (("T_max", T_max), ("control_dt", control_dt), ("noise_T", noise_T)):
            if not (math.isfinite(float(v)) and (float(v) > 0 or nm == "T_max")):
                raise SmahcInputError(nm, f"must be finite{'' if nm == 'T_max' else ' and > 0'}"
                                      f" (got {v})")
        for nm, v, w in (("n_tau", n_tau, t_hi - t_lo), ("n_offset", n_offset, d_hi - d_lo)):
            if isinstance(v, bool) or int(v) != v or int(v) < (1 if w == 0 else 2):
                raise SmahcInputError(nm, f"must be an integer >= 2 (got {v!r})")
        self.q = chi2_2_quantile(level)
        self.level = float(level)
        self.T_max = float(T_max)
        self.dt = float(control_dt)
        self.sigma = float(noise_T)
        taus = np.linspace(t_lo, t_hi, int(n_tau) if t_hi > t_lo else 1)
        offs = np.linspace(d_lo, d_hi, int(n_offset) if d_hi > d_lo else 1)
        self.taus, self.offsets = taus, offs
        self.h_tau = taus[1] - taus[0] if taus.size > 1 else 0.0
        self.h_off = offs[1] - offs[0] if offs.size > 1 else 0.0
        tg, dg = np.meshgrid(taus, offs, indexing="ij")
        self.tau = tg.ravel()
        self.off = dg.ravel()
        self.e = np.exp(-self.dt / self.tau)
        self.range = ((t_lo, t_hi), (d_lo, d_hi))
        self.T = None
        self.last = None

    def reset(self, T_meas: float, T_amb_meas: float, a0: float) -> LagEstimate:
        """Start an episode: the measurements of the reset and ``a0 = a(lambda_0)`` (deg C,
        the scenario's ambient without the offset)."""
        self._a = float(a0)
        self.T = self._a + self.off  # the panel starts at the ambient
        self.ll = np.zeros_like(self.T)
        self.n = 0
        self._measure(T_meas, T_amb_meas, self._a)
        return self.last

    def update(self, s: float, T_meas: float, T_amb_meas: float, a1: float) -> LagEstimate:
        """One control interval: the command fraction ``s`` in [0, 1] played over it (the
        action ``x`` gives ``s = (x + 1)/2``), then the measurements at its end and ``a1 =
        a(lambda_{k+1})``."""
        if self.T is None:
            raise SmahcInputError("identifier", "update before reset")
        s = min(max(float(s), 0.0), 1.0)
        ta0 = self._a + self.off
        Tc = np.where(self.T_max > ta0, ta0 + s * (self.T_max - ta0), ta0)
        a1 = float(a1)
        self.T = np.maximum(Tc + (self.T - Tc) * self.e, a1 + self.off)
        self._a = a1
        self._measure(T_meas, T_amb_meas, a1)
        return self.last

    def _measure(self, T_meas, T_amb_meas, a):
        rT = float(T_meas) - self.T
        ra = float(T_amb_meas) - a - self.off
        self.ll -= (rT * rT + ra * ra) / (2.0 * self.sigma ** 2)
        self.n += 1
        self.last = self.estimate()

    def region(self) -> np.ndarray:
        """Boolean mask of the grid points in the confidence region and of their neighbours
        on the grid (the 8 around each: the true ``theta`` lies between grid points), shape
        (n_tau n_offset,)."""
        m = (2.0 * (np.max(self.ll) - self.ll) <= self.q).reshape(self.taus.size,
                                                                  self.offsets.size)
        d = m.copy()
        d[1:, :] |= m[:-1, :]
        d[:-1, :] |= m[1:, :]
        e = d.copy()
        e[:, 1:] |= d[:, :-1]
        e[:, :-1] |= d[:, 1:]
        return e.ravel()

    def estimate(self) -> LagEstimate:
        """The estimate of the last instant (:class:`LagEstimate`)."""
        m = self.region()
        i = int(np.argmax(self.ll))
        tr = self.tau[m]
        dr = self.off[m]
        Tr = self.T[m]
        return LagEstimate(
            n=self.n, tau=float(self.tau[i]), offset=float(self.off[i]),
            tau_interval=(float(tr.min()), float(tr.max())),
            offset_interval=(float(dr.min()), float(dr.max())),
            T_low=float(Tr.min()), T_high=float(Tr.max()), n_region=int(m.sum()))

    def members(self):
        """``(tau, offset, T, e)`` of the region's grid points (arrays of equal length)."""
        m = self.region()
        return self.tau[m], self.off[m], self.T[m], self.e[m]
