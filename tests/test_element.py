"""Verification of the BFS element, the quadrature, the mesh numbering and the BC masks.

Sources: polynomial exactness is a property of the interpolation (Bogner, Fox & Schmit
1965: the bicubic Hermite rectangle interpolates every bicubic ``sum_{i,j<=3} c_ij x^i y^j``
exactly) and of Gauss-Legendre quadrature (exact for degree ``2 n - 1``); the expected
values are closed-form integrals and derivatives, not outputs of the code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fe_fixtures import bicubic_field, cached_model, isotropic_config

from solver.bc import bending_constraints, membrane_constraints
from solver.element import (
    LOCAL_NODES,
    bfs_shape,
    bilinear_shape,
    gauss_legendre_unit,
    hermite_1d,
)
from solver.mesh import element_dofs, full_dof_count, rectangular_mesh

DX, DY = 0.07, 0.045  # a non-square element (m)


# ----------------------------------------------------------------------------- quadrature
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 8])
def test_gauss_rule_exact_to_degree_2n_minus_1(n):
    """Gauss-Legendre on [0, 1] integrates ``x^k`` exactly (``1 / (k + 1)``) for
    ``k <= 2 n - 1`` (relative 1e-13) and not for ``k = 2 n``, where the error is the rule's
    closed-form remainder ``(n!)^4 / ((2n+1) ((2n)!)^2)`` on [0, 1] (Abramowitz & Stegun
    25.4.30 with ``f^(2n) = (2n)!``), relative 1e-4."""
    x, w = gauss_legendre_unit(n)
    assert x.shape == w.shape == (n,)
    assert np.all((x > 0) & (x < 1)) and np.all(w > 0)
    for k in range(2 * n):
        assert np.sum(w * x**k) == pytest.approx(1.0 / (k + 1), rel=1e-13)
    remainder = math.factorial(n) ** 4 / ((2 * n + 1) * math.factorial(2 * n) ** 2)
    assert 1.0 / (2 * n + 1) - np.sum(w * x ** (2 * n)) == pytest.approx(remainder, rel=1e-4)


def test_tensor_rule_weights_sum_to_element_area():
    """The element tables' weights sum to ``dx dy`` (exact integral of 1), 1e-14 relative."""
    for n in (2, 4, 6):
        assert bfs_shape(n, DX, DY).weights.sum() == pytest.approx(DX * DY, rel=1e-14)
        assert bilinear_shape(n, DX, DY).weights.sum() == pytest.approx(DX * DY, rel=1e-14)


# ----------------------------------------------------------------------------- Hermite 1-D
def test_hermite_1d_nodal_conditions():
    """Cubic Hermite functions: value/slope DOFs are Kronecker deltas at s = 0, 1
    (definition of the interpolation; slopes physical, i.e. d/dx = d/ds / L), to 1e-14."""
    L = 0.37
    H = hermite_1d(np.array([0.0, 1.0]), L)
    # rows: function k; value at (0, 1) and physical slope at (0, 1)
    vals = H[0].T  # (2 points, 4 functions)
    slopes = H[1].T
    np.testing.assert_allclose(vals, [[1, 0, 0, 0], [0, 0, 1, 0]], atol=1e-14)
    np.testing.assert_allclose(slopes, [[0, 1, 0, 0], [0, 0, 0, 1]], atol=1e-14)


def test_hermite_1d_reproduces_cubics():
    """Any cubic ``p`` is reproduced with its first and second derivatives by the 1-D
    Hermite interpolant of ``(p(0), p'(0), p(L), p'(L))``: exact, 1e-12 relative."""
    rng = np.random.default_rng(1)
    L = 0.23
    c = rng.standard_normal(4)
    p = np.polynomial.Polynomial(c)
    s = np.linspace(0, 1, 7)
    H = hermite_1d(s, L)
    dofs = np.array([p(0.0), p.deriv()(0.0), p(L), p.deriv()(L)])
    for d in range(3):
        expect = p.deriv(d)(s * L)
        np.testing.assert_allclose(dofs @ H[d], expect, rtol=1e-12, atol=1e-12 * np.abs(c).max())


