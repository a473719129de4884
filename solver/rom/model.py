r"""The reduced-order model's data type and version: :class:`ReducedModel`.

Contract
--------
:class:`ReducedModel` is the frozen result of a reduction (:func:`solver.rom.reduce.reduce_model`)
and what the cache (:mod:`solver.rom.cache`) stores and rebuilds: the cubic coefficients
``r0, K1, K2, K3`` on a temperature grid (interpolated linearly between grid points by
:meth:`ReducedModel.coefficients`), the mass, aerodynamic and load projections, the basis and
its nodal deflections, and the certificate. :data:`ARRAY_FIELDS`, :data:`FLOAT_FIELDS`,
:data:`STR_FIELDS` and :data:`INT_FIELDS` list its fields (the cache stores exactly these);
:data:`ALGORITHM_VERSION` is part of every cache key: bump it when a change alters a ROM's
numbers. The equations and symbols are those of :mod:`solver.rom.reduce`.

Why a module of its own: the reduction builds this type and the cache reads and writes it;
with the type below both, the cache does not import the reduction (no import cycle), and a
reader of a cached ROM needs neither the FE model nor the basis construction.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from solver.errors import SmahcInputError

__all__ = [
    "ALGORITHM_VERSION",
    "ARRAY_FIELDS",
    "Coefficients",
    "FLOAT_FIELDS",
    "INT_FIELDS",
    "ReducedModel",
    "STR_FIELDS",
]

#: Version of the reduction algorithm (part of the cache key).
ALGORITHM_VERSION = 3

#: Array fields of :class:`ReducedModel` (the cache stores exactly these).
ARRAY_FIELDS = ("dT_grid", "Mq", "Aq", "pq", "K1", "K2", "K3", "r0", "w_nodes", "w_center",
                "basis")
FLOAT_FIELDS = ("omega0", "mu_over_M", "a", "b", "h", "H", "T_ref", "rho_h", "D110")
STR_FIELDS = ("config_hash", "key", "config_name")
INT_FIELDS = ("n_modes",)


class Coefficients(NamedTuple):
    """Cubic coefficients at one temperature (nondimensional, see module docstring).

    Attributes
    ----------
    K1 : ndarray, shape (N, N)
    K2 : ndarray, shape (N, N, N)
    K3 : ndarray, shape (N, N, N, N)
    r0 : ndarray, shape (N,)
    """

    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    r0: np.ndarray


# ----------------------------------------------------------------------------- the ROM
@dataclass(frozen=True, eq=False)
class ReducedModel:
    r"""The exact cubic ROM of one panel on a temperature grid (arrays read-only).

    Motion (``tau = omega0 t``, primes ``d/dtau``)::

        Mq q'' + g_a Mq q' + r(q; dT) + lam (Aq q + pq) = 0,
        r(q; dT) = r0 + K1 q + K2(q, q) + K3(q, q, q),   g_a = sqrt(lam * mu_over_M)

    Attributes
    ----------
    config_hash : str
        :func:`solver.config.config_hash` of the panel configuration.
    key : str
        Cache key (sha256 hex) of the inputs (config, ``n_modes``, grid, basis options).
    config_name : str
        The configuration's name (label only).
    n_modes : int
        Number of in-vacuo modes in the basis; ``N`` (= ``basis.shape[1]``) also counts
        the static shapes.
    dT_grid : ndarray, shape (nT,)
        Temperature rises above ``T_ref`` (deg C), strictly increasing.
    Mq : ndarray, shape (N, N)
        ``Phi' M_b Phi / m_ref``, symmetric positive definite.
    Aq : ndarray, shape (N, N)
        ``Phi' A_a Phi / (m_ref omega0^2)`` (not symmetric).
    pq : ndarray, shape (N,)
        ``Phi' P_sal / (m_ref omega0^2)``.
    K1 : ndarray, shape (nT, N, N)
        Linear stiffness, symmetric.
    K2 : ndarray, shape (nT, N, N, N)
        Quadratic stiffness, fully symmetric: ``K2(q,q)_i = sum_jk K2[i,j,k] q_j q_k``.
    K3 : ndarray, shape (nT, N, N, N, N)
        Cubic stiffness, fully symmetric.
    r0 : ndarray, shape (nT, N)
        Load at ``q = 0`` (thermal and recovery resultants acting through the
        initial curvature and the laminate coupling).
    omega0 : float
        ``sqrt(D110 / (rho_h a^4))`` (rad/s).
    mu_over_M : float
        Aerodynamic damping parameter ``C_a`` of ``config.aero`` (``= mu/M`` when
        ``aero.mach == 0``, the ``M >> 1`` form), so that ``g_a = sqrt(lam * mu_over_M)``.
    a, b, h, H : float
        Panel length, width, thickness and initial rise (m).
    T_ref : float
        Reference temperature (deg C); ``T = T_ref + dT``.
    rho_h : float
        Mass per area at ``T_ref`` (kg/m^2).
    D110 : float
        Reference stiffness (N m).
    w_nodes : ndarray, shape (ny + 1, nx + 1, N)
        ``w / h`` at the FE nodes per unit ``q_i``.
    w_center : ndarray, shape (N,)
        ``w / h`` at the panel centre ``(a/2, b/2)`` per unit ``q_i``.
    basis : ndarray, shape (n_b, N)
        ``Phi`` (free bending DOFs, m per unit ``q``).
    basis_info : dict
        ``kind`` ("modes" or "modes+static"), ``dT_basis``, ``n_modes``,
        ``omega_nondim`` of the basis modes, ``static_shapes`` (descriptions of the
        kept shapes), ``dropped`` (shapes already in the span), ``mesh``; with a
        certificate also ``requested_n_modes`` and ``enrichment`` (one entry per
        enrichment step: ``N`` and the certificate's worst difference).
    certificate : dict
        :meth:`solver.rom.certificate.Certificate.to_dict` of this ROM (FE and ROM
        flutter boundaries per certified temperature); empty when not certified.
    """

    config_hash: str
    key: str
    config_name: str
    n_modes: int
    dT_grid: np.ndarray
    Mq: np.ndarray
    Aq: np.ndarray
    pq: np.ndarray
    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    r0: np.ndarray
    omega0: float
    mu_over_M: float
    a: float
    b: float
    h: float
    H: float
    T_ref: float
    rho_h: float
    D110: float
    w_nodes: np.ndarray
    w_center: np.ndarray
    basis: np.ndarray
    basis_info: dict = field(default_factory=dict)
    certificate: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ARRAY_FIELDS:
            arr = np.array(getattr(self, name), dtype=np.float64, order="C", copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for name in FLOAT_FIELDS:
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "n_modes", int(self.n_modes))
        object.__setattr__(self, "basis_info", json.loads(json.dumps(self.basis_info)))
        object.__setattr__(self, "certificate",
                           json.loads(json.dumps(self.certificate or {}, allow_nan=False)))
        n, nT = self.Mq.shape[0], self.dT_grid.shape[0]
        expected = {
            "dT_grid": (nT,), "Mq": (n, n), "Aq": (n, n), "pq": (n,), "K1": (nT, n, n),
            "K2": (nT, n, n, n), "K3": (nT, n, n, n, n), "r0": (nT, n), "w_center": (n,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"ReducedModel.{name}: expected shape {shape}, "
                                 f"got {getattr(self, name).shape}")
        if self.w_nodes.ndim != 3 or self.w_nodes.shape[2] != n:
            raise ValueError(f"ReducedModel.w_nodes: expected (ny+1, nx+1, {n}), "
                             f"got {self.w_nodes.shape}")
        if self.basis.ndim != 2 or self.basis.shape[1] != n:
            raise ValueError(f"ReducedModel.basis: expected (n_b, {n}), got {self.basis.shape}")
        if nT < 1 or (nT > 1 and not np.all(np.diff(self.dT_grid) > 0)):
            raise ValueError("ReducedModel.dT_grid: must be non-empty and strictly increasing")

    # ---- sizes and scales ------------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of generalised coordinates (modes + static shapes)."""
        return int(self.Mq.shape[0])

    @property
    def nT(self) -> int:
        return int(self.dT_grid.shape[0])

    @property
    def m_ref(self) -> float:
        """Reference modal mass ``rho_h a b h^2`` (kg m^2)."""
        return self.rho_h * self.a * self.b * self.h**2

    @property
    def force_scale(self) -> float:
        """``m_ref omega0^2`` (J): divides every FE force projected on ``Phi``."""
        return self.m_ref * self.omega0**2

    @property
    def is_flat(self) -> bool:
        return self.H == 0.0

    # ---- coefficients ----------------------------------------------------------------
    def locate(self, dT: float) -> tuple[int, float]:
        """Interval ``i`` and weight ``t`` of ``dT``: value ``(1 - t) X[i] + t X[i + 1]``.

        Raises
        ------
        SmahcInputError
            ``dT`` not finite or outside ``[dT_grid[0], dT_grid[-1]]`` (no extrapolation).
        """
        try:
            x = float(dT)
        except (TypeError, ValueError):
            raise SmahcInputError("dT", f"must be a real number (got {dT!r})") from None
        g = self.dT_grid
        if not np.isfinite(x):
            raise SmahcInputError("dT", f"must be finite (got {x})")
        if x < g[0] or x > g[-1]:
            raise SmahcInputError(
                "dT", f"{x:g} C is outside the ROM's temperature grid [{g[0]:g}, {g[-1]:g}] C "
                "(build the ROM with a wider dT_grid)")
        if self.nT == 1:
            return 0, 0.0
        i = int(np.clip(np.searchsorted(g, x, side="right") - 1, 0, self.nT - 2))
        t = (x - g[i]) / (g[i + 1] - g[i])
        return i, float(t)

    def coefficients(self, dT: float) -> Coefficients:
        """``(K1, K2, K3, r0)`` at ``dT``, linearly interpolated in ``dT_grid``.

        Exact (the stored grid values) at a grid point.
        """
        i, t = self.locate(dT)

        def interp(X):
            if t == 0.0:
                return X[i]
            if t == 1.0:
                return X[i + 1]
            return (1.0 - t) * X[i] + t * X[i + 1]

        return Coefficients(interp(self.K1), interp(self.K2), interp(self.K3), interp(self.r0))

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim not in (1, 2) or q.shape[-1] != self.N:
            raise SmahcInputError("q", f"expected shape ({self.N},) or (B, {self.N}), "
                                  f"got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise SmahcInputError("q", "must be finite")
        return q

    def force(self, q, dT: float, lam: float = 0.0) -> np.ndarray:
        """Restoring force ``r(q; dT) + lam (Aq q + pq)`` (nondimensional).

        Parameters
        ----------
        q : array_like, shape (N,) or (B, N)
        dT : float
            Temperature rise (deg C).
        lam : float
            Nondimensional dynamic pressure.

        Returns
        -------
        ndarray, shape of ``q``
        """
        q = self._q(q)
        K1, K2, K3, r0 = self.coefficients(dT)
        n = self.N
        lead = q.shape[:-1]
        qq = (q[..., :, None] * q[..., None, :]).reshape(lead + (n * n,))
        k3qq = (qq @ K3.reshape(n * n, n * n).T).reshape(lead + (n, n))
        out = (r0 + q @ K1.T + qq @ K2.reshape(n, n * n).T
               + np.einsum("...ij,...j->...i", k3qq, q))
        if lam != 0.0:
            out = out + float(lam) * (q @ self.Aq.T + self.pq)
        return out

    def tangent(self, q, dT: float, lam: float = 0.0) -> np.ndarray:
        """Jacobian ``dr/dq = K1 + 2 K2(q, .) + 3 K3(q, q, .) + lam Aq``.

        Parameters
        ----------
        q : array_like, shape (N,) or (B, N)
        dT, lam : float

        Returns
        -------
        ndarray, shape (N, N) or (B, N, N)
        """
        q = self._q(q)
        K1, K2, K3, _ = self.coefficients(dT)
        n = self.N
        if q.ndim == 1:  # one state: two matrix-vector products (no einsum planning)
            J = K1 + 2.0 * (K2.reshape(n * n, n) @ q).reshape(n, n) + 3.0 * (
                K3.reshape(n * n, n * n) @ np.outer(q, q).ravel()).reshape(n, n)
        else:
            J = (K1 + 2.0 * np.einsum("ijk,...k->...ij", K2, q)
                 + 3.0 * np.einsum("ijkl,...k,...l->...ij", K3, q, q, optimize=True))
        if lam != 0.0:
            J = J + float(lam) * self.Aq
        return J

    def potential(self, q, dT: float):
        """Condensed strain energy ``V(q) - V(0)`` over ``m_ref omega0^2`` (no aero terms).

        ``V(q) - V(0) = r0 q + 1/2 q'K1 q + 1/3 K2(q,q,q) + 1/4 K3(q,q,q,q)``; its
        gradient is :meth:`force` at ``lam = 0``.

        Returns
        -------
        float or ndarray (B,)
        """
        q = self._q(q)
        K1, K2, K3, r0 = self.coefficients(dT)
        V = (q @ r0 + 0.5 * np.einsum("...i,ij,...j->...", q, K1, q)
             + np.einsum("ijk,...i,...j,...k->...", K2, q, q, q, optimize=True) / 3.0
             + np.einsum("ijkl,...i,...j,...k,...l->...", K3, q, q, q, q, optimize=True) / 4.0)
        return float(V) if np.ndim(V) == 0 else V

    # ---- deflections -----------------------------------------------------------------
    def bending_dofs(self, q) -> np.ndarray:
        """Physical FE bending DOFs ``W_b = Phi q`` (m), shape (n_b,) or (B, n_b)."""
        return self._q(q) @ self.basis.T

    def deflection_over_h(self, q) -> np.ndarray:
        """``w / h`` at the FE nodes, shape (ny + 1, nx + 1) (or (B, ny + 1, nx + 1))."""
        q = self._q(q)
        return np.moveaxis(self.w_nodes @ q.T, -1, 0) if q.ndim == 2 else self.w_nodes @ q

    def wmax_over_h(self, q) -> float:
        """Signed largest nodal ``|w| / h`` (formulation sec. 7 "Reported amplitudes")."""
        w = self.deflection_over_h(q).ravel() if np.ndim(q) == 1 else None
        if w is None:
            raise SmahcInputError("q", "wmax_over_h takes one state, shape (N,)")
        return float(w[np.argmax(np.abs(w))])

    def w_center_over_h(self, q) -> float | np.ndarray:
        """``w / h`` at the panel centre."""
        out = self._q(q) @ self.w_center
        return float(out) if np.ndim(out) == 0 else out

    def sensor_matrix(self, points) -> np.ndarray:
        """Matrix ``S`` (n_points, N) with ``w/h`` at nodal points ``= S @ q``.

        Parameters
        ----------
        points : array_like, shape (n_points, 2)
            ``(x, y)`` in metres; each must be an FE node (to 1e-9 of the spacing).

        Raises
        ------
        SmahcInputError
            Wrong shape, or a point off the panel or not on a node.
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1 and pts.shape == (2,):
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise SmahcInputError("points", f"expected shape (n_points, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise SmahcInputError("points", "must be finite")
        ny1, nx1, _ = self.w_nodes.shape
        dx, dy = self.a / (nx1 - 1), self.b / (ny1 - 1)
        fi, fj = pts[:, 0] / dx, pts[:, 1] / dy
        i, j = np.rint(fi).astype(int), np.rint(fj).astype(int)
        bad = ((np.abs(fi - i) > 1e-9) | (np.abs(fj - j) > 1e-9) | (i < 0) | (i >= nx1)
               | (j < 0) | (j >= ny1))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise SmahcInputError(
                "points", f"point {k} ({pts[k, 0]:g}, {pts[k, 1]:g}) m is not an FE node "
                f"(nodes every dx = {dx:g} m, dy = {dy:g} m on [0, {self.a:g}] x [0, {self.b:g}])")
        return np.ascontiguousarray(self.w_nodes[j, i, :])

    # ---- interop ---------------------------------------------------------------------
    def cubic_system(self):
        """The :class:`solver.rom.system.CubicSystem` of this ROM (imports numba).

        Its temperature argument ``T`` is this ROM's temperature *rise* ``dT``
        (``T_grid = dT_grid``).
        """
        from solver.rom.system import CubicSystem

        return CubicSystem(self.Mq, self.Aq, self.pq, self.dT_grid, self.K1, self.K2, self.K3,
                           self.r0, mu_over_M=self.mu_over_M)

    def arrays(self) -> dict:
        """All array fields (read-only views), by name."""
        return {name: getattr(self, name) for name in ARRAY_FIELDS}

    def same_as(self, other: ReducedModel) -> bool:
        """True when every field of ``other`` is bit-identical to this one's."""
        for f in dataclasses.fields(self):
            x, y = getattr(self, f.name), getattr(other, f.name)
            if isinstance(x, np.ndarray):
                if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
                    return False
            elif x != y:
                return False
        return True
