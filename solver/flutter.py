"""Frequency-domain flutter boundary at elevated temperatures (formulation secs. 3, 6).

At the converged aerostatic state ``W_s(T, lambda)`` the motion is linearised,
``K_t = K_tan(W_s) + lambda A_a``, the membrane DOFs are condensed,
``Kbar = K_t,bb - K_t,bm K_t,mm^-1 K_t,mb``, and ``Kbar phi = kappa M_b phi`` is
solved (paper Eqs. 19-27). In nondimensional form ``kbar = kappa / omega0^2`` and,
with motion ``~ exp(Omega t)``, ``kappa = -(Omega^2 + g_a omega0 Omega)``:

    Omega / omega0 = (-g_a +- sqrt(g_a^2 - 4 kbar)) / 2 .

Criteria (over the lowest ``n_modes`` eigenvalues, ordered by ``Re kbar``; a complex
eigenvalue counts only when its conjugate partner is among them too, so a pair that
straddles the window is left out):

* ``coalescence`` (the paper's ``lambda_cr``): the smallest ``lambda`` at which two
  eigenvalues merge and become complex, ``|Im kbar| > im_tol |kbar|``.
* ``damped`` (what a time integration sees): some eigenvalue has
  ``Im(kbar)^2 > g_a^2 Re(kbar)``, i.e. ``Re(Omega) > 0``, with ``g_a = sqrt(lambda C_a)``.
* ``divergence``: a real eigenvalue ``kbar < 0``.

Restricting the criteria to the lowest few modes avoids the trap of formulation
sec. 6: with many DOFs, nearly degenerate *higher* modes merge at very small
``lambda`` with a tiny imaginary part (``paper-plate`` at ``dT = 10``: modes 6 and 7
near ``kbar = 10490`` merge at ``lambda = 39`` with ``|Im kbar| / |kbar| < 2e-3``);
aerodynamic damping suppresses them, but a pure coalescence test would call them
flutter. The result names the pair that merged.

Algorithm (``scan="grid"``; the default ``scan="intervals"`` is :mod:`solver.stability`)
------------------------------------------------------------------------------------------
Every criterion is the sign of a smooth *margin* (:class:`Indicators`): for the
coalescence, ``max_j -Re[(k_{j+1} - k_j)^2] / (|k_j| + |k_{j+1}|)^2 - im_tol^2`` over
adjacent pairs (the discriminant of the merging pair, analytic through the merge);
for the damped criterion ``max_j (Im k_j^2 - g_a^2 Re k_j) / |k_j|^2 - im_tol^2``;
for divergence ``-min Re k_j / max|k|`` over the real eigenvalues.

1. The aerostatic state is continued on the grid ``0, lam_step, ...`` (each state
   starts from the nearest converged one with a secant predictor; a state that still
   balances the new load, such as the flat state of an unbuckled flat panel, is reused
   without a Newton solve), and the margins are evaluated with the projected problem
   (:class:`ProjectedEigs`: lowest ``n_basis`` in-vacuo modes of the state plus 4
   aerodynamic Krylov vectors) until they change sign.
2. Each bracket is shrunk on the projected problem by the Illinois (modified
   regula-falsi) method with steps kept ``0.49 tol`` inside the bracket, so that a
   bracket of width ``<= tol`` closes two evaluations after the estimate has
   converged; bisection takes over when a step does not halve the bracket.
3. The estimate is verified with the full condensed eigenproblem
   (:func:`aeroelastic_eigs`: dense ``eigvals`` for ``n_b <= 400``, shift-invert
   Arnoldi above), first at ``estimate -+ 0.49 tol`` (usually already a bracket),
   otherwise by secant steps to a full-problem bracket and the same Illinois shrink.
   The reported boundary is the linear interpolation of the margin inside the final
   full-problem bracket ``[lo, hi]``, ``hi - lo <= tol`` (``FlutterResult.bracket``).

The tangent's lambda-free part ``K_tan(W)`` and its condensation are computed once per
static state (``A_a`` lives in the bending block only, so ``Kbar(lambda) =
Kbar_tan + lambda A_a`` exactly), ``K_mm`` is factorised once per temperature (it
depends on ``dT`` only: ``K_mm = int B_m' A B_m dA``), and the whole solver runs with
one BLAS thread (:func:`solver.flutter_kernels.blas_threads`).

Aerostatic branches of flat panels
----------------------------------
Above its buckling temperature a flat panel starts on the postbuckled branch. Under
the aerostatic load ``lambda A_a W_b`` that branch either rejoins the flat state
(``paper-plate`` at ``dT = 25``: the flow restabilises the flat state at
``lambda ~ 108``) or, from ``dT ~ 27.7`` on, ends at a fold (``dT = 30``:
``lambda = 138.5``, where its lowest real ``kbar`` reaches 0; confirmed by
:func:`solver.static.arc_length_path`). The flat state is always an equilibrium of a flat panel
with a symmetric layup, but it is a valid continuation only when it is *stable* there
(no divergence, no coalescence and no damped instability among the lowest modes). At
``dT = 30`` it is not: its two lowest eigenvalues have merged into a complex pair
with negative real part (``kbar = -76 +- 102 i`` at ``lambda = 140``), so past the fold
no stable static state exists (snap-through into a dynamic motion). With the default
``scan="intervals"`` (:mod:`solver.stability`, issue 20) such a point is a ``fold``
boundary located by arc length (``lambda_fold``, 138.51 at ``dT = 30``); with
``scan="grid"`` (the former driver, described above) it is reported
``static_not_converged`` with ``lambda_static_limit`` (the last converged ``lambda`` on
the branch, a lower bound of the fold within ``min(tol/2, 0.5)`` of the last failure;
0.08 below the arc-length limit point at ``dT = 30``), never with a boundary taken on
another branch. The same holds for curved panels whose aerostatic branch snaps
(``paper-shell-1`` at ``dT = 45``: ``lambda ~ 227``, where the interval scan also follows
the arc-length path onto the branch the panel snaps onto).

The grid driver evaluates the margins on the grid only and ends the scan at a failed
static step; it can walk over a window of instability narrower than ``lam_step`` and it
misses the converged states between the last grid point and a failure (issue 20). The
interval scan (:func:`solver.stability.stability_along_lambda`) is the default.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import linear_sum_assignment

from .errors import SmahcInputError
from .flutter_kernels import blas_threads
from .model import PanelModel, aero_matrix_full, banded_solver, internal_force, residual
from .static import DEFAULT_RTOL, DEFAULT_TOL, static_path

CRITERIA = ("coalescence", "damped")
EIG_METHODS = ("auto", "dense", "arnoldi")
#: largest ``n_b`` for which ``method="auto"`` uses the dense eigensolver
DENSE_MAX = 400
_KEYS = ("coalescence", "damped", "divergence")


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
    """

    def __init__(self, model: PanelModel, W: np.ndarray, dT: float, K=None):
        self.model, self.W, self.dT = model, W, float(dT)
        if K is None:
            _, K = internal_force(model, W, dT)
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
        A = lin.standard() + lam * _aero_standard(model)
        if vectors:
            kb, y = sla.eig(A, check_finite=False)
            kb, y = _sort(kb, y)
            phi = sla.solve_triangular(_mass_factor(model).T, y, lower=False, check_finite=False)
            return (kb, phi) if k is None else (kb[:k], phi[:, :k])
        kb = _sort(sla.eigvals(A, check_finite=False))[0]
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
    """Lowest ``m`` eigenvectors of the symmetric part of ``Kbar_tan`` (``M_b``-normalised)."""
    model = lin.model
    Kbar = lin.kbar()
    Kbar = 0.5 * (Kbar + Kbar.T)
    m = int(min(m, model.n_b))
    _, V = sla.eigh(Kbar, _mass_dense(model), subset_by_index=[0, m - 1], check_finite=False)
    return V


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


