"""Vectorised assembly of the internal force ``f(W)`` and tangent ``K_tan(W)``.

Formulation sec. 4: with the generalised strain ``e = [eps0; kappa]`` and
stress ``s = [N; M] = C e - s0`` (``C = [[A, B], [B, D]]``,
``s0 = [N_T - N_r; M_T - M_r]``), the strain energy is
``U(W) = int 1/2 e' C e - e' s0 dA`` and, with ``L = de/dW`` the linearised
strain operator,

    f     = int L' s dA
    K_tan = int L' C L + G' Nhat G dA

where ``G W_b = {w,x, w,y}`` and ``Nhat = [[N_x, N_xy], [N_xy, N_y]]``. These are
exactly the paper's split ``K + K_wo - K_T + K_r + N1 + N1_wo + N2`` and load
vectors, assembled directly from the resultants at the quadrature points.

Everything here is a pure function of arrays held by :class:`~solver.model.PanelModel`:
no Python loop over elements or Gauss points; the element loops are batched
matrix products over ``(element, point)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class Scatter:
    """Precomputed map from element-matrix entries to CSR storage.

    Attributes
    ----------
    n : int
        Size of the assembled square matrix.
    rows : ndarray of int, shape (ne, nd)
        Global (free) index of each element DOF, ``n`` for a constrained DOF.
    indptr, indices : ndarray of int
        CSR structure of the assembled matrix.
    position : ndarray of int, shape (ne * nd * nd,)
        CSR data position of each element entry, ``nnz`` for a dropped entry.
    """

    n: int
    rows: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    position: np.ndarray

    @property
    def nnz(self) -> int:
        return len(self.indices)

    def matrix(self, element_matrices: np.ndarray) -> sp.csr_matrix:
        """Assemble ``(ne, nd, nd)`` element matrices into a CSR matrix (n, n)."""
        data = np.bincount(
            self.position, weights=element_matrices.ravel(), minlength=self.nnz + 1
        )[: self.nnz]
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    def vector(self, element_vectors: np.ndarray) -> np.ndarray:
        """Assemble ``(ne, nd)`` element vectors into a vector (n,)."""
        return np.bincount(
            self.rows.ravel(), weights=element_vectors.ravel(), minlength=self.n + 1
        )[: self.n]


def make_scatter(rows: np.ndarray, n: int) -> Scatter:
    """Build the CSR scatter map of element DOF rows (``n`` marks a dropped DOF)."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    ne, nd = rows.shape
    I = np.broadcast_to(rows[:, :, None], (ne, nd, nd)).ravel()
    J = np.broadcast_to(rows[:, None, :], (ne, nd, nd)).ravel()
    valid = (I < n) & (J < n)
    key = I * (n + 1) + J
    unique = np.unique(key[valid])
    position = np.full(key.shape, len(unique), dtype=np.int64)
    position[valid] = np.searchsorted(unique, key[valid])
    ui = unique // (n + 1)
    indices = unique % (n + 1)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, ui + 1, 1)
    indptr = np.cumsum(indptr)
    return Scatter(n, rows, indptr, indices.astype(np.int64), position)


@dataclass(frozen=True)
class StrainOperators:
    """Tabulated parts of the linearised strain operator ``L`` (sec. 4).

    Attributes
    ----------
    weights : ndarray, shape (ng,)
        Quadrature weights times element area (m^2).
    Nx, Ny : ndarray, shape (ng, 16)
        ``d N_w / dx``, ``d N_w / dy`` of the bending shape functions.
    kappa : ndarray, shape (ng, 3, 16)
        ``kappa = B_b W_b = -{w,xx, w,yy, 2 w,xy}``.
    membrane : ndarray, shape (ng, 3, nmd)
        ``B_m``: ``{u,x, v,y, u,y + v,x}`` over the element's membrane DOFs.
    L_static : ndarray, shape (ng, 6, nd)
        ``L`` with the deflection-dependent rows (bending columns of the membrane
        strains) set to zero.
    P_xx, P_yy, P_xy : ndarray, shape (ng, 256)
        Outer products ``Nx Nx'``, ``Ny Ny'``, ``Nx Ny' + Ny Nx'`` (flattened) for
        the geometric stiffness ``G' Nhat G``.
    wo_x, wo_y : ndarray, shape (ne, ng)
        Slopes of the initial shape ``w_o`` at the quadrature points.
    """

    weights: np.ndarray
    Nx: np.ndarray
    Ny: np.ndarray
    kappa: np.ndarray
    membrane: np.ndarray
    L_static: np.ndarray
    P_xx: np.ndarray
    P_yy: np.ndarray
    P_xy: np.ndarray
    wo_x: np.ndarray
    wo_y: np.ndarray
    kappa_flat: np.ndarray  # (16, 3 ng): W_b -> kappa at all points
    membrane_flat: np.ndarray  # (nmd, 3 ng): W_m -> membrane strain at all points


