"""Shape functions of the 4-node Bogner-Fox-Schmit (BFS) rectangle and Gauss quadrature.

Elements are small pieces of data (scikit-fem style): :func:`bfs_shape` and
:func:`bilinear_shape` tabulate the shape functions and their derivatives at the
quadrature points of one rectangular element of size ``dx x dy``. Because the mesh
is uniform, one tabulation serves every element.

Symbols (paper, Eq. 1; formulation sec. 1)
-----------------------------------------
========  ==========================================================
``w``     transverse deflection; nodal DOFs ``w, w,x, w,y, w,xy``
``u, v``  in-plane displacements; bilinear (1 DOF a node each) or
          bicubic Hermite (``u, u,x, u,y, u,xy`` a node, BFS 1965)
``N_w``   bicubic Hermite interpolation of ``w`` (16 functions)
========  ==========================================================

Local node order: ``(0, 0), (1, 0), (1, 1), (0, 1)`` in ``(xi, eta)``, i.e.
counter-clockwise from the element's lower-left corner. Within a node, Hermite
DOFs are ordered ``(value, d/dx, d/dy, d2/dxdy)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: local node coordinates (xi, eta) in the unit square, counter-clockwise
LOCAL_NODES = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.int64)


def gauss_legendre_unit(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points and weights on ``[0, 1]``.

    Parameters
    ----------
    n : int
        Number of points; exact for polynomials of degree ``2 n - 1``.

    Returns
    -------
    points, weights : ndarray, shape (n,)
    """
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def hermite_1d(xi: np.ndarray, length: float) -> np.ndarray:
    """Cubic Hermite functions on ``[0, 1]`` and their physical derivatives.

    Parameters
    ----------
    xi : ndarray, shape (n,)
        Points in ``[0, 1]``.
    length : float
        Physical element length (m); slope functions carry it so that their
        DOFs are physical derivatives.

    Returns
    -------
    ndarray, shape (3, 4, n)
        ``[d, k, :]``: ``d``-th physical derivative (0, 1, 2) of function ``k``:
        ``k = 0`` value at 0, ``1`` slope at 0, ``2`` value at 1, ``3`` slope at 1.
    """
    xi = np.asarray(xi, dtype=float)
    L = float(length)
    out = np.empty((3, 4, xi.size))
    s, s2, s3 = xi, xi**2, xi**3
    out[0, 0] = 1 - 3 * s2 + 2 * s3
    out[0, 1] = L * (s - 2 * s2 + s3)
    out[0, 2] = 3 * s2 - 2 * s3
    out[0, 3] = L * (-s2 + s3)
    out[1, 0] = (-6 * s + 6 * s2) / L
    out[1, 1] = 1 - 4 * s + 3 * s2
    out[1, 2] = (6 * s - 6 * s2) / L
    out[1, 3] = -2 * s + 3 * s2
    out[2, 0] = (-6 + 12 * s) / L**2
    out[2, 1] = (-4 + 6 * s) / L
    out[2, 2] = (6 - 12 * s) / L**2
    out[2, 3] = (-2 + 6 * s) / L
    return out


def lagrange_1d(xi: np.ndarray, length: float) -> np.ndarray:
    """Linear Lagrange functions on ``[0, 1]``: ``[d, k, :]`` for ``d = 0, 1``, ``k = 0, 1``."""
    xi = np.asarray(xi, dtype=float)
    out = np.empty((2, 2, xi.size))
    out[0, 0] = 1 - xi
    out[0, 1] = xi
    out[1, 0] = -1.0 / length
    out[1, 1] = 1.0 / length
    return out


@dataclass(frozen=True)
class ElementTable:
    """Shape functions of one element tabulated at its quadrature points.

    Attributes
    ----------
    xi, eta : ndarray, shape (ng,)
        Quadrature points in the unit square (tensor product, ``xi`` fastest).
    weights : ndarray, shape (ng,)
        Quadrature weights times the element area ``dx dy`` (m^2).
    N : ndarray, shape (ng, nf)
        Function values.
    Nx, Ny : ndarray, shape (ng, nf)
        First physical derivatives (1/m).
    Nxx, Nyy, Nxy : ndarray, shape (ng, nf) or None
        Second derivatives (1/m^2); None for the bilinear element.
    """

    xi: np.ndarray
    eta: np.ndarray
    weights: np.ndarray
    N: np.ndarray
    Nx: np.ndarray
    Ny: np.ndarray
    Nxx: np.ndarray | None
    Nyy: np.ndarray | None
    Nxy: np.ndarray | None

    @property
    def n_functions(self) -> int:
        return self.N.shape[1]


def _tensor_points(n_gauss: int, dx: float, dy: float):
    g, wg = gauss_legendre_unit(n_gauss)
    xi = np.tile(g, n_gauss)
    eta = np.repeat(g, n_gauss)
    weights = np.outer(wg, wg).ravel() * dx * dy  # eta-major, xi fastest
    return g, xi, eta, weights


def bfs_shape(n_gauss: int, dx: float, dy: float) -> ElementTable:
    """Bicubic Hermite (BFS) shape functions at ``n_gauss x n_gauss`` Gauss points.

    Function index ``4 * node + c`` with ``c`` in (value, d/dx, d/dy, d2/dxdy).
    """
    g, xi, eta, weights = _tensor_points(n_gauss, dx, dy)
    hx = hermite_1d(g, dx)  # (3, 4, n)
    hy = hermite_1d(g, dy)
    ng = n_gauss * n_gauss
    shape = {key: np.empty((ng, 16)) for key in ("N", "Nx", "Ny", "Nxx", "Nyy", "Nxy")}
    # derivative orders (in x, in y) of each tabulated quantity
    orders = {"N": (0, 0), "Nx": (1, 0), "Ny": (0, 1), "Nxx": (2, 0), "Nyy": (0, 2), "Nxy": (1, 1)}
    for node, (nxi, neta) in enumerate(LOCAL_NODES):
        # 1-D function indices: value/slope at the node's end
        vx, sx = (0, 1) if nxi == 0 else (2, 3)
        vy, sy = (0, 1) if neta == 0 else (2, 3)
        for c, (kx, ky) in enumerate(((vx, vy), (sx, vy), (vx, sy), (sx, sy))):
            for key, (dxo, dyo) in orders.items():
                # point index p = j * n + i: xi index i (fast), eta index j
                shape[key][:, 4 * node + c] = np.outer(hy[dyo, ky], hx[dxo, kx]).ravel()
    return ElementTable(xi, eta, weights, **shape)


def bilinear_shape(n_gauss: int, dx: float, dy: float) -> ElementTable:
    """Bilinear Lagrange shape functions (function index = local node)."""
    g, xi, eta, weights = _tensor_points(n_gauss, dx, dy)
    lx = lagrange_1d(g, dx)
    ly = lagrange_1d(g, dy)
    ng = n_gauss * n_gauss
    N = np.empty((ng, 4))
    Nx = np.empty((ng, 4))
    Ny = np.empty((ng, 4))
    for node, (nxi, neta) in enumerate(LOCAL_NODES):
        N[:, node] = np.outer(ly[0, neta], lx[0, nxi]).ravel()
        Nx[:, node] = np.outer(ly[0, neta], lx[1, nxi]).ravel()
        Ny[:, node] = np.outer(ly[1, neta], lx[0, nxi]).ravel()
    return ElementTable(xi, eta, weights, N, Nx, Ny, None, None, None)
