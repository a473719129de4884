"""The aeroelastic operators at a static state and their eigenvalues (paper Eqs. 19-27).

Contract: :func:`aero_damping` (``g_a``), :class:`Linearisation` (the lambda-free tangent
``K_tan(W_s)`` at one static state, condensed to the bending DOFs, and its standard form
``L^-1 Kbar L^-T / omega0^2`` with ``M_b = L L'``), the full condensed eigenproblem
(:func:`aeroelastic_eigs`, dense or shift-invert Arnoldi), the projected one
(:class:`ProjectedEigs`: in-vacuo modes plus aerodynamic Krylov vectors) and
:func:`growth_rates` (``Omega / omega0`` from ``kbar``). ``kbar`` is nondimensional
(``kappa / omega0^2``), eigenvalues are sorted by real part.

Why a module: every driver (the grid boundary, the interval scan, the sweep, the ROM's
certificate) needs the eigenvalues of ``Kbar_tan + lambda A_a`` at a static state and
nothing else of the flutter package; the operators and their caches live in one place.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SmahcInputError
from ..flutter_kernels import blas_threads
from ..model import PanelModel, aero_matrix_full, internal_force

EIG_METHODS = ("auto", "dense", "arnoldi")
#: largest ``n_b`` for which ``method="auto"`` uses the dense eigensolver
DENSE_MAX = 400
# ----------------------------------------------------------------------------- operators
def aero_damping(model: PanelModel, lam: float) -> float:
    """Nondimensional aerodynamic damping ``g_a = sqrt(lambda C_a)`` (Eq. 7)."""
    return float(np.sqrt(max(lam, 0.0) * model.config.aero.C_a))


def _cached(model: PanelModel, key, make):
    value = model.cache.get(key)
    if value is None:
        value = model.cache[key] = make()
    return value


def _mass_factor(model: PanelModel) -> np.ndarray:
    """Lower Cholesky factor ``L`` of ``M_b`` (dense, cached)."""
    return _cached(model, "mass_cholesky",
                   lambda: sla.cholesky(model.M_b.toarray(), lower=True))


def _mass_dense(model: PanelModel) -> np.ndarray:
    return _cached(model, "flutter.M_b_dense", lambda: model.M_b.toarray())


def _standard_form(model: PanelModel, K: np.ndarray) -> np.ndarray:
    """``L^-1 K L^-T / omega0^2`` with ``M_b = L L'`` (eigenvalues are ``kbar``)."""
    L = _mass_factor(model)
    A = sla.solve_triangular(L, sla.solve_triangular(L, K.T, lower=True, check_finite=False).T,
                             lower=True, check_finite=False)
    A /= model.omega0**2
    return A


def _aero_standard(model: PanelModel) -> np.ndarray:
    return _cached(model, "flutter.A_std", lambda: _standard_form(model, model.A_a.toarray()))


def _kmm_solver(model: PanelModel, dT: float, K):
    """Sparse LU of ``K_mm`` at ``dT`` (cached: ``K_mm`` does not depend on ``W``)."""
    nb = model.n_b
    return _cached(model, ("flutter.kmm", float(dT)),
                   lambda: spla.splu(sp.csc_matrix(K[nb:, nb:])))


