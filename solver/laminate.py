"""Classical laminate stiffness and thermal / recovery resultants, pure functions of T.

Formulation sec. 2 (paper Eqs. 5-6):
``N = A eps0 + B kappa - N_T + N_r``, ``M = B eps0 + D kappa - M_T + M_r``, with vectors
ordered ``(x, y, xy)`` and the engineering shear strain ``gamma_xy = u,y + v,x``.

- ``A, B, D = sum_k Qbar_k(T) * (dz, z dz, z^2 dz)`` integrated over ply ``k``, with the
  properties at the current temperature ``T`` (hybrid lamina with ``E_s(T)`` if SMA).
- Thermal resultants are integrals over temperature (the paper's Ref. 9):
  ``N_T(T) = sum_k int_{z_k}^{z_k+1} int_{T_ref}^{T} Qbar_k(tau) alpha_k(tau) dtau dz``,
  ``M_T`` with ``z dz``; computed with Gauss-Legendre quadrature in ``tau`` (6 points per
  segment, segments of at most 25 C, split at the Nitinol modulus table's knots for the
  hybrid lamina so that each segment sees one PCHIP cubic piece: converged to round-off for
  Table 1's smooth dependence and for the PCHIP-based hybrid).
- SMA hybrid panels (``V_s = sma.volume_fraction``, ``V_m = 1 - V_s``):

  * ``T < A_s`` ("martensite"): the hybrid lamina's ordinary thermal resultants, ``N_r = 0``.
  * ``T >= A_s`` ("austenite"): only the host composite expands,
    ``N_T = V_m sum_k int int Qbar_m,k(tau) alpha_m,k(tau) dtau dz``, and the restrained
    fibres add the tension ``N_r = V_s sum_k int sigma_r(T) {c^2, s^2, s c} dz``
    (``M_r`` with ``z dz``; ``c = cos theta_k``, ``s = sin theta_k``). ``sigma_r(T)`` is
    the table's heating curve unless the configuration gives the recovery-stress state
    ``sma.sigma_r`` (a constant, e.g. the fibres' state on cooling from :mod:`solver.sma`).

  ``N_T`` jumps at ``T = A_s``: that is the paper's model (Eq. 5), kept as is. Solvers that
  march in temperature must not difference ``N_T`` across ``A_s``.

Symbols
-------
=========  ================================================  =========
symbol     meaning                                           unit
=========  ================================================  =========
Q, Qbar    reduced / transformed reduced lamina stiffness    Pa
A, B, D    extension, coupling, bending stiffness            N/m, N, N m
N_T, M_T   thermal force / moment resultants                 N/m, N
N_r, M_r   SMA recovery force / moment resultants            N/m, N
theta_k    ply angle (x to fibre, counterclockwise)          rad
z_k        ply interface coordinates, ``z_0 = -h/2``         m
rho_h      mass per unit area ``sum_k rho_k t_k``            kg/m^2
D110       reference bending stiffness (see :func:`d110`)    N m
omega_0    ``sqrt(D110 / (rho_h a^4))``                      rad/s
=========  ================================================  =========
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from solver.config import PanelConfig
from solver.errors import SmahcInputError
from solver.materials import (
    PlyProperties,
    hybrid_ply_properties,
    ply_properties,
    recovery_stress,
)

__all__ = [
    "LaminateState",
    "laminate_state",
    "d110",
    "reference_frequency",
    "reduced_stiffness",
    "transformed_stiffness",
    "thermal_expansion_vector",
    "ply_interfaces",
]

#: Gauss-Legendre points per temperature segment.
_N_GAUSS_TAU = 6
#: Longest temperature segment of the quadrature (degC).
_MAX_SEGMENT = 25.0
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_N_GAUSS_TAU)


@dataclass(frozen=True, slots=True)
class LaminateState:
    """Laminate stiffness and resultants at one temperature.

    Attributes
    ----------
    T : float
        Temperature (degC).
    dT : float
        ``T - T_ref`` (degC).
    A : ndarray, shape (3, 3)
        Extensional stiffness (N/m).
    B : ndarray, shape (3, 3)
        Extension-bending coupling (N).
    D : ndarray, shape (3, 3)
        Bending stiffness (N m).
    N_T : ndarray, shape (3,)
        Thermal force resultant ``(x, y, xy)`` (N/m), enters as ``N = ... - N_T``.
    M_T : ndarray, shape (3,)
        Thermal moment resultant (N).
    N_r : ndarray, shape (3,)
        SMA recovery force resultant (N/m, tension positive), enters as ``N = ... + N_r``.
    M_r : ndarray, shape (3,)
        SMA recovery moment resultant (N).
    rho_h : float
        Mass per unit area including the SMA fibres (kg/m^2).
    h : float
        Thickness (m).
    D110 : float
        Reference bending stiffness (N m), :func:`d110`.
    regime : str
        ``"composite"`` (no SMA), ``"martensite"`` (``T < A_s``) or ``"austenite"``.
    Qbar : ndarray, shape (n_plies, 3, 3)
        Transformed reduced stiffness of each ply at ``T`` (Pa).
    z : ndarray, shape (n_plies + 1,)
        Ply interface coordinates, bottom to top (m).
    """

    T: float
    dT: float
    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    N_T: np.ndarray
    M_T: np.ndarray
    N_r: np.ndarray
    M_r: np.ndarray
    rho_h: float
    h: float
    D110: float
    regime: str
    Qbar: np.ndarray
    z: np.ndarray


# --------------------------------------------------------------------------------------
# Small pure kernels
# --------------------------------------------------------------------------------------
def reduced_stiffness(props: PlyProperties) -> np.ndarray:
    """Reduced (plane-stress) stiffness ``Q`` in the lamina axes.

    ``Q11 = E1 / (1 - nu12 nu21)``, ``Q22 = E2 / (1 - nu12 nu21)``,
    ``Q12 = nu12 E2 / (1 - nu12 nu21)``, ``Q66 = G12``, ``nu21 = nu12 E2 / E1``.

    Parameters
    ----------
    props : PlyProperties
        Scalars or arrays of shape ``S``.

    Returns
    -------
    ndarray, shape S + (3, 3)
        ``Q`` (Pa), engineering shear strain.
    """
    E1, E2, G12, nu12 = (np.asarray(x, dtype=float) for x in (props.E1, props.E2, props.G12,
                                                                props.nu12))
    den = 1.0 - nu12 * nu12 * E2 / E1
    Q = np.zeros(np.broadcast(E1, E2, G12, nu12).shape + (3, 3))
    Q[..., 0, 0] = E1 / den
    Q[..., 1, 1] = E2 / den
    Q[..., 0, 1] = Q[..., 1, 0] = nu12 * E2 / den
    Q[..., 2, 2] = G12
    return Q


def transformed_stiffness(Q: np.ndarray, theta) -> np.ndarray:
    """Transformed reduced stiffness ``Qbar`` of plies at angles `theta`.

    Parameters
    ----------
    Q : ndarray, shape S + (3, 3)
        Reduced stiffness in the lamina axes (Pa).
    theta : float or ndarray, shape broadcastable with S
        Ply angle (rad), from ``x`` to the fibre direction, counterclockwise.

    Returns
    -------
    ndarray, shape broadcast(S, theta) + (3, 3)
        ``Qbar`` (Pa) in ``(x, y, xy)``, engineering shear strain (Jones, Eq. 2.85).
    """
    th = np.asarray(theta, dtype=float)
    c, s = np.cos(th), np.sin(th)
    c2, s2, cs = c * c, s * s, c * s
    Q11, Q22, Q12, Q66 = Q[..., 0, 0], Q[..., 1, 1], Q[..., 0, 1], Q[..., 2, 2]
    shape = np.broadcast(Q11, th).shape
    Qb = np.empty(shape + (3, 3))
    Qb[..., 0, 0] = Q11 * c2 * c2 + 2.0 * (Q12 + 2.0 * Q66) * s2 * c2 + Q22 * s2 * s2
    Qb[..., 1, 1] = Q11 * s2 * s2 + 2.0 * (Q12 + 2.0 * Q66) * s2 * c2 + Q22 * c2 * c2
    Qb[..., 0, 1] = Qb[..., 1, 0] = (Q11 + Q22 - 4.0 * Q66) * s2 * c2 + Q12 * (s2 * s2 + c2 * c2)
    Qb[..., 0, 2] = Qb[..., 2, 0] = (Q11 - Q12 - 2.0 * Q66) * cs * c2 + (
        Q12 - Q22 + 2.0 * Q66
    ) * cs * s2
    Qb[..., 1, 2] = Qb[..., 2, 1] = (Q11 - Q12 - 2.0 * Q66) * cs * s2 + (
        Q12 - Q22 + 2.0 * Q66
    ) * cs * c2
    Qb[..., 2, 2] = (Q11 + Q22 - 2.0 * Q12 - 2.0 * Q66) * s2 * c2 + Q66 * (s2 * s2 + c2 * c2)
    return Qb


def thermal_expansion_vector(alpha1, alpha2, theta) -> np.ndarray:
    """Expansion coefficients ``{alpha_x, alpha_y, alpha_xy}`` of plies at angles `theta`.

    ``alpha_x = alpha1 c^2 + alpha2 s^2``, ``alpha_y = alpha1 s^2 + alpha2 c^2``,
    ``alpha_xy = 2 (alpha1 - alpha2) s c`` (engineering shear).

    Parameters
    ----------
    alpha1, alpha2 : float or ndarray, shape S
        Lamina-axis coefficients (1/degC).
    theta : float or ndarray, broadcastable with S
        Ply angle (rad).

    Returns
    -------
    ndarray, shape broadcast(S, theta) + (3,)
    """
    th = np.asarray(theta, dtype=float)
    a1, a2 = np.asarray(alpha1, dtype=float), np.asarray(alpha2, dtype=float)
    c, s = np.cos(th), np.sin(th)
    return np.stack(
        np.broadcast_arrays(a1 * c * c + a2 * s * s, a1 * s * s + a2 * c * c,
                            2.0 * (a1 - a2) * s * c),
        axis=-1,
    )


def ply_interfaces(h: float, n_plies: int) -> np.ndarray:
    """Interface coordinates ``z_k = -h/2 + k h / n`` (m), shape ``(n_plies + 1,)``."""
    return -0.5 * h + h * np.arange(n_plies + 1) / n_plies


# --------------------------------------------------------------------------------------
# Laminate
# --------------------------------------------------------------------------------------
def _props(cfg: PanelConfig, T, hybrid: bool) -> PlyProperties:
    if hybrid:
        return hybrid_ply_properties(cfg.host_material, cfg.sma, T)
    return ply_properties(cfg.host_material, T)


def _tau_nodes(T0: float, T1: float, knots: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights for ``int_{T0}^{T1} f(tau) dtau`` (signed)."""
    if T1 == T0:
        return np.empty(0), np.empty(0)
    lo, hi = min(T0, T1), max(T0, T1)
    pts = {lo, hi}
    pts.update(k for k in knots if lo < k < hi)
    pts = sorted(pts)
    bounds = [pts[0]]
    for p in pts[1:]:
        n_sub = max(1, math.ceil((p - bounds[-1]) / _MAX_SEGMENT))
        bounds.extend(np.linspace(bounds[-1], p, n_sub + 1)[1:].tolist())
    b = np.asarray(bounds)
    mid, half = 0.5 * (b[1:] + b[:-1]), 0.5 * (b[1:] - b[:-1])
    tau = (mid[:, None] + half[:, None] * _GL_X[None, :]).ravel()
    w = (half[:, None] * _GL_W[None, :]).ravel()
    if T1 < T0:
        w = -w
    return tau, w