def growth_rates(kbar: np.ndarray, g_a: float) -> tuple[np.ndarray, np.ndarray]:
    """Less stable root ``Omega / omega0`` of each eigenvalue: (real part, |imaginary part|)."""
    s = np.sqrt(g_a**2 - 4.0 * np.asarray(kbar, dtype=complex))
    s = np.where(s.real < 0, -s, s)
    om = (-g_a + s) / 2.0
    return om.real, np.abs(om.imag)


# ----------------------------------------------------------------------------- criteria
@dataclass(frozen=True)
class Indicators:
    """Stability indicators at one ``lambda`` (lowest ``n_modes`` eigenvalues).

    Attributes
    ----------
    lam : float
    kbar : ndarray of complex, shape (k,)
        The eigenvalues the criteria looked at (``k = n_modes``, or one fewer when the
        ``n_modes``-th is complex and its conjugate is not among them).
    g_a : float
    coalesced, damped_unstable, divergent : bool
        The three criteria (each ``margin > 0``).
    pair : tuple of int or None
        0-based indices of the first complex pair.
    coalescence_margin, damped_margin, divergence_margin : float
        Smooth margins (see the module docstring), positive exactly when the
        criterion holds.
    pair_margins : ndarray, shape (k - 1,)
        ``-Re[(k_{j+1} - k_j)^2] / (|k_j| + |k_{j+1}|)^2 - im_tol^2`` per adjacent pair.
    damped_margins : ndarray, shape (k,)
        ``(Im k_j^2 - g_a^2 Re k_j) / |k_j|^2 - im_tol^2`` per eigenvalue.
    pair_damped_margins : ndarray, shape (k - 1,)
        ``[-Re((k_{j+1} - k_j)^2) / 4 - g_a^2 Re(k_j + k_{j+1}) / 2] / ((|k_j| +
        |k_{j+1}|) / 2)^2 - im_tol^2`` per adjacent pair: equal to ``damped_margins``
        of a merged pair ``a +- i b`` and continuous (smooth) through the merge, so a
        root finder can follow the pair from below the coalescence to the damped
        boundary.
    """

    lam: float
    kbar: np.ndarray
    g_a: float
    coalesced: bool
    damped_unstable: bool
    divergent: bool
    pair: tuple[int, int] | None
    coalescence_margin: float = float("nan")
    damped_margin: float = float("nan")
    divergence_margin: float = float("nan")
    pair_margins: np.ndarray = field(default=None, repr=False)
    damped_margins: np.ndarray = field(default=None, repr=False)
    pair_damped_margins: np.ndarray = field(default=None, repr=False)

    def margin(self, key: str, ref: int | None = None) -> float:
        """Margin of ``"coalescence"``, ``"damped"`` or ``"divergence"``.

        With ``ref`` (the index of the pair, or of the eigenvalue, that crosses), the
        margin of that one alone, a smooth function of ``lambda`` through the
        crossing; it is replaced by the overall margin whenever their signs differ
        (another pair crossed), so its sign is always the criterion's.
        """
        overall = {"coalescence": self.coalescence_margin, "damped": self.damped_margin,
                   "divergence": self.divergence_margin}[key]
        local = None
        if ref is not None and key == "coalescence" and self.pair_margins is not None \
                and ref < len(self.pair_margins):
            local = float(self.pair_margins[ref])
        elif ref is not None and key == "damped" and self.pair_damped_margins is not None \
                and ref < len(self.pair_damped_margins):
            local = float(self.pair_damped_margins[ref])
        if local is None or (local > 0) != (overall > 0):
            return overall
        return local

    def crossing(self, key: str) -> int | None:
        """Index to follow for ``margin(key, ref)``: the merged pair or the least
        damped eigenvalue (None when the criterion does not hold)."""
        if not self.flag(key):
            return None
        if key == "coalescence":
            return None if self.pair is None else self.pair[0]
        if key == "damped" and self.damped_margins is not None:
            j = int(np.argmax(self.damped_margins))
            k = self.kbar
            for i in (j - 1, j):  # the merged pair holding the least damped eigenvalue
                if 0 <= i < len(k) - 1 and abs(k[i + 1] - np.conj(k[i])) <= 1e-8 * abs(k[i]) \
                        and abs(k[i].imag) > 0:
                    return i
        return None

    def flag(self, key: str) -> bool:
        return {"coalescence": self.coalesced, "damped": self.damped_unstable,
                "divergence": self.divergent}[key]


