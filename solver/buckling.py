"""Linear analyses at a temperature: prestressed modes and thermal buckling.

* :func:`prebuckling_state`: the membrane state of a flat panel at ``dT`` with
  ``W_b = 0`` (``f_m = 0`` solved exactly; it is linear in ``W_m`` there).
* :func:`buckling_temperature`: the smallest ``dT`` at which the membrane-condensed
  tangent ``Kbar(dT)`` of the flat prebuckled state becomes singular. With
  temperature-dependent properties ``Kbar`` is not linear in ``dT``, so the root of
  its lowest eigenvalue is bracketed and found by Brent's method.
* :func:`natural_modes`: in-vacuo frequencies and modes about a static state,
  ``Kbar phi = omega^2 M_b phi`` (thermal and recovery prestress, and the static
  deflection, enter through ``K_tan``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from .model import PanelModel, internal_force
from .static import condensed_tangent


@dataclass(frozen=True)
class BucklingResult:
    """Linear thermal buckling of a flat panel.

    Attributes
    ----------
    dT_cr : float
        Critical temperature rise (deg C); NaN when not found.
    converged : bool
    iterations : int
        Evaluations of the lowest eigenvalue.
    xtol : float
        Absolute tolerance on ``dT_cr`` (deg C).
    mode : ndarray, shape (n_b,)
        Buckling mode (bending DOFs), ``max|w| = 1``.
    message : str
    """

    dT_cr: float
    converged: bool
    iterations: int
    xtol: float
    mode: np.ndarray
    message: str


@dataclass(frozen=True)
class ModalResult:
    """Natural frequencies and modes about a state.

    Attributes
    ----------
    omega : ndarray, shape (k,)
        Circular frequencies (rad/s); NaN for an unstable (negative) eigenvalue.
    omega_nondim : ndarray, shape (k,)
        ``omega a^2 sqrt(rho h / D110)`` (= ``omega / omega0``).
    eigenvalues : ndarray, shape (k,)
        ``omega^2`` (1/s^2), negative when the state is unstable.
    shapes : ndarray, shape (n_b, k)
        Mode shapes (bending DOFs), mass-normalised: ``phi' M_b phi = 1``.
    dT : float
    """

    omega: np.ndarray
    omega_nondim: np.ndarray
    eigenvalues: np.ndarray
    shapes: np.ndarray
    dT: float

    @property
    def omega_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)


def prebuckling_state(model: PanelModel, dT: float) -> np.ndarray:
    """Free DOF vector of the flat membrane state at ``dT`` (``W_b = 0``)."""
    W = model.zeros()
    f, K = internal_force(model, W, dT)
    nb = model.n_b
    if model.n_m:
        Kmm = K[nb:, nb:].toarray()
        W[nb:] = -sla.solve(Kmm, f[nb:], assume_a="pos")
    return W


def _lowest_eig(model, W, dT, k=1):
    _, K = internal_force(model, W, dT)
    Kbar = condensed_tangent(model, K)
    Kbar = 0.5 * (Kbar + Kbar.T)
    return sla.eigh(Kbar, model.M_b.toarray(), subset_by_index=[0, k - 1], check_finite=False)


def buckling_temperature(model: PanelModel, *, dT_max: float = 1000.0, xtol: float = 1e-4
                         ) -> BucklingResult:
    """Linear thermal buckling temperature rise of a flat panel.

    Parameters
    ----------
    model : PanelModel
        A flat panel (``H = 0``) whose flat state is an equilibrium (no thermal
        moment: symmetric laminate).
    dT_max : float
        Search limit (deg C).
    xtol : float
        Absolute tolerance on ``dT_cr`` (deg C).

    Returns
    -------
    BucklingResult

    Raises
    ------
    ValueError
        For a curved panel (no bifurcation: it deflects from the first degree of
        heating) or a panel with a thermal bending load.
    """
    if not model.is_flat:
        raise ValueError("buckle: the panel is curved (H_over_h > 0); a curved panel has no "
                         "distinct buckling temperature: use the static path instead")
    count = [0]

    def kmin(dT):
        count[0] += 1
        W = prebuckling_state(model, dT)
        return float(_lowest_eig(model, W, dT)[0][0])

    W1 = prebuckling_state(model, 1.0)
    f1, _ = internal_force(model, W1, 1.0, tangent=False)
    scale = np.max(np.abs(f1[: model.n_b] * model.dof_scale[: model.n_b]))
    ref = model.D110 * model.h**2 / model.a**2
    if scale > 1e-8 * ref:
        raise ValueError("buckle: the flat state is not an equilibrium (thermal or recovery "
                         "moment, e.g. an unsymmetric layup): there is no bifurcation buckling")
    k0 = kmin(0.0)
    lo, klo = 0.0, k0
    hi = None
    step = 10.0
    dT = 0.0
    while dT < dT_max:
        dT = min(dT + step, dT_max)
        kd = kmin(dT)
        if kd <= 0:
            hi = dT
            break
        # secant estimate of the root to grow the step
        slope = (kd - klo) / (dT - lo)
        lo, klo = dT, kd
        if slope < 0:
            step = float(np.clip(-kd / slope * 1.2, 1.0, 200.0))
        else:
            step = min(2 * step, 200.0)
    if hi is None:
        return BucklingResult(float("nan"), False, count[0], xtol, np.full(model.n_b, np.nan),
                              f"no buckling below dT = {dT_max:g} C")
    root = brentq(kmin, lo, hi, xtol=xtol)
    W = prebuckling_state(model, root)
    _, v = _lowest_eig(model, W, root)
    mode = v[:, 0]
    wn = model.nodal_deflection(np.concatenate([mode, np.zeros(model.n_m)])).ravel()
    mode = mode / wn[np.argmax(np.abs(wn))]
    return BucklingResult(float(root), True, count[0], xtol, mode, "converged (brentq)")


def natural_modes(model: PanelModel, dT: float, W: np.ndarray | None = None, n: int = 6
                  ) -> ModalResult:
    """In-vacuo natural frequencies and modes about the state ``W`` at ``dT``.

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise (deg C): sets ``A, D`` and the thermal and recovery prestress.
    W : ndarray, shape (n,), optional
        Static state to linearise about (default: the flat prebuckling state for
        a flat panel, the undeformed shape for a curved one; pass the static
        state from :func:`solver.static.static_path` for a heated curved panel
        or a postbuckled plate).
    n : int
        Number of modes.

    Returns
    -------
    ModalResult
    """
    if W is None:
        W = prebuckling_state(model, dT) if model.is_flat else model.zeros()
    if not np.all(np.isfinite(W)):
        raise ValueError("natural_modes: the state W is not finite (a failed static solve?)")
    n = int(min(n, model.n_b))
    ev, vec = _lowest_eig(model, W, dT, n)
    omega = np.sqrt(np.where(ev > 0, ev, np.nan))
    return ModalResult(omega, omega / model.omega0, ev, vec, float(dT))