def _thermal_integral(cfg: PanelConfig, T: float, hybrid: bool, theta: np.ndarray) -> np.ndarray:
    """``int_{T_ref}^{T} Qbar_k(tau) alpha_k(tau) dtau`` per ply, shape (n_plies, 3) (N/m^2)."""
    knots = cfg.sma.modulus.T if (hybrid and cfg.sma is not None) else ()
    tau, w = _tau_nodes(cfg.T_ref, T, knots)
    if tau.size == 0:
        return np.zeros((theta.size, 3))
    p = _props(cfg, tau, hybrid)  # arrays (n_tau,)
    Q = reduced_stiffness(p)  # (n_tau, 3, 3)
    Qb = transformed_stiffness(Q[:, None], theta[None, :])  # (n_tau, n, 3, 3)
    al = thermal_expansion_vector(p.alpha1[:, None], p.alpha2[:, None], theta[None, :])
    f = np.einsum("tkij,tkj->tki", Qb, al)  # (n_tau, n, 3)
    return np.einsum("t,tki->ki", w, f)


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@functools.lru_cache(maxsize=8192)
def _laminate_state_cached(cfg: PanelConfig, T: float) -> LaminateState:
    h = cfg.panel.h
    theta = np.radians(np.asarray(cfg.laminate.layup, dtype=float))
    n = theta.size
    z = ply_interfaces(h, n)
    dz1 = z[1:] - z[:-1]
    dz2 = 0.5 * (z[1:] ** 2 - z[:-1] ** 2)
    dz3 = (z[1:] ** 3 - z[:-1] ** 3) / 3.0
    sma = cfg.sma
    hybrid = sma is not None

    p = _props(cfg, T, hybrid)
    Qb = transformed_stiffness(reduced_stiffness(p)[None], theta)  # (n, 3, 3)
    A = np.einsum("k,kij->ij", dz1, Qb)
    B = np.einsum("k,kij->ij", dz2, Qb)
    D = np.einsum("k,kij->ij", dz3, Qb)
    rho_h = float(p.rho) * h

    N_r = np.zeros(3)
    M_r = np.zeros(3)
    if sma is None:
        regime = "composite"
        I = _thermal_integral(cfg, T, hybrid=False, theta=theta)
    elif T < sma.A_s:
        regime = "martensite"
        I = _thermal_integral(cfg, T, hybrid=True, theta=theta)
    else:
        regime = "austenite"
        I = (1.0 - sma.volume_fraction) * _thermal_integral(cfg, T, hybrid=False, theta=theta)
        sig = (recovery_stress(T, sma.prestrain, sma.recovery) if sma.sigma_r is None
               else sma.sigma_r)  # the recovery-stress state, when the config gives one
        c, s = np.cos(theta), np.sin(theta)
        dirs = np.stack([c * c, s * s, s * c], axis=-1)  # (n, 3)
        N_r = sma.volume_fraction * sig * (dz1 @ dirs)
        M_r = sma.volume_fraction * sig * (dz2 @ dirs)
    N_T = dz1 @ I
    M_T = dz2 @ I
    _readonly(A, B, D, N_T, M_T, N_r, M_r, Qb, z)
    return LaminateState(
        T=T,
        dT=T - cfg.T_ref,
        A=A,
        B=B,
        D=D,
        N_T=N_T,
        M_T=M_T,
        N_r=N_r,
        M_r=M_r,
        rho_h=rho_h,
        h=h,
        D110=d110(cfg),
        regime=regime,
        Qbar=Qb,
        z=z,
    )