def indicators(kbar: np.ndarray, lam: float, g_a: float, n_modes: int,
               im_tol: float = 1e-6) -> Indicators:
    """Evaluate the three criteria on the lowest ``n_modes`` eigenvalues (sorted by Re).

    Parameters
    ----------
    kbar : ndarray of complex, shape (>= n_modes,)
        Eigenvalues sorted by real part; pass at least ``n_modes + 1`` so that a
        conjugate pair split by the window can be recognised and left out.
    lam, g_a : float
        ``lambda`` and ``g_a = sqrt(lambda C_a)``.
    n_modes : int
    im_tol : float
        Relative ``|Im kbar| / |kbar|`` above which an eigenvalue counts as complex.

    Returns
    -------
    Indicators
    """
    kall = np.asarray(kbar, dtype=complex)
    n = int(min(n_modes, len(kall)))
    k = kall[:n]
    mag = np.maximum(np.abs(k), 1e-300)
    cplx = np.abs(k.imag) > im_tol * mag
    if n >= 1 and cplx[-1] and len(kall) > n:
        # the last one's partner lies outside the window: drop the split pair
        partner = kall[n]
        if abs(partner - np.conj(k[-1])) <= 1e-8 * mag[-1]:
            n -= 1
            k, mag, cplx = k[:n], mag[:n], cplx[:n]
    tol2 = im_tol**2
    pair = None
    if n >= 2:
        d = k[1:] - k[:-1]
        s = mag[1:] + mag[:-1]
        pm = -(d * d).real / s**2 - tol2
        c_margin = float(np.max(pm))
        conj = cplx[:-1] & cplx[1:] & (np.abs(k[1:] - np.conj(k[:-1])) <= 1e-8 * mag[:-1])
        hits = np.flatnonzero(conj & (pm > 0))
        if hits.size:
            pair = (int(hits[0]), int(hits[0]) + 1)
        pdm = ((-(d * d).real / 4 - g_a**2 * (k[1:] + k[:-1]).real / 2) / (s / 2) ** 2
               - tol2)
    else:
        pm = pdm = np.zeros(0)
        c_margin = -1.0 - tol2
    if n >= 1:
        dm = (k.imag**2 - g_a**2 * k.real) / mag**2 - tol2
        d_margin = float(np.max(dm))
        real = ~cplx
        if np.any(real):
            v_margin = float(np.max(-k.real[real]) / np.max(mag))
        else:
            v_margin = -1.0
    else:
        dm = np.zeros(0)
        d_margin, v_margin = -1.0, -1.0
    return Indicators(float(lam), k, float(g_a), c_margin > 0, d_margin > 0, v_margin > 0,
                      pair, c_margin, d_margin, v_margin, pm, dm, pdm)


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class FlutterResult:
    """Flutter boundary at one temperature.

    Attributes
    ----------
    dT : float
        Temperature rise (deg C).
    lambda_cr : float
        Coalescence boundary (NaN when not found); the paper's ``lambda_cr``. With
        ``scan="intervals"``: the start of the first interval under the coalescence
        criterion, whatever its kind (flutter, fold or divergence).
    lambda_cr_damped : float
        Damped boundary ``Im(kbar)^2 > g_a^2 Re(kbar)`` (NaN when not found); with
        ``scan="intervals"`` the first interval under the damped criterion.
    lambda_div : float
        Divergence (real ``kbar < 0``) below the flutter boundary, else NaN.
    omega_cr : float
        Nondimensional flutter frequency ``sqrt(Re kbar)`` (``omega / omega0``) of the
        merged pair at ``lambda_cr``.
    omega_cr_damped : float
        ``Im(Omega)/omega0`` of the unstable root at ``lambda_cr_damped``.
    pair : tuple of int or None
        0-based indices (in ``Re kbar`` order) of the pair that merged at ``lambda_cr``
        (the tracked mode labels are in ``intervals``).
    status : str
        The kind of the first interval under ``criterion``: ``"flutter"``,
        ``"flutter_postbuckled"`` (the panel is postbuckled at ``lambda = 0``; its
        aerostatic state at ``lambda_cr`` may have returned to flat), ``"fold"`` (the
        aerostatic branch turns back: snap-through), ``"divergence"``; or
        ``"no_flutter_below_lam_max"``, ``"unstable_at_zero"``, ``"static_not_converged"``
        (no static state at ``lambda = 0``, or arc-length continuation failed before any
        interval: see ``static_failure``), ``"not_converged"`` (the full eigenproblem did
        not confirm the bracket). With ``scan="grid"`` (the former driver) a fold is
        reported ``"static_not_converged"`` with ``lambda_static_limit``.
    criterion : str
        The criterion used for ``status`` (``"coalescence"`` or ``"damped"``).
    tol : float
        Bracket width in ``lambda`` (the boundaries are within ``tol`` of the truth of
        the discretised problem).
    n_modes : int
        How many of the lowest eigenvalues the criteria look at.
    evaluations : int
        Eigen solves used (projected and full).
    log : tuple of str
    converged : bool
        The boundary of ``criterion`` was bracketed to ``tol`` by the full problem.
    bracket, bracket_damped : tuple of float
        Final full-problem brackets ``(lo, hi)`` of the two boundaries (NaN when none).
    full_evaluations : int
        Full (non-projected) eigen solves among ``evaluations``.
    lambda_static_limit : float
        Where the aerostatic branch ended (last converged ``lambda``, to ``tol``) when it
        ended below the boundary; NaN otherwise.
    wmax_over_h : float
        Signed largest aerostatic deflection ``w / h`` at ``lambda_cr`` (at
        ``lambda_cr_damped`` for the damped criterion).
    intervals : tuple of solver.stability.StabilityInterval
        (``scan="intervals"``) every unstable interval found up to ``lambda_scanned``:
        flutter under each criterion, folds and divergence (:mod:`solver.stability`).
    lambda_fold : float
        First fold of the aerostatic branch (NaN when none was met).
    lambda_flutter : float
        Start of the first flutter interval under ``criterion`` (NaN when none).
    static_failure : str
        Why arc-length continuation failed (``status == "static_not_converged"``).
    lambda_scanned : float
        How far in ``lambda`` the scan went (it stops once both criteria have an
        interval unless ``complete``, and at a fold beyond which no state exists).
    """

    dT: float
    lambda_cr: float
    lambda_cr_damped: float
    lambda_div: float
    omega_cr: float
    omega_cr_damped: float
    pair: tuple[int, int] | None
    status: str
    criterion: str
    tol: float
    n_modes: int
    evaluations: int
    log: tuple = field(default=())
    converged: bool = False
    bracket: tuple = (float("nan"), float("nan"))
    bracket_damped: tuple = (float("nan"), float("nan"))
    full_evaluations: int = 0
    lambda_static_limit: float = float("nan")
    wmax_over_h: float = float("nan")
    intervals: tuple = ()
    lambda_fold: float = float("nan")
    lambda_flutter: float = float("nan")
    static_failure: str = ""
    lambda_scanned: float = float("nan")

    def intervals_for(self, criterion: str | None = None) -> tuple:
        """The intervals under ``criterion`` (default: the result's own)."""
        c = criterion or self.criterion
        return tuple(i for i in self.intervals if i.applies_to(c))

    def boundary(self, criterion: str | None = None) -> float:
        """The boundary of ``criterion`` (default: the result's own)."""
        c = criterion or self.criterion
        return self.lambda_cr if c == "coalescence" else self.lambda_cr_damped


# ----------------------------------------------------------------------------- static
def _scaled_residual(model: PanelModel, Psi: np.ndarray) -> float:
    ref = model.D110 * model.h**2 / model.a**2
    return float(np.max(np.abs(Psi * model.dof_scale)) / ref)


def _wmax_over_h(model: PanelModel, W: np.ndarray) -> float:
    w = model.nodal_deflection(W).ravel()
    return float(w[np.argmax(np.abs(w))] / model.h)


