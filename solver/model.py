"""The FE panel model: the only place that assembles (formulation secs. 1-4).

:func:`build_model` turns a validated :class:`~solver.config.PanelConfig` into a
frozen :class:`PanelModel` holding the mesh, DOF maps, boundary conditions,
tabulated shape functions, the mass matrix and the piston-theory operators.
The nonlinear operators are pure functions of ``(model, W, dT)``:
:func:`internal_force` returns ``f(W)`` and ``K_tan(W)``, :func:`residual`
adds the aerodynamic terms ``lambda (A_a W_b + P_sal)`` and a uniform pressure.

Symbols
-------
=========  ==============================================================
``W``      free DOF vector ``[W_b (n_b) | W_m (n_m)]`` (m, rad, 1/m)
``w_o``    initial shape ``4 H x (a - x) / a^2`` (Eq. 4), ``H = (H/h) h``
``M_b``    ``rho h int N_w' N_w dA`` (no rotary inertia)
``A_a``    ``D110 / a^3 int N_w' N_w,x dA`` (not symmetric)
``P_sal``  ``D110 / a^3 int N_w' w_o,x dA``
``D110``   ``D(1,1)`` of the laminate with all plies at 0 deg, at ``T_ref``
``omega0`` ``sqrt(D110 / (rho h a^4))`` (rad/s)
=========  ==============================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import assembly
from .bc import bending_constraints, membrane_constraints
from .element import ElementTable, bfs_shape, bilinear_shape, hermite_1d
from .mesh import Mesh, element_dofs, full_dof_count, rectangular_mesh


@dataclass(frozen=True)
class Section:
    """Laminate section constants at one temperature (formulation sec. 2).

    Attributes
    ----------
    dT : float
        Temperature rise above ``T_ref`` (deg C).
    C : ndarray, shape (6, 6)
        ``[[A, B], [B, D]]`` (N/m, N, N m).
    s0 : ndarray, shape (6,)
        ``[N_T - N_r; M_T - M_r]`` (N/m, N).
    """

    dT: float
    C: np.ndarray
    s0: np.ndarray


@dataclass(frozen=True, eq=False)
class PanelModel:
    """Assembled, temperature-independent data of one panel discretisation.

    Attributes
    ----------
    config : PanelConfig
        The validated configuration it was built from.
    mesh : Mesh
    membrane : str
        ``"bilinear"`` or ``"bicubic"`` in-plane interpolation.
    a, b, h, H : float
        Length, width, thickness, initial rise (m).
    ops : assembly.StrainOperators
    edofs : ndarray of int, shape (ne, nd)
        Full-vector DOFs of each element.
    free : ndarray of int, shape (n,)
        Full-vector index of each free DOF (bending ones first).
    n_b, n_m : int
        Numbers of free bending and membrane DOFs.
    scatter : assembly.Scatter
        Element-to-CSR map of the ``n x n`` tangent.
    M_b, A_a : scipy.sparse.csr_matrix, shape (n_b, n_b)
        Mass (kg) and aerodynamic stiffness (N/m per unit lambda) matrices.
    P_sal, F_p : ndarray, shape (n_b,)
        Static aerodynamic load per unit lambda (N) and load of a unit uniform
        pressure acting in +z (N per Pa).
    D110, omega0, rho_h : float
        Reference stiffness (N m), frequency (rad/s), mass per area (kg/m^2).
    dof_scale : ndarray, shape (n,)
        Typical size of each DOF (``h``, ``h/dx``, ...) for convergence norms.
    """

    config: object
    mesh: Mesh
    membrane: str
    a: float
    b: float
    h: float
    H: float
    bend: ElementTable
    memb: ElementTable
    ops: assembly.StrainOperators
    edofs: np.ndarray
    free: np.ndarray
    n_b: int
    n_m: int
    scatter: assembly.Scatter
    M_b: sp.csr_matrix
    A_a: sp.csr_matrix
    P_sal: np.ndarray
    F_p: np.ndarray
    D110: float
    omega0: float
    rho_h: float
    dof_scale: np.ndarray
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n(self) -> int:
        """Number of free DOFs."""
        return self.n_b + self.n_m

    @property
    def is_flat(self) -> bool:
        return self.H == 0.0

    def zeros(self) -> np.ndarray:
        """A zero free DOF vector."""
        return np.zeros(self.n)

    def section(self, dT: float) -> Section:
        """Laminate section constants at ``T_ref + dT`` (cached per model)."""
        key = float(dT)
        sec = self.cache.get(("section", key))
        if sec is None:
            if len(self.cache) > 4096:
                self.cache.clear()
            sec = self.cache[("section", key)] = section_at(self.config, key)
        return sec

    def full_vector(self, W: np.ndarray) -> np.ndarray:
        """Expand a free vector (n,) to the full vector with zeros at constraints."""
        nb_full, nm_full = full_dof_count(self.mesh, self.membrane)
        out = np.zeros(nb_full + nm_full)
        out[self.free] = W
        return out

    def element_values(self, W: np.ndarray) -> np.ndarray:
        """Element DOF values, shape (ne, nd)."""
        return self.full_vector(W)[self.edofs]

    def nodal_deflection(self, W: np.ndarray) -> np.ndarray:
        """Deflection ``w`` at the nodes (m), shape (ny + 1, nx + 1)."""
        full = self.full_vector(W)
        return full[0 : 4 * self.mesh.n_nodes : 4].reshape(self.mesh.ny + 1, self.mesh.nx + 1)

    def initial_shape(self, x: np.ndarray) -> np.ndarray:
        """``w_o(x) = 4 H x (a - x) / a^2`` (m)."""
        x = np.asarray(x, dtype=float)
        return 4.0 * self.H * x * (self.a - x) / self.a**2

    def deflection_at(self, W: np.ndarray, x, y) -> np.ndarray:
        """Deflection ``w(x, y)`` (m) from the Hermite interpolation, any points.

        Parameters
        ----------
        W : ndarray, shape (n,)
        x, y : array_like
            Coordinates (m), broadcast together.
        """
        return self.deflection_matrix(x, y) @ self.full_vector(W)[: 4 * self.mesh.n_nodes]

    def deflection_matrix(self, x, y) -> np.ndarray:
        """Matrix ``S`` (npts, 4 nn) with ``w(x_p, y_p) = S @ W_b_full``."""
        x, y = np.broadcast_arrays(np.atleast_1d(np.asarray(x, float)), np.atleast_1d(y))
        x, y = x.ravel(), np.asarray(y, float).ravel()
        m = self.mesh
        if np.any((x < -1e-12) | (x > self.a + 1e-12) | (y < -1e-12) | (y > self.b + 1e-12)):
            raise ValueError("deflection_at: points must lie on the panel [0, a] x [0, b]")
        i = np.clip((x / m.dx).astype(int), 0, m.nx - 1)
        j = np.clip((y / m.dy).astype(int), 0, m.ny - 1)
        xi = x / m.dx - i
        eta = y / m.dy - j
        S = np.zeros((x.size, 4 * m.n_nodes))
        for p in range(x.size):
            hx = hermite_1d(np.array([xi[p]]), m.dx)[0, :, 0]
            hy = hermite_1d(np.array([eta[p]]), m.dy)[0, :, 0]
            e = j[p] * m.nx + i[p]
            for k, (nxi, neta) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
                vx, sx = (0, 1) if nxi == 0 else (2, 3)
                vy, sy = (0, 1) if neta == 0 else (2, 3)
                node = m.element_nodes[e, k]
                vals = (hx[vx] * hy[vy], hx[sx] * hy[vy], hx[vx] * hy[sy], hx[sx] * hy[sy])
                S[p, 4 * node : 4 * node + 4] += vals
        return S


def section_at(config, dT: float) -> Section:
    """Section constants ``C`` and ``s0`` of a configuration at ``T_ref + dT``."""
    from .laminate import laminate_state

    lam = laminate_state(config, config.T_ref + dT)
    C = np.block([[lam.A, lam.B], [lam.B, lam.D]])
    s0 = np.concatenate([lam.N_T - lam.N_r, lam.M_T - lam.M_r])
    C.setflags(write=False)
    s0.setflags(write=False)
    return Section(dT, C, s0)


def build_model(config, *, nx: int | None = None, ny: int | None = None,
                membrane: str | None = None, n_gauss: int | None = None) -> PanelModel:
    """Build the FE model of a panel.

    Parameters
    ----------
    config : PanelConfig or str or dict
        Anything :func:`solver.config.load_config` accepts.
    nx, ny, membrane, n_gauss : optional
        Override the ``[mesh]`` section (mesh-convergence studies).

    Returns
    -------
    PanelModel

    Raises
    ------
    ConfigError
        Invalid configuration, or a mesh whose estimated memory
        (:func:`solver.limits.fe_memory_estimate`) exceeds the available memory.
    """
    from .config import load_config, with_overrides
    from .laminate import d110, laminate_state, reference_frequency

    config = load_config(config)
    over = {}
    if nx is not None:
        over["mesh.nx"] = int(nx)
    if ny is not None:
        over["mesh.ny"] = int(ny)
    if membrane is not None:
        over["mesh.membrane"] = membrane
    if n_gauss is not None:
        over["mesh.gauss"] = int(n_gauss)
    if over:
        config = with_overrides(config, over)
    return _build(config, d110(config), reference_frequency(config),
                  laminate_state(config, config.T_ref).rho_h)


def _build(config, D110: float, omega0: float, rho_h: float) -> PanelModel:
    from .limits import check_fe_memory

    p, ms = config.panel, config.mesh
    check_fe_memory(ms.nx, ms.ny, ms.membrane, ms.gauss)  # before any allocation
    a, b, h = float(p.a), float(p.b), float(p.h)
    H = float(p.H)
    mesh = rectangular_mesh(a, b, ms.nx, ms.ny)
    membrane = ms.membrane
    bend = bfs_shape(ms.gauss, mesh.dx, mesh.dy)
    memb = bend if membrane == "bicubic" else bilinear_shape(ms.gauss, mesh.dx, mesh.dy)

    # initial shape slopes at the quadrature points
    xq = mesh.element_origin[:, 0:1] + bend.xi[None, :] * mesh.dx
    wo_x = 4.0 * H * (a - 2.0 * xq) / a**2
    wo_y = np.zeros_like(wo_x)
    ops = assembly.strain_operators(bend, memb, membrane, wo_x, wo_y)

    edofs = element_dofs(mesh, membrane)
    fixed = np.concatenate(
        [bending_constraints(mesh, p.boundary), membrane_constraints(mesh, p.inplane, membrane)]
    )
    free = np.flatnonzero(~fixed)
    nb_full, _ = full_dof_count(mesh, membrane)
    n_b = int(np.count_nonzero(free < nb_full))
    n = len(free)
    index = np.full(len(fixed), n, dtype=np.int64)
    index[free] = np.arange(n)
    rows = index[edofs]
    scatter = assembly.make_scatter(rows, n)

    rows_b = np.where(rows[:, :16] < n_b, rows[:, :16], n_b)
    sc_b = assembly.make_scatter(rows_b, n_b)
    wts = bend.weights
    Me = rho_h * np.einsum("g,ga,gb->ab", wts, bend.N, bend.N)
    ne = mesh.n_elements
    M_b = sc_b.matrix(np.broadcast_to(Me, (ne, 16, 16)))
    Ae = (D110 / a**3) * np.einsum("g,ga,gb->ab", wts, bend.N, bend.Nx)
    A_a = sc_b.matrix(np.broadcast_to(Ae, (ne, 16, 16)))
    P_sal = sc_b.vector((D110 / a**3) * np.einsum("g,ga,eg->ea", wts, bend.N, wo_x))
    F_p = sc_b.vector(np.broadcast_to(np.einsum("g,ga->a", wts, bend.N), (ne, 16)))

    # typical DOF sizes for convergence norms: w ~ h, slopes ~ h/dx, membrane ~ h^2/a
    comp_scale = np.array([h, h / mesh.dx, h / mesh.dy, h / (mesh.dx * mesh.dy)])
    full_scale = np.empty(len(fixed))
    full_scale[:nb_full] = np.tile(comp_scale, mesh.n_nodes)
    if membrane == "bilinear":
        full_scale[nb_full:] = h * h / a
    else:
        mscale = (h * h / a) * comp_scale / h
        full_scale[nb_full:] = np.tile(mscale, 2 * mesh.n_nodes)
    for arr in (edofs, free, P_sal, F_p, full_scale):
        arr.setflags(write=False)
    return PanelModel(
        config=config, mesh=mesh, membrane=membrane, a=a, b=b, h=h, H=H,
        bend=bend, memb=memb, ops=ops, edofs=edofs, free=free, n_b=n_b, n_m=n - n_b,
        scatter=scatter, M_b=M_b, A_a=A_a, P_sal=P_sal, F_p=F_p, D110=float(D110),
        omega0=float(omega0), rho_h=float(rho_h), dof_scale=full_scale[free],
    )


def internal_force(model: PanelModel, W: np.ndarray, dT: float, tangent: bool = True):
    """Internal force ``f(W) = dU/dW`` and tangent ``K_tan = d2U/dW2`` at ``T_ref + dT``.

    Parameters
    ----------
    model : PanelModel
    W : ndarray, shape (n,)
        Free DOF vector.
    dT : float
        Uniform temperature rise (deg C).
    tangent : bool
        Also assemble ``K_tan``.

    Returns
    -------
    f : ndarray, shape (n,)
        Internal force (N, N m).
    K : scipy.sparse.csr_matrix, shape (n, n), or None
        Symmetric tangent stiffness.
    """
    sec = model.section(dT)
    We = model.element_values(W)
    tensors = None
    if tangent:
        key = ("tensors", sec.dT)
        tensors = model.cache.get(key)
        if tensors is None:
            basis = model.cache.get("tensor_basis")
            if basis is None:
                basis = model.cache["tensor_basis"] = assembly.section_tensor_basis(model.ops)
            tensors = model.cache[key] = basis.tensors(sec.C)
    fe, Ke, _ = assembly.element_force_tangent(model.ops, We, sec.C, sec.s0, tangent, tensors)
    f = model.scatter.vector(fe)
    K = model.scatter.matrix(Ke) if tangent else None
    return f, K


def strain_energy(model: PanelModel, W: np.ndarray, dT: float) -> float:
    """Strain energy ``U(W)`` (J) at ``T_ref + dT`` (formulation sec. 4)."""
    sec = model.section(dT)
    return assembly.element_energy(model.ops, model.element_values(W), sec.C, sec.s0)


def aero_matrix_full(model: PanelModel) -> sp.csr_matrix:
    """``A_a`` on the sparsity pattern of the tangent, shape (n, n) (cached per model).

    Sharing the tangent's pattern lets ``K_tan + lambda A_a`` be formed by adding
    the ``data`` arrays, and keeps the banded-solver map valid.
    """
    A = model.cache.get("A_a_full")
    if A is None:
        b = model.bend
        Ae = (model.D110 / model.a**3) * np.einsum("g,ga,gb->ab", b.weights, b.N, b.Nx)
        nd = model.edofs.shape[1]
        Ke = np.zeros((model.mesh.n_elements, nd, nd))
        Ke[:, :16, :16] = Ae
        A = model.cache["A_a_full"] = model.scatter.matrix(Ke)
    return A


def banded_solver(model: PanelModel):
    """Map from the tangent's CSR data to LAPACK band storage (cached per model).

    The free DOFs are renumbered node by node, which gives a bandwidth of about
    ``(nx + 2) x (DOFs per node)``; the Newton systems are then solved with
    ``scipy.linalg.solve_banded`` (LAPACK ``gbsv``), several times faster than a
    dense or general sparse LU at these sizes.

    Returns
    -------
    BandedSolver
        ``.solve(K_csr, rhs) -> x`` for any matrix on the tangent's pattern and
        ``.is_positive_definite(K_csr)`` (banded Cholesky).
    """
    solver = model.cache.get("banded")
    if solver is not None:
        return solver
    import scipy.linalg as sla

    nb_full, _ = full_dof_count(model.mesh, model.membrane)
    nn = model.mesh.n_nodes
    k = 1 if model.membrane == "bilinear" else 4
    full = model.free
    node = np.where(full < nb_full, full // 4,
                    ((full - nb_full) % (k * nn)) // k)
    perm = np.lexsort((full, node))  # new position -> old index
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    sc = model.scatter
    rows = np.repeat(np.arange(sc.n), np.diff(sc.indptr))
    r, c = inv[rows], inv[sc.indices]
    lower = int(np.max(r - c))
    upper = int(np.max(c - r))
    pos = (upper + r - c) * sc.n + c

    class BandedSolver:
        """``solve(K, rhs)`` and ``is_positive_definite(K)`` for K on the tangent's pattern."""

        bandwidth = (lower, upper)

        @staticmethod
        def band(K):
            ab = np.zeros((lower + upper + 1, sc.n))
            ab.flat[pos] = K.data
            return ab

        def solve(self, K, rhs):
            x = sla.solve_banded((lower, upper), self.band(K), rhs[perm], check_finite=False)
            return x[inv]

        def solve_spd(self, K, rhs):
            """Banded Cholesky solve of a symmetric K; None when K is not positive definite."""
            try:
                x = sla.solveh_banded(self.band(K)[: upper + 1], rhs[perm], lower=False,
                                      check_finite=False)
            except sla.LinAlgError:
                return None
            return x[inv]

        def is_positive_definite(self, K) -> bool:
            """Cholesky test of a symmetric K (upper band storage is the top of ``band``)."""
            try:
                sla.cholesky_banded(self.band(K)[: upper + 1], lower=False, check_finite=False)
            except sla.LinAlgError:
                return False
            return True

    solver = model.cache["banded"] = BandedSolver()
    return solver