# ----------------------------------------------------------------------------- BFS 2-D
def _element_dofs_of(c, x0=0.0, y0=0.0):
    """BFS DOFs ``(p, p_x, p_y, p_xy)`` per local node of the element at (x0, y0)."""
    dofs = np.empty(16)
    for k, (i, j) in enumerate(LOCAL_NODES):
        p, px, py, _, _, pxy = bicubic_field(c, x0 + i * DX, y0 + j * DY)
        dofs[4 * k : 4 * k + 4] = (p, px, py, pxy)
    return dofs


def test_bfs_reproduces_bicubic_polynomials():
    """The BFS shape functions and their first and second derivatives reproduce a random
    bicubic polynomial exactly at the Gauss points (BFS 1965: the element space contains
    every bicubic), relative 1e-11 of the field's size."""
    rng = np.random.default_rng(2)
    table = bfs_shape(4, DX, DY)
    x, y = table.xi * DX, table.eta * DY
    for _ in range(3):
        c = rng.standard_normal((4, 4)) / np.array([1, DX, DX**2, DX**3])[:, None] \
            / np.array([1, DY, DY**2, DY**3])[None, :]
        d = _element_dofs_of(c)
        exact = bicubic_field(c, x, y)
        got = (table.N @ d, table.Nx @ d, table.Ny @ d, table.Nxx @ d, table.Nyy @ d,
               table.Nxy @ d)
        for g, e in zip(got, exact, strict=True):
            np.testing.assert_allclose(g, e, rtol=1e-11, atol=1e-11 * np.abs(e).max())


def test_bfs_does_not_reproduce_quartic():
    """Control for the test above: ``x^4`` is outside the bicubic space, so its Hermite
    interpolant differs at the Gauss points (error > 1e-3 of ``dx^4``, the size of the
    cubic Hermite remainder ``s^2 (1-s)^2 dx^4``)."""
    table = bfs_shape(4, DX, DY)
    x = table.xi * DX
    d = np.empty(16)
    for k, (i, _) in enumerate(LOCAL_NODES):
        xn = i * DX
        d[4 * k : 4 * k + 4] = (xn**4, 4 * xn**3, 0.0, 0.0)
    assert np.max(np.abs(table.N @ d - x**4)) > 1e-3 * DX**4


def test_bilinear_reproduces_bilinear_fields():
    """Bilinear membrane functions reproduce ``a + b x + c y + d x y`` and its first
    derivatives exactly (relative 1e-12)."""
    table = bilinear_shape(3, DX, DY)
    x, y = table.xi * DX, table.eta * DY
    a0, b0, c0, d0 = 0.3, -1.2, 2.5, 7.0
    f = lambda X, Y: a0 + b0 * X + c0 * Y + d0 * X * Y  # noqa: E731
    nodal = np.array([f(i * DX, j * DY) for i, j in LOCAL_NODES])
    np.testing.assert_allclose(table.N @ nodal, f(x, y), rtol=1e-12)
    np.testing.assert_allclose(table.Nx @ nodal, b0 + d0 * y, rtol=1e-12)
    np.testing.assert_allclose(table.Ny @ nodal, c0 + d0 * x, rtol=1e-12)


@pytest.mark.parametrize("n_gauss, exact", [(4, True), (3, False)])
def test_element_mass_integrates_bicubic_square(n_gauss, exact):
    """``d' (rho h int N' N dA) d = rho h int p^2 dA`` for a bicubic ``p``: ``p^2`` has
    degree 6 per direction, integrated exactly by 4 Gauss points (degree 7) and not by 3
    (degree 5). Reference: the closed-form integral of the monomial expansion; 1e-12."""
    c = np.zeros((4, 4))
    c[3, 0], c[0, 3], c[1, 1], c[0, 0] = 1.0 / DX**3, 1.0 / DY**3, 1.0 / (DX * DY), 1.0
    table = bfs_shape(n_gauss, DX, DY)
    d = _element_dofs_of(c)
    M = np.einsum("g,ga,gb->ab", table.weights, table.N, table.N)
    # exact int_0^DX int_0^DY p^2: expand p^2 = sum c_ij c_kl x^(i+k) y^(j+l)
    exact_int = sum(
        c[i, j] * c[k, l] * DX ** (i + k + 1) / (i + k + 1) * DY ** (j + l + 1) / (j + l + 1)
        for i in range(4) for j in range(4) for k in range(4) for l in range(4)
    )
    err = abs(d @ M @ d - exact_int) / exact_int
    if exact:
        assert err < 1e-12
    else:
        assert err > 1e-8


