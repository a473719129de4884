"""The flutter boundary at one temperature: :func:`flutter_boundary`.

Contract: ``flutter_boundary(model, dT, ...)`` returns a :class:`FlutterResult` with the
coalescence, damped and divergence boundaries (nondimensional ``lambda``) and a status;
``scan="intervals"`` (default) runs :func:`solver.flutter.stability.stability_along_lambda`
and summarises its intervals (:func:`result_from_scan`), ``scan="grid"`` runs the former
grid driver (see the package docstring, :mod:`solver.flutter`).

Why a module: the driver composes the operators, criteria, statics and root finding of the
other modules into the one call the applications use.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import SmahcInputError
from ..flutter_kernels import blas_threads
from ..model import PanelModel
from .aeroelastic import EIG_METHODS, ProjectedEigs, _full_eigs, aero_damping, growth_rates
from .aerostatic import _is_postbuckled, _StaticTracker, _wmax_over_h, initial_static_state
from .criteria import _KEYS, CRITERIA, FlutterResult, indicators, pair_frequency
from .roots import _bracket_from, _interp_root, _shrink
from .stability import stability_along_lambda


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
        ``"intervals"`` (default): :func:`solver.flutter.stability.stability_along_lambda`, an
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
        st = stability_along_lambda(model, float(dT), lam_max=float(lam_max), tol=float(tol),
                                    n_modes=int(n_modes), im_tol=float(im_tol), W0=W0,
                                    n_basis=int(n_basis), method=method,
                                    dlam_max=float(lam_step),
                                    dlam_min=float(min(0.05, lam_step)),
                                    stop_after=None if complete else CRITERIA)
        f = st.first(criterion)
        if not complete and f is not None and not f.verified:
            # the scan stopped at a boundary the full problem did not confirm: the complete
            # scan (every state up to lam_max) is the answer, and the log says so
            st0 = st
            st = stability_along_lambda(model, float(dT), lam_max=float(lam_max),
                                        tol=float(tol), n_modes=int(n_modes),
                                        im_tol=float(im_tol), W0=W0, n_basis=int(n_basis),
                                        method=method, dlam_max=float(lam_step),
                                        dlam_min=float(min(0.05, lam_step)), stop_after=None)
            note = (f"{criterion}: the first boundary ({f.start:.6g}) was not confirmed by "
                    "the full eigenproblem; the complete scan to lambda = "
                    f"{lam_max:g} replaced the one that stopped at {st0.lam_scanned:.6g}")
            st = replace(st, log=st.log + (note,))
        return result_from_scan(model, st, criterion)
    with blas_threads(1):
        return _flutter_boundary(model, float(dT), criterion, float(lam_max), float(lam_step),
                                 float(tol), int(n_modes), float(im_tol), W0, int(n_basis),
                                 method)


def result_from_scan(model: PanelModel, st, criterion: str) -> FlutterResult:
    """:class:`FlutterResult` of a :class:`~solver.flutter.intervals.StabilityScan` under
    ``criterion``.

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
            kw["omega_cr"] = pair_frequency(hi.kbar[list(pair)])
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