def strain_operators(bend, memb, membrane_kind: str, wo_x, wo_y) -> StrainOperators:
    """Tabulate the static parts of ``L`` from element shape tables.

    Parameters
    ----------
    bend : ElementTable
        BFS table for ``w`` (16 functions, with second derivatives).
    memb : ElementTable
        Table for ``u`` and ``v`` (bilinear: 4 functions; bicubic: 16).
    membrane_kind : str
        Only used for the docstring-level consistency check.
    wo_x, wo_y : ndarray, shape (ne, ng)
        Initial-shape slopes at the quadrature points.
    """
    ng = bend.N.shape[0]
    nf = memb.N.shape[1]
    assert membrane_kind in ("bilinear", "bicubic") and nf in (4, 16)
    kappa = -np.stack([bend.Nxx, bend.Nyy, 2.0 * bend.Nxy], axis=1)
    bm = np.zeros((ng, 3, 2 * nf))
    bm[:, 0, :nf] = memb.Nx
    bm[:, 1, nf:] = memb.Ny
    bm[:, 2, :nf] = memb.Ny
    bm[:, 2, nf:] = memb.Nx
    nd = 16 + 2 * nf
    L = np.zeros((ng, 6, nd))
    L[:, :3, 16:] = bm
    L[:, 3:, :16] = kappa
    P_xx = np.einsum("ga,gb->gab", bend.Nx, bend.Nx).reshape(ng, 256)
    P_yy = np.einsum("ga,gb->gab", bend.Ny, bend.Ny).reshape(ng, 256)
    P_xy = np.einsum("ga,gb->gab", bend.Nx, bend.Ny)
    P_xy = (P_xy + P_xy.transpose(0, 2, 1)).reshape(ng, 256)
    return StrainOperators(
        bend.weights, bend.Nx, bend.Ny, kappa, bm, L, P_xx, P_yy, P_xy,
        np.ascontiguousarray(wo_x), np.ascontiguousarray(wo_y),
        np.ascontiguousarray(kappa.transpose(2, 0, 1).reshape(16, 3 * ng)),
        np.ascontiguousarray(bm.transpose(2, 0, 1).reshape(2 * nf, 3 * ng)),
    )


def element_fields(ops: StrainOperators, We: np.ndarray):
    """Generalised strains and slopes at the quadrature points.

    Parameters
    ----------
    ops : StrainOperators
    We : ndarray, shape (ne, nd)
        Element DOF values (constrained DOFs zero).

    Returns
    -------
    e : ndarray, shape (ne, ng, 6)
        ``[eps_x, eps_y, gamma_xy, kappa_x, kappa_y, kappa_xy]`` (Eq. 2 corrected).
    wxt, wyt : ndarray, shape (ne, ng)
        Total slopes ``w_o,x + w,x`` and ``w_o,y + w,y``.
    """
    ne = We.shape[0]
    ng = ops.Nx.shape[0]
    wb = We[:, :16]
    wx = wb @ ops.Nx.T
    wy = wb @ ops.Ny.T
    e = np.empty((ne, ng, 6))
    e[:, :, :3] = (We[:, 16:] @ ops.membrane_flat).reshape(ne, ng, 3)
    e[:, :, 3:] = (wb @ ops.kappa_flat).reshape(ne, ng, 3)
    e[:, :, 0] += 0.5 * wx * wx + ops.wo_x * wx
    e[:, :, 1] += 0.5 * wy * wy + ops.wo_y * wy
    e[:, :, 2] += wx * wy + ops.wo_x * wy + ops.wo_y * wx
    return e, ops.wo_x + wx, ops.wo_y + wy


def linearised_operator(ops: StrainOperators, wxt: np.ndarray, wyt: np.ndarray) -> np.ndarray:
    """``L = de/dW`` at every quadrature point, shape (ne, ng, 6, nd) (reference form)."""
    ne = wxt.shape[0]
    L = np.broadcast_to(ops.L_static, (ne,) + ops.L_static.shape).copy()
    L[:, :, 0, :16] = wxt[:, :, None] * ops.Nx
    L[:, :, 1, :16] = wyt[:, :, None] * ops.Ny
    L[:, :, 2, :16] = wxt[:, :, None] * ops.Ny + wyt[:, :, None] * ops.Nx
    return L


