r"""The benchmark's safety rule under the v1 excitation: the *excited boundary* ``lambda_s(T)``.

Why a rule below ``lambda_cr``
------------------------------
``lambda_cr(T)`` (the damped flutter table, :mod:`smahc_env.flutter_table`) is where the
least-damped mode's damping vanishes. Under v1's persistent excitation
(:mod:`smahc_env.disturbance`) a panel held *at* it responds without bound in the mean
square (a random walk), and held just below it responds with a stationary variance that
grows like ``1 / damping``: for one mode of decay rate ``alpha`` (``Re s = -alpha``) driven
by white velocity kicks of variance ``sigma_k^2`` every ``Delta``, the energy balance gives
``E[v^2] = sigma_k^2 / (4 alpha Delta)`` and ``E[x^2] = E[v^2] / omega^2``, so the rms
response grows like ``1 / sqrt(alpha)`` (Crandall & Mark, *Random Vibration in Mechanical
Systems*, 1963, ch. 2). The score of the benchmark is the *amplitude* (flutter-free: the
largest sensor amplitude about the static state below ``a = 0.1 h``,
:mod:`agents.evaluate`), so the rule asks for the damping that keeps that peak below
``a`` with a stated confidence; an oracle riding ``lambda_cr`` itself reached 0.101 h.

The rule
--------
``lambda <= lambda_s(T)``, where ``lambda_s(T)`` is the largest ``lambda <= lambda_cr(T)``
at which the probability that the excited linear response about the static state exceeds
``a`` at some sensor, over an exposure of ``T_e`` (default: the whole episode, 4 s), is at
most ``p`` (default 1e-3: 99.9 % confidence for an episode spent entirely on the rule):

1. Linearise the reduced-order model about its static state ``q_s(dT, lambda)``:
   ``M q'' + g_a M q' + (J(q_s; dT) + lambda A) q = 0``, ``g_a = sqrt(lambda mu/M)``
   (the kernel's equations, :mod:`smahc_env.kernel`), state ``x = (q, q')``, ``x' = A x``.
2. The excitation kicks the modal velocity by ``L xi_k`` at each control instant
   (:func:`smahc_env.disturbance.excitation_factor`); between kicks the state follows
   ``Phi = exp(A Delta tau)``. The stationary covariance right after a kick solves the
   discrete Lyapunov equation ``P = Phi P Phi^T + G``, ``G = diag(0, L L^T)``
   (:func:`scipy.linalg.solve_discrete_lyapunov`); within the interval it is
   ``exp(A s) P exp(A s)^T``, evaluated at ``phases`` points. The sensor rms ``sigma_i``
   is the largest of them, the sensor velocity rms ``sigma'_i`` the one after the kick.
3. Rice's formula for a stationary Gaussian process (Rice 1945; Crandall & Mark ch. 4):
   the mean rate of crossings of ``|w_i| = a`` is ``2 nu_i exp(-a^2 / (2 sigma_i^2))``
   with ``nu_i = sigma'_i / (2 pi sigma_i)``. The Poisson approximation and a union bound
   over the sensors give the exceedance probability ``p_e <= sum_i 2 nu_i T_e exp(-a^2 /
   (2 sigma_i^2))`` (conservative: the kicks' broadband velocity raises ``nu_i``, and the
   crossings of a narrow-band response come in clumps, fewer than Poisson).
4. ``lambda_s(T)`` is found by bisection on ``p_e(T, lambda) = p`` below the boundary (an
   unstable ``Phi`` is ``p_e = inf``), at the nodes of the flutter table refined to 1 C
   (the table's own linear interpolation is off by about as much as the margin), capped by
   the table, and is linear in ``T`` between nodes.

With the defaults (``a = 0.1 h``, ``p = 1e-3``, 4 s, three sensors) the required sensor
rms is about ``a / 5.6 = 0.018 h``; the rule is then 0.3-0.7 % below ``lambda_cr`` on the
default panel (the *damped margin* ``m(T) = lambda_cr / lambda_s - 1``,
:attr:`SafetyTable.margin`): the response is small until the last per cent before the
boundary, where the aerodynamic damping of the merging pair vanishes
(docs/benchmark.md, section 8, has the numbers and the oracle under the rule).

What it assumes: the response quasi-stationary (the variance relaxes in ``1/(2 alpha)``,
tens of ms on the rule, against the seconds over which ``T`` and ``lambda`` change), the
linearisation (the cubic stiffness only lowers the amplitude below the boundary), the
excitation white between kicks (``correlation = 0``; a correlated excitation is not
covered and raises :class:`~solver.errors.SmahcInputError`).
"""

