r"""The exact reduction on a basis: membrane condensation and the cubic coefficients.

Contract
--------
:func:`reduction_operators` evaluates the temperature-independent fields of a basis ``Phi``
at the ``P`` quadrature points (:class:`ReductionOperators`: the strains linear in ``q``,
the quadratic ones per unique index pair, the membrane operator ``B_m`` and the parts of
``K_mm``);
:func:`coefficients_at` then gives, at one temperature rise ``dT``, the exact condensation
``W_m(q) = u0 + U1 q + U2(q, q)`` (:func:`membrane_condensation`) and the coefficients
``r0, K1, K2, K3`` of ``r(q) = r0 + K1 q + K2(q, q) + K3(q, q, q)``
(:class:`ExactCoefficients`, nondimensional; ``K2``, ``K3`` bitwise fully symmetric). The
equations are derived in :mod:`solver.rom.reduce` (module docstring, "Reduction"); the
builder calls :func:`coefficients_at` at every grid temperature.

Why a module of its own: this is the reduction's arithmetic, exact for any basis and
independent of how the basis was chosen (:mod:`solver.rom.basis`) or whether the result is
cached or certified (:mod:`solver.rom.reduce`); the interpolation error check
(:func:`solver.rom.reduce.interpolation_error`) calls it off the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.errors import SmahcInputError

__all__ = [
    "ExactCoefficients",
    "ReductionOperators",
    "coefficients_at",
    "membrane_condensation",
    "membrane_operator",
    "reduction_operators",
]


@dataclass(frozen=True, eq=False)
class ReductionOperators:
    """Temperature-independent fields of the basis at the ``P`` quadrature points.

    Points are ordered ``p = element * n_gauss^2 + gauss point``; strain arrays are
    component-major (``[component, point, ...]``) so that every product with the
    laminate matrices is one BLAS call.

    Attributes
    ----------
    Phi : ndarray, shape (n_b, N)
    weights : ndarray, shape (P,)
        Quadrature weight times element area (m^2).
    X, Y : ndarray, shape (P, N)
        ``w,x`` and ``w,y`` per unit ``q_i`` (1/m times m).
    e1 : ndarray, shape (6, P, N)
        Strain linear in ``W_b = Phi q`` without the membrane DOFs:
        ``[w_o,x w,x; w_o,y w,y; w_o,x w,y + w_o,y w,x; kappa]`` per unit ``q_i``.
    e2 : ndarray, shape (3, P, n_pairs)
        ``[1/2 w,x^2; 1/2 w,y^2; w,x w,y]`` symmetric bilinear form per unique pair
        ``(i <= j)`` (``pair_i, pair_j``): ``E2_ij = E2_ji = e2[:, :, pair(i, j)]``.
    Bm : scipy.sparse.csr_matrix, shape (3P, n_m)
        Free membrane DOFs -> ``{u,x, v,y, u,y + v,x}`` at the points (row
        ``c P + p`` for component ``c`` at point ``p``).
    BmT : scipy.sparse.csr_matrix, shape (n_m, 3P)
        Its transpose.
    Kmm_parts : tuple of tuple of scipy.sparse.csc_matrix, (3, 3) of shape (n_m, n_m)
        ``sum_p w_p B_m,c' B_m,d`` so that ``K_mm = sum_cd A_cd Kmm_parts[c][d]``.
    pair_i, pair_j : ndarray of int, shape (n_pairs,)
        ``np.triu_indices(N)``.
    pair_index : ndarray of int, shape (N, N)
        Pair number of ``(i, j)`` (symmetric).
    """

    Phi: np.ndarray
    weights: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    Bm: sp.csr_matrix
    BmT: sp.csr_matrix
    Kmm_parts: tuple
    pair_i: np.ndarray
    pair_j: np.ndarray
    pair_index: np.ndarray

    @property
    def N(self) -> int:
        return int(self.Phi.shape[1])

    @property
    def P(self) -> int:
        return int(self.weights.shape[0])


def membrane_operator(model) -> sp.csr_matrix:
    """``B_m`` of all points as a sparse matrix (3P, n_m) over the free membrane DOFs.

    Row ``c P + p``: strain component ``c`` (``u,x``, ``v,y``, ``u,y + v,x``) at point ``p``.
    """
    from solver.mesh import full_dof_count

    ops = model.ops
    nb_full, nm_full = full_dof_count(model.mesh, model.membrane)
    index = np.full(nb_full + nm_full, -1, dtype=np.int64)
    index[model.free] = np.arange(model.n)
    mcols = index[model.edofs[:, 16:]]  # (ne, nmd)
    ne, nmd = mcols.shape
    ng = ops.membrane.shape[0]
    P = ne * ng
    rows = (np.arange(ne)[:, None, None, None] * ng + np.arange(ng)[None, :, None, None]
            + P * np.arange(3)[None, None, :, None])
    rows = np.broadcast_to(rows, (ne, ng, 3, nmd))
    cols = np.broadcast_to(mcols[:, None, None, :] - model.n_b, (ne, ng, 3, nmd))
    vals = np.broadcast_to(ops.membrane[None], (ne, ng, 3, nmd))
    mask = (np.broadcast_to(mcols[:, None, None, :], (ne, ng, 3, nmd)) >= model.n_b) & (vals != 0)
    return sp.csr_matrix((vals[mask], (rows[mask], cols[mask])), shape=(3 * ne * ng, model.n_m))


def reduction_operators(model, Phi: np.ndarray) -> ReductionOperators:
    """Tabulate :class:`ReductionOperators` of the basis ``Phi`` (n_b, N) on ``model``."""
    from solver.mesh import full_dof_count

    Phi = np.ascontiguousarray(np.asarray(Phi, dtype=float))
    if Phi.ndim != 2 or Phi.shape[0] != model.n_b:
        raise SmahcInputError("Phi", f"expected shape ({model.n_b}, N), got {Phi.shape}")
    N = Phi.shape[1]
    ops = model.ops
    nb_full, nm_full = full_dof_count(model.mesh, model.membrane)
    full = np.zeros((nb_full + nm_full, N))
    full[model.free[: model.n_b]] = Phi
    wb = full[model.edofs[:, :16]]  # (ne, 16, N)
    ne = wb.shape[0]
    ng = ops.Nx.shape[0]
    P = ne * ng
    X = np.einsum("ga,ean->egn", ops.Nx, wb).reshape(P, N)
    Y = np.einsum("ga,ean->egn", ops.Ny, wb).reshape(P, N)
    kap = np.einsum("gca,ean->egcn", ops.kappa, wb).reshape(P, 3, N)
    wo_x = ops.wo_x.reshape(P)
    wo_y = ops.wo_y.reshape(P)
    e1 = np.empty((6, P, N))
    e1[0] = wo_x[:, None] * X
    e1[1] = wo_y[:, None] * Y
    e1[2] = wo_x[:, None] * Y + wo_y[:, None] * X
    e1[3:] = kap.transpose(1, 0, 2)
    pi, pj = np.triu_indices(N)
    e2 = np.empty((3, P, pi.size))
    e2[0] = 0.5 * X[:, pi] * X[:, pj]
    e2[1] = 0.5 * Y[:, pi] * Y[:, pj]
    e2[2] = 0.5 * (X[:, pi] * Y[:, pj] + Y[:, pi] * X[:, pj])
    pidx = np.empty((N, N), dtype=np.int64)
    pidx[pi, pj] = np.arange(pi.size)
    pidx[pj, pi] = np.arange(pi.size)
    weights = np.tile(ops.weights, ne)
    Bm = membrane_operator(model)
    BmT = Bm.T.tocsr()
    rows = [Bm[c * P : (c + 1) * P] for c in range(3)]  # (P, n_m): component c
    Wd = sp.diags(weights)
    parts = tuple(tuple((rows[c].T @ Wd @ rows[d]).tocsc() for d in range(3)) for c in range(3))
    return ReductionOperators(Phi, weights, X, Y, e1, e2, Bm, BmT, parts, pi, pj, pidx)


# ----------------------------------------------------------------------------- coefficients
@dataclass(frozen=True, eq=False)
class ExactCoefficients:
    """Coefficients computed exactly at one temperature (no interpolation).

    Attributes
    ----------
    dT : float
        Temperature rise (deg C).
    K1, K2, K3, r0 : ndarray
        Nondimensional (divided by ``m_ref omega0^2``), shapes (N, N), (N, N, N),
        (N, N, N, N), (N,).
    u0 : ndarray, shape (n_m,)
        Membrane DOFs at ``q = 0`` (m).
    U1 : ndarray, shape (n_m, N)
        Linear membrane response per unit ``q`` (m).
    U2 : ndarray, shape (n_m, n_pairs)
        Quadratic membrane response per unique pair ``(i <= j)``:
        ``W_m(q) = u0 + U1 q + sum_ij U2[:, pair(i, j)] q_i q_j``.
    """

    dT: float
    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    r0: np.ndarray
    u0: np.ndarray
    U1: np.ndarray
    U2: np.ndarray


_SORTED_CACHE: dict = {}


def _sorted_indices(N: int, order: int) -> np.ndarray:
    """Sorted index tuple of every entry of an ``N^order`` tensor, shape (order, N^order)."""
    key = (N, order)
    s = _SORTED_CACHE.get(key)
    if s is None:
        s = np.sort(np.indices((N,) * order).reshape(order, -1), axis=0)
        s.setflags(write=False)
        _SORTED_CACHE[key] = s
    return s


def _solve_spd(K: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
    """Solve ``K x = rhs`` for the SPD membrane stiffness (dense Cholesky when small)."""
    import scipy.linalg as sla

    n = K.shape[0]
    try:
        if n <= 1500:
            return sla.cho_solve(sla.cho_factor(K.toarray(), check_finite=False), rhs,
                                 check_finite=False)
        return spla.splu(K.tocsc()).solve(rhs)
    except (sla.LinAlgError, RuntimeError) as exc:
        raise SmahcInputError("model", f"membrane stiffness K_mm is singular or not positive "
                              f"definite ({exc}): the in-plane boundary conditions leave a "
                              "rigid-body motion") from None


def membrane_condensation(ops: ReductionOperators, C: np.ndarray, s0: np.ndarray):
    """Exact condensation ``W_m(q) = u0 + U1 q + U2(q, q)`` at one temperature.

    Solves ``K_mm [u0, U1, U2] = -[G0, G1, G2]`` (module docstring) with one sparse LU.

    Parameters
    ----------
    ops : ReductionOperators
    C : ndarray, shape (6, 6)
        ``[[A, B], [B, D]]`` (N/m, N, N m).
    s0 : ndarray, shape (6,)
        ``[N_T - N_r; M_T - M_r]`` (N/m, N).

    Returns
    -------
    u0 : ndarray (n_m,)
    U1 : ndarray (n_m, N)
    U2 : ndarray (n_m, n_pairs)
    """
    A, B = C[:3, :3], C[:3, 3:]
    w = ops.weights
    P, N = ops.P, ops.N
    Bm = ops.Bm
    n_m = Bm.shape[1]
    if n_m == 0:
        return np.zeros(0), np.zeros((0, N)), np.zeros((0, ops.pair_i.size))
    BmT = ops.BmT
    Kmm = ops.Kmm_parts[0][0] * A[0, 0]
    for c in range(3):
        for d in range(3):
            if (c, d) != (0, 0) and A[c, d] != 0.0:
                Kmm = Kmm + ops.Kmm_parts[c][d] * A[c, d]
    Kmm = Kmm.tocsc()
    npair = ops.pair_i.size
    ce1 = A @ ops.e1[:3].reshape(3, P * N) + B @ ops.e1[3:].reshape(3, P * N)
    ae2 = A @ ops.e2.reshape(3, P * npair)
    rhs = np.empty((n_m, 1 + N + npair))
    rhs[:, 0] = BmT @ (-s0[:3, None] * w[None, :]).reshape(3 * P)
    rhs[:, 1 : 1 + N] = BmT @ (ce1.reshape(3, P, N) * w[None, :, None]).reshape(3 * P, N)
    rhs[:, 1 + N :] = BmT @ (ae2.reshape(3, P, npair) * w[None, :, None]).reshape(3 * P, npair)
    sol = -_solve_spd(Kmm, rhs)
    return sol[:, 0], sol[:, 1 : 1 + N], sol[:, 1 + N :]


def coefficients_at(ops: ReductionOperators, model, dT: float) -> ExactCoefficients:
    """The exact cubic coefficients at one temperature rise ``dT`` (deg C).

    Parameters
    ----------
    ops : ReductionOperators
        From :func:`reduction_operators` for the basis.
    model : PanelModel
        Supplies ``C(dT)``, ``s0(dT)`` (``model.section``) and the scales.
    dT : float

    Returns
    -------
    ExactCoefficients
    """
    sec = model.section(float(dT))
    C, s0 = np.asarray(sec.C), np.asarray(sec.s0)
    A = C[:3, :3]
    w = ops.weights
    P, N = ops.P, ops.N
    pi, pidx = ops.pair_i, ops.pair_index
    u0, U1, U2 = membrane_condensation(ops, C, s0)
    Bm = ops.Bm
    if Bm.shape[1]:
        E1 = ops.e1.copy()
        E1[:3] += (Bm @ U1).reshape(3, P, N)
        E2 = ops.e2 + (Bm @ U2).reshape(3, P, pi.size)
        e0m = (Bm @ u0).reshape(3, P)
    else:
        E1, E2 = ops.e1, ops.e2
        e0m = np.zeros((3, P))
    s_0 = np.empty((6, P))  # resultants at q = 0
    s_0[:3] = A @ e0m - s0[:3, None]
    s_0[3:] = C[3:, :3] @ e0m - s0[3:, None]
    CE1 = (C @ E1.reshape(6, P * N)).reshape(6, P, N)
    scale = 1.0 / (model.rho_h * model.a * model.b * model.h**2 * model.omega0**2)

    ws_0 = s_0 * w[None, :]
    r0 = ws_0.reshape(6 * P) @ E1.reshape(6 * P, N)
    K1 = (E1 * w[None, :, None]).reshape(6 * P, N).T @ CE1.reshape(6 * P, N)
    geo = ws_0[:3].reshape(3 * P) @ E2.reshape(3 * P, -1)  # (n_pairs,)
    K1 = K1 + 2.0 * geo[pidx]
    K1 = 0.5 * (K1 + K1.T)

    E2w = (E2 * w[None, :, None]).reshape(3 * P, -1)
    T3 = CE1[:3].reshape(3 * P, N).T @ E2w  # (N, n_pairs): T3[i, p(jk)]
    AE2 = (A @ E2.reshape(3, -1)).reshape(3 * P, -1)
    T4 = 0.5 * (E2w.T @ AE2)  # (n_pairs, n_pairs): T4[p(ij), p(kl)]

    s3 = _sorted_indices(N, 3)
    a, b_, c = s3
    K2 = (T3[a, pidx[b_, c]] + T3[b_, pidx[a, c]] + T3[c, pidx[a, b_]]).reshape(N, N, N)
    s4 = _sorted_indices(N, 4)
    a, b_, c, d = s4
    K3 = (T4[pidx[a, b_], pidx[c, d]] + T4[pidx[a, c], pidx[b_, d]]
          + T4[pidx[a, d], pidx[b_, c]]).reshape(N, N, N, N) * (4.0 / 3.0)
    return ExactCoefficients(float(dT), K1 * scale, K2 * scale, K3 * scale, r0 * scale,
                             u0, U1, U2)