def test_model_deflection_reproduces_bicubic_on_mesh():
    """``PanelModel.deflection_matrix`` (the Hermite interpolation across elements)
    reproduces a global bicubic polynomial at arbitrary points, including element edges
    and the panel corners: exact, relative 1e-11."""
    m = cached_model(isotropic_config(a=0.3, b=0.2, nx=3, ny=2))
    rng = np.random.default_rng(3)
    c = rng.standard_normal((4, 4)) / np.array([1, 0.3, 0.09, 0.027])[:, None]
    xy = m.mesh.node_xy()
    p, px, py, _, _, pxy = bicubic_field(c, xy[:, 0], xy[:, 1])
    Wb_full = np.column_stack([p, px, py, pxy]).ravel()
    x = np.concatenate([rng.uniform(0, 0.3, 20), [0.0, 0.3, 0.1, 0.2, 0.3]])
    y = np.concatenate([rng.uniform(0, 0.2, 20), [0.0, 0.2, 0.1, 0.0, 0.2]])
    got = m.deflection_matrix(x, y) @ Wb_full
    expect = bicubic_field(c, x, y)[0]
    np.testing.assert_allclose(got, expect, rtol=1e-11, atol=1e-11 * np.abs(expect).max())


def test_deflection_outside_panel_is_an_error():
    """Points off ``[0, a] x [0, b]`` raise one ValueError naming the reason."""
    m = cached_model(isotropic_config(nx=2, ny=2))
    with pytest.raises(ValueError, match="points must lie on the panel"):
        m.deflection_at(m.zeros(), 0.31, 0.1)


# ----------------------------------------------------------------------------- mesh & BCs
def test_mesh_numbering_and_element_geometry():
    """Node ``j (nx+1) + i`` sits at ``(x_i, y_j)``; element ``j nx + i`` has its lower-left
    corner at node ``(i, j)`` and nodes counter-clockwise (mesh module docstring)."""
    mesh = rectangular_mesh(0.3, 0.2, 3, 2)
    xy = mesh.node_xy()
    assert xy.shape == (12, 2)
    np.testing.assert_allclose(xy[5], [0.1, 0.1])  # node 5 = (i=1, j=1)
    for e in range(mesh.n_elements):
        i, j = e % 3, e // 3
        np.testing.assert_allclose(mesh.element_origin[e], [0.1 * i, 0.1 * j], atol=1e-15)
        corners = xy[mesh.element_nodes[e]]
        expect = mesh.element_origin[e] + LOCAL_NODES * np.array([mesh.dx, mesh.dy])
        np.testing.assert_allclose(corners, expect, atol=1e-15)
    with pytest.raises(ValueError, match="nx and ny must be >= 1"):
        rectangular_mesh(0.3, 0.2, 0, 2)


@pytest.mark.parametrize("membrane, k", [("bilinear", 1), ("bicubic", 4)])
def test_element_dof_map(membrane, k):
    """Element DOFs: 16 bending DOFs ``4 node + c``, then ``u`` and ``v`` blocks of ``k`` per
    node (offsets ``4 nn`` and ``4 nn + k nn``), as documented in :mod:`solver.mesh`."""
    mesh = rectangular_mesh(0.3, 0.2, 3, 2)
    nn = mesh.n_nodes
    ed = element_dofs(mesh, membrane)
    assert ed.shape == (6, 16 + 8 * k)
    assert full_dof_count(mesh, membrane) == (4 * nn, 2 * k * nn)
    nodes = mesh.element_nodes[4]
    np.testing.assert_array_equal(ed[4, :16], (4 * nodes[:, None] + np.arange(4)).ravel())
    np.testing.assert_array_equal(ed[4, 16 : 16 + 4 * k],
                                  (4 * nn + k * nodes[:, None] + np.arange(k)).ravel())
    np.testing.assert_array_equal(ed[4, 16 + 4 * k :], ed[4, 16 : 16 + 4 * k] + k * nn)