@dataclass(frozen=True)
class SectionTensors:
    """Temperature-dependent products of the strain operators (one per section).

    With ``X = [Nx; 0; Ny]``, ``Y = [0; Ny; Nx]`` (so the bending columns of the
    membrane strain are ``wxt X + wyt Y``) and ``Kb`` the curvature operator, the
    element tangent is a sum of fixed matrices weighted by the slopes and
    resultants at the quadrature points:

        K_bb = sum_g w_g [wxt^2 X'AX + wxt wyt (X'AY + Y'AX) + wyt^2 Y'AY
                          + wxt (X'B Kb + Kb'B X) + wyt (Y'B Kb + Kb'B Y)
                          + N_x Nx Nx' + N_y Ny Ny' + N_xy (Nx Ny' + Ny Nx')] + sum_g w_g Kb'D Kb
        K_bm = sum_g w_g [wxt X'A Bm + wyt Y'A Bm] + sum_g w_g Kb'B Bm
        K_mm = sum_g w_g Bm'A Bm

    so one tangent costs a few matrix products over ``(element, point)``.
    """

    bb: np.ndarray        # (8 ng, 256): slope- and resultant-weighted matrices
    bb_const: np.ndarray  # (16, 16)
    bm: np.ndarray        # (2 ng, 16 nmd)
    bm_const: np.ndarray  # (16, nmd)
    mm: np.ndarray        # (nmd, nmd)


def section_tensors(ops: StrainOperators, C: np.ndarray) -> SectionTensors:
    """Precompute :class:`SectionTensors` for the laminate stiffness ``C`` (6, 6)."""
    A, B, D = C[:3, :3], C[:3, 3:], C[3:, 3:]
    ng = ops.Nx.shape[0]
    w = ops.weights
    X = np.zeros((ng, 3, 16))
    X[:, 0] = ops.Nx
    X[:, 2] = ops.Ny
    Y = np.zeros((ng, 3, 16))
    Y[:, 1] = ops.Ny
    Y[:, 2] = ops.Nx
    Kb = ops.kappa
    Bm = ops.membrane
    nmd = Bm.shape[2]

    def quad(P, M, Q):
        return np.einsum("gia,ij,gjb->gab", P, M, Q)

    XAY = quad(X, A, Y)
    XBK = quad(X, B, Kb)
    YBK = quad(Y, B, Kb)
    terms = [quad(X, A, X), XAY + XAY.transpose(0, 2, 1), quad(Y, A, Y),
             XBK + XBK.transpose(0, 2, 1), YBK + YBK.transpose(0, 2, 1)]
    bb = np.stack([t.reshape(ng, 256) for t in terms], axis=1)
    bb = np.concatenate([bb, np.stack([ops.P_xx, ops.P_yy, ops.P_xy], axis=1)], axis=1)
    bb_const = np.einsum("g,gab->ab", w, quad(Kb, D, Kb))
    bm = np.stack([quad(X, A, Bm).reshape(ng, -1), quad(Y, A, Bm).reshape(ng, -1)], axis=1)
    bm_const = np.einsum("g,gab->ab", w, quad(Kb, B, Bm))
    mm = np.einsum("g,gab->ab", w, quad(Bm, A, Bm))
    return SectionTensors(bb.reshape(8 * ng, 256), bb_const, bm.reshape(2 * ng, 16 * nmd),
                          bm_const, mm)


@dataclass(frozen=True)
class SectionTensorBasis:
    """:class:`SectionTensors` of the 18 unit laminate matrices (one per model).

    ``section_tensors`` is linear in ``A``, ``B`` and ``D``, so the tensors of any
    section are a weighted sum of these, with the 18 independent entries of the
    three symmetric 3 x 3 blocks as weights (one small matrix product instead of
    re-forming the quadratic forms at every temperature).
    """

    index: tuple  # (block row, block col, i, j) of each unit matrix
    stacked: np.ndarray  # (18, size) flattened tensors, less the C-independent part
    offset: np.ndarray  # (size,) the C-independent part (geometric-stiffness matrices)
    shapes: tuple  # shapes of (bb, bb_const, bm, bm_const, mm)

    def tensors(self, C: np.ndarray) -> SectionTensors:
        w = np.array([C[3 * r + i, 3 * c + j] for r, c, i, j in self.index])
        flat = self.offset + w @ self.stacked
        parts, k = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape))
            parts.append(flat[k : k + size].reshape(shape))
            k += size
        return SectionTensors(*parts)


