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

from solver.errors import SmahcInputError

from .params import OBSERVATION_ITEMS

#: name of the optional estimated-damping feature in ``observation`` (appended last; its
#: estimator is :class:`DampingEstimator`, run by :class:`smahc_env.env.PanelFlutterEnv`)
DAMPING_ITEM = "damping"

__all__ = ["DAMPING_ITEM", "DampingEstimate", "DampingEstimator", "ObservationSpec",
           "damping_estimator", "fill_observation", "observation_spec", "snap_sensors"]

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


# ----------------------------------------------------------------------------- damping
@dataclass(frozen=True)
class DampingEstimate:
    """One output of :class:`DampingEstimator`.

    Attributes
    ----------
    alpha : float
        Estimated decay rate of the least-damped pole (1/s; ``-ln(rho) / Delta``; NaN before
        ``warmup`` instants).
    sd_alpha : float
        Its standard deviation (1/s; NaN before ``warmup``).
    rho : float
        Largest root modulus of the AR polynomial, in [0, 1].
    n : int
        Instants seen since the reset.
    ready : bool
        ``n >= warmup``.
    """

    alpha: float
    sd_alpha: float
    rho: float
    n: int
    ready: bool


class DampingEstimator:
    """Online damping of the least-damped pole: a recursive least-squares AR(p) fit, with
    exponential forgetting, to the first differences of the sensor channels, one polynomial
    for all of them (they share the poles of the sampled panel ``Phi = exp(A Delta)``), an
    intercept per channel; ``alpha = -ln(rho) / Delta`` from the largest root modulus
    ``rho`` (``|z| = exp(-alpha Delta)`` survives the aliasing of the ~200 Hz modes at the
    100 Hz control rate). Method: damping identification from random response as in flight
    flutter testing (Ljung, *System Identification*, 2nd ed. 1999, sec. 11.2; Cooper,
    Emmett & Wright, J. Aircraft 30(4), 1993); :mod:`agents.estimator` has the details,
    docs/benchmark.md section 12 what it measures (bias, scatter, lag, its ceiling near 20
    1/s).

    Parameters
    ----------
    n_sensors : int
        Sensors fed per instant (>= 1).
    control_dt : float
        ``Delta``: the interval between instants (s).
    order : int
        ``p`` (>= 2).
    ff : float
        Forgetting factor per instant, in (0, 1].
    warmup : int
        Instants before the estimate is reported (>= order + 2).
    delta : float
        Initial covariance ``P_0 = delta I`` (per unit of the scaled signal).
    scale : float
        The signal is divided by it (units of ``h``: the rms order of the response).
    """

    def __init__(self, n_sensors: int, control_dt: float, *, order: int = 4,
                 ff: float = 0.98, warmup: int = 20, delta: float = 1e3,
                 scale: float = 1e-2, difference: bool = True):
        if isinstance(n_sensors, bool) or not isinstance(n_sensors, int) or n_sensors < 1:
            raise SmahcInputError("n_sensors", f"must be an integer >= 1 (got {n_sensors!r})")
        if isinstance(order, bool) or not isinstance(order, int) or order < 2:
            raise SmahcInputError("order", f"must be an integer >= 2 (got {order!r})")
        if not (math.isfinite(float(control_dt)) and float(control_dt) > 0):
            raise SmahcInputError("control_dt", f"must be finite and > 0 (got {control_dt})")
        if not (0.0 < float(ff) <= 1.0):
            raise SmahcInputError("ff", f"must be in (0, 1] (got {ff})")
        if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < order + 2:
            raise SmahcInputError("warmup", f"must be an integer >= order + 2 (got {warmup!r})")
        for nm, v in (("delta", delta), ("scale", scale)):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise SmahcInputError(nm, f"must be finite and > 0 (got {v})")
        self.ns = n_sensors
        self.dt = float(control_dt)
        self.p = order
        self.ff = float(ff)
        self.warmup = warmup
        self.delta = float(delta)
        self.scale = float(scale)
        self.difference = bool(difference)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        m = self.p + self.ns
        self.theta = np.zeros(m)
        self.P = self.delta * np.eye(m)
        self._prev = np.zeros(self.ns)  # last raw sample
        self._hist = np.zeros((self.p, self.ns))  # last p differences, newest first
        self._st = np.zeros(4)  # differences seen, residual sum, weight, have a sample
        self._y = np.zeros(self.ns)
        self.n = 0
        self.last = DampingEstimate(math.nan, math.nan, math.nan, 0, False)

    def update(self, w) -> DampingEstimate:
        """Feed the sensors at this instant and return the estimate.

        Parameters
        ----------
        w : array_like, shape (n_sensors,)
            The sensor components (units of ``h``; non-finite: the instant is skipped).
        """
        y = self._y
        y[:] = np.asarray(w, dtype=np.float64).reshape(-1)[: self.ns]
        y /= self.scale
        self.n += 1
        _rls_step(y, self.theta, self.P, self._prev, self._hist, self._st, self.ff,
                  self.difference)
        return self._report()

    def _report(self) -> DampingEstimate:
        nd = int(self._st[0])
        if nd <= self.p or self.n < self.warmup:
            self.last = DampingEstimate(math.nan, math.nan, math.nan, self.n, False)
            return self.last
        rho, var = _largest_root(self.theta, self.P, self.p)
        rho = min(rho, 1.0)
        var *= self._st[1] / max(self._st[2], 1e-12)  # sigma_e^2 g^T P g
        alpha = -math.log(max(rho, 1e-300)) / self.dt
        sd = math.sqrt(max(var, 0.0)) / (max(rho, 1e-12) * self.dt)
        self.last = DampingEstimate(alpha, sd, rho, self.n, True)
        return self.last

    def feature(self) -> float:
        """The observation feature ``alpha Delta = -ln(rho)`` of the last estimate (0 before
        the warm-up: no evidence of damping)."""
        e = self.last
        return e.alpha * self.dt if e.ready else 0.0