class _StaticTracker:
    """Aerostatic state ``W_s(dT, lambda)`` continued in ``lambda`` (with a flat fallback).

    ``state(lam)`` starts from the nearest converged state: reuses it when it still
    balances the load at ``lam`` (scaled residual below ``DEFAULT_RTOL``), else runs
    Newton from a secant predictor, else marches with halved steps down to
    ``min_step``. A converged Newton solution is accepted only when it stays on the
    branch: its deflection differs from the predictor by at most
    ``jump_tol h + 0.5 |predicted increment|`` (nodal ``w``), otherwise the step is
    halved (Newton from a far predictor can land on another equilibrium, e.g. the flat
    state past a fold). For a flat panel whose branch ended, the flat state is taken
    when ``stable(W, lam)`` says it is stable there. ``last_ok``/``first_fail`` bracket
    the end of the branch.
    """

    def __init__(self, model: PanelModel, dT: float, W0: np.ndarray, log: list, *,
                 lam0: float = 0.0, stable=None, min_step: float = 0.05,
                 max_step: float = 10.0, max_iter: int = 8, jump_tol: float = 0.05):
        self.model, self.dT, self.log = model, float(dT), log
        self.points: list[tuple[float, np.ndarray, str]] = [(float(lam0), W0, "initial")]
        self.stable = stable
        self.min_step, self.max_step, self.max_iter = min_step, max_step, max_iter
        self.jump_tol = jump_tol
        self.last_ok = float(lam0)
        self.first_fail = np.inf
        self.solves = 0
        self.jumps = 0
        self._lins: dict = {}
        self._flat = None

    # -- helpers
    def _nearest(self, lam, branch=None):
        pts = [p for p in self.points if branch is None or p[2] == branch] or self.points
        return min(pts, key=lambda p: abs(p[0] - lam))

    def _add(self, lam, W, branch):
        self.points.append((float(lam), W, branch))
        if lam > self.last_ok and branch != "flat":
            self.last_ok = float(lam)

    def _predict(self, lam, lam1, W1, branch):
        others = [p for p in self.points if p[2] == branch and p[0] != lam1]
        if not others:
            return W1
        lam2, W2, _ = min(others, key=lambda p: abs(p[0] - lam1))
        if abs(lam - lam1) > 2.0 * abs(lam1 - lam2):
            return W1
        return W1 + (W1 - W2) * (lam - lam1) / (lam1 - lam2)

    def _continued(self, lam, lam_from, W_from, branch):
        """Newton from the secant predictor, accepted only if it stays on the branch."""
        pred = self._predict(lam, lam_from, W_from, branch)
        W = self._newton(lam, pred)
        if W is None:
            return None
        m = self.model
        w_pred = m.nodal_deflection(pred)
        inc = np.max(np.abs(w_pred - m.nodal_deflection(W_from))) / m.h
        err = np.max(np.abs(m.nodal_deflection(W) - w_pred)) / m.h
        if err > self.jump_tol + 0.5 * inc:
            self.jumps += 1
            return None
        return W

    def _newton(self, lam, guess):
        """Newton-Raphson with :func:`solver.static.solve_static`'s convergence test.

        Returns the converged ``W`` (or None) and keeps the last tangent ``K_tan`` (at
        the iterate one step of ``<= DEFAULT_TOL`` before ``W``) for the linearisation.
        """
        m, dT = self.model, self.dT
        self.solves += 1
        bs = banded_solver(m)
        nb = m.n_b
        A = aero_matrix_full(m)
        W = np.array(guess, dtype=float)
        prev_step = np.inf
        for it in range(self.max_iter):
            f, K = internal_force(m, W, dT)
            Psi = f.copy()
            Psi[:nb] += lam * (m.A_a @ W[:nb] + m.P_sal)
            if not np.isfinite(_scaled_residual(m, Psi)):
                return None
            J = sp.csr_matrix((K.data + lam * A.data, K.indices, K.indptr), shape=K.shape)
            try:
                dW = bs.solve(J, -Psi)
            except (RuntimeError, ValueError, sla.LinAlgError):
                return None
            if not np.all(np.isfinite(dW)):
                return None
            W = W + dW
            step = float(np.max(np.abs(dW) / m.dof_scale))
            if step <= DEFAULT_TOL:
                Psi, _ = residual(m, W, dT, lam, tangent=False)
                if _scaled_residual(m, Psi) <= DEFAULT_RTOL:
                    W.setflags(write=False)
                    self._lins[id(W)] = Linearisation(m, W, dT, K)
                    return W
            if step > 1e6 or (it >= 2 and step > prev_step):
                return None  # diverging (Newton converges quadratically or not at all here)
            prev_step = step
        return None

    def linearisation(self, W) -> Linearisation:
        lin = self._lins.get(id(W))
        if lin is None or lin.W is not W:
            lin = self._lins[id(W)] = Linearisation(self.model, W, self.dT)
        return lin

    def flat_state(self):
        """The flat (membrane-only) state if it is an equilibrium, else None."""
        if self._flat is None:
            from .buckling import prebuckling_state

            W = prebuckling_state(self.model, self.dT)
            f, _ = internal_force(self.model, W, self.dT, tangent=False)
            ok = _scaled_residual(self.model, f) <= DEFAULT_RTOL
            self._flat = (W if ok else None,)
        return self._flat[0]

    # -- main entry
    def state(self, lam: float, branch: str | None = None):
        """Converged ``W`` at ``lam`` (None when no stable static state was found)."""
        m = self.model
        lam = float(lam)
        lam0, W0, br = self._nearest(lam, branch)
        if lam0 == lam:
            return W0
        Psi, _ = residual(m, W0, self.dT, lam, tangent=False)
        if _scaled_residual(m, Psi) <= DEFAULT_RTOL:
            self._add(lam, W0, br)
            return W0
        W = self._continued(lam, lam0, W0, br)
        if W is None:
            W = self._march(lam0, W0, lam, br)
        if W is not None:
            self._add(lam, W, br)
            return W
        if lam > lam0:
            self.first_fail = min(self.first_fail, lam)
        if m.is_flat and br != "flat":
            flat = self.flat_state()
            if flat is not None and self.stable is not None:
                ok, why = self.stable(flat, lam)
                if ok:
                    self.log.append(f"lambda={lam:.6g}: the aerostatic branch ended or rejoined "
                                    f"the flat state (last state at lambda={self.last_ok:.6g}); "
                                    f"took the flat state, a "
                                    f"stable equilibrium of the flat panel there ({why})")
                    self._add(lam, flat, "flat")
                    return flat
                self.log.append(f"lambda={lam:.6g}: the aerostatic branch ended (last state at "
                                f"lambda={self.last_ok:.6g}); the flat state is an equilibrium "
                                f"there but not stable ({why}): not taken")
        return None

    def _march(self, lam0, W0, lam, branch):
        """March from ``(lam0, W0)`` to ``lam``: steps of ``<= max_step``; after a failure
        at ``lam_f`` bisect ``[p, lam_f]`` (one Newton solve halves it) down to
        ``min_step``."""
        direction = 1.0 if lam > lam0 else -1.0
        step = min(abs(lam - lam0), self.max_step)
        p, W = lam0, W0
        fail = None
        while p != lam:
            nxt = lam if abs(lam - p) <= step * (1 + 1e-12) else p + direction * step
            if fail is not None and (nxt - fail) * direction >= 0:
                nxt = 0.5 * (p + fail)
            if abs(nxt - p) < self.min_step:
                return None
            Wn = self._continued(nxt, p, W, branch)
            if Wn is None:
                fail = nxt
                if direction > 0:
                    self.first_fail = min(self.first_fail, nxt)
                continue
            if nxt != lam:
                self._add(nxt, Wn, branch)
            p, W = nxt, Wn
        return W