class Linearisation:
    """The lambda-free tangent at one static state and its condensed forms.

    Parameters
    ----------
    model : PanelModel
    W : ndarray, shape (n,)
        Static state.
    dT : float
        Temperature rise (deg C).

    Attributes
    ----------
    K : scipy.sparse.csr_matrix, shape (n, n), optional
        ``K_tan(W)`` when already assembled (a Newton solve's last tangent); the
        aerodynamic part ``lambda A_a`` is added per ``lambda``.
    f : ndarray, shape (n,) or None
        The internal force ``f(W)`` when the tangent was assembled here (with it), else
        None (the static tracker reuses it for the residual at ``W``).
    """

    def __init__(self, model: PanelModel, W: np.ndarray, dT: float, K=None):
        self.model, self.W, self.dT = model, W, float(dT)
        self.f = None
        if K is None:
            self.f, K = internal_force(model, W, dT)
        self.K = K
        nb = model.n_b
        self.Kbb = K[:nb, :nb]
        self.Kbm = K[:nb, nb:]
        self.Kmb = K[nb:, :nb]
        self._kbar = None
        self._std = None

    def kbar(self) -> np.ndarray:
        """Dense condensed tangent ``Kbar_tan = K_bb - K_bm K_mm^-1 K_mb`` (n_b, n_b)."""
        if self._kbar is None:
            m = self.model
            Kbar = self.Kbb.toarray()
            if m.n_m:
                X = _kmm_solver(m, self.dT, self.K).solve(self.Kmb.toarray())
                Kbar -= self.Kbm @ X
            self._kbar = Kbar
        return self._kbar

    def standard(self) -> np.ndarray:
        """``L^-1 Kbar_tan L^-T / omega0^2`` (cached)."""
        if self._std is None:
            self._std = _standard_form(self.model, self.kbar())
        return self._std

    def reduce(self, V: np.ndarray) -> np.ndarray:
        """``V' Kbar_tan V`` without the dense condensation, shape (m, m)."""
        m = self.model
        Kr = V.T @ (self.Kbb @ V)
        if m.n_m:
            Y = _kmm_solver(m, self.dT, self.K).solve(np.asarray(self.Kmb @ V))
            Kr -= (self.Kbm.T @ V).T @ Y
        return Kr

    def jacobian(self, lam: float) -> sp.csr_matrix:
        """``K_tan + lambda A_a`` on the tangent's pattern (n, n)."""
        if lam == 0.0:
            return self.K
        A = aero_matrix_full(self.model)
        K = self.K
        return sp.csr_matrix((K.data + lam * A.data, K.indices, K.indptr), shape=K.shape)


def _sort(k: np.ndarray, vecs: np.ndarray | None = None):
    order = np.lexsort((k.imag, k.real))
    return (k[order], None if vecs is None else vecs[:, order])


def _resolve_method(model: PanelModel, method: str, vectors: bool = False) -> str:
    if method == "auto":
        # with eigenvectors the dense eig costs ~3x more: Arnoldi wins from n_b ~ 150
        return "dense" if model.n_b <= (150 if vectors else DENSE_MAX) else "arnoldi"
    return method


def _full_eigs(lin: Linearisation, lam: float, k: int | None = None, method: str = "auto",
               vectors: bool = False):
    """Eigenvalues ``kbar`` (sorted by real part) of the full condensed problem.

    ``k`` limits the output to the lowest ``k`` (required by the Arnoldi method).
    """
    model = lin.model
    nb = model.n_b
    method = _resolve_method(model, method, vectors)
    if method == "arnoldi" and (k is None or k >= nb - 2):
        method = "dense"
    if method == "dense":
        # S + lambda A_std formed in Fortran order: LAPACK then works on it in place (a C-ordered
        # n_b x n_b array is first copied, transposed, by the wrapper)
        A = np.multiply(_aero_standard(model), lam, order="F")
        A += lin.standard()
        if vectors:
            kb, y = sla.eig(A, overwrite_a=True, check_finite=False)
            kb, y = _sort(kb, y)
            phi = sla.solve_triangular(_mass_factor(model).T, y, lower=False, check_finite=False)
            return (kb, phi) if k is None else (kb[:k], phi[:, :k])
        kb = _sort(sla.eigvals(A, overwrite_a=True, check_finite=False))[0]
        return kb if k is None else kb[:k]
    # shift-invert Arnoldi: T = Kbar^-1 M_b (the membrane rows of J^-1 [M_b x; 0] are
    # the condensation), eigenvalues 1 / kappa; the largest are the lowest |kappa|
    lu = spla.splu(sp.csc_matrix(lin.jacobian(lam)))
    Mb = model.M_b
    zeros = np.zeros(model.n_m)

    def matvec(x):
        return lu.solve(np.concatenate([Mb @ np.asarray(x).ravel(), zeros]))[:nb]

    op = spla.LinearOperator((nb, nb), matvec=matvec, dtype=float)
    nk = int(min(k + 2, nb - 2))
    ncv = int(min(nb - 1, max(2 * nk + 1, 24)))
    nu, vec = spla.eigs(op, k=nk, which="LM", ncv=ncv, tol=1e-13,
                        v0=np.ones(nb) / np.sqrt(nb))
    kb = 1.0 / nu / model.omega0**2
    kb, vec = _sort(kb, vec)
    if vectors:
        return kb[:k], vec[:, :k]
    return kb[:k]