def laminate_state(config: PanelConfig, T: float) -> LaminateState:
    """Laminate stiffness and thermal / recovery resultants at temperature `T`.

    Parameters
    ----------
    config : PanelConfig
        Validated configuration (layup, host material, SMA, ``T_ref``).
    T : float
        Absolute temperature (degC), uniform over the panel.

    Returns
    -------
    LaminateState
        Arrays are read-only; results are cached on ``(config, T)``.

    Raises
    ------
    SmahcInputError
        If `T` is not a finite number, or the material law is extrapolated to a
        non-positive modulus.

    Notes
    -----
    See the module docstring for the regimes and the jump of ``N_T`` at ``A_s``.
    """
    if isinstance(T, bool) or not isinstance(T, int | float | np.floating | np.integer):
        raise SmahcInputError("T", f"must be a number in degC (got {T!r})")
    Tf = float(T)
    if not math.isfinite(Tf):
        raise SmahcInputError("T", f"must be finite (got {Tf})")
    return _laminate_state_cached(config, Tf)


@functools.lru_cache(maxsize=1024)
def d110(config: PanelConfig) -> float:
    """Reference bending stiffness ``D110`` (N m) of formulation sec. 3.

    ``D(1,1)`` of the panel's laminate with every ply turned to 0 deg, at ``T_ref``:
    ``D110 = Q11(T_ref) h^3 / 12``. The ply properties are those the panel has: the SMA
    hybrid lamina (rule of mixtures with ``E_s(T_ref)``) when the panel has SMA fibres, the
    host composite otherwise. A positive ``config.aero.D110`` overrides the computed value.

    Parameters
    ----------
    config : PanelConfig

    Returns
    -------
    float
        ``D110`` (N m); about 28.4 N m for ``paper-plate``.
    """
    if config.aero.D110 > 0.0:
        return float(config.aero.D110)
    p = _props(config, config.T_ref, config.sma is not None)
    Q11 = float(reduced_stiffness(p)[0, 0])
    return Q11 * config.panel.h**3 / 12.0


def reference_frequency(config: PanelConfig) -> float:
    """Reference frequency ``omega_0 = sqrt(D110 / (rho_h a^4))`` (rad/s).

    ``rho_h`` is the mass per unit area at ``T_ref`` (SMA fibres included). About 26 rad/s
    for ``paper-plate`` and 22 rad/s for ``paper-smahc-plate``.
    """
    st = laminate_state(config, config.T_ref)
    return math.sqrt(d110(config) / (st.rho_h * config.panel.a**4))
