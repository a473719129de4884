"""Boundary conditions as masks of constrained DOFs (formulation sec. 1).

Transverse (every edge alike):

* ``simply_supported``: on an edge ``x = const``: ``w = w,y = 0``; on ``y = const``:
  ``w = w,x = 0`` (the deflection and its tangential derivative vanish; the
  normal slope and the twist ``w,xy`` are free).
* ``clamped``: ``w = w,x = w,y = w,xy = 0`` on every edge.

In-plane:

* ``immovable`` (the paper's case): ``u = v = 0`` on every edge.
* ``movable``: the edges are free in-plane (no normal or shear traction restrained,
  so thermal expansion is free); only the three in-plane rigid-body motions are
  removed, statically determinately: ``u = v = 0`` at the corner ``(0, 0)`` and
  ``v = 0`` at the corner ``(a, 0)``.

For the bicubic Hermite membrane, a displacement held along an edge also has its
tangential derivative held (``u = 0`` on ``x = 0`` implies ``u,y = 0`` there).
"""

from __future__ import annotations

import numpy as np

from .mesh import MEMBRANE_DOFS_PER_NODE, Mesh

BOUNDARIES = ("clamped", "simply_supported")
INPLANE = ("immovable", "movable")


def _edge_nodes(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (nn,) of nodes on an ``x = const`` and a ``y = const`` edge."""
    i = np.tile(np.arange(mesh.nx + 1), mesh.ny + 1)
    j = np.repeat(np.arange(mesh.ny + 1), mesh.nx + 1)
    on_x_edge = (i == 0) | (i == mesh.nx)
    on_y_edge = (j == 0) | (j == mesh.ny)
    return on_x_edge, on_y_edge


def bending_constraints(mesh: Mesh, boundary: str) -> np.ndarray:
    """Mask (4 nn,) of constrained bending DOFs ``(w, w,x, w,y, w,xy)`` per node."""
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary must be one of {BOUNDARIES} (got {boundary!r})")
    on_x, on_y = _edge_nodes(mesh)
    fixed = np.zeros((mesh.n_nodes, 4), dtype=bool)
    if boundary == "clamped":
        fixed[on_x | on_y] = True
    else:
        fixed[on_x, 0] = fixed[on_x, 2] = True  # w, w,y on x = const
        fixed[on_y, 0] = fixed[on_y, 1] = True  # w, w,x on y = const
    return fixed.ravel()


def membrane_constraints(mesh: Mesh, inplane: str, membrane: str) -> np.ndarray:
    """Mask (2 k nn,) of constrained membrane DOFs, ordered ``[u block | v block]``."""
    if inplane not in INPLANE:
        raise ValueError(f"inplane must be one of {INPLANE} (got {inplane!r})")
    k = MEMBRANE_DOFS_PER_NODE[membrane]
    on_x, on_y = _edge_nodes(mesh)
    fu = np.zeros((mesh.n_nodes, k), dtype=bool)
    fv = np.zeros((mesh.n_nodes, k), dtype=bool)
    # component indices: value, and the derivative tangential to each edge kind
    if inplane == "movable":
        corner0 = 0  # node (0, 0)
        corner1 = mesh.nx  # node (a, 0)
        fu[corner0, 0] = fv[corner0, 0] = True
        fv[corner1, 0] = True
        return np.concatenate([fu.ravel(), fv.ravel()])
    tan_x_edge = [0] if k == 1 else [0, 2]  # along x = const the tangent is y
    tan_y_edge = [0] if k == 1 else [0, 1]
    for comp in tan_x_edge:
        fv[on_x, comp] = True
        fu[on_x, comp] = True
    for comp in tan_y_edge:
        fu[on_y, comp] = True
        fv[on_y, comp] = True
    return np.concatenate([fu.ravel(), fv.ravel()])