def aeroelastic_eigs(model: PanelModel, W: np.ndarray, dT: float, lam: float,
                     vectors: bool = False, *, k: int | None = None, method: str = "dense"):
    """Eigenvalues ``kbar`` of the linearised aeroelastic problem at a static state.

    Parameters
    ----------
    model : PanelModel
    W : ndarray, shape (n,)
        Converged static state ``W_s(dT, lambda)``.
    dT : float
        Temperature rise (deg C).
    lam : float
        Nondimensional dynamic pressure ``lambda``.
    vectors : bool
        Also return the eigenvectors (bending DOFs; ``phi' M_b phi = 1`` for the dense
        method, unit 2-norm for Arnoldi).
    k : int, optional
        Return only the lowest ``k`` (by real part).
    method : {"dense", "arnoldi", "auto"}
        Dense ``eig`` of the standard form ``L^-1 Kbar L^-T`` (all eigenvalues), or
        shift-invert Arnoldi on the sparse ``K_tan + lambda A_a`` (lowest ``k``).

    Returns
    -------
    kbar : ndarray of complex, shape (n_b,) or (k,)
        ``kappa / omega0^2``, sorted by real part (then imaginary part).
    phi : ndarray of complex, shape (n_b, n_b) or (n_b, k), only when ``vectors``
    """
    if method not in EIG_METHODS:
        raise SmahcInputError("method", f"must be one of {EIG_METHODS} (got {method!r})")
    with blas_threads(1):
        return _full_eigs(Linearisation(model, W, dT), lam, k, method, vectors)


def _symmetric_modes(lin: Linearisation, m: int) -> np.ndarray:
    """Lowest ``m`` eigenvectors of the symmetric part of ``Kbar_tan`` (``M_b``-normalised).

    From the standard form ``S = L^-1 Kbar L^-T / omega0^2`` (``M_b = L L'``; cached on
    ``lin``, the full eigenproblem at the same state uses it too): the modes are ``L^-T U``
    with ``U`` the lowest eigenvectors of the symmetric part of ``S`` (the generalized
    ``eigh(Kbar_sym, M_b)`` reduced ``M_b`` anew at every basis, ~1 ms more on 196 DOFs).
    """
    model = lin.model
    S = lin.standard()
    m = int(min(m, model.n_b))
    _, U = sla.eigh(0.5 * (S + S.T), subset_by_index=[0, m - 1], check_finite=False)
    return sla.solve_triangular(_mass_factor(model).T, U, lower=False, check_finite=False)


def _add_krylov(model: PanelModel, Kbar: np.ndarray, V: np.ndarray, q: int) -> np.ndarray:
    """Append ``Kbar^-1 A_a V[:, :q]`` to the ``M_b``-orthonormal ``V``, orthonormalised."""
    try:
        X = sla.solve(Kbar, model.A_a @ V[:, :q], check_finite=False)
    except (sla.LinAlgError, ValueError):
        return V
    if not np.all(np.isfinite(X)):
        return V
    Mb = model.M_b
    for _ in range(2):  # Gram-Schmidt against V in the M_b inner product, twice
        X -= V @ (V.T @ (Mb @ X))
    G = X.T @ (Mb @ X)
    w, U = sla.eigh(0.5 * (G + G.T))
    keep = w > 1e-10 * max(w.max(), 1e-300)
    if not np.any(keep):
        return V
    X = X @ (U[:, keep] / np.sqrt(w[keep]))
    return np.hstack([V, X])


