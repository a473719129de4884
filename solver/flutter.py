"""Frequency-domain flutter boundary at elevated temperatures (formulation secs. 3, 6).

At the converged aerostatic state ``W_s(T, lambda)`` the motion is linearised,
``K_t = K_tan(W_s) + lambda A_a``, the membrane DOFs are condensed,
``Kbar = K_t,bb - K_t,bm K_t,mm^-1 K_t,mb``, and ``Kbar phi = kappa M_b phi`` is
solved (paper Eqs. 19-27). In nondimensional form ``kbar = kappa / omega0^2`` and,
with motion ``~ exp(Omega t)``, ``kappa = -(Omega^2 + g_a omega0 Omega)``:

    Omega / omega0 = (-g_a +- sqrt(g_a^2 - 4 kbar)) / 2 .

Criteria (over the lowest ``n_modes`` eigenvalues, ordered by ``Re kbar``):

* ``coalescence`` (the paper's ``lambda_cr``): the smallest ``lambda`` at which two
  eigenvalues merge and become complex, ``|Im kbar| > im_tol |kbar|``.
* ``damped`` (what a time integration sees): some eigenvalue has
  ``Im(kbar)^2 > g_a^2 Re(kbar)``, i.e. ``Re(Omega) > 0``, with ``g_a = sqrt(lambda C_a)``.
* ``divergence``: a real eigenvalue ``kbar < 0``.

Restricting the criteria to the lowest few modes avoids the trap of formulation
sec. 6: with many DOFs, nearly degenerate *higher* modes merge at very small
``lambda`` with a tiny imaginary part; aerodynamic damping suppresses them, but a
pure coalescence test over all modes would call them flutter. The result names the
pair that merged.

The boundary is bracketed on a ``lambda`` grid (continuing the static state from
one ``lambda`` to the next) and bisected to ``tol`` (default 0.1). For a flat panel
above its buckling temperature the aerostatic state starts on the postbuckled
branch; when that branch ends (a fold in ``lambda``), the flat state, which is
always an equilibrium of a flat panel, is taken if it is stable, and the switch is
logged. When no static state can be found the point is reported
``static_not_converged``: never a number.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from .model import PanelModel, internal_force, residual
from .static import condensed_tangent, solve_static, static_path

CRITERIA = ("coalescence", "damped")


def aero_damping(model: PanelModel, lam: float) -> float:
    """Nondimensional aerodynamic damping ``g_a = sqrt(lambda C_a)`` (Eq. 7)."""
    return float(np.sqrt(max(lam, 0.0) * model.config.aero.C_a))


def _mass_factor(model: PanelModel) -> np.ndarray:
    L = model.cache.get("mass_cholesky")
    if L is None:
        L = model.cache["mass_cholesky"] = sla.cholesky(model.M_b.toarray(), lower=True)
    return L


def aeroelastic_eigs(model: PanelModel, W: np.ndarray, dT: float, lam: float,
                     vectors: bool = False):
    """Eigenvalues ``kbar`` of the linearised aeroelastic problem at a static state.

    Parameters
    ----------
    model : PanelModel
    W : ndarray, shape (n,)
        Converged static state ``W_s(dT, lambda)``.
    dT, lam : float
    vectors : bool
        Also return the eigenvectors (bending DOFs, M_b-normalised).

    Returns
    -------
    kbar : ndarray of complex, shape (n_b,)
        ``kappa / omega0^2``, sorted by real part.
    phi : ndarray of complex, shape (n_b, n_b), only when ``vectors``
    """
    _, K = residual(model, W, dT, lam)
    Kbar = condensed_tangent(model, K)
    L = _mass_factor(model)
    # standard form: L^-1 Kbar L^-T y = kappa y, phi = L^-T y
    A = sla.solve_triangular(L, sla.solve_triangular(L, Kbar.T, lower=True).T, lower=True)
    A /= model.omega0**2
    if vectors:
        k, y = sla.eig(A, check_finite=False)
        order = np.lexsort((k.imag, k.real))
        phi = sla.solve_triangular(L.T, y[:, order], lower=False)
        return k[order], phi
    k = sla.eigvals(A, check_finite=False)
    return k[np.lexsort((k.imag, k.real))]


class ProjectedEigs:
    """Aeroelastic eigenvalues in a subspace of in-vacuo modes (fast bracketing).

    ``V`` holds the lowest ``m`` eigenvectors of the symmetric condensed tangent
    at a reference state; at any state the projected problem
    ``V' Kbar V y = kappa V' M_b V y`` is formed without the dense condensation,
    ``V' Kbar V = V' K_bb V - (K_mb V)' K_mm^-1 (K_mb V)``, with a sparse LU of
    ``K_mm``. Its lowest eigenvalues converge quickly with ``m``; the boundary
    found with it is always verified with the full problem
    (:func:`aeroelastic_eigs`) at the ends of the final bracket.
    """

    def __init__(self, model: PanelModel, W: np.ndarray, dT: float, lam: float, m: int = 30):
        import scipy.sparse.linalg as spla

        self.model = model
        self.spla = spla
        nb = model.n_b
        _, K = residual(model, W, dT, 0.0)
        Kbar = condensed_tangent(model, K)
        Kbar = 0.5 * (Kbar + Kbar.T)
        m = int(min(m, nb))
        _, V = sla.eigh(Kbar, model.M_b.toarray(), subset_by_index=[0, m - 1],
                        check_finite=False)
        self.V = V
        self.Mr = V.T @ (model.M_b @ V)
        self.nb = nb

    def __call__(self, W: np.ndarray, dT: float, lam: float) -> np.ndarray:
        model, V, nb = self.model, self.V, self.nb
        _, K = residual(model, W, dT, lam)
        K = K.tocsr()
        Kbb = K[:nb, :nb]
        Kr = V.T @ (Kbb @ V)
        if model.n_m:
            Kmb = K[nb:, :nb]
            Kbm = K[:nb, nb:]
            lu = self.spla.splu(K[nb:, nb:].tocsc())
            Kr -= (Kbm.T @ V).T @ lu.solve(np.asarray(Kmb @ V))
        k = sla.eigvals(Kr, self.Mr, check_finite=False) / model.omega0**2
        return k[np.lexsort((k.imag, k.real))]


def growth_rates(kbar: np.ndarray, g_a: float) -> tuple[np.ndarray, np.ndarray]:
    """Less stable root ``Omega / omega0`` of each eigenvalue: (real part, imaginary part)."""
    s = np.sqrt(g_a**2 - 4.0 * np.asarray(kbar, dtype=complex))
    s = np.where(s.real < 0, -s, s)
    om = (-g_a + s) / 2.0
    return om.real, np.abs(om.imag)


@dataclass(frozen=True)
class Indicators:
    """Stability indicators at one ``lambda`` (lowest ``n_modes`` eigenvalues)."""

    lam: float
    kbar: np.ndarray
    g_a: float
    coalesced: bool
    damped_unstable: bool
    divergent: bool
    pair: tuple[int, int] | None


def indicators(kbar: np.ndarray, lam: float, g_a: float, n_modes: int,
               im_tol: float = 1e-6) -> Indicators:
    """Evaluate the three criteria on the lowest ``n_modes`` eigenvalues (sorted by Re)."""
    k = np.asarray(kbar)[:n_modes]
    mag = np.maximum(np.abs(k), 1e-300)
    complex_ = np.abs(k.imag) > im_tol * mag
    pair = None
    if np.any(complex_):
        i = int(np.flatnonzero(complex_)[0])
        pair = (i, i + 1) if i + 1 < len(k) and complex_[min(i + 1, len(k) - 1)] else (i - 1, i)
    damped = bool(np.any(k.imag**2 > g_a**2 * k.real + (im_tol * mag) ** 2))
    divergent = bool(np.any((~complex_) & (k.real < 0)))
    return Indicators(lam, k, g_a, bool(np.any(complex_)), damped, divergent, pair)


@dataclass(frozen=True)
class FlutterResult:
    """Flutter boundary at one temperature.

    Attributes
    ----------
    dT : float
    lambda_cr : float
        Coalescence boundary (NaN when not found); the paper's ``lambda_cr``.
    lambda_cr_damped : float
        Damped boundary ``Im(kbar)^2 > g_a^2 Re(kbar)`` (NaN when not found).
    lambda_div : float
        Divergence (real ``kbar < 0``) below the flutter boundary, else NaN.
    omega_cr : float
        Nondimensional flutter frequency ``sqrt(Re kbar)`` at ``lambda_cr``.
    omega_cr_damped : float
        ``Im(Omega)/omega0`` of the unstable root at ``lambda_cr_damped``.
    pair : tuple of int or None
        0-based indices (in ``Re kbar`` order) of the pair that merged at ``lambda_cr``.
    status : str
        ``"flutter"``, ``"flutter_postbuckled"``, ``"divergence"``,
        ``"static_not_converged"``, ``"no_flutter_below_lam_max"``, ``"unstable_at_zero"``.
    criterion : str
        The criterion used for ``status`` (``"coalescence"`` or ``"damped"``).
    tol : float
        Bisection tolerance in ``lambda``.
    n_modes : int
        How many of the lowest eigenvalues the criteria look at.
    evaluations : int
        Eigen solves used.
    log : tuple of str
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

    def boundary(self, criterion: str | None = None) -> float:
        """The boundary of ``criterion`` (default: the result's own)."""
        c = criterion or self.criterion
        return self.lambda_cr if c == "coalescence" else self.lambda_cr_damped