def initial_static_state(model: PanelModel, dT: float, log: list):
    """Static state at ``(dT, lambda = 0)`` by continuation in ``dT`` (seeded for flat panels).

    Returns
    -------
    W : ndarray or None
    postbuckled : bool
    """
    n = max(1, int(np.ceil(abs(dT) / 5.0)))
    path = static_path(model, np.linspace(0.0, dT, n + 1), "dT")
    log.extend(path.log)
    st = path.states[-1]
    if not st.converged:
        return None, False
    return st.W, _is_postbuckled(model, st.W)


def _is_postbuckled(model, W) -> bool:
    return bool(model.is_flat and np.max(np.abs(model.nodal_deflection(W))) > 1e-3 * model.h)


# ----------------------------------------------------------------------------- root finding
def _interp_root(a, fa, b, fb):
    if fb == fa or not (np.isfinite(fa) and np.isfinite(fb)):
        return 0.5 * (a + b)
    return float(np.clip(a - fa * (b - a) / (fb - fa), a, b))


def _shrink(F, a, fa, b, fb, tol, max_eval):
    """Illinois shrink of a bracket (``fa <= 0 < fb``) to width ``<= tol``.

    Steps stay ``0.49 tol`` inside the bracket, so that once the estimate has
    converged the bracket closes in at most two more evaluations; a bisection step is
    forced when two steps have not halved the bracket. Returns ``(a, fa, b, fb, ok)``;
    ``ok`` is False when ``F`` returned None (no static state) or ``max_eval`` ran out.
    """
    ga, gb = fa, fb
    side = 0
    inset = 0.49 * tol
    widths = [b - a]
    n = 0
    while b - a > tol:
        if n >= max_eval:
            return a, fa, b, fb, False
        if len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]:
            x = 0.5 * (a + b)
            widths = [b - a]
        else:
            x = _interp_root(a, ga, b, gb)
        x = min(max(x, a + inset), b - inset)
        fx = F(x)
        n += 1
        if fx is None:
            return a, fa, b, fb, False
        if fx > 0:
            b, fb, gb = x, fx, fx
            if side == 1:
                ga *= 0.5
            side = 1
        else:
            a, fa, ga = x, fx, fx
            if side == -1:
                gb *= 0.5
            side = -1
        widths.append(b - a)
    return a, fa, b, fb, True


def _bracket_from(F, x0, tol, lo_bound, hi_bound, max_eval):
    """Find ``a < b``, ``b - a <= tol``, ``F(a) <= 0 < F(b)`` starting near ``x0``.

    Evaluates ``x0 -+ 0.49 tol`` first; when that is no bracket, takes secant steps
    (offset ``0.49 tol`` past the estimated root, at most a doubling step away) until
    a non-positive point lies below the lowest positive one, then shrinks with
    :func:`_shrink`. Returns ``(a, fa, b, fb, ok, n_eval)``.
    """
    inset = 0.49 * tol
    pts: list[tuple[float, float]] = []
    n = 0
    fail = (np.nan, np.nan, np.nan, np.nan, False)

    def ev(x):
        nonlocal n
        n += 1
        v = F(x)
        if v is not None:
            pts.append((float(x), float(v)))
        return v

    x1 = max(min(x0 - inset, hi_bound - 2 * inset), lo_bound)
    if ev(x1) is None or ev(x1 + 2 * inset) is None:
        return fail + (n,)
    step = 2 * inset
    while True:
        pts.sort()
        pos = [p for p in pts if p[1] > 0]
        if pos:
            b, fb = pos[0]
            below = [p for p in pts if p[0] < b]
            if below:
                a, fa = below[-1]
                break
            # the boundary is below the lowest point: secant step (trusted up to 1.5
            # times its length) when the margin rises with lambda, else a doubling step
            (xa, fa_), (xb, fb_) = pts[0], pts[1]
            if fb_ > fa_:
                est = xa - fa_ * (xb - xa) / (fb_ - fa_)
                x = max(min(est - inset, xa - inset), xa - max(2 * step, 1.5 * (xa - est)))
            else:
                x = xa - 2 * step
            x = max(x, lo_bound)
            if x >= xa:
                return fail + (n,)
        else:
            # everything stable: the boundary is above the highest point
            (xa, fa_), (xb, fb_) = pts[-2], pts[-1]
            if fb_ > fa_:
                est = xb - fb_ * (xb - xa) / (fb_ - fa_)
                x = min(max(est + inset, xb + inset), xb + max(2 * step, 1.5 * (est - xb)))
            else:
                x = xb + 2 * step
            x = min(x, hi_bound)
            if x <= xb:
                return fail + (n,)
        if n >= max_eval:
            return fail + (n,)
        step *= 2
        if ev(x) is None:
            return fail + (n,)
    a, fa, b, fb, ok = _shrink(F, a, fa, b, fb, tol, max(0, max_eval - n))
    return a, fa, b, fb, ok, n