class ProjectedEigs:
    """Aeroelastic eigenvalues in a subspace of in-vacuo modes (fast bracketing).

    The basis ``V`` holds the lowest ``m`` eigenvectors of the symmetric condensed
    tangent at a reference state plus ``n_aero`` Krylov vectors ``Kbar^-1 A_a phi_j`` of
    the lowest ``n_aero`` modes (the static response of the panel to each mode's
    aerodynamic load), ``M_b``-orthonormalised. At any state the projected problem
    ``V' Kbar V y = kappa y`` is formed without the dense condensation,
    ``V' Kbar V = V' K_bb V - (K_bm' V)' K_mm^-1 (K_mb V) + lambda V' A_a V``, with the
    sparse LU of ``K_mm`` cached per temperature. The Krylov vectors carry the
    streamwise harmonics the merging pair needs: on ``paper-smahc-plate`` at
    ``dT = 29.5`` the projected ``lambda_cr`` is off by -3.6 with 30 modes and by 0.65
    with 50, but by 0.0014 with 30 + 4 (measured). A boundary found with it is always
    verified with the full problem (:func:`aeroelastic_eigs`).

    Parameters
    ----------
    model : PanelModel
    W : ndarray, shape (n,)
        Reference state of the basis.
    dT, lam : float
        Temperature rise (deg C) and the reference ``lambda`` (unused: the basis is of
        the symmetric ``K_tan`` part, which does not depend on ``lambda``).
    m : int
        Number of in-vacuo modes.
    lin : Linearisation, optional
        The linearisation at ``W`` when already computed.
    n_aero : int
        Number of Krylov vectors (0: in-vacuo modes only). They are left out when
        ``Kbar`` is singular at the reference state.
    """

    def __init__(self, model: PanelModel, W: np.ndarray, dT: float, lam: float = 0.0,
                 m: int = 30, lin: Linearisation | None = None, n_aero: int = 4):
        self.model = model
        self.W = W
        with blas_threads(1):
            lin = lin if lin is not None else Linearisation(model, W, dT)
            V = _symmetric_modes(lin, m)
            q = int(min(n_aero, V.shape[1], model.n_b - V.shape[1]))
            if q > 0:
                V = _add_krylov(model, lin.kbar(), V, q)
            self.V = V
            self.Mr = self.V.T @ (model.M_b @ self.V)
            self.Ar = self.V.T @ (model.A_a @ self.V)
        self.nb = model.n_b
        self._reduced: dict = {}

    def eigs(self, lin: Linearisation, lam: float) -> np.ndarray:
        """Projected ``kbar`` at a linearised state, sorted by real part."""
        Kr = self._reduced.get(id(lin))
        if Kr is None or Kr[0] is not lin:
            Kr = (lin, lin.reduce(self.V))
            if len(self._reduced) > 256:
                self._reduced.clear()
            self._reduced[id(lin)] = Kr
        # V is M_b-orthonormal (eigh), so V' M_b V = I and the problem is standard
        k = sla.eigvals(Kr[1] + lam * self.Ar, check_finite=False)
        return _sort(k / self.model.omega0**2)[0]

    def __call__(self, W: np.ndarray, dT: float, lam: float) -> np.ndarray:
        with blas_threads(1):
            return self.eigs(Linearisation(self.model, W, dT), lam)


def _mac(a: np.ndarray, b: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``|a_i^H M b_j|^2 / ((a_i^H M a_i)(b_j^H M b_j))``, shape (ka, kb)."""
    Ma, Mb_ = M @ a, M @ b
    ab = a.conj().T @ Mb_
    aa = np.real(np.einsum("ij,ij->j", a.conj(), Ma))
    bb = np.real(np.einsum("ij,ij->j", b.conj(), Mb_))
    return np.abs(ab) ** 2 / np.outer(aa, bb)


def growth_rates(kbar: np.ndarray, g_a: float) -> tuple[np.ndarray, np.ndarray]:
    """Less stable root ``Omega / omega0`` of each eigenvalue: (real part, |imaginary part|)."""
    s = np.sqrt(g_a**2 - 4.0 * np.asarray(kbar, dtype=complex))
    s = np.where(s.real < 0, -s, s)
    om = (-g_a + s) / 2.0
    return om.real, np.abs(om.imag)


