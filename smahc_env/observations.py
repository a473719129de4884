r"""Observation vector of ``PanelFlutter-v0``: layout, normalisation, numba fill.

Groups (:data:`smahc_env.params.OBSERVATION_ITEMS`, always in this order):

==============  ========  ==========================================================
group           size      components (each normalised to O(1))
==============  ========  ==========================================================
``sensors``     2 n_s     ``w_i / h`` at the sensors (total deflection from the initial
                          shape), then ``(dw_i/dtau) / h / v_s`` (``tau = omega0 t``,
                          ``v_s`` the ``velocity_scale``, about the flutter frequency
                          ``omega/omega0``: an oscillation of amplitude ``A`` at that
                          frequency reads ``A`` in both)
``temperature`` 2         ``(T - T_ref) / (T_max - T_ref)``, ``(T_amb - T_ref) /
                          (T_max - T_ref)``: 0 at ``T_ref``, 1 at ``T_max``
``lambda``      1         ``lambda / lambda_ref``
``lambda_rate`` 1         ``(d lambda/dt) / lambda_ref`` in 1/s (backward difference over
                          the last control interval)
``modal``       2 N       ``q`` (``w/h`` per mode), then ``q' / v_s``
==============  ========  ==========================================================

Every component is clipped to ``[-obs_clip, obs_clip]``, the bounds of the ``Box``
(float32). A non-finite value never reaches the agent: :func:`fill_observation`
leaves the row unchanged (the last finite observation) and returns False.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .params import OBSERVATION_ITEMS

__all__ = ["ObservationSpec", "fill_observation", "observation_spec", "snap_sensors"]

#: scale slots in :attr:`ObservationSpec.scales`
SC_TREF, SC_TSPAN, SC_LAMREF, SC_VSCALE, SC_CLIP = range(5)


@dataclass(frozen=True, eq=False)
class ObservationSpec:
    """Layout and normalisation of the observation vector.

    Attributes
    ----------
    items : tuple of str
        Groups included, in order.
    n_sensors, n_modes : int
    dim : int
        Length of the vector.
    labels : tuple of str
        Name of every component.
    flags : ndarray, shape (5,), int64
        1 for each group of :data:`OBSERVATION_ITEMS` included.
    scales : ndarray, shape (5,)
        ``T_ref, T_max - T_ref, lambda_ref, velocity_scale, obs_clip``.
    sensor_xy : ndarray, shape (n_s, 2)
        Sensor positions (m), on FE nodes.
    S : ndarray, shape (n_s, N)
        ``w/h`` at the sensors per unit ``q``.
    """

    items: tuple
    n_sensors: int
    n_modes: int
    dim: int
    labels: tuple
    flags: np.ndarray
    scales: np.ndarray
    sensor_xy: np.ndarray
    S: np.ndarray

    def space(self):
        """The ``gymnasium.spaces.Box`` of the observation (float32, +-obs_clip)."""
        from gymnasium import spaces

        c = float(self.scales[SC_CLIP])
        return spaces.Box(low=-c, high=c, shape=(self.dim,), dtype=np.float32)


def snap_sensors(rom, fractions) -> tuple[np.ndarray, np.ndarray]:
    """Nearest FE nodes to sensor points given as fractions ``(x/a, y/b)``.

    Returns
    -------
    xy : ndarray, shape (n_s, 2)
        Node positions (m).
    S : ndarray, shape (n_s, N)
        :meth:`ReducedModel.sensor_matrix` there.
    """
    ny1, nx1, _ = rom.w_nodes.shape
    fr = np.asarray(fractions, dtype=float).reshape(-1, 2)
    i = np.rint(fr[:, 0] * (nx1 - 1)).astype(int)
    j = np.rint(fr[:, 1] * (ny1 - 1)).astype(int)
    xy = np.column_stack([i * rom.a / (nx1 - 1), j * rom.b / (ny1 - 1)])
    return xy, np.ascontiguousarray(rom.sensor_matrix(xy))


def observation_spec(rom, items, sensor_fractions, *, T_ref: float, T_max: float,
                     lambda_ref: float, velocity_scale: float, obs_clip: float
                     ) -> ObservationSpec:
    """Build the :class:`ObservationSpec` of a ROM and the environment's choices.

    Parameters
    ----------
    rom : ReducedModel
    items : sequence of str
        Subset of :data:`OBSERVATION_ITEMS`.
    sensor_fractions : sequence of (float, float)
    T_ref, T_max : float
        Reference and highest commanded temperature (deg C), ``T_max > T_ref``.
    lambda_ref, velocity_scale, obs_clip : float
        Positive scales.
    """
    from solver.errors import SmahcInputError

    if not T_max > T_ref:
        raise SmahcInputError("T_max", f"must exceed T_ref = {T_ref:g} C (got {T_max:g})")
    xy, S = snap_sensors(rom, sensor_fractions)
    ns, n = S.shape[0], rom.N
    flags = np.array([1 if it in items else 0 for it in OBSERVATION_ITEMS], dtype=np.int64)
    labels: list[str] = []
    if flags[0]:
        labels += [f"w/h@({x:.3f},{y:.3f})" for x, y in xy]
        labels += [f"v@({x:.3f},{y:.3f})" for x, y in xy]
    if flags[1]:
        labels += ["T", "T_amb"]
    if flags[2]:
        labels += ["lambda"]
    if flags[3]:
        labels += ["lambda_rate"]
    if flags[4]:
        labels += [f"q{i}" for i in range(n)] + [f"dq{i}" for i in range(n)]
    scales = np.array([T_ref, T_max - T_ref, lambda_ref, velocity_scale, obs_clip], dtype=float)
    return ObservationSpec(tuple(it for it in OBSERVATION_ITEMS if it in items), ns, n,
                           len(labels), tuple(labels), flags, scales, xy, S)


@njit(cache=True)
def _put(buf, k, x, clip):
    if x > clip:
        x = clip
    elif x < -clip:
        x = -clip
    buf[k] = x
    return k + 1


@njit(cache=True)
def fill_observation(row, buf, q, v, S, T, T_amb, lam, lam_rate, flags, scales):
    """Write one observation into ``row`` (float32), clipped; keep ``row`` if non-finite.

    Parameters
    ----------
    row : ndarray, shape (dim,), float32, out
    buf : ndarray, shape (>= dim,), float64, work
    q, v : ndarray, shape (N,)
        Modal state ``q`` and ``q' = dq/dtau``.
    S : ndarray, shape (n_s, N)
        Sensor matrix.
    T, T_amb : float
        Panel and ambient temperature (deg C).
    lam, lam_rate : float
        ``lambda`` and ``d lambda / dt`` (1/s).
    flags : ndarray (5,) int64
        Groups included (:data:`OBSERVATION_ITEMS` order).
    scales : ndarray (5,)
        ``T_ref, T_span, lambda_ref, velocity_scale, clip``.

    Returns
    -------
    bool
        True if written; False (row unchanged) when a value was not finite.
    """
    clip = scales[SC_CLIP]
    vs = scales[SC_VSCALE]
    ns, n = S.shape
    k = 0
    if flags[0] != 0:
        for i in range(ns):
            w = 0.0
            for j in range(n):
                w += S[i, j] * q[j]
            k = _put(buf, k, w, clip)
        for i in range(ns):
            w = 0.0
            for j in range(n):
                w += S[i, j] * v[j]
            k = _put(buf, k, w / vs, clip)
    if flags[1] != 0:
        k = _put(buf, k, (T - scales[SC_TREF]) / scales[SC_TSPAN], clip)
        k = _put(buf, k, (T_amb - scales[SC_TREF]) / scales[SC_TSPAN], clip)
    if flags[2] != 0:
        k = _put(buf, k, lam / scales[SC_LAMREF], clip)
    if flags[3] != 0:
        k = _put(buf, k, lam_rate / scales[SC_LAMREF], clip)
    if flags[4] != 0:
        for j in range(n):
            k = _put(buf, k, q[j], clip)
        for j in range(n):
            k = _put(buf, k, v[j] / vs, clip)
    for i in range(k):
        if not math.isfinite(buf[i]):
            return False
    for i in range(k):
        row[i] = buf[i]
    return True
