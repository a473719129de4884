r"""Reward terms of ``PanelFlutter-v0`` (small pure functions, numba-compiled).

Per control interval ``[t_k, t_k+1]``:

.. math::

    r_k = -w_m\,m_k - w_h\,H_k - P_k,

* motion ``m_k = (1/n_sub) sum_{s=1}^{n_sub} (1/n_s) sum_i ((w_i(t_s) - w_{s,i}) / h)^2``:
  the mean square of the sensor deflections over ``h`` about the static state
  ``w_s = S q_s(T, lambda)``, averaged over the interval's Newmark steps (an LCO of
  amplitude ``A`` at the sensors gives about ``A^2 / 2``);
* heating ``H_k = (T - T_amb) / (T_max - T_amb)`` in ``[0, 1]`` (0 when ``T_max <=
  T_amb``), with the interval-held ``T`` and ``T_amb``: the share of the available
  heating used;
* termination ``P_k``: 0, or on termination a penalty; by default
  ``w_m A_lim^2 n_rem`` (the motion cost at the structural limit ``A_lim`` for each of
  the ``n_rem`` remaining steps), so that ending the episode early never pays.

Every function here is ``@njit(cache=True)`` and callable from Python as well.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = [
    "heating_fraction",
    "interval_motion",
    "step_reward",
    "termination_penalty",
]


@njit(cache=True)
def heating_fraction(T, T_amb, T_max):
    """Share of the available heating in use, ``(T - T_amb) / (T_max - T_amb)`` clipped to [0, 1].

    Parameters
    ----------
    T, T_amb, T_max : float
        Panel, ambient and highest commanded temperature (deg C).

    Returns
    -------
    float
        0 when ``T_max <= T_amb`` (no heating available).
    """
    span = T_max - T_amb
    if not span > 0.0:
        return 0.0
    x = (T - T_amb) / span
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True)
def interval_motion(rec_q, n_rec, qs, S, ws):
    """Mean square and peak of the sensor deflections about the static state over an interval.

    Parameters
    ----------
    rec_q : ndarray, shape (>= n_rec + 1, N)
        Recorded modal states; rows ``1 .. n_rec`` are the interval's steps (row 0 is its
        start and is not counted).
    n_rec : int
        Steps recorded; 0 uses row 0 alone.
    qs : ndarray, shape (N,)
        Static state ``q_s(T, lambda)``.
    S : ndarray, shape (n_s, N)
        Sensor matrix (``w/h`` at the sensors per unit ``q``).
    ws : ndarray, shape (>= n_s,), work
        Receives the static sensor deflections ``S q_s``.

    Returns
    -------
    mean_square : float
        ``(1/n_rec) sum_s (1/n_s) sum_i ((S (q_s_step - q_s))_i)^2`` (in ``h^2``).
    peak : float
        Largest ``|w_i| / h`` (total deflection) at the sensors over those rows.
    motion_peak : float
        Largest ``|w_i - w_s,i| / h`` (deflection about the static state) over those rows.
    """
    n_s, n = S.shape
    r0 = 1
    r1 = n_rec + 1
    if n_rec <= 0:
        r0 = 0
        r1 = 1
    for i in range(n_s):  # the static deflections, once
        t = 0.0
        for j in range(n):
            t += S[i, j] * qs[j]
        ws[i] = t
    acc = 0.0
    peak = 0.0
    dpeak = 0.0
    for r in range(r0, r1):
        qr = rec_q[r]
        for i in range(n_s):
            w = 0.0
            si = S[i]
            for j in range(n):
                w += si[j] * qr[j]
            d = w - ws[i]
            acc += d * d
            aw = abs(w)
            if aw > peak:
                peak = aw
            ad = abs(d)
            if ad > dpeak:
                dpeak = ad
    return acc / ((r1 - r0) * n_s), peak, dpeak


@njit(cache=True)
def termination_penalty(terminated, w_motion, limit, remaining, fixed):
    """Penalty on termination.

    Parameters
    ----------
    terminated : bool
    w_motion : float
        Motion weight ``w_m``.
    limit : float
        Structural limit ``A_lim`` on ``|w|/h``.
    remaining : int
        Control steps left in the episode after this one.
    fixed : float
        A fixed penalty if >= 0; negative selects ``w_m A_lim^2 remaining``.

    Returns
    -------
    float
        >= 0 (subtracted from the reward).
    """
    if not terminated:
        return 0.0
    if fixed >= 0.0:
        return fixed
    return w_motion * limit * limit * max(remaining, 0)


@njit(cache=True)
def step_reward(motion, heating, w_motion, w_heating, penalty):
    """``-(w_m motion + w_h heating) - penalty``; non-finite motion counts as the penalty only."""
    m = motion if math.isfinite(motion) else 0.0
    return -(w_motion * m + w_heating * heating) - penalty
