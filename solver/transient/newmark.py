r"""Newmark / HHT-alpha integration of the full FE equations of motion.

Equations (formulation sec. 4, Eq. 11 before modal reduction), free DOFs
``W = [W_b | W_m]``:

    M_b W_b'' + c M_b W_b' + f_b(W) + lambda (A_a W_b + P_sal) - p F_p = 0
                                                             f_m(W) = 0

with ``c = g_a omega0`` (``g_a = sqrt(lambda C_a)``, Eq. 7), ``f = dU/dW`` the internal
force of :func:`solver.model.internal_force` (von Karman / Marguerre strains, thermal and
SMA recovery resultants at ``T_ref + dT``), ``K_tan`` its tangent, and no in-plane
inertia (the membrane rows are algebraic, as in the paper).

Time discretisation
-------------------
HHT-alpha (Hilber, Hughes and Taylor 1977) with ``alpha`` in ``[-1/3, 0]``,
``beta = (1 - alpha)^2 / 4``, ``gamma = 1/2 - alpha``:

    M_b a_{n+1} + (1 + alpha) [c M_b v_{n+1} + F(W_{n+1})] - alpha [c M_b v_n + F(W_n)] = 0

(``F`` the static residual ``f + lambda (A_a W_b + P_sal) - p F_p``), with the Newmark
updates of ``W_b`` and ``v``. ``alpha = 0`` is the average-acceleration rule
(``beta = 1/4``, ``gamma = 1/2``): unconditionally stable, no numerical dissipation, and
for a linear system the trapezoidal rule of the first-order system (its stability
boundary is the linear system's exactly, for any step). ``alpha < 0`` damps the
unresolved high modes: the spectral radius at ``omega dt -> inf`` is
``(1 + alpha) / (1 - alpha)``; :func:`algorithmic_damping` gives the damping ratio and
period error at any ``omega dt``: ``alpha = -0.1`` damps a mode resolved by 40 steps a
period by a ratio of 4e-5, by 10 steps 2.1e-3, by 4 steps 1.7e-2, and the unresolved
ones by up to 0.18 a step (spectral radius 0.818).

Energy
------
With ``alpha = 0``, the average-acceleration updates give the exact identity

    KE_{n+1} - KE_n = -dW . (F_n + F_{n+1}) / 2 - dW_b . c M_b (v_n + v_{n+1}) / 2

(``dW = W_{n+1} - W_n``, membrane rows zero at convergence). The strain energy ``U`` of
the FE model is a quartic polynomial of ``W``, for which the trapezoidal rule of the
work integral is exact up to one term:
``dW . (f_n + f_{n+1}) / 2 = U_{n+1} - U_n + dW' (K_{n+1} - K_n) dW / 12``. So without
aerodynamics and damping ``E = KE + U`` changes per step by
``-dW' (K_{n+1} - K_n) dW / 12`` (zero for a linear system) plus the Newton residual's
work: the energy is conserved exactly for a linear system and to ``O((omega dt)^2)``,
without secular drift (the trapezoidal rule is conjugate to the symplectic midpoint rule),
for the nonlinear one. The run records ``KE``, the potential
``U - U_ref + lambda P_sal . W_b - p F_p . W_b`` and the cumulated work of the
non-conservative forces (damping and ``lambda A_a W_b``, trapezoidal rule), so that
``energy_balance = E - E_0 - work_nc`` is the numerical energy error.

Newton
------
The unknown of each step is ``W_{n+1}`` (all free DOFs). Jacobian
``(1 / (beta dt^2) + (1 + alpha) c gamma / (beta dt)) M + (1 + alpha) (K_tan + lambda A_a)``
on the tangent's sparsity pattern, factorised (:data:`SOLVERS`: LAPACK band LU in
reverse Cuthill-McKee order, or SuperLU) and *reused* across iterations and steps while
Newton converges with it (modified Newton); when the residual contracts by less than
``stall`` per iteration the tangent is reassembled at the current iterate and
refactorised. Converged when the scaled residual ``max|R_i s_i|`` is below
``rtol`` times the scaled inertia / force change of the step (plus a floor ``atol`` of the
static scale ``D110 h^2 / a^2``) and the estimated next correction (the last
``max|dW_i / s_i|`` times the last residual contraction) below ``tol`` times the step's
motion (plus ``atol``), ``s_i`` the DOF scales of the model. A step that
does not converge in ``max_iter`` iterations ends the run with status
``newton_not_converged`` (never a number).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.errors import SmahcInputError, real_number
from solver.model import PanelModel, aero_matrix_full, internal_force, strain_energy

__all__ = [
    "MAX_FULL_ORDER_DOFS",
    "SOLVERS",
    "STATUSES",
    "FullOrderIntegrator",
    "TransientRun",
    "algorithmic_damping",
    "check_full_order_size",
    "mass_matrix_full",
]

#: Largest number of free DOFs the full-order integrator accepts (a 24 x 24 bicubic mesh
#: has ~7 400; each step then costs tens of milliseconds: longer runs are for the ROM).
MAX_FULL_ORDER_DOFS = 10_000
#: Linear solvers of the Newton systems.
SOLVERS = ("banded", "splu")
#: Run statuses (``ok`` the only one whose record is complete).
STATUSES = ("ok", "newton_not_converged", "nonfinite", "singular", "amplitude_limit")


def check_full_order_size(model: PanelModel) -> None:
    """Raise :class:`SmahcInputError` (field ``mesh``) past :data:`MAX_FULL_ORDER_DOFS`."""
    if model.n > MAX_FULL_ORDER_DOFS:
        ms = model.config.mesh
        raise SmahcInputError(
            "mesh", f"{ms.nx} x {ms.ny} {ms.membrane} has {model.n} free DOFs, more than "
            f"the full-order limit {MAX_FULL_ORDER_DOFS} (use the ROM, --order rom)")


# ----------------------------------------------------------------------------- scheme
def _scheme(alpha: float) -> tuple[float, float]:
    """``(beta, gamma)`` of HHT-alpha."""
    return (1.0 - alpha) ** 2 / 4.0, 0.5 - alpha


def algorithmic_damping(alpha: float, omega_dt: float) -> dict:
    """Spectral radius, damping ratio and period error of HHT-alpha on ``x'' + w^2 x = 0``.

    The amplification matrix of one step on ``(x, v dt, a dt^2)`` is formed from the
    scheme's three equations; its principal (complex) eigenvalues ``rho exp(+-i phi)``
    give the damping ratio ``-log(rho) / phi`` and the relative period error
    ``omega dt / phi - 1``.

    Parameters
    ----------
    alpha : float
        In ``[-1/3, 0]``.
    omega_dt : float
        ``omega dt`` (rad), > 0.

    Returns
    -------
    dict
        ``spectral_radius`` (largest ``|eigenvalue|``), ``damping_ratio``,
        ``period_error``.
    """
    beta, gamma = _scheme(alpha)
    W = float(omega_dt) ** 2
    # unknowns (x1, v1, a1) (v in units of 1/dt, a of 1/dt^2); rows: equation of motion,
    # displacement update, velocity update
    L = np.array([[(1 + alpha) * W, 0.0, 1.0], [1.0, 0.0, -beta], [0.0, 1.0, -gamma]])
    R = np.array([[alpha * W, 0.0, 0.0], [1.0, 1.0, 0.5 - beta], [0.0, 1.0, 1.0 - gamma]])
    ev = np.linalg.eigvals(np.linalg.solve(L, R))
    cplx = ev[np.abs(ev.imag) > 1e-14]
    rho = float(np.max(np.abs(ev)))
    if cplx.size == 0:
        return {"spectral_radius": rho, "damping_ratio": float("nan"),
                "period_error": float("nan")}
    z = cplx[np.argmax(np.abs(cplx))]
    phi = abs(float(np.angle(z)))
    return {"spectral_radius": rho, "damping_ratio": -float(np.log(abs(z))) / phi,
            "period_error": float(omega_dt) / phi - 1.0}


# ----------------------------------------------------------------------------- operators
def mass_matrix_full(model: PanelModel) -> sp.csr_matrix:
    """``M_b`` on the tangent's sparsity pattern, shape (n, n), zero membrane rows (cached)."""
    M = model.cache.get("transient.M_full")
    if M is None:
        b = model.bend
        Me = model.rho_h * np.einsum("g,ga,gb->ab", b.weights, b.N, b.N)
        nd = model.edofs.shape[1]
        Ke = np.zeros((model.mesh.n_elements, nd, nd))
        Ke[:, :16, :16] = Me
        M = model.cache["transient.M_full"] = model.scatter.matrix(Ke)
    return M


