"""Uniform rectangular meshes of the panel and their degree-of-freedom maps.

The panel ``[0, a] x [0, b]`` is cut into ``nx x ny`` equal rectangles. Node
``n = j (nx + 1) + i`` sits at ``(x_i, y_j)``; element ``e = j nx + i`` has its
lower-left corner at node ``(i, j)``.

Full DOF vector (before boundary conditions)::

    [ W_b (4 nn) | u (k nn) | v (k nn) ]

with ``W_b`` ordered node by node as ``(w, w,x, w,y, w,xy)`` and ``k = 1``
(bilinear membrane) or ``k = 4`` (bicubic Hermite ``u, u,x, u,y, u,xy``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .element import LOCAL_NODES

MEMBRANE_DOFS_PER_NODE = {"bilinear": 1, "bicubic": 4}


@dataclass(frozen=True)
class Mesh:
    """A uniform ``nx x ny`` rectangular mesh of ``[0, a] x [0, b]``.

    Attributes
    ----------
    nx, ny : int
        Elements streamwise (x) and spanwise (y).
    a, b : float
        Panel length and width (m).
    x, y : ndarray, shapes (nx + 1,), (ny + 1,)
        Node coordinates (m).
    element_nodes : ndarray of int, shape (ne, 4)
        Global node numbers of each element, local order of
        :data:`solver.element.LOCAL_NODES`.
    element_origin : ndarray, shape (ne, 2)
        Lower-left corner of each element (m).
    """

    nx: int
    ny: int
    a: float
    b: float
    x: np.ndarray
    y: np.ndarray
    element_nodes: np.ndarray
    element_origin: np.ndarray

    @property
    def dx(self) -> float:
        return self.a / self.nx

    @property
    def dy(self) -> float:
        return self.b / self.ny

    @property
    def n_nodes(self) -> int:
        return (self.nx + 1) * (self.ny + 1)

    @property
    def n_elements(self) -> int:
        return self.nx * self.ny

    def node_xy(self) -> np.ndarray:
        """Node coordinates, shape (nn, 2), node ``j (nx+1) + i`` at ``(x_i, y_j)``."""
        X, Y = np.meshgrid(self.x, self.y)
        return np.column_stack([X.ravel(), Y.ravel()])


def rectangular_mesh(a: float, b: float, nx: int, ny: int) -> Mesh:
    """Build the uniform mesh of ``[0, a] x [0, b]`` with ``nx x ny`` elements."""
    if nx < 1 or ny < 1:
        raise ValueError(f"mesh: nx and ny must be >= 1 (got {nx}, {ny})")
    x = np.linspace(0.0, a, nx + 1)
    y = np.linspace(0.0, b, ny + 1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    nodes = np.empty((nx * ny, 4), dtype=np.int64)
    for k, (di, dj) in enumerate(LOCAL_NODES):
        nodes[:, k] = (j + dj) * (nx + 1) + (i + di)
    origin = np.column_stack([x[i], y[j]])
    return Mesh(nx, ny, float(a), float(b), x, y, nodes, origin)


def element_dofs(mesh: Mesh, membrane: str) -> np.ndarray:
    """Full-vector DOF indices of each element.

    Parameters
    ----------
    mesh : Mesh
    membrane : {"bilinear", "bicubic"}

    Returns
    -------
    ndarray of int, shape (ne, 16 + 8 k)
        Local order ``[w DOFs (16) | u DOFs (4 k) | v DOFs (4 k)]``.
    """
    k = MEMBRANE_DOFS_PER_NODE[membrane]
    nn = mesh.n_nodes
    en = mesh.element_nodes
    c4 = np.arange(4)
    bend = (4 * en[:, :, None] + c4).reshape(len(en), 16)
    if k == 1:
        u = 4 * nn + en
        v = 4 * nn + nn + en
    else:
        u = (4 * nn + 4 * en[:, :, None] + c4).reshape(len(en), 16)
        v = u + 4 * nn
    return np.hstack([bend, u, v])


def full_dof_count(mesh: Mesh, membrane: str) -> tuple[int, int]:
    """Numbers of bending and membrane DOFs of the full (unconstrained) vector."""
    k = MEMBRANE_DOFS_PER_NODE[membrane]
    return 4 * mesh.n_nodes, 2 * k * mesh.n_nodes