from __future__ import annotations

import bisect
import hashlib
import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from solver.errors import SmahcInputError, real_number

__all__ = ["FORMAT_VERSION", "SafetyRule", "SafetyTable", "cached_excited_boundary",
           "exceedance_probability", "excited_boundary", "kicked_covariance",
           "stationary_response"]

#: version of :func:`excited_boundary`'s numbers and of the cache file (bump on a change)
FORMAT_VERSION = 1


@dataclass(frozen=True)
class SafetyRule:
    """Parameters of the rule (module docstring).

    Attributes
    ----------
    amplitude_threshold : float
        ``a``: the score's threshold on the sensor amplitude about the static state (units
        of ``h``; :class:`agents.evaluate.Criteria`'s default 0.1).
    exceedance : float
        ``p``: allowed probability of exceeding ``a`` over the exposure, in (0, 1).
    exposure : float or None
        ``T_e`` (s); None: the episode's duration.
    phases : int
        Points per control interval at which the covariance is evaluated (>= 1).
    """

    amplitude_threshold: float = 0.1
    exceedance: float = 1e-3
    exposure: float | None = None
    phases: int = 8

    def __post_init__(self):
        real_number("safety.amplitude_threshold", self.amplitude_threshold, positive=True)
        p = real_number("safety.exceedance", self.exceedance, positive=True)
        if not p < 1.0:
            raise SmahcInputError("safety.exceedance", f"must be in (0, 1) (got {p:g})")
        if self.exposure is not None:
            real_number("safety.exposure", self.exposure, positive=True)
        if isinstance(self.phases, bool) or not isinstance(self.phases, int) or self.phases < 1:
            raise SmahcInputError("safety.phases", f"must be an integer >= 1 (got "
                                  f"{self.phases!r})")