class _BandedLU:
    """LU (LAPACK ``gbtrf``/``gbtrs``) of matrices on the tangent's pattern.

    The DOFs are renumbered by reverse Cuthill-McKee on the pattern, which makes the
    matrix banded; each factorisation copies the CSR data into band storage.
    """

    def __init__(self, model: PanelModel):
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        sc = model.scatter
        n = sc.n
        pattern = sp.csr_matrix((np.ones(sc.nnz), sc.indices, sc.indptr), shape=(n, n))
        perm = np.asarray(reverse_cuthill_mckee(pattern, symmetric_mode=True), dtype=np.int64)
        inv = np.empty_like(perm)
        inv[perm] = np.arange(n)
        rows = np.repeat(np.arange(n), np.diff(sc.indptr))
        r, c = inv[rows], inv[sc.indices]
        self.kl = int(max(0, np.max(r - c)))
        self.ku = int(max(0, np.max(c - r)))
        self.n, self.perm, self.inv = n, perm, inv
        self.ldab = 2 * self.kl + self.ku + 1
        self.pos = (self.kl + self.ku + r - c) * n + c
        self._lu = self._piv = None

    def factor(self, data: np.ndarray) -> bool:
        from scipy.linalg import lapack

        ab = np.zeros((self.ldab, self.n))
        ab.flat[self.pos] = data
        ab = np.asfortranarray(ab)
        lu, piv, info = lapack.dgbtrf(ab, self.kl, self.ku, overwrite_ab=1)
        if info != 0 or not np.all(np.isfinite(lu[self.kl:])):
            self._lu = None
            return False
        self._lu, self._piv = lu, piv
        return True

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        from scipy.linalg import lapack

        x, info = lapack.dgbtrs(self._lu, self.kl, self.ku, rhs[self.perm], self._piv)
        return x[self.inv]