#: the ``"damping"`` feature's estimator options (docs/benchmark.md, section 12)
DAMPING_OPTIONS = {"order": 6, "ff": 0.99, "warmup": 20, "difference": True}


def damping_estimator(n_sensors: int, control_dt: float) -> DampingEstimator:
    """The estimator of the ``"damping"`` observation feature: :class:`DampingEstimator`
    on the ``2 n_sensors`` sensor components of the observation (deflections and
    velocities, noisy as the agent sees them), with :data:`DAMPING_OPTIONS`."""
    return DampingEstimator(2 * int(n_sensors), float(control_dt), **DAMPING_OPTIONS)


@njit(cache=True)
def _rls_step(y, theta, P, prev, hist, st, ff, difference):
    """One instant of :class:`DampingEstimator` in place: the RLS updates of the AR
    coefficients and intercepts ``theta`` (p + n_s,) and ``P`` by each sensor's regression
    (forgetting ``ff`` once per instant), then the history ``hist`` (p, n_s) of the
    differences ``y - prev``; ``st = (differences seen, residual sum, its weight, have a
    sample)``. A non-finite ``y`` is skipped."""
    ns = y.size
    p = hist.shape[0]
    m = p + ns
    for i in range(ns):
        if not math.isfinite(y[i]):
            return
    if st[3] == 0.0:
        prev[:] = y
        st[3] = 1.0
        return
    d = np.empty(ns)
    for i in range(ns):
        d[i] = y[i] - prev[i] if difference else y[i]
        prev[i] = y[i]
    if st[0] >= p:
        phi = np.zeros(m)
        Pphi = np.empty(m)
        lam = ff
        for i in range(ns):
            for j in range(p):
                phi[j] = hist[j, i]
            for j in range(ns):
                phi[p + j] = 0.0
            phi[p + i] = 1.0
            den = lam
            for r in range(m):
                s = 0.0
                for c in range(m):
                    s += P[r, c] * phi[c]
                Pphi[r] = s
                den += phi[r] * s
            e = d[i]
            for r in range(m):
                e -= phi[r] * theta[r]
            for r in range(m):
                theta[r] += Pphi[r] / den * e
            for r in range(m):
                for c in range(m):
                    P[r, c] = (P[r, c] - Pphi[r] * Pphi[c] / den) / lam
            st[1] = lam * st[1] + e * e * lam / den
            st[2] = lam * st[2] + 1.0
            lam = 1.0
        for r in range(m):
            for c in range(r + 1, m):
                s = 0.5 * (P[r, c] + P[c, r])
                P[r, c] = s
                P[c, r] = s
    for j in range(p - 1, 0, -1):
        for i in range(ns):
            hist[j, i] = hist[j - 1, i]
    for i in range(ns):
        hist[0, i] = d[i]
    st[0] += 1.0


@njit(cache=True)
def _largest_root(theta, P, p):
    """``(rho, g^T P g)``: the largest root modulus of ``z^p - sum_j a_j z^(p-j)`` (``a =
    theta[:p]``) and the quadratic form of its gradient ``g_j = d rho / d a_j = Re(conj(z)
    z^(p-j) / A'(z)) / rho`` (a simple root) with the coefficients' block of ``P``."""
    C = np.zeros((p, p), dtype=np.complex128)
    for j in range(p):
        C[0, j] = theta[j]
    for j in range(1, p):
        C[j, j - 1] = 1.0
    z = np.linalg.eigvals(C)
    k = 0
    for j in range(1, p):
        if abs(z[j]) > abs(z[k]):
            k = j
    z0 = z[k]
    rho = abs(z0)
    dA = p * z0 ** (p - 1)
    for j in range(1, p):
        dA -= theta[j - 1] * (p - j) * z0 ** (p - j - 1)
    g = np.zeros(p)
    if abs(dA) > 0.0 and rho > 0.0:
        for j in range(p):
            dz = z0 ** (p - 1 - j) / dA
            g[j] = (z0.conjugate() * dz).real / rho
    v = 0.0
    for r in range(p):
        for c in range(p):
            v += g[r] * P[r, c] * g[c]
    return rho, v