def section_tensor_basis(ops: StrainOperators) -> SectionTensorBasis:
    """Tabulate :class:`SectionTensorBasis` for the strain operators ``ops``."""
    def flat(t):
        return np.concatenate([x.ravel() for x in (t.bb, t.bb_const, t.bm, t.bm_const, t.mm)])

    t0 = section_tensors(ops, np.zeros((6, 6)))
    offset = flat(t0)
    shapes = tuple(x.shape for x in (t0.bb, t0.bb_const, t0.bm, t0.bm_const, t0.mm))
    index = []
    rows = []
    for r, c in ((0, 0), (0, 1), (1, 1)):  # A, B, D blocks
        for i in range(3):
            for j in range(i, 3):
                E = np.zeros((6, 6))
                E[3 * r + i, 3 * c + j] = E[3 * r + j, 3 * c + i] = 1.0
                E[3 * c + i, 3 * r + j] = E[3 * c + j, 3 * r + i] = 1.0
                rows.append(flat(section_tensors(ops, E)) - offset)
                index.append((r, c, i, j))
    return SectionTensorBasis(tuple(index), np.array(rows), offset, shapes)


def element_force_tangent(
    ops: StrainOperators, We: np.ndarray, C: np.ndarray, s0: np.ndarray, tangent: bool = True,
    tensors: SectionTensors | None = None,
):
    """Element internal forces and (optionally) tangent matrices.

    Parameters
    ----------
    ops : StrainOperators
    We : ndarray, shape (ne, nd)
    C : ndarray, shape (6, 6)
        Laminate stiffness ``[[A, B], [B, D]]`` at the current temperature.
    s0 : ndarray, shape (6,)
        ``[N_T - N_r; M_T - M_r]`` at the current temperature.
    tangent : bool
        Also return element tangents.
    tensors : SectionTensors, optional
        Precomputed for ``C`` (computed here when absent).

    Returns
    -------
    fe : ndarray, shape (ne, nd)
    Ke : ndarray, shape (ne, nd, nd) or None
    s : ndarray, shape (ne, ng, 6)
        Resultants ``[N; M]`` at the quadrature points.
    """
    e, wxt, wyt = element_fields(ops, We)
    s = e @ C.T - s0
    ne, ng = wxt.shape
    nmd = ops.membrane.shape[2]
    sw = s * ops.weights[None, :, None]
    fe = np.empty((ne, 16 + nmd))
    cx = wxt * sw[:, :, 0] + wyt * sw[:, :, 2]
    cy = wyt * sw[:, :, 1] + wxt * sw[:, :, 2]
    fe[:, :16] = cx @ ops.Nx + cy @ ops.Ny + sw[:, :, 3:].reshape(ne, 3 * ng) @ ops.kappa_flat.T
    fe[:, 16:] = sw[:, :, :3].reshape(ne, 3 * ng) @ ops.membrane_flat.T
    if not tangent:
        return fe, None, s
    if tensors is None:
        tensors = section_tensors(ops, C)
    w = ops.weights[None, :]
    coef = np.empty((ne, ng, 8))
    coef[:, :, 0] = w * wxt * wxt
    coef[:, :, 1] = w * wxt * wyt
    coef[:, :, 2] = w * wyt * wyt
    coef[:, :, 3] = w * wxt
    coef[:, :, 4] = w * wyt
    coef[:, :, 5:] = sw[:, :, :3]
    Ke = np.empty((ne, 16 + nmd, 16 + nmd))
    Ke[:, :16, :16] = (coef.reshape(ne, 8 * ng) @ tensors.bb).reshape(ne, 16, 16) + tensors.bb_const
    kbm = (coef[:, :, 3:5].reshape(ne, 2 * ng) @ tensors.bm).reshape(ne, 16, nmd) + tensors.bm_const
    Ke[:, :16, 16:] = kbm
    Ke[:, 16:, :16] = kbm.transpose(0, 2, 1)
    Ke[:, 16:, 16:] = tensors.mm
    return fe, Ke, s


def element_energy(ops: StrainOperators, We: np.ndarray, C: np.ndarray, s0: np.ndarray) -> float:
    """Strain energy ``U = int 1/2 e' C e - e' s0 dA`` (J) of the whole panel."""
    e, _, _ = element_fields(ops, We)
    dens = 0.5 * np.einsum("egi,ij,egj->eg", e, C, e) - e @ s0
    return float(np.sum(dens * ops.weights[None, :]))