class _SpluLU:
    """SuperLU (:func:`scipy.sparse.linalg.splu`, COLAMD) of matrices on the tangent's pattern."""

    def __init__(self, model: PanelModel):
        self.sc = model.scatter
        self._lu = None

    def factor(self, data: np.ndarray) -> bool:
        sc = self.sc
        A = sp.csr_matrix((data, sc.indices, sc.indptr), shape=(sc.n, sc.n)).tocsc()
        try:
            self._lu = spla.splu(A)
        except RuntimeError:  # "Factor is exactly singular"
            self._lu = None
            return False
        return True

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self._lu.solve(rhs)


# ----------------------------------------------------------------------------- the record
@dataclass(frozen=True)
class TransientRun:
    """Record of one full-order integration.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Recorded times (s), ``t[0]`` the start.
    w_nodes : ndarray, shape (m, ny + 1, nx + 1)
        Deflection from the initial shape over ``h`` at the nodes.
    W : ndarray, shape (m, n) or None
        Recorded free DOF vectors (with ``record_state``).
    kinetic, potential : ndarray, shape (m,)
        ``1/2 v' M_b v`` and ``U(W) - U(W_ref) + lambda P_sal . W_b - p F_p . W_b`` (J).
    work_nc : ndarray, shape (m,)
        Work done on the panel by damping and ``-lambda A_a W_b`` since the start (J).
    iterations : ndarray of int, shape (steps,)
        Newton iterations of each step.
    residual : ndarray, shape (steps,)
        Accepted scaled residual of each step, relative to its reference (see module).
    factorizations : int
        Jacobian factorisations in the run.
    status : str
        One of :data:`STATUSES`.
    steps : int
        Steps completed.
    dt, alpha : float
    W_end : ndarray, shape (n,)
    V_end, A_end : ndarray, shape (n_b,)
        Final state (velocity and acceleration of the bending DOFs).
    message : str
    """

    t: np.ndarray
    w_nodes: np.ndarray
    W: np.ndarray | None
    kinetic: np.ndarray
    potential: np.ndarray
    work_nc: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    factorizations: int
    status: str
    steps: int
    dt: float
    alpha: float
    W_end: np.ndarray
    V_end: np.ndarray
    A_end: np.ndarray
    message: str = ""

    @property
    def energy(self) -> np.ndarray:
        """``KE + potential`` (J)."""
        return self.kinetic + self.potential

    @property
    def energy_balance(self) -> np.ndarray:
        """``E - E_0 - work_nc`` (J): the numerical energy error."""
        e = self.energy
        return e - e[0] - self.work_nc

    def diagnostics(self) -> dict:
        """JSON-able summary: status, steps, Newton iterations, residual, energy error."""
        it = self.iterations
        e = self.energy
        bal = self.energy_balance
        scale = float(np.max(np.abs(e - self.potential[0]))) if len(e) else 0.0
        return {"status": self.status, "steps": int(self.steps),
                "newton_iterations_mean": float(np.mean(it)) if len(it) else 0.0,
                "newton_iterations_max": int(np.max(it)) if len(it) else 0,
                "factorizations": int(self.factorizations),
                "max_residual": float(np.max(self.residual)) if len(it) else 0.0,
                "energy_balance_max_rel": (float(np.max(np.abs(bal)) / scale) if scale > 0
                                           else None),
                "message": self.message}