def _edge_kind(mesh):
    i = np.tile(np.arange(mesh.nx + 1), mesh.ny + 1)
    j = np.repeat(np.arange(mesh.ny + 1), mesh.nx + 1)
    return (i == 0) | (i == mesh.nx), (j == 0) | (j == mesh.ny)


@pytest.mark.parametrize("boundary", ["clamped", "simply_supported"])
def test_bending_constraints(boundary):
    """Clamped: all four DOFs of every edge node fixed; simply supported: ``w`` and the
    tangential slope fixed (``w,y`` on ``x = const``, ``w,x`` on ``y = const``), normal slope
    and twist free (formulation sec. 1). Expected mask built node by node from the rule."""
    mesh = rectangular_mesh(0.3, 0.2, 3, 2)
    on_x, on_y = _edge_kind(mesh)
    expect = np.zeros((mesh.n_nodes, 4), bool)
    for node in range(mesh.n_nodes):
        if boundary == "clamped":
            expect[node] = on_x[node] or on_y[node]
        else:
            expect[node, 0] = on_x[node] or on_y[node]
            expect[node, 1] = on_y[node]
            expect[node, 2] = on_x[node]
    mask = bending_constraints(mesh, boundary)
    np.testing.assert_array_equal(mask, expect.ravel())
    # hand count on 3 x 2: 10 edge nodes; SS: w on 10, w,y on the 6 x-edge nodes, w,x on 8
    assert mask.sum() == {"clamped": 40, "simply_supported": 24}[boundary]
    with pytest.raises(ValueError, match="boundary must be one of"):
        bending_constraints(mesh, "free")


@pytest.mark.parametrize("membrane", ["bilinear", "bicubic"])
@pytest.mark.parametrize("inplane", ["immovable", "movable"])
def test_membrane_constraints(inplane, membrane):
    """Immovable: ``u = v = 0`` on every edge, and for the bicubic membrane a held
    displacement also has its tangential derivative held; movable: only the in-plane
    rigid-body motions are removed, ``u = v = 0`` at corner (0, 0) and ``v = 0`` at (a, 0)
    (solver.bc docstring). Expected masks from the rule, node by node."""
    mesh = rectangular_mesh(0.3, 0.2, 3, 2)
    on_x, on_y = _edge_kind(mesh)
    k = 1 if membrane == "bilinear" else 4
    fu = np.zeros((mesh.n_nodes, k), bool)
    fv = np.zeros((mesh.n_nodes, k), bool)
    tan_x = [0] if k == 1 else [0, 2]  # x = const edge: tangent is y -> (value, d/dy)
    tan_y = [0] if k == 1 else [0, 1]
    if inplane == "immovable":
        for node in range(mesh.n_nodes):
            if on_x[node]:
                fu[node, tan_x] = fv[node, tan_x] = True
            if on_y[node]:
                fu[node, tan_y] = fv[node, tan_y] = True
    else:
        fu[0, 0] = fv[0, 0] = True
        fv[mesh.nx, 0] = True
    mask = membrane_constraints(mesh, inplane, membrane)
    np.testing.assert_array_equal(mask, np.concatenate([fu.ravel(), fv.ravel()]))
    # hand counts on 3 x 2 (6 nodes on x = const edges, 8 on y = const, 4 corners shared)
    counts = {("immovable", "bilinear"): 20, ("movable", "bilinear"): 3,
              ("immovable", "bicubic"): 48, ("movable", "bicubic"): 3}
    assert mask.sum() == counts[inplane, membrane]
    with pytest.raises(ValueError, match="inplane must be one of"):
        membrane_constraints(mesh, "sliding", membrane)