@dataclass(frozen=True, eq=False)
class SafetyTable:
    """``lambda_s(T)`` on the flutter table's grid (arrays read-only).

    Attributes
    ----------
    T : ndarray, shape (n,)
        Temperatures (deg C): the flutter table's nodes, refined
        (:func:`excited_boundary`).
    lambda_s : ndarray, shape (n,)
        The excited boundary (NaN where the table has none, 0 where it is 0).
    lambda_cr : ndarray, shape (n,)
        The flutter table's boundary (interpolated at the refined nodes).
    probability : ndarray, shape (n,)
        ``p_e`` at ``lambda_s`` (<= the rule's ``exceedance``).
    iterations : ndarray of int, shape (n,)
        Bisection steps per node.
    converged : bool
        Every finite node bracketed and bisected to ``tol``.
    rule : SafetyRule
    exposure : float
        ``T_e`` used (s).
    tol : float
        Bisection tolerance, relative in ``lambda``.
    """

    T: np.ndarray
    lambda_s: np.ndarray
    lambda_cr: np.ndarray
    probability: np.ndarray
    iterations: np.ndarray
    converged: bool
    rule: SafetyRule
    exposure: float
    tol: float

    def __post_init__(self):
        for name in ("T", "lambda_s", "lambda_cr", "probability", "iterations"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "_Tl", self.T.tolist())
        object.__setattr__(self, "_ll", self.lambda_s.tolist())

    @property
    def margin(self) -> np.ndarray:
        """``m(T) = lambda_cr / lambda_s - 1`` at the nodes (the damped margin)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.lambda_cr / self.lambda_s - 1.0

    def __call__(self, T) -> np.ndarray:
        """``lambda_s`` at ``T`` (deg C), linear between nodes, NaN outside (array)."""
        T = np.asarray(T, dtype=float)
        out = np.interp(T, self.T, self.lambda_s)
        return np.where((T < self.T[0]) | (T > self.T[-1]), np.nan, out)

    def at(self, T: float) -> float:
        """:meth:`__call__` for one float (no numpy: the environment's step)."""
        Tl = self._Tl
        if not Tl[0] <= T <= Tl[-1]:
            return math.nan
        i = bisect.bisect_right(Tl, T) - 1
        if i >= len(Tl) - 1:
            return self._ll[-1]
        s = (T - Tl[i]) / (Tl[i + 1] - Tl[i])
        return self._ll[i] + s * (self._ll[i + 1] - self._ll[i])

    def to_dict(self) -> dict:
        return {"T": self.T.tolist(), "lambda_s": self.lambda_s.tolist(),
                "lambda_cr": self.lambda_cr.tolist(), "margin": self.margin.tolist(),
                "probability": self.probability.tolist(),
                "iterations": self.iterations.tolist(), "converged": self.converged,
                "exposure": self.exposure, "tol": self.tol,
                "amplitude_threshold": self.rule.amplitude_threshold,
                "exceedance": self.rule.exceedance}


def _state_matrix(physics, dT: float, lam: float) -> np.ndarray:
    """``A`` (2N, 2N) of the linearised equations about the static state (step 1)."""
    rom = physics.rom
    M, Aq = physics.MA[0], physics.MA[1]
    n = M.shape[0]
    q, _ = physics.static_state(float(dT), float(lam))
    K = np.linalg.solve(M, rom.tangent(q, float(dT)) + lam * Aq)
    c = math.sqrt(max(lam, 0.0) * rom.mu_over_M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -K
    A[n:, n:] = -c * np.eye(n)
    return A


def kicked_covariance(A: np.ndarray, L: np.ndarray, S: np.ndarray, dtau: float,
                      phases: int = 8):
    """Stationary sensor rms of ``x' = A x`` kicked by ``(0, L xi_k)`` every ``dtau`` (step 2).

    Parameters
    ----------
    A : ndarray, shape (2N, 2N)
        State matrix of ``x = (q, q')``.
    L : ndarray, shape (N, N)
        Kick factor.
    S : ndarray, shape (n_s, N)
        Output map of ``q``.
    dtau : float
        Kick interval (the time unit of ``A``).
    phases : int
        Points per interval at which the displacement covariance is evaluated.

    Returns
    -------
    sigma, sigma_v : ndarray, shape (n_s,) or None
        rms of ``S q`` (largest over the phases) and of ``S q'`` right after the kick; None
        when ``exp(A dtau)`` is not stable (spectral radius >= 1).
    """
    from scipy.linalg import expm, solve_discrete_lyapunov

    n = A.shape[0] // 2
    Phi = expm(A * dtau)
    if np.max(np.abs(np.linalg.eigvals(Phi))) >= 1.0 - 1e-12:
        return None, None
    G = np.zeros_like(A)
    G[n:, n:] = L @ L.T
    P = solve_discrete_lyapunov(Phi, G)
    Es = expm(A * (dtau / phases))
    sig2 = np.einsum("ij,jk,ik->i", S, P[:n, :n], S)
    sv2 = np.einsum("ij,jk,ik->i", S, P[n:, n:], S)
    Pk = P
    for _ in range(1, phases):
        Pk = Es @ Pk @ Es.T
        sig2 = np.maximum(sig2, np.einsum("ij,jk,ik->i", S, Pk[:n, :n], S))
    return np.sqrt(np.maximum(sig2, 0.0)), np.sqrt(np.maximum(sv2, 0.0))


def stationary_response(physics, dT: float, lam: float, S: np.ndarray, L: np.ndarray,
                        dtau: float, phases: int = 8):
    """Stationary sensor response of the panel at ``(dT, lam)`` to the kicks (steps 1-2):
    :func:`kicked_covariance` of the linearisation about the static state.

    Parameters
    ----------
    physics : smahc_env.physics.PanelPhysics
    dT, lam : float
        Temperature rise (deg C) and ``lambda``.
    S : ndarray, shape (n_s, N)
        ``w/h`` at the sensors per unit ``q``.
    L : ndarray, shape (N, N)
        Kick factor (``(dw/dtau)/h`` per unit normal draw).
    dtau : float
        Control interval in ``tau = omega0 t``.
    phases : int

    Returns
    -------
    sigma, sigma_v : ndarray, shape (n_s,) or None
        As :func:`kicked_covariance`.
    """
    return kicked_covariance(_state_matrix(physics, dT, lam), L, S, dtau, phases)


def exceedance_probability(sigma, sigma_v, threshold: float, exposure_tau: float) -> float:
    """``sum_i 2 nu_i T_e exp(-a^2 / (2 sigma_i^2))`` (step 3; ``T_e`` in ``tau`` units);
    inf for an unstable response (``sigma`` None)."""
    if sigma is None:
        return math.inf
    s = np.asarray(sigma, dtype=float)
    ok = s > 0
    nu = np.asarray(sigma_v, dtype=float)[ok] / (2.0 * math.pi * s[ok])
    return float(np.sum(2.0 * nu * exposure_tau * np.exp(-threshold**2 / (2.0 * s[ok]**2))))


def refined_grid(dT, lam, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The table's nodes ``dT`` with every interval split into ``ceil(width / spacing)``
    equal parts, and ``lam`` interpolated linearly onto them (NaN next to a NaN node)."""
    dT = np.asarray(dT, dtype=float)
    lam = np.asarray(lam, dtype=float)
    pts, vals = [dT[:1]], [lam[:1]]
    for i in range(dT.size - 1):
        m = max(1, int(math.ceil((dT[i + 1] - dT[i]) / spacing - 1e-9)))
        s = np.arange(1, m + 1) / m
        pts.append(dT[i] + s * (dT[i + 1] - dT[i]))
        v = lam[i] + s * (lam[i + 1] - lam[i])
        if not (math.isfinite(lam[i]) and math.isfinite(lam[i + 1])):
            v = np.where(s == 1.0, lam[i + 1], np.nan)
        vals.append(v)
    return np.concatenate(pts), np.concatenate(vals)


def excited_boundary(physics, S: np.ndarray, L: np.ndarray, control_dt: float,
                     episode_time: float, rule: SafetyRule | None = None, *,
                     tol: float = 1e-6, lower: float = 0.9, spacing: float = 1.0
                     ) -> SafetyTable:
    """``lambda_s(T)`` on the nodes of ``physics.table`` refined to ``spacing`` (module
    docstring, step 4).

    The flutter table is linear between its nodes (2.5 C apart by default; 10 C on the
    tests' panel), and its interpolation error (about 0.1 % on the default panel) is of the
    order of the rule's margin, so the rule is computed from the reduced-order model at
    nodes at most ``spacing`` apart, and capped by the interpolated table
    (``lambda_s <= lambda_cr``).

    Parameters
    ----------
    physics : smahc_env.physics.PanelPhysics
    S, L : ndarray
        Sensor map (n_s, N) and kick factor (N, N) of the panel.
    control_dt, episode_time : float
        Kick interval and default exposure (s).
    rule : SafetyRule, optional
    tol : float
        Relative bisection tolerance on ``lambda``.
    spacing : float
        Largest distance between the rule's nodes (deg C).
    lower : float
        The bracket's lower end, ``lower * lambda_cr`` (its ``p_e`` must be below ``p``;
        otherwise the node is not converged and takes ``lower * lambda_cr``).
    """
    rule = SafetyRule() if rule is None else rule
    tab = physics.table
    rom = physics.rom
    dtau = rom.omega0 * float(control_dt)
    Te = float(episode_time if rule.exposure is None else rule.exposure)
    Te_tau = rom.omega0 * Te
    a, p = rule.amplitude_threshold, rule.exceedance
    dTs, lcr = refined_grid(tab.dT, tab.lambda_cr, float(spacing))
    ls = lcr.copy()
    prob = np.full(lcr.size, math.nan)
    its = np.zeros(lcr.size, dtype=np.int64)
    ok_all = True

    def pe(dT, lam):
        s, sv = stationary_response(physics, dT, lam, S, L, dtau, rule.phases)
        return exceedance_probability(s, sv, a, Te_tau)

    for i, dT in enumerate(dTs):
        hi = lcr[i]
        if not (math.isfinite(hi) and hi > 0):
            continue
        p_hi = pe(dT, hi)
        if p_hi <= p:  # the boundary itself is quiet enough (not expected)
            ls[i], prob[i] = hi, p_hi
            continue
        lo = lower * hi
        p_lo = pe(dT, lo)
        if p_lo > p:
            ok_all = False
            ls[i], prob[i] = lo, p_lo
            continue
        k = 0
        while hi - lo > tol * lcr[i] and k < 100:
            mid = 0.5 * (lo + hi)
            pm = pe(dT, mid)
            if pm <= p:
                lo, p_lo = mid, pm
            else:
                hi = mid
            k += 1
        ls[i], prob[i], its[i] = lo, p_lo, k
    return SafetyTable(T=float(tab.T_ref) + dTs, lambda_s=ls, lambda_cr=lcr,
                       probability=prob, iterations=its, converged=ok_all, rule=rule,
                       exposure=Te, tol=float(tol))


def _key(physics, S, L, control_dt, episode_time, rule, tol, spacing) -> str:
    """sha256 of everything :func:`excited_boundary` reads (the ROM's arrays, the table,
    the sensors and kicks, the intervals, the rule, the options, :data:`FORMAT_VERSION`)."""
    h = hashlib.sha256()
    rom = physics.rom
    for a in (physics.K1g, physics.r0g, physics.Kstg, physics.Kbg, physics.pq, physics.MA,
              physics.T_grid, rom.K2, rom.K3, np.asarray(S), np.asarray(L),
              np.asarray(physics.table.dT), np.asarray(physics.table.lambda_cr)):
        h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    meta = {"omega0": rom.omega0, "mu": rom.mu_over_M, "T_ref": physics.table.T_ref,
            "control_dt": float(control_dt), "episode_time": float(episode_time),
            "rule": asdict(rule), "tol": float(tol), "spacing": float(spacing),
            "format": FORMAT_VERSION}
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()


def cached_excited_boundary(physics, S, L, control_dt: float, episode_time: float,
                            rule: SafetyRule | None = None, *, cache=True, tol: float = 1e-6,
                            spacing: float = 1.0) -> SafetyTable:
    """:func:`excited_boundary`, kept on disk beside the flutter tables
    (:func:`smahc_env.flutter_table.table_cache_dir`: ``cache`` a directory, True the
    default one, False none) as ``safety-<key>.json`` (written atomically; a file that does
    not parse or has another key is recomputed)."""
    from solver.io import write_atomic

    from .flutter_table import table_cache_dir

    rule = SafetyRule() if rule is None else rule
    if cache is False or cache is None:
        return excited_boundary(physics, S, L, control_dt, episode_time, rule, tol=tol,
                                spacing=spacing)
    key = _key(physics, S, L, control_dt, episode_time, rule, tol, spacing)
    d = table_cache_dir(None if cache is True else cache)
    path = d / f"safety-{key}.json"
    try:
        data = json.loads(path.read_text())
        if data.get("key") == key:
            return SafetyTable(T=np.array(data["T"]), lambda_s=np.array(data["lambda_s"]),
                               lambda_cr=np.array(data["lambda_cr"]),
                               probability=np.array(data["probability"]),
                               iterations=np.array(data["iterations"], dtype=np.int64),
                               converged=bool(data["converged"]), rule=rule,
                               exposure=float(data["exposure"]), tol=float(data["tol"]))
    except (OSError, ValueError, KeyError, TypeError):
        pass
    st = excited_boundary(physics, S, L, control_dt, episode_time, rule, tol=tol,
                          spacing=spacing)
    try:
        d.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"key": key, **st.to_dict()}))
    except OSError:  # a read-only cache: the table is still returned
        pass
    return st