# ----------------------------------------------------------------------------- boundary
def _check_inputs(criterion, tol, lam_max, lam_step, n_modes, im_tol, n_basis, method, dT):
    if criterion not in CRITERIA:
        raise SmahcInputError("criterion", f"must be one of {CRITERIA} (got {criterion!r})")
    for name, v in (("tol", tol), ("lam_max", lam_max), ("lam_step", lam_step),
                    ("im_tol", im_tol)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not np.isfinite(v) or v <= 0:
            raise SmahcInputError(name, f"must be a positive finite number (got {v!r})")
    if im_tol >= 1:
        raise SmahcInputError("im_tol", f"must be < 1 (got {im_tol!r})")
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 2:
        raise SmahcInputError("n_modes", f"must be an integer >= 2 (got {n_modes!r})")
    if isinstance(n_basis, bool) or not isinstance(n_basis, (int, np.integer)) or n_basis < 0 \
            or 0 < n_basis <= n_modes:
        raise SmahcInputError("n_basis", f"must be 0 or an integer > n_modes = {n_modes} "
                              f"(got {n_basis!r})")
    if method not in EIG_METHODS:
        raise SmahcInputError("method", f"must be one of {EIG_METHODS} (got {method!r})")
    if isinstance(dT, bool) or not np.isfinite(float(dT)):
        raise SmahcInputError("dT", f"must be a finite number (got {dT!r})")


def flutter_boundary(model: PanelModel, dT: float = 0.0, *, criterion: str = "coalescence",
                     lam_max: float = 3000.0, lam_step: float = 50.0, tol: float = 0.1,
                     n_modes: int = 6, im_tol: float = 1e-6, W0: np.ndarray | None = None,
                     n_basis: int = 30, method: str = "auto", scan: str = "intervals",
                     complete: bool = False) -> FlutterResult:
    """Flutter boundaries (coalescence, damped, divergence, fold) at one temperature.

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise (deg C).
    criterion : {"coalescence", "damped"}
        Which boundary sets ``status`` (both are always computed).
    lam_max, lam_step : float
        Bracketing grid ``0, lam_step, ..., lam_max`` (nondimensional ``lambda``).
    tol : float
        Width of the final full-problem bracket in ``lambda``.
    n_modes : int
        Lowest eigenvalues the criteria consider (>= 2).
    im_tol : float
        Relative size of ``Im kbar`` that counts as complex, in (0, 1).
    W0 : ndarray, shape (n,), optional
        Static state at ``lambda = 0`` (computed by continuation in ``dT`` when absent).
    n_basis : int
        Number of in-vacuo modes of the subspace used to bracket and shrink
        (:class:`ProjectedEigs`, which adds 4 aerodynamic Krylov vectors; > ``n_modes``);
        the final bracket is always the full problem's. 0 uses the full problem
        throughout.
    method : {"auto", "dense", "arnoldi"}
        Full eigensolver (``auto``: dense for ``n_b <= 400``).
    scan : {"intervals", "grid"}
        ``"intervals"`` (default): :func:`solver.stability.stability_along_lambda`, an
        adaptive step (at most ``lam_step``, the former grid's step; the stability map
        uses 25) with the margins at every converged state and arc length through
        folds; ``"grid"``: the former driver (margins on the grid ``0, lam_step, ...``
        only; kept for comparison).
    complete : bool
        ``scan="intervals"`` only: scan all of ``[0, lam_max]`` (every interval) instead
        of stopping once both criteria have an interval.

    Returns
    -------
    FlutterResult

    Raises
    ------
    SmahcInputError
        For a bad criterion, tolerance, grid, mode count, basis size or method.
    """
    _check_inputs(criterion, tol, lam_max, lam_step, n_modes, im_tol, n_basis, method, dT)
    if W0 is not None:
        W0 = np.asarray(W0, dtype=float)
        if W0.shape != (model.n,):
            raise SmahcInputError("W0", f"must have shape ({model.n},) (got {W0.shape})")
    if scan not in ("intervals", "grid"):
        raise SmahcInputError("scan", f"must be 'intervals' or 'grid' (got {scan!r})")
    if scan == "intervals":
        from .stability import stability_along_lambda

        st = stability_along_lambda(model, float(dT), lam_max=float(lam_max), tol=float(tol),
                                    n_modes=int(n_modes), im_tol=float(im_tol), W0=W0,
                                    n_basis=int(n_basis), method=method,
                                    dlam_max=float(lam_step),
                                    dlam_min=float(min(0.05, lam_step)),
                                    stop_after=None if complete else CRITERIA)
        return result_from_scan(model, st, criterion)
    with blas_threads(1):
        return _flutter_boundary(model, float(dT), criterion, float(lam_max), float(lam_step),
                                 float(tol), int(n_modes), float(im_tol), W0, int(n_basis),
                                 method)


def result_from_scan(model: PanelModel, st, criterion: str) -> FlutterResult:
    """:class:`FlutterResult` of a :class:`solver.stability.StabilityScan` under ``criterion``.

    ``lambda_cr`` / ``lambda_cr_damped`` are the starts of the first intervals under the
    coalescence / damped criterion whatever their kind; ``status`` is the kind of the first
    interval under ``criterion``.
    """
    nan = float("nan")
    first = {c: st.first(c) for c in CRITERIA}
    flut = {c: min((i for i in st.intervals if i.kind == "flutter" and i.criterion == c),
                   key=lambda i: i.start, default=None) for c in CRITERIA}
    f = first[criterion]
    log = list(st.log)
    lam_static = nan
    if f is None:
        status = {"complete": "no_flutter_below_lam_max"}.get(st.status, "static_not_converged")
        if st.status != "complete":
            lam_static = float(st.lam_scanned)
            log.append(st.static_failure or st.status)
    elif f.start <= 0.0 and f.note.startswith("unstable from the start"):
        status = "unstable_at_zero"
    elif not f.verified:
        status = "not_converged"
    elif f.kind == "flutter":
        status = "flutter_postbuckled" if st.postbuckled else "flutter"
    else:
        status = f.kind
    if f is not None and f.kind == "fold":
        lam_static = float(f.start_bracket[0])
    wmax = nan
    if f is not None and f.kind != "fold":
        near = st.state_near(f.start_bracket[1], f.branch)
        if near is not None:
            wmax = _wmax_over_h(model, near[1])
    fc, fd = flut["coalescence"], flut["damped"]
    pair = None
    omega_cr = omega_d = nan
    if fc is not None:
        pair = fc.pair_at_start
        omega_cr = fc.frequency
    if fd is not None:
        omega_d = fd.frequency
    first_c, first_d = first["coalescence"], first["damped"]
    return FlutterResult(
        st.dT, st.lambda_cr("coalescence"), st.lambda_cr("damped"), st.lambda_div,
        omega_cr if first_c is not None and first_c.kind == "flutter" else nan,
        omega_d if first_d is not None and first_d.kind == "flutter" else nan,
        pair if first_c is not None and first_c.kind == "flutter" else None,
        status, criterion, st.tol, st.n_modes, st.evaluations, tuple(log),
        bool(f is not None and f.verified and status != "unstable_at_zero"),
        first_c.start_bracket if first_c is not None else (nan, nan),
        first_d.start_bracket if first_d is not None else (nan, nan),
        st.full_evaluations, lam_static, wmax, st.intervals, st.lambda_fold,
        st.lambda_flutter(criterion), st.static_failure, st.lam_scanned)


def _flutter_boundary(model, dT, criterion, lam_max, lam_step, tol, n_modes, im_tol, W0,
                      n_basis, method) -> FlutterResult:
    log: list[str] = []
    nan = float("nan")
    postbuckled = False
    if W0 is None:
        W0, postbuckled = initial_static_state(model, dT, log)
    elif np.all(np.isfinite(W0)):
        postbuckled = _is_postbuckled(model, W0)
    if W0 is None or not np.all(np.isfinite(W0)):
        return FlutterResult(dT, nan, nan, nan, nan, nan, None, "static_not_converged",
                             criterion, tol, n_modes, 0,
                             tuple(log + ["no static state at lambda = 0"]))
    count = {"proj": 0, "full": 0}
    nk = n_modes + 1

    def full_ind(W, lam):
        count["full"] += 1
        k = _full_eigs(tracker.linearisation(W), lam, nk + 2, method)
        return indicators(k, lam, aero_damping(model, lam), n_modes, im_tol)

    def stable(W, lam):
        r = full_ind(W, lam)
        bad = [key for key in _KEYS if r.flag(key)]
        why = f"lowest kbar {np.array2string(r.kbar[:3], precision=4)}"
        return (not bad), (why if not bad else f"{', '.join(bad)}; {why}")

    tracker = _StaticTracker(model, dT, W0, log, stable=stable, min_step=min(tol / 2, 0.5))
    proj = [None]
    if n_basis:
        proj[0] = ProjectedEigs(model, W0, dT, 0.0, n_basis, lin=tracker.linearisation(W0))

    def evaluate(lam, full=False, branch=None):
        W = tracker.state(lam, branch)
        if W is None:
            return None
        if full or proj[0] is None:
            return full_ind(W, lam)
        count["proj"] += 1
        k = proj[0].eigs(tracker.linearisation(W), lam)
        return indicators(k[: nk + 2], lam, aero_damping(model, lam), n_modes, im_tol)

    def result(status, **kw):
        return FlutterResult(dT, kw.get("lam_cr", nan), kw.get("lam_d", nan),
                             kw.get("lam_div", nan), kw.get("omega_cr", nan),
                             kw.get("om_d", nan), kw.get("pair"), status, criterion, tol,
                             n_modes, count["proj"] + count["full"], tuple(log),
                             kw.get("converged", False), kw.get("bracket", (nan, nan)),
                             kw.get("bracket_d", (nan, nan)), count["full"],
                             kw.get("lam_static", nan), kw.get("wmax", nan))

    if proj[0] is not None:  # exact at lambda = 0 (the basis holds Kbar's lowest modes)
        count["proj"] += 1
        first = indicators(proj[0].eigs(tracker.linearisation(W0), 0.0)[: nk + 2], 0.0, 0.0,
                           n_modes, im_tol)
    else:
        first = full_ind(W0, 0.0)
    if first.divergent or first.coalesced:
        log.append("the static state is unstable at lambda = 0 (lowest kbar "
                   f"{np.array2string(first.kbar[:3], precision=4)})")
        return result("unstable_at_zero")

    # 1. grid
    found: dict = dict.fromkeys(_KEYS)
    prev = first
    failed_at = None
    lam = 0.0
    while lam < lam_max and (found["coalescence"] is None or found["damped"] is None):
        lam = min(lam + lam_step, lam_max)
        cur = evaluate(lam)
        if cur is None:
            failed_at = lam
            break
        for key in _KEYS:
            if found[key] is None and cur.flag(key) and not prev.flag(key):
                found[key] = (prev, cur)
        if found["divergence"] is not None and found[criterion] is None:
            break
        prev = cur

    # 2-3. shrink each bracket (projected), verify and finish with the full problem
    def refine(key):
        lo, hi = found[key]
        ref = hi.crossing(key)
        if proj[0] is not None:
            W_lo = tracker.state(lo.lam)
            if W_lo is not proj[0].W:
                proj[0] = ProjectedEigs(model, W_lo, dT, lo.lam, n_basis,
                                        lin=tracker.linearisation(W_lo))

            def Fp(x):
                r = evaluate(x)
                return None if r is None else r.margin(key, ref)

            fa, fb = Fp(lo.lam), Fp(hi.lam)
            if fa is not None and fb is not None and fa <= 0 < fb:
                a, fa, b, fb, _ = _shrink(Fp, lo.lam, fa, hi.lam, fb, tol / 2, 40)
                guess = _interp_root(a, fa, b, fb)
            else:
                guess = 0.5 * (lo.lam + hi.lam)
                log.append(f"{key}: the new projection basis did not bracket [{lo.lam:.6g}, "
                           f"{hi.lam:.6g}]; starting the full problem at the midpoint")
        else:
            guess = 0.5 * (lo.lam + hi.lam)
        inds: dict = {}

        def Ff(x):
            r = evaluate(x, full=True)
            if r is None:
                return None
            inds[x] = r
            return r.margin(key, ref)

        a, fa, b, fb, ok, _ = _bracket_from(Ff, guess, tol, 0.0, lam_max + lam_step, 40)
        if not ok:
            log.append(f"{key}: the full eigenproblem did not confirm a bracket near "
                       f"lambda = {guess:.6g}")
            return None
        return _interp_root(a, fa, b, fb), (a, b), inds[a], inds[b]

    results = {key: refine(key) for key in _KEYS if found[key] is not None}
    kw: dict = {}
    if results.get("coalescence"):
        lam_cr, br, _, hi = results["coalescence"]
        pair = hi.pair
        kw.update(lam_cr=lam_cr, bracket=br, pair=pair)
        if pair is not None:
            kw["omega_cr"] = float(np.sqrt(max(np.mean(hi.kbar[list(pair)].real), 0.0)))
    if results.get("damped"):
        lam_d, br, _, hi = results["damped"]
        re, im = growth_rates(hi.kbar, hi.g_a)
        kw.update(lam_d=lam_d, bracket_d=br, om_d=float(im[np.argmax(re)]))
    if results.get("divergence"):
        kw["lam_div"] = results["divergence"][0]
    target = kw.get("lam_cr" if criterion == "coalescence" else "lam_d", nan)
    lam_div = kw.get("lam_div", nan)
    refined_ok = results.get(criterion) is not None
    if refined_ok:  # aerostatic deflection at the bracket's upper end (within tol)
        Wt = tracker.state(results[criterion][1][1])
        if Wt is not None:
            kw["wmax"] = _wmax_over_h(model, Wt)
    if np.isfinite(lam_div) and not (np.isfinite(target) and target < lam_div):
        status = "divergence"
        kw["converged"] = True
    elif np.isfinite(target):
        status = "flutter_postbuckled" if postbuckled else "flutter"
        kw["converged"] = True
    elif found[criterion] is not None and not refined_ok:
        status = "not_converged"
    elif failed_at is not None:
        status = "static_not_converged"
        kw["lam_static"] = tracker.last_ok
        log.append(f"no stable aerostatic state beyond lambda = {tracker.last_ok:.6g} (Newton "
                   f"failed from lambda = {min(tracker.first_fail, failed_at):.6g} on; the "
                   "flat-state fallback, where applicable, was rejected): a fold of the "
                   "aerostatic branch (snap-through) or no static equilibrium")
    else:
        status = "no_flutter_below_lam_max"
    return result(status, **kw)


# ----------------------------------------------------------------------------- sweep
@dataclass(frozen=True)
class FlutterSweep:
    """Eigenvalues over a ``lambda`` sweep with modes tracked by eigenvector continuity.

    Attributes
    ----------
    dT : float
    lam : ndarray, shape (m,)
    kbar : ndarray of complex, shape (m, k)
        Tracked eigenvalues ``kappa/omega0^2``: column ``j`` follows one mode (MAC
        assignment between consecutive ``lambda``); NaN after a failed static state.
    growth : ndarray, shape (m, k)
        ``Re(Omega)/omega0`` of the less stable root (V-g style damping).
    frequency : ndarray, shape (m, k)
        ``Im(Omega)/omega0`` of that root.
    g_a : ndarray, shape (m,)
    wmax_over_h : ndarray, shape (m,)
        Signed aerostatic deflection.
    static_states : tuple of ndarray or None
        ``W_s`` at each ``lambda``.
    log : tuple of str
    mac : ndarray, shape (m, k)
        MAC of each tracked mode with itself at the previous ``lambda`` (NaN at the first
        point and after a failure).
    """

    dT: float
    lam: np.ndarray
    kbar: np.ndarray
    growth: np.ndarray
    frequency: np.ndarray
    g_a: np.ndarray
    wmax_over_h: np.ndarray
    static_states: tuple
    log: tuple
    mac: np.ndarray = field(default=None)


def _mac(a: np.ndarray, b: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``|a_i^H M b_j|^2 / ((a_i^H M a_i)(b_j^H M b_j))``, shape (ka, kb)."""
    Ma, Mb_ = M @ a, M @ b
    ab = a.conj().T @ Mb_
    aa = np.real(np.einsum("ij,ij->j", a.conj(), Ma))
    bb = np.real(np.einsum("ij,ij->j", b.conj(), Mb_))
    return np.abs(ab) ** 2 / np.outer(aa, bb)


def flutter_sweep(model: PanelModel, dT: float, lams, *, n_modes: int = 6,
                  W0: np.ndarray | None = None, progress=None,
                  method: str = "auto") -> FlutterSweep:
    """Eigenvalues, tracked modes and static states over a ``lambda`` sweep (Fig. 9).

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise (deg C).
    lams : array_like, shape (m,)
        Increasing ``lambda`` values (start at 0 for a continuation from rest).
    n_modes : int
        Modes tracked.
    W0 : ndarray, optional
        Static state at the first ``lambda``.
    progress : callable, optional
        Called with the number of points done.
    method : {"auto", "dense", "arnoldi"}
        Full eigensolver.

    Returns
    -------
    FlutterSweep
    """
    lams = np.asarray(lams, dtype=float).ravel()
    if lams.size == 0 or not np.all(np.isfinite(lams)) or np.any(np.diff(lams) <= 0):
        raise SmahcInputError("lams", "must be a non-empty, strictly increasing array of "
                              "finite numbers")
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise SmahcInputError("n_modes", f"must be a positive integer (got {n_modes!r})")
    if method not in EIG_METHODS:
        raise SmahcInputError("method", f"must be one of {EIG_METHODS} (got {method!r})")
    with blas_threads(1):
        return _flutter_sweep(model, float(dT), lams, int(n_modes), W0, progress, method)


def _flutter_sweep(model, dT, lams, n_modes, W0, progress, method) -> FlutterSweep:
    log: list[str] = []
    if W0 is None:
        W0, _ = initial_static_state(model, dT, log)
    m = len(lams)
    kb = np.full((m, n_modes), np.nan + 0j)
    macs = np.full((m, n_modes), np.nan)
    states: list = [None] * m
    wmax = np.full(m, np.nan)
    Mb = _mass_dense(model)
    prev_vecs = None
    nk = min(n_modes + 4, model.n_b)
    if W0 is not None:
        def stable(W, lam):
            k = _full_eigs(tracker.linearisation(W), lam, nk, method)
            r = indicators(k, lam, aero_damping(model, lam), n_modes)
            bad = [key for key in _KEYS if r.flag(key)]
            why = f"lowest kbar {np.array2string(r.kbar[:3], precision=4)}"
            return (not bad), (why if not bad else f"{', '.join(bad)}; {why}")

        tracker = _StaticTracker(model, dT, W0, log, lam0=float(lams[0]), stable=stable)
        for i, lam in enumerate(lams):
            W = tracker.state(lam)
            if W is None:
                log.append(f"sweep stopped: no aerostatic state at lambda = {lam:.4g}")
                break
            k, phi = _full_eigs(tracker.linearisation(W), lam, nk, method, vectors=True)
            if prev_vecs is None:
                order = np.arange(n_modes)
            else:
                mac = _mac(prev_vecs, phi, Mb)
                _, order = linear_sum_assignment(1.0 - mac)
                macs[i] = mac[np.arange(n_modes), order]
            kb[i] = k[order]
            prev_vecs = phi[:, order]
            states[i] = W
            wmax[i] = _wmax_over_h(model, W)
            if progress is not None:
                progress(i + 1)
    g = np.array([aero_damping(model, lam) for lam in lams])
    growth = np.full(kb.shape, np.nan)
    freq = np.full(kb.shape, np.nan)
    for i in range(m):
        if np.all(np.isfinite(kb[i].real)):
            growth[i], freq[i] = growth_rates(kb[i], g[i])
    return FlutterSweep(float(dT), lams, kb, growth, freq, g, wmax, tuple(states), tuple(log),
                        macs)


# ----------------------------------------------------------------------------- over dT
def boundary_over_temperature(model: PanelModel, dTs, *, criterion: str = "coalescence",
                              progress=None, **kwargs) -> list[FlutterResult]:
    """``lambda_cr(dT)`` with a status for every temperature (Figs. 10-11).

    Each temperature's static state at ``lambda = 0`` is continued from the previous
    temperature's (steps of at most 5 C), so the postbuckled branch is kept along the
    sweep; a temperature whose static state does not converge is reported
    ``static_not_converged`` and the next one continues from the last converged state.

    Parameters
    ----------
    model : PanelModel
    dTs : array_like, shape (m,)
        Temperature rises (deg C), in continuation order.
    criterion : {"coalescence", "damped"}
    progress : callable, optional
        Called with the number of temperatures done.
    **kwargs
        Passed to :func:`flutter_boundary`.

    Returns
    -------
    list of FlutterResult
    """
    if criterion not in CRITERIA:
        raise SmahcInputError("criterion", f"must be one of {CRITERIA} (got {criterion!r})")
    dTs = np.asarray(dTs, dtype=float).ravel()
    if not np.all(np.isfinite(dTs)):
        raise SmahcInputError("dTs", "must be finite numbers")
    out = []
    W = None
    prev_dT = 0.0
    with blas_threads(1):
        for i, dT in enumerate(dTs):
            values = np.linspace(prev_dT, dT, max(1, int(np.ceil(abs(dT - prev_dT) / 5.0))) + 1)
            path = static_path(model, values, "dT", W0=W)
            st = path.states[-1]
            if st.converged:
                W, prev_dT = st.W, float(dT)
                r = flutter_boundary(model, float(dT), criterion=criterion, W0=st.W, **kwargs)
                if _is_postbuckled(model, W) and r.status == "flutter":
                    r = replace(r, status="flutter_postbuckled")
            else:
                nan = float("nan")
                r = FlutterResult(float(dT), nan, nan, nan, nan, nan, None,
                                  "static_not_converged", criterion,
                                  float(kwargs.get("tol", 0.1)), int(kwargs.get("n_modes", 6)),
                                  0, tuple(path.log) + ("static state at lambda = 0 did not "
                                                        "converge",))
            out.append(r)
            if progress is not None:
                progress(i + 1)
    return out