def residual(model: PanelModel, W: np.ndarray, dT: float, lam: float = 0.0,
             pressure: float = 0.0, tangent: bool = True):
    """Static residual ``Psi(W) = f(W) + lambda (A_a W_b + P_sal) - p F_p`` and its Jacobian.

    Parameters
    ----------
    model : PanelModel
    W : ndarray, shape (n,)
    dT : float
        Temperature rise (deg C).
    lam : float
        Nondimensional dynamic pressure ``lambda = 2 q a^3 / (beta D110)``.
    pressure : float
        Uniform static pressure acting in +z (Pa).
    tangent : bool

    Returns
    -------
    Psi : ndarray, shape (n,)
    J : scipy.sparse.csr_matrix or None
        ``K_tan + lambda A_a`` (not symmetric when ``lambda != 0``).
    """
    f, K = internal_force(model, W, dT, tangent)
    nb = model.n_b
    if lam != 0.0:
        f = f.copy()
        f[:nb] += lam * (model.A_a @ W[:nb] + model.P_sal)
        if tangent:
            Aa = aero_matrix_full(model)
            K = sp.csr_matrix((K.data + lam * Aa.data, K.indices, K.indptr), shape=K.shape)
    if pressure != 0.0:
        f = f.copy()
        f[:nb] -= pressure * model.F_p
    return f, K
