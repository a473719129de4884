"""Sweeps: eigenvalues over ``lambda`` (Fig. 9) and the boundary over temperature (Figs. 10-11).

Contract: :func:`flutter_sweep` returns a :class:`FlutterSweep` (eigenvalues tracked by
eigenvector continuity, MAC assignment, growth rates and static states at each
``lambda``); :func:`boundary_over_temperature` returns one :class:`FlutterResult` per
temperature, each temperature's ``lambda = 0`` state continued from the previous one.

Why a module: both are loops over one of the two parameters around the single-point
solvers; the figures and the flutter table are built on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..errors import SmahcInputError
from ..flutter_kernels import blas_threads
from ..model import PanelModel
from ..static import static_path
from .aeroelastic import EIG_METHODS, _full_eigs, _mac, _mass_dense, aero_damping, growth_rates
from .aerostatic import _is_postbuckled, _StaticTracker, _wmax_over_h, initial_static_state
from .boundary import flutter_boundary
from .criteria import _KEYS, CRITERIA, FlutterResult, indicators


# ----------------------------------------------------------------------------- sweep
@dataclass(frozen=True)
class FlutterSweep:
    """Eigenvalues over a ``lambda`` sweep with modes tracked by eigenvector continuity.

    Attributes
    ----------
    dT : float
    lam : ndarray, shape (m,)
    kbar : ndarray of complex, shape (m, k)
        Tracked eigenvalues ``kappa/omega0^2``: column ``j`` follows one mode (MAC
        assignment between consecutive ``lambda``); NaN after a failed static state.
    growth : ndarray, shape (m, k)
        ``Re(Omega)/omega0`` of the less stable root (V-g style damping).
    frequency : ndarray, shape (m, k)
        ``Im(Omega)/omega0`` of that root.
    g_a : ndarray, shape (m,)
    wmax_over_h : ndarray, shape (m,)
        Signed aerostatic deflection.
    static_states : tuple of ndarray or None
        ``W_s`` at each ``lambda``.
    log : tuple of str
    mac : ndarray, shape (m, k)
        MAC of each tracked mode with itself at the previous ``lambda`` (NaN at the first
        point and after a failure).
    """

    dT: float
    lam: np.ndarray
    kbar: np.ndarray
    growth: np.ndarray
    frequency: np.ndarray
    g_a: np.ndarray
    wmax_over_h: np.ndarray
    static_states: tuple
    log: tuple
    mac: np.ndarray = field(default=None)


def flutter_sweep(model: PanelModel, dT: float, lams, *, n_modes: int = 6,
                  W0: np.ndarray | None = None, progress=None,
                  method: str = "auto") -> FlutterSweep:
    """Eigenvalues, tracked modes and static states over a ``lambda`` sweep (Fig. 9).

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise (deg C).
    lams : array_like, shape (m,)
        Increasing ``lambda`` values (start at 0 for a continuation from rest).
    n_modes : int
        Modes tracked.
    W0 : ndarray, optional
        Static state at the first ``lambda``.
    progress : callable, optional
        Called with the number of points done.
    method : {"auto", "dense", "arnoldi"}
        Full eigensolver.

    Returns
    -------
    FlutterSweep
    """
    lams = np.asarray(lams, dtype=float).ravel()
    if lams.size == 0 or not np.all(np.isfinite(lams)) or np.any(np.diff(lams) <= 0):
        raise SmahcInputError("lams", "must be a non-empty, strictly increasing array of "
                              "finite numbers")
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise SmahcInputError("n_modes", f"must be a positive integer (got {n_modes!r})")
    if method not in EIG_METHODS:
        raise SmahcInputError("method", f"must be one of {EIG_METHODS} (got {method!r})")
    with blas_threads(1):
        return _flutter_sweep(model, float(dT), lams, int(n_modes), W0, progress, method)


def _flutter_sweep(model, dT, lams, n_modes, W0, progress, method) -> FlutterSweep:
    log: list[str] = []
    if W0 is None:
        W0, _ = initial_static_state(model, dT, log)
    m = len(lams)
    kb = np.full((m, n_modes), np.nan + 0j)
    macs = np.full((m, n_modes), np.nan)
    states: list = [None] * m
    wmax = np.full(m, np.nan)
    Mb = _mass_dense(model)
    prev_vecs = None
    nk = min(n_modes + 4, model.n_b)
    if W0 is not None:
        def stable(W, lam):
            k = _full_eigs(tracker.linearisation(W), lam, nk, method)
            r = indicators(k, lam, aero_damping(model, lam), n_modes)
            bad = [key for key in _KEYS if r.flag(key)]
            why = f"lowest kbar {np.array2string(r.kbar[:3], precision=4)}"
            return (not bad), (why if not bad else f"{', '.join(bad)}; {why}")

        tracker = _StaticTracker(model, dT, W0, log, lam0=float(lams[0]), stable=stable)
        for i, lam in enumerate(lams):
            W = tracker.state(lam)
            if W is None:
                log.append(f"sweep stopped: no aerostatic state at lambda = {lam:.4g}")
                break
            k, phi = _full_eigs(tracker.linearisation(W), lam, nk, method, vectors=True)
            if prev_vecs is None:
                order = np.arange(n_modes)
            else:
                mac = _mac(prev_vecs, phi, Mb)
                _, order = linear_sum_assignment(1.0 - mac)
                macs[i] = mac[np.arange(n_modes), order]
            kb[i] = k[order]
            prev_vecs = phi[:, order]
            states[i] = W
            wmax[i] = _wmax_over_h(model, W)
            if progress is not None:
                progress(i + 1)
    g = np.array([aero_damping(model, lam) for lam in lams])
    growth = np.full(kb.shape, np.nan)
    freq = np.full(kb.shape, np.nan)
    for i in range(m):
        if np.all(np.isfinite(kb[i].real)):
            growth[i], freq[i] = growth_rates(kb[i], g[i])
    return FlutterSweep(float(dT), lams, kb, growth, freq, g, wmax, tuple(states), tuple(log),
                        macs)


# ----------------------------------------------------------------------------- over dT
def boundary_over_temperature(model: PanelModel, dTs, *, criterion: str = "coalescence",
                              progress=None, **kwargs) -> list[FlutterResult]:
    """``lambda_cr(dT)`` with a status for every temperature (Figs. 10-11).

    Each temperature's static state at ``lambda = 0`` is continued from the previous
    temperature's (steps of at most 5 C), so the postbuckled branch is kept along the
    sweep; a temperature whose static state does not converge is reported
    ``static_not_converged`` and the next one continues from the last converged state.

    Parameters
    ----------
    model : PanelModel
    dTs : array_like, shape (m,)
        Temperature rises (deg C), in continuation order.
    criterion : {"coalescence", "damped"}
    progress : callable, optional
        Called with the number of temperatures done.
    **kwargs
        Passed to :func:`flutter_boundary`.

    Returns
    -------
    list of FlutterResult
    """
    if criterion not in CRITERIA:
        raise SmahcInputError("criterion", f"must be one of {CRITERIA} (got {criterion!r})")
    dTs = np.asarray(dTs, dtype=float).ravel()
    if not np.all(np.isfinite(dTs)):
        raise SmahcInputError("dTs", "must be finite numbers")
    out = []
    W = None
    prev_dT = 0.0
    with blas_threads(1):
        for i, dT in enumerate(dTs):
            values = np.linspace(prev_dT, dT, max(1, int(np.ceil(abs(dT - prev_dT) / 5.0))) + 1)
            path = static_path(model, values, "dT", W0=W)
            st = path.states[-1]
            if st.converged:
                W, prev_dT = st.W, float(dT)
                r = flutter_boundary(model, float(dT), criterion=criterion, W0=st.W, **kwargs)
                if _is_postbuckled(model, W) and r.status == "flutter":
                    r = replace(r, status="flutter_postbuckled")
            else:
                nan = float("nan")
                r = FlutterResult(float(dT), nan, nan, nan, nan, nan, None,
                                  "static_not_converged", criterion,
                                  float(kwargs.get("tol", 0.1)), int(kwargs.get("n_modes", 6)),
                                  0, tuple(path.log) + ("static state at lambda = 0 did not "
                                                        "converge",))
            out.append(r)
            if progress is not None:
                progress(i + 1)
    return out