class _StaticTracker:
    """Aerostatic state ``W_s(dT, lambda)`` continued in ``lambda`` (with a branch fallback)."""

    def __init__(self, model: PanelModel, dT: float, W0: np.ndarray, log: list):
        self.model, self.dT, self.log = model, dT, log
        self.points: list[tuple[float, np.ndarray]] = [(0.0, W0)]

    def _nearest(self, lam):
        return min(self.points, key=lambda p: abs(p[0] - lam))

    def state(self, lam: float):
        """Converged W at ``lam`` or None."""
        m = self.model
        lam0, W0 = self._nearest(lam)
        if lam0 == lam:
            return W0
        st = solve_static(m, self.dT, lam, W0=W0)
        if not st.converged:
            n = max(2, int(np.ceil(abs(lam - lam0) / 10.0)))
            path = static_path(m, np.linspace(lam0, lam, n + 1)[1:], "lam", dT=self.dT,
                               W0=W0, seed=False)
            st = path.states[-1]
        if not st.converged and m.is_flat:
            flat = _flat_state(m, self.dT)
            if flat is not None and _statically_stable(m, flat, self.dT, lam):
                self.log.append(f"lambda={lam:.4g}: the aerostatic branch ended; took the flat "
                                "state (a stable equilibrium of the flat panel there)")
                self.points.append((lam, flat))
                return flat
        if not st.converged:
            return None
        self.points.append((lam, st.W))
        return st.W