# ----------------------------------------------------------------------------- integrator
class FullOrderIntegrator:
    """HHT-alpha / Newmark integrator of the full FE equations at fixed ``(dT, lambda, p)``.

    Parameters
    ----------
    model : PanelModel
        At most :data:`MAX_FULL_ORDER_DOFS` free DOFs.
    dT : float
        Temperature rise (deg C): thermal and SMA recovery loads of the sections.
    lam : float
        Nondimensional dynamic pressure (aerodynamic stiffness ``lambda A_a``, load
        ``lambda P_sal``).
    dt : float
        Time step (s).
    pressure : float
        Uniform static pressure (Pa, +z).
    alpha : float
        HHT parameter in ``[-1/3, 0]`` (0: average acceleration).
    damping : float, optional
        ``g_a`` (default ``sqrt(lambda C_a)``, Eq. 7); 0 turns the aerodynamic damping off.
    solver : {"banded", "splu"}
    tol, rtol, atol : float
        Newton tolerances (module docstring); ``tol`` defaults to ``rtol``.
    max_iter : int
        Newton iterations per step.
    stall : float
        Residual contraction per iteration above which the tangent is always
        refactorised.
    refactor_cost : float, optional
        Cost of assembling and factorising the Jacobian in units of one reused-factor
        iteration (default ``2 + n kl (kl + ku) / 5e6`` from the band of the RCM order:
        ~2 on a 4 x 4 mesh, ~8 on 8 x 8 bicubic, measured on this machine's BLAS).
    amplitude_limit : float
        A run stops (status ``amplitude_limit``) when ``max |w| / h`` exceeds it.
    """

    def __init__(self, model: PanelModel, dT: float, lam: float, dt: float, *,
                 pressure: float = 0.0, alpha: float = 0.0, damping: float | None = None,
                 solver: str = "banded", tol: float | None = None, rtol: float = 1e-8,
                 atol: float = 1e-13, max_iter: int = 30, stall: float = 0.5,
                 refactor_cost: float | None = None, amplitude_limit: float = 50.0):
        from solver.flutter import aero_damping
        from solver.limits import MAX_ABS_DT, MAX_LAMBDA

        check_full_order_size(model)
        self.dT = real_number("dT", dT)
        if abs(self.dT) > MAX_ABS_DT:
            raise SmahcInputError("dT", f"|dT| must be <= {MAX_ABS_DT:g} (got {self.dT:g})")
        self.lam = real_number("lam", lam)
        if abs(self.lam) > MAX_LAMBDA:
            raise SmahcInputError("lam", f"|lambda| must be <= {MAX_LAMBDA:g} (got {lam:g})")
        self.dt = real_number("dt", dt, positive=True)
        self.pressure = real_number("pressure", pressure)
        self.alpha = real_number("alpha", alpha)
        if not -1.0 / 3.0 <= self.alpha <= 0.0:
            raise SmahcInputError("alpha", f"must be in [-1/3, 0] (got {alpha:g})")
        if solver not in SOLVERS:
            raise SmahcInputError("solver", f"must be one of {SOLVERS} (got {solver!r})")
        g_a = aero_damping(model, self.lam) if damping is None else real_number(
            "damping", damping, nonnegative=True)
        tol = rtol if tol is None else tol
        for name, v in (("tol", tol), ("rtol", rtol), ("atol", atol)):
            real_number(name, v, positive=True)
        if not (isinstance(max_iter, int) and max_iter >= 2):
            raise SmahcInputError("max_iter", f"must be an integer >= 2 (got {max_iter!r})")
        self.model = model
        self._damping_given = damping is not None
        self.g_a = float(g_a)
        self.c = self.g_a * model.omega0  # damping G = c M_b (1/s)
        self.beta, self.gamma = _scheme(self.alpha)
        self.tol, self.rtol, self.atol = float(tol), float(rtol), float(atol)
        self.max_iter, self.stall = int(max_iter), float(stall)
        self.amplitude_limit = real_number("amplitude_limit", amplitude_limit, positive=True)
        self.solver = solver
        self._lu = (_BandedLU if solver == "banded" else _SpluLU)(model)
        band = self._lu if solver == "banded" else _BandedLU(model)
        self.refactor_cost = (2.0 + model.n * band.kl * (band.kl + band.ku) / 5e6
                              if refactor_cost is None else
                              real_number("refactor_cost", refactor_cost, nonnegative=True))
        Mb_dense = model.n_b <= 800
        self._M = mass_matrix_full(model)
        self._A = aero_matrix_full(model)
        nb = model.n_b
        self._Mb = model.M_b.toarray() if Mb_dense else model.M_b  # dense: cheaper matvec
        self._Aa = model.A_a
        self._load = np.zeros(model.n)  # constant part of F: lambda P_sal - p F_p (bending)
        self._load[:nb] = self.lam * model.P_sal - self.pressure * model.F_p
        self._fscale = model.D110 * model.h**2 / model.a**2
        self._factored = False
        self.factorizations = 0
        self._U_ref = strain_energy(model, model.zeros(), self.dT)
        # nodal w: free index of each node's w DOF (-1 when constrained)
        nn = model.mesh.n_nodes
        index = np.full(model.full_vector(model.zeros()).size, -1, dtype=np.int64)
        index[model.free] = np.arange(model.n)
        self._w_index = index[0 : 4 * nn : 4]
        self._w_shape = (model.mesh.ny + 1, model.mesh.nx + 1)
        self._Kmm_lu = None

    def set_lambda(self, lam: float) -> None:
        """Move the integrator to another ``lambda`` (a sweep in steps of ``lambda``).

        Updates the aerodynamic stiffness, load and damping ``g_a = sqrt(lambda C_a)``
        (unless it was given) and drops the factorisation (the Jacobian holds
        ``lambda A_a``); the next :meth:`run` continues from the state it is given.
        """
        from solver.flutter import aero_damping
        from solver.limits import MAX_LAMBDA

        lam = real_number("lam", lam)
        if abs(lam) > MAX_LAMBDA:
            raise SmahcInputError("lam", f"|lambda| must be <= {MAX_LAMBDA:g} (got {lam:g})")
        m = self.model
        self.lam = lam
        if not self._damping_given:
            self.g_a = float(aero_damping(m, lam))
            self.c = self.g_a * m.omega0
        self._load[: m.n_b] = lam * m.P_sal - self.pressure * m.F_p
        self._factored = False

    # ------------------------------------------------------------------ pieces
    def force(self, W: np.ndarray, tangent: bool = False):
        """``F(W) = f(W) + lambda (A_a W_b + P_sal) - p F_p`` (n,) and ``K_tan`` (or None)."""
        f, K = internal_force(self.model, W, self.dT, tangent)
        nb = self.model.n_b
        F = f + self._load
        if self.lam != 0.0:
            F[:nb] += self.lam * (self._Aa @ W[:nb])
        return F, K

    def w_over_h(self, W: np.ndarray) -> np.ndarray:
        """Nodal ``w / h``, shape (ny + 1, nx + 1)."""
        idx = self._w_index
        w = np.where(idx >= 0, W[np.maximum(idx, 0)], 0.0)
        return (w / self.model.h).reshape(self._w_shape)

    def equilibrate_membrane(self, W: np.ndarray) -> np.ndarray:
        """``W`` with ``W_m`` solving ``f_m(W) = 0`` for its ``W_b`` (exact: linear in ``W_m``).

        ``f_m`` is linear in ``W_m`` with the constant matrix ``K_mm``; two solves
        (the second removes round-off).
        """
        m = self.model
        nb = m.n_b
        W = np.array(W, dtype=float)
        if m.n_m == 0:
            return W
        if self._Kmm_lu is None:
            _, K = internal_force(m, W, self.dT)
            self._Kmm_lu = spla.splu(sp.csc_matrix(K[nb:, nb:]))
        for _ in range(2):
            f, _ = internal_force(m, W, self.dT, tangent=False)
            W[nb:] -= self._Kmm_lu.solve(f[nb:])
        return W

    def acceleration(self, W: np.ndarray, V: np.ndarray) -> np.ndarray:
        """``a = -M_b^-1 (c M_b v + F_b(W))`` (n_b,) (the equation of motion at a state)."""
        F, _ = self.force(W)
        nb = self.model.n_b
        lu = self.model.cache.get("transient.Mb_lu")
        if lu is None:
            lu = self.model.cache["transient.Mb_lu"] = spla.splu(sp.csc_matrix(self._Mb))
        return -lu.solve(F[:nb]) - self.c * V

    def _factor(self, K) -> bool:
        cm = 1.0 / (self.beta * self.dt**2) + (1 + self.alpha) * self.c * self.gamma / (
            self.beta * self.dt)
        data = (1 + self.alpha) * K.data + cm * self._M.data
        if self.lam != 0.0:
            data = data + (1 + self.alpha) * self.lam * self._A.data
        self.factorizations += 1
        self._factored = self._lu.factor(data)
        return self._factored

    def potential(self, W: np.ndarray) -> float:
        """``U(W) - U(0) + lambda P_sal . W_b - p F_p . W_b`` (J)."""
        return strain_energy(self.model, W, self.dT) - self._U_ref + float(
            self._load[: self.model.n_b] @ W[: self.model.n_b])

    # ------------------------------------------------------------------ run
    def run(self, W0: np.ndarray, V0: np.ndarray | None = None, n_steps: int = 1, *,
            record_every: int = 1, record_state: bool = False, energy: bool = True,
            equilibrate: bool = True, A0: np.ndarray | None = None) -> TransientRun:
        """Integrate ``n_steps`` steps from ``(W0, V0)``.

        Parameters
        ----------
        W0 : ndarray, shape (n,)
            Initial free DOF vector (its membrane part is re-solved from ``f_m = 0``
            unless ``equilibrate`` is False).
        V0 : ndarray, shape (n_b,), optional
            Initial velocity of the bending DOFs (default 0).
        n_steps : int
        record_every : int
            Record every that many steps (and the start).
        record_state : bool
            Also record the full ``W``.
        energy : bool
            Record the energies (one strain-energy evaluation per record).
        equilibrate : bool
        A0 : ndarray, shape (n_b,), optional
            Initial acceleration (default: from the equation of motion).

        Returns
        -------
        TransientRun
        """
        from solver.flutter_kernels import blas_threads

        # the element products are small: one BLAS thread is several times faster
        with blas_threads(1):
            return self._run(W0, V0, n_steps, record_every, record_state, energy,
                             equilibrate, A0)

    def _run(self, W0, V0, n_steps, record_every, record_state, energy, equilibrate, A0):
        from solver.limits import MAX_STEPS

        m = self.model
        nb, n = m.n_b, m.n
        if not (isinstance(n_steps, (int, np.integer)) and 0 <= n_steps <= MAX_STEPS):
            raise SmahcInputError("n_steps", f"must be an integer in [0, {MAX_STEPS}] "
                                  f"(got {n_steps!r})")
        if not (isinstance(record_every, (int, np.integer)) and record_every >= 1):
            raise SmahcInputError("record_every", f"must be an integer >= 1 (got {record_every!r})")
        W = np.array(W0, dtype=float)
        if W.shape != (n,) or not np.all(np.isfinite(W)):
            raise SmahcInputError("W0", f"must be a finite vector of shape ({n},)")
        V = np.zeros(nb) if V0 is None else np.array(V0, dtype=float)
        if V.shape != (nb,) or not np.all(np.isfinite(V)):
            raise SmahcInputError("V0", f"must be a finite vector of shape ({nb},)")
        if equilibrate:
            W = self.equilibrate_membrane(W)
        A = self.acceleration(W, V) if A0 is None else np.array(A0, dtype=float)
        dt, al, be, ga, c = self.dt, self.alpha, self.beta, self.gamma, self.c
        s = m.dof_scale
        s_b = s[:nb]
        inv_s = 1.0 / s
        Mb, Aa = self._Mb, self._Aa
        n_rec = n_steps // record_every + 1
        t_rec = np.zeros(n_rec)
        w_rec = np.zeros((n_rec,) + self._w_shape)
        W_rec = np.zeros((n_rec, n)) if record_state else None
        ke = np.zeros(n_rec)
        pe = np.zeros(n_rec)
        wnc = np.zeros(n_rec)
        iters = np.zeros(n_steps, dtype=np.int32)
        resid = np.zeros(n_steps)

        def record(k, W, V, work):
            t_rec[k] = (k * record_every) * dt
            w_rec[k] = self.w_over_h(W)
            if record_state:
                W_rec[k] = W
            if energy:
                ke[k] = 0.5 * float(V @ (Mb @ V))
                pe[k] = self.potential(W)
            wnc[k] = work

        F, K = self.force(W, tangent=not self._factored)
        if not self._factored and not self._factor(K):
            return self._finish(t_rec[:0], w_rec[:0], W_rec, ke[:0], pe[:0], wnc[:0],
                                iters[:0], resid[:0], "singular", 0, W, V, A,
                                "the initial Jacobian is singular")
        record(0, W, V, 0.0)
        work = 0.0
        status, message, k_rec, done = "ok", "", 1, 0
        W_prev = W.copy()
        fa = self.lam * (Aa @ W[:nb]) if self.lam != 0.0 else np.zeros(nb)
        for step in range(n_steps):
            # predictor: a_{n+1} = a_n (bending DOFs; an extrapolation from a_{n-1} saved
            # no iterations at w ~ h), W_m linearly from the last two states
            base = W[:nb] + dt * V + dt * dt * (0.5 - be) * A  # a = (W_b - base) / (beta dt^2)
            Wk = W.copy()
            Wk[:nb] = base + be * dt * dt * A
            Wk[nb:] += W[nb:] - W_prev[nb:]
            r_prev = last_corr = np.inf
            converged = False
            r = ref = np.nan
            for it in range(1, self.max_iter + 1):
                Fk, _ = self.force(Wk)
                a = (Wk[:nb] - base) / (be * dt * dt)
                v = V + dt * ((1 - ga) * A + ga * a)
                R = (1 + al) * Fk - al * F
                inert = Mb @ (a + c * ((1 + al) * v - al * V)) if c else Mb @ a
                R[:nb] += inert
                r = float(np.abs(R * s).max())
                if not np.isfinite(r):
                    status, message = "nonfinite", f"non-finite residual at step {step + 1}"
                    break
                ref = max(float(np.abs(inert * s_b).max()) if nb else 0.0,
                          float(np.abs((Fk - F) * s).max()))
                motion = float(np.abs((Wk - W) * inv_s).max())
                target = self.rtol * ref + self.atol * self._fscale
                rho = r / r_prev
                # the next correction is about rho times the last one; a residual 1000
                # times below its target is converged whatever the last correction (it
                # sits at the round-off floor, where rho ~ 1 says nothing)
                if r <= target and (last_corr * min(1.0, rho) <= self.tol * motion + self.atol
                                    or r <= 1e-3 * target):
                    converged = True
                    break
                if it > 1 and r > target and (
                        rho > self.stall
                        or np.log(target / r) / np.log(rho) > self.refactor_cost + 2.0):
                    # the reused factorisation converges too slowly to pay: the
                    # consistent tangent at this iterate
                    _, Kk = internal_force(m, Wk, self.dT)
                    if not self._factor(Kk):
                        status, message = "singular", f"singular Jacobian at step {step + 1}"
                        break
                r_prev = r
                dW = -self._lu.solve(R)
                Wk += dW
                last_corr = float(np.abs(dW * inv_s).max())
            iters[step] = it
            resid[step] = r / ref if ref > 0 else r
            if status != "ok":
                break
            if not converged:
                status = "newton_not_converged"
                message = (f"Newton did not converge at step {step + 1} "
                           f"(t = {(step + 1) * dt:.6g} s) in {self.max_iter} iterations: "
                           f"scaled residual {r:.3g}, reference {ref:.3g}")
                break
            # accept the step
            fa_new = self.lam * (Aa @ Wk[:nb]) if self.lam != 0.0 else fa
            dWb = Wk[:nb] - W[:nb]
            work -= float(dWb @ (0.5 * (fa + fa_new) + c * (Mb @ (0.5 * (V + v)))))
            W_prev, W, V, A, F, fa = W, Wk, v, a, Fk, fa_new
            done = step + 1
            if done % record_every == 0:
                record(k_rec, W, V, work)
                k_rec += 1
            if done % 10 == 0 or done == n_steps:
                wmax = float(np.max(np.abs(self.w_over_h(W))))
                if wmax > self.amplitude_limit:
                    status = "amplitude_limit"
                    message = (f"max |w|/h = {wmax:.3g} > {self.amplitude_limit:g} at "
                               f"t = {done * dt:.6g} s")
                    break
        tried = done + (status not in ("ok", "amplitude_limit"))
        return self._finish(t_rec[:k_rec], w_rec[:k_rec],
                            None if W_rec is None else W_rec[:k_rec], ke[:k_rec], pe[:k_rec],
                            wnc[:k_rec], iters[:tried], resid[:tried], status, done, W, V, A,
                            message)

    def _finish(self, t, w, Wr, ke, pe, wnc, iters, resid, status, steps, W, V, A, message):
        return TransientRun(t, w, Wr, ke, pe, wnc, iters, resid, self.factorizations, status,
                            int(steps), self.dt, self.alpha, W.copy(), V.copy(), A.copy(),
                            message)