def _flat_state(model, dT):
    from .buckling import prebuckling_state

    W = prebuckling_state(model, dT)
    f, _ = internal_force(model, W, dT, tangent=False)
    return W if np.max(np.abs(f[: model.n_b])) <= 1e-9 * np.max(np.abs(f) + 1e-300) else W


def _statically_stable(model, W, dT, lam):
    k = aeroelastic_eigs(model, W, dT, lam)
    return bool(np.all(k.real > 0) or np.all((np.abs(k.imag) > 0) | (k.real > 0)))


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
    postbuckled = model.is_flat and np.max(np.abs(model.nodal_deflection(st.W))) > 1e-3 * model.h
    return st.W, bool(postbuckled)


def flutter_boundary(model: PanelModel, dT: float = 0.0, *, criterion: str = "coalescence",
                     lam_max: float = 3000.0, lam_step: float = 50.0, tol: float = 0.1,
                     n_modes: int = 6, im_tol: float = 1e-6, W0: np.ndarray | None = None,
                     n_basis: int = 30) -> FlutterResult:
    """Flutter boundaries (coalescence, damped, divergence) at one temperature.

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise (deg C).
    criterion : {"coalescence", "damped"}
        Which boundary sets ``status`` (both are always computed).
    lam_max, lam_step : float
        Bracketing grid ``0, lam_step, ..., lam_max``.
    tol : float
        Bisection tolerance in ``lambda``.
    n_modes : int
        Lowest eigenvalues the criteria consider.
    im_tol : float
        Relative size of ``Im kbar`` that counts as complex.
    W0 : ndarray, optional
        Static state at ``lambda = 0`` (computed by continuation in ``dT`` when absent).
    n_basis : int
        Size of the in-vacuo mode subspace used to bracket and bisect
        (:class:`ProjectedEigs`); the final bracket is always checked with the
        full eigenproblem. 0 uses the full problem throughout.

    Returns
    -------
    FlutterResult
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA} (got {criterion!r})")
    log: list[str] = []
    postbuckled = False
    if W0 is None:
        W0, postbuckled = initial_static_state(model, dT, log)
    nan = float("nan")
    if W0 is None:
        return FlutterResult(dT, nan, nan, nan, nan, nan, None, "static_not_converged",
                             criterion, tol, n_modes, 0, tuple(log))
    tracker = _StaticTracker(model, dT, W0, log)
    count = [0]
    proj = [ProjectedEigs(model, W0, dT, 0.0, n_basis)] if n_basis else [None]

    def evaluate(lam, full=False):
        W = tracker.state(lam)
        if W is None:
            return None
        count[0] += 1
        if full or proj[0] is None:
            k = aeroelastic_eigs(model, W, dT, lam)
        else:
            k = proj[0](W, dT, lam)
        return indicators(k, lam, aero_damping(model, lam), n_modes, im_tol)

    first = evaluate(0.0)
    if first.divergent or first.coalesced:
        return FlutterResult(dT, nan, nan, nan, nan, nan, None, "unstable_at_zero", criterion, tol,
                             n_modes, count[0], tuple(log + ["the static state is unstable at "
                                                             "lambda = 0"]))
    found = {"coalescence": None, "damped": None, "divergence": None}
    flags = {"coalescence": lambda r: r.coalesced, "damped": lambda r: r.damped_unstable,
             "divergence": lambda r: r.divergent}
    prev = first
    failed_at = None
    lam = 0.0
    while lam < lam_max and (found["coalescence"] is None or found["damped"] is None):
        lam = min(lam + lam_step, lam_max)
        cur = evaluate(lam)
        if cur is None:
            failed_at = lam
            break
        for key, flag in flags.items():
            if found[key] is None and flag(cur) and not flag(prev):
                found[key] = (prev, cur)
        if found["divergence"] is not None and found[criterion] is None:
            break
        prev = cur

    def bisect(key, lo, hi, full):
        flag = flags[key]
        while hi.lam - lo.lam > tol:
            mid = evaluate(0.5 * (lo.lam + hi.lam), full)
            if mid is None:
                log.append(f"bisection of {key}: static state failed at lambda="
                           f"{0.5 * (lo.lam + hi.lam):.4g}")
                break
            if flag(mid):
                hi = mid
            else:
                lo = mid
        return lo, hi

    def refine(key):
        """Bisect on the projected problem, then verify (and if needed redo) with the full one."""
        lo, hi = found[key]
        flag = flags[key]
        if proj[0] is None:
            return bisect(key, lo, hi, True)
        W_lo = tracker.state(lo.lam)
        proj[0] = ProjectedEigs(model, W_lo, dT, lo.lam, n_basis)  # basis at the bracket
        lo, hi = bisect(key, evaluate(lo.lam), evaluate(hi.lam), False)
        flo, fhi = evaluate(lo.lam, True), evaluate(hi.lam, True)
        if flo is None or fhi is None:
            return lo, hi
        # widen the projected bracket until the full problem brackets the boundary too
        delta = max(hi.lam - lo.lam, tol)
        while flag(flo) and flo.lam > 0:
            flo = evaluate(max(0.0, flo.lam - delta), True)
            delta *= 2
            if flo is None:
                return lo, hi
        delta = max(hi.lam - lo.lam, tol)
        while not flag(fhi) and fhi.lam < lam_max + lam_step:
            fhi = evaluate(fhi.lam + delta, True)
            delta *= 2
            if fhi is None:
                return lo, hi
        if flag(flo) or not flag(fhi):
            log.append(f"{key}: the full eigenproblem did not confirm the bracket")
            return lo, hi
        return bisect(key, flo, fhi, True)

    results = {}
    for key in found:
        if found[key] is not None:
            results[key] = refine(key)
    lam_cr = omega_cr = lam_d = om_d = lam_div = nan
    pair = None
    if "coalescence" in results:
        lo, hi = results["coalescence"]
        lam_cr = 0.5 * (lo.lam + hi.lam)
        pair = hi.pair
        omega_cr = float(np.sqrt(max(np.mean(hi.kbar[list(pair)].real), 0.0)))
    if "damped" in results:
        lo, hi = results["damped"]
        lam_d = 0.5 * (lo.lam + hi.lam)
        re, im = growth_rates(hi.kbar, hi.g_a)
        om_d = float(im[np.argmax(re)])
    if "divergence" in results:
        lam_div = 0.5 * sum(r.lam for r in results["divergence"])
    target = lam_cr if criterion == "coalescence" else lam_d
    if np.isfinite(lam_div) and not (np.isfinite(target) and target < lam_div):
        status = "divergence"
    elif np.isfinite(target):
        status = "flutter_postbuckled" if postbuckled else "flutter"
    elif failed_at is not None:
        status = "static_not_converged"
        log.append(f"no aerostatic state at lambda = {failed_at:.4g} (Newton and the flat-state "
                   "fallback failed): snap-through or no static equilibrium")
    else:
        status = "no_flutter_below_lam_max"
    return FlutterResult(float(dT), lam_cr, lam_d, lam_div, omega_cr, om_d, pair, status,
                         criterion, tol, n_modes, count[0], tuple(log))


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


def _mac(a: np.ndarray, b: np.ndarray, M: np.ndarray) -> np.ndarray:
    ab = a.conj().T @ M @ b
    aa = np.real(np.einsum("ij,ik,kj->j", a.conj(), M, a))
    bb = np.real(np.einsum("ij,ik,kj->j", b.conj(), M, b))
    return np.abs(ab) ** 2 / np.outer(aa, bb)


def flutter_sweep(model: PanelModel, dT: float, lams, *, n_modes: int = 6,
                  W0: np.ndarray | None = None, progress=None) -> FlutterSweep:
    """Eigenvalues, tracked modes and static states over a ``lambda`` sweep (Fig. 9).

    Parameters
    ----------
    model : PanelModel
    dT : float
    lams : array_like, shape (m,)
        Increasing ``lambda`` values (start at 0 for a continuation from rest).
    n_modes : int
        Modes tracked.
    W0 : ndarray, optional
        Static state at the first ``lambda``.
    progress : callable, optional
        Called with the number of points done.

    Returns
    -------
    FlutterSweep
    """
    lams = np.asarray(lams, dtype=float)
    log: list[str] = []
    if W0 is None:
        W0, _ = initial_static_state(model, dT, log)
    m = len(lams)
    kb = np.full((m, n_modes), np.nan + 0j)
    states: list = [None] * m
    wmax = np.full(m, np.nan)
    Mb = model.M_b.toarray()
    prev_vecs = None
    if W0 is not None:
        tracker = _StaticTracker(model, dT, W0, log)
        if lams[0] != 0.0:
            tracker.points = [(lams[0], W0)]
        for i, lam in enumerate(lams):
            W = tracker.state(lam)
            if W is None:
                log.append(f"sweep stopped: no aerostatic state at lambda = {lam:.4g}")
                break
            k, phi = aeroelastic_eigs(model, W, dT, lam, vectors=True)
            nk = min(len(k), n_modes + 4)
            k, phi = k[:nk], phi[:, :nk]
            if prev_vecs is None:
                order = np.arange(n_modes)
            else:
                cost = 1.0 - _mac(prev_vecs, phi, Mb)
                _, order = linear_sum_assignment(cost)
            kb[i] = k[order]
            prev_vecs = phi[:, order]
            states[i] = W
            w = model.nodal_deflection(W).ravel()
            wmax[i] = w[np.argmax(np.abs(w))] / model.h
            if progress is not None:
                progress(i + 1)
    g = np.array([aero_damping(model, lam) for lam in lams])
    re, im = growth_rates(np.nan_to_num(kb, nan=0.0), 0.0)
    growth = np.empty_like(re)
    freq = np.empty_like(im)
    for i in range(m):
        growth[i], freq[i] = growth_rates(kb[i], g[i])
    bad = ~np.isfinite(kb.real)
    growth[bad] = np.nan
    freq[bad] = np.nan
    del re, im
    return FlutterSweep(float(dT), lams, kb, growth, freq, g, wmax, tuple(states), tuple(log))


def boundary_over_temperature(model: PanelModel, dTs, *, criterion: str = "coalescence",
                              progress=None, **kwargs) -> list[FlutterResult]:
    """``lambda_cr(dT)`` with a status for every temperature (Figs. 10-11).

    Each temperature's static state at ``lambda = 0`` is continued from the
    previous temperature's, so the postbuckled branch is kept along the sweep.
    """
    out = []
    log: list[str] = []
    W = None
    prev_dT = 0.0
    postbuckled = False
    for i, dT in enumerate(np.asarray(dTs, dtype=float)):
        values = np.linspace(prev_dT, dT, max(1, int(np.ceil(abs(dT - prev_dT) / 5.0))) + 1)
        path = static_path(model, values, "dT", W0=W)
        st = path.states[-1]
        if st.converged:
            W, prev_dT = st.W, dT
            postbuckled = model.is_flat and np.max(np.abs(model.nodal_deflection(W))) > 1e-3 * model.h
        r = flutter_boundary(model, dT, criterion=criterion, W0=st.W if st.converged else None,
                             **kwargs)
        if st.converged and postbuckled and r.status == "flutter":
            from dataclasses import replace

            r = replace(r, status="flutter_postbuckled")
        if not st.converged:
            from dataclasses import replace

            r = replace(r, status="static_not_converged",
                        log=tuple(path.log) + ("static state at lambda = 0 did not converge",))
        out.append(r)
        if progress is not None:
            progress(i + 1)
    del log
    return out
