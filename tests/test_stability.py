"""Verification of the stability driver along lambda (solver.flutter.stability, issue 20).

* What the driver may miss, on an analytic two-mode model whose windows are known in closed
  form (the driver's own scanner run with an analytic evaluator).
* A brute-force reference, computed independently in this file: the aerostatic state by
  Newton (:func:`solver.static.solve_static`) at fixed steps of ``lambda`` (1.0) with a
  secant predictor, the full dense eigenproblem (:func:`solver.flutter.aeroelastic_eigs`,
  ``method="dense"``) at every converged state, the criteria's definitions
  (:func:`solver.flutter.indicators`) at each, ends by linear interpolation of the margin
  between the fixed steps, and pseudo-arc-length continuation with small steps
  (:func:`solver.static.arc_length_path`, ``ds = 0.005``) where Newton fails, to locate a
  fold. The driver's intervals (ends within tolerance, none missing, none extra) must match
  it over a grid of ``dT`` for a flat composite plate and curved shells ``H/h = 1, 3``
  (composite and SMAHC), both criteria.
* Folds: the paper-plate fold at ``dT = 30`` and a curved-shell fold with snap-through onto a
  remote branch, confirmed by the arc-length path.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np
import pytest

from solver.config import load_config, with_overrides
from solver.errors import SmahcInputError
from solver.flutter import (
    aero_damping,
    aeroelastic_eigs,
    flutter_boundary,
    indicators,
    initial_static_state,
)
from solver.flutter.criteria import _KEYS
from solver.flutter.stability import _Scanner, stability_along_lambda
from solver.flutter_kernels import blas_threads
from solver.model import build_model
from solver.static import arc_length_path, solve_static


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    with blas_threads(1):
        yield


# ----------------------------------------------------------------------------- analytic model
class _AnalyticTracker:
    """Static 'state' that never changes (the analytic model has no statics)."""

    def __init__(self, W):
        self.W = W
        self.points = [(0.0, W, "initial")]

    def state(self, lam, branch=None):
        return self.W

    def _nearest(self, lam, branch=None):
        return (float(lam), self.W, "initial")


class _AnalyticEvaluator:
    """Eigenvalues of ``A(lam) = diag(k) + f(lam) (e_0 e_1' - e_1 e_0')`` (n = 5).

    ``k = (1, 3, 6, 8, 11)``: modes 0 and 1 merge where ``f(lam) > (k_1 - k_0) / 2 = 1``
    (the eigenvalues are ``2 +- sqrt(1 - f^2)``), the others stay real.
    """

    def __init__(self, f, n_modes=4):
        self.f = f
        self.k = np.array([1.0, 3.0, 6.0, 8.0, 11.0])
        self.n_modes, self.im_tol = n_modes, 1e-6
        self.count = {"proj": 0, "full": 0}
        self.model = SimpleNamespace(M_b=np.eye(5), config=SimpleNamespace(
            aero=SimpleNamespace(C_a=0.0)))

    def _A(self, lam):
        A = np.diag(self.k)
        A[0, 1], A[1, 0] = self.f(lam), -self.f(lam)
        return A

    def eigs(self, W, lam, vectors=False):
        self.count["proj"] += 1
        k, y = np.linalg.eig(self._A(lam))
        order = np.lexsort((k.imag, k.real))
        return k[order], (y[:, order] if vectors else None)

    def full_indicators(self, W, lam):
        self.count["full"] += 1
        k, _ = self.eigs(W, lam)
        return indicators(k, lam, 0.0, self.n_modes)

    def point(self, W, lam, branch, prev=None):
        from solver.flutter.stability import _Evaluator

        return _Evaluator.point(self, W, lam, branch, prev)


def _analytic_scan(f, lam_max=100.0, **kw):
    model = SimpleNamespace(h=1.0, M_b=np.eye(5), nodal_deflection=lambda W: np.zeros(1),
                            config=SimpleNamespace(aero=SimpleNamespace(C_a=0.0)))
    settings = dict(tol=0.01, n_modes=4, im_tol=1e-6, n_basis=0, method="dense",
                    dlam_max=25.0, dlam_min=0.05, margin_res=0.02, mac_min=0.9, dw_max=0.02,
                    stop_after=(), arc_steps=0, arc_ds=0.02)
    settings.update(kw)
    sc = _Scanner(model, 0.0, lam_max, settings["tol"], settings["n_modes"],
                  settings["im_tol"], settings["n_basis"], settings["method"],
                  settings["dlam_max"], settings["dlam_min"], settings["margin_res"],
                  settings["mac_min"], settings["dw_max"], settings["stop_after"],
                  settings["arc_steps"], settings["arc_ds"])
    W = np.zeros(1)
    return sc._run_with(W, _AnalyticTracker(W), _AnalyticEvaluator(f, settings["n_modes"]))


def _coalescence(scan):
    return [i for i in scan.intervals if i.kind == "flutter" and i.criterion == "coalescence"]


@pytest.mark.parametrize("width", [40.0, 10.0, 2.0, 0.5, 0.1, 0.02])
def test_narrow_windows_are_found(width):
    """Analytic two-mode windows, the physical kind (a pair approaches, merges and separates
    again): with ``f(lam)^2 = 1 + e - a (lam - c)^2``, ``a = 1 / 5000``, the discriminant of
    the pair is ``1 - f^2 = a (lam - c)^2 - e`` and the pair merges exactly on ``|lam - c| <
    w / 2``, ``e = a (w / 2)^2``: ends ``c -+ w / 2`` in closed form, and the peak margin is
    only ``e / 4`` (5e-9 for w = 0.02). The coalescence margin is a smooth hump (locally
    quadratic), the case the module docstring says is found down to any width. Windows of
    width 40 down to 0.02 at 7 positions relative to the evaluations (centre offsets over one
    largest step): each found exactly once, ends within tol = 0.01, no other interval; the
    pair is (0, 1)."""
    a = 1.0 / 5000.0
    e = a * (width / 2) ** 2
    for c in 40.0 + np.linspace(0.0, 25.0, 7, endpoint=False):
        def f(lam, c=c):
            return np.sqrt(max(1.0 + e - a * (lam - c) ** 2, 0.0))
        scan = _analytic_scan(f)
        iv = _coalescence(scan)
        assert len(iv) == 1, (width, c, scan.intervals)
        assert abs(iv[0].start - (c - width / 2)) <= 0.01, (width, c, iv[0])
        assert abs(iv[0].end - (c + width / 2)) <= 0.01, (width, c, iv[0])
        assert iv[0].pair == (0, 1)
        assert all(i.kind == "flutter" for i in scan.intervals)


@pytest.mark.parametrize("sigma", [30.0, 12.5])
def test_windows_wider_than_the_largest_step_are_found_whatever_their_shape(sigma):
    """Gaussian coupling ``f = 1.2 exp(-((lam - c) / sigma)^2)``: the pair merges where
    ``f > 1``, ends ``c -+ sigma sqrt(ln 1.2)`` in closed form. sigma = 30 gives a window of
    25.6, wider than the largest step (dlam_max = 25): found whatever the margin's shape,
    since consecutive evaluations are at most dlam_max apart (the guarantee that needs no
    smoothness). sigma = 12.5 gives 10.7, narrower than a step, but the margin rises over
    ~2 sigma and the step control (margin_res) resolves the rise. 5 offsets each; found
    once, ends within tol = 0.01."""
    half = sigma * np.sqrt(np.log(1.2))
    for c in 60.0 + np.linspace(0.0, 25.0, 5, endpoint=False):
        scan = _analytic_scan(lambda lam, c=c: 1.2 * np.exp(-((lam - c) / sigma) ** 2),
                              lam_max=150.0)
        iv = _coalescence(scan)
        assert len(iv) == 1, (sigma, c, scan.intervals)
        assert abs(iv[0].start - (c - half)) <= 0.01 and abs(iv[0].end - (c + half)) <= 0.01


# ----------------------------------------------------------------------------- brute force
@functools.cache
def small_model(name, nx=6, ny=6):
    return build_model(with_overrides(load_config(name), {"mesh.nx": nx, "mesh.ny": ny}))


def _runs(flags):
    """(start index, end index or None) of each run of True."""
    out, start = [], None
    for i, f in enumerate(flags):
        if f and start is None:
            start = i
        elif not f and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def _crossing(lams, m, i0, i1):
    """Linear interpolation of the zero of the margin between fixed steps i0 and i1."""
    a, b, fa, fb = lams[i0], lams[i1], m[i0], m[i1]
    return float(a - fa * (b - a) / (fb - fa))


@functools.cache
def brute_force(name, dT, lam_max, ds=0.01, n_modes=6, nx=6):
    """Reference intervals of one panel along lambda (see the module docstring).

    The branch from ``lambda = 0`` is traced by pseudo-arc-length continuation alone
    (``arc_length_path``, scaled step ``ds = 0.01``: at most 1.0 in ``lambda`` per step, with
    ``p_scale = 100``), so it passes through any S-shaped part of the branch instead of
    jumping over it; the full dense eigenproblem is solved at every path point. The trace
    ends at the first limit point in ``lambda`` (the fold: the vertex of the parabola through
    the three path points around the largest ``lambda``), except for a flat panel whose
    buckled branch returns to the flat state (``max |w| < 0.02 h`` at the limit point: the
    pitchfork where the flow restabilises the flat state), which is continued from the flat
    state. Ends are the linear interpolation of each margin between path points.

    Returns ``(intervals, fold)``: ``intervals`` a list of ``(key, start, end)`` with key in
    ("coalescence", "damped", "divergence"), ``end`` None when open at the last state;
    ``fold`` the limit point (None when the branch goes on to lam_max).
    """
    from solver.buckling import prebuckling_state

    m = small_model(name, nx, nx)
    W, _ = initial_static_state(m, dT, [])
    start = solve_static(m, dT, 0.0, W0=W)
    assert start.converged
    P, Ws, fold = [], [], None
    while True:
        pmax = [start.lam]

        def stop(p, W, pmax=pmax):
            if p < pmax[0] - 1e-9:
                return "turned"
            pmax[0] = p
            return None

        path = arc_length_path(m, "lam", start, ds, 100000, p_stop=lam_max, stop=stop)
        assert path.converged, path.message
        p = path.p
        if not path.message.startswith("stopped: turned"):
            P += list(p)
            Ws += list(path.W)
            break
        i = int(np.argmax(p))
        c = np.polyfit(np.arange(3.0), p[i - 1:i + 2], 2) if 0 < i < len(p) - 1 else None
        lam_f = float(np.polyval(c, -c[1] / (2 * c[0]))) if c is not None and c[0] < 0 \
            else float(p[i])
        P += list(p[:i + 1])
        Ws += list(path.W[:i + 1])
        if m.is_flat and np.max(np.abs(m.nodal_deflection(path.W[i]))) < 0.02 * m.h:
            start = solve_static(m, dT, float(p[i]), W0=prebuckling_state(m, dT))
            assert start.converged
            continue
        fold = lam_f
        break
    lams = np.array(P)
    margins = {key: [] for key in _KEYS}
    for lam, W in zip(lams, Ws, strict=True):
        k = aeroelastic_eigs(m, W, dT, lam, method="dense")
        ind = indicators(k[:n_modes + 3], lam, aero_damping(m, lam), n_modes)
        for key in _KEYS:
            margins[key].append(ind.margin(key))
    out = []
    for key in _KEYS:
        mk = np.array(margins[key])
        for i0, i1 in _runs(mk > 0):
            s = 0.0 if i0 == 0 else _crossing(lams, mk, i0 - 1, i0)
            e = None if i1 is None else _crossing(lams, mk, i1 - 1, i1)
            out.append((key, s, e))
    return out, fold


def _driver_intervals(name, dT, lam_max, nx=6):
    m = small_model(name, nx, nx)
    scan = stability_along_lambda(m, dT, lam_max=lam_max)
    return scan


CASES = [("paper-plate", 0.0, 600.0), ("paper-plate", 20.0, 400.0), ("paper-plate", 30.0, 300.0),
         ("paper-shell-1", 20.0, 400.0), ("paper-shell-1", 45.0, 300.0),
         ("paper-shell-3", 60.0, 300.0),
         ("paper-smahc-shell-1", 160.0, 300.0), ("paper-smahc-shell-3", 200.0, 300.0)]


@pytest.mark.slow
@pytest.mark.parametrize("name,dT,lam_max", CASES)
def test_intervals_match_brute_force(name, dT, lam_max):
    """Driver against the brute-force reference (module docstring), 6 x 6 meshes, both
    criteria and divergence: every reference interval on the branch from lambda = 0 is
    found with both ends within 0.5 (half the reference's largest step; the driver's own
    ends are within tol = 0.1 of the discrete truth), no extra one (a driver interval the
    reference does not have must be narrower than one reference step and is then confirmed
    by the dense eigenproblem at its middle), and the fold, where the branch folds, within
    0.1 of the reference's limit point. Intervals of either that start within 0.5 of the
    fold are the fold's own loss of stability (the lowest pair going unstable as the
    branch turns, e.g. paper-shell-1 at dT = 45: a damped interval from 230.286, 0.005
    below the fold, in both) and are compared as the fold."""
    ref, fold = brute_force(name, dT, lam_max)
    scan = _driver_intervals(name, dT, lam_max)
    got = [i for i in scan.intervals if i.branch == 0 and i.kind != "fold"]
    last = lam_max if fold is None else fold
    if fold is not None:
        ref = [r for r in ref if r[1] < fold - 0.5]
        got = [i for i in got if i.start < fold - 0.5]
    for key, s, e in ref:
        crit = None if key == "divergence" else key
        kind = "divergence" if key == "divergence" else "flutter"
        match = [i for i in got if i.kind == kind and i.criterion == crit
                 and abs(i.start - s) <= 0.5]
        assert len(match) == 1, (key, s, e, scan.intervals)
        i = match[0]
        if e is None:  # open at the reference's last state: open, or closing at a fold
            assert i.end is None or i.end >= last - 1.0, (key, s, i)
        else:
            assert i.end is not None and abs(i.end - e) <= 0.5, (key, s, e, i)
        got.remove(i)
    m = small_model(name)
    for i in got:  # extras: only windows narrower than one reference step, confirmed finely
        assert i.end is not None and i.end - i.start < 1.0, (i, ref)
        W = scan.state_near(0.5 * (i.start + i.end))[1]
        mid = 0.5 * (i.start + i.end)
        st = solve_static(m, dT, mid, W0=W)
        k = aeroelastic_eigs(m, st.W, dT, mid, method="dense")
        key = "divergence" if i.kind == "divergence" else i.criterion
        assert indicators(k[:9], mid, aero_damping(m, mid), 6).flag(key), i
    if fold is None:
        assert np.isnan(scan.lambda_fold) or scan.lambda_fold > lam_max
    else:
        assert abs(scan.lambda_fold - fold) <= 0.1, (scan.lambda_fold, fold)
        folds = [i for i in scan.intervals if i.kind == "fold"]
        assert folds and folds[0].start == scan.lambda_fold


# ----------------------------------------------------------------------------- folds
def test_plate_fold_confirmed_by_arc_length():
    """paper-plate (preset mesh) at dT = 30: the postbuckled branch folds at lambda = 138.51
    (test_flutter's arc-length value, ds = 0.05): kind 'fold' under both criteria, lambda_cr
    = lambda_fold within 0.05 of it, the stored arc-length path has a limit point there, and
    no state was found beyond it (the flat state is unstable there): the interval is open."""
    m = build_model("paper-plate")
    scan = stability_along_lambda(m, 30.0, lam_max=400.0)
    folds = [i for i in scan.intervals if i.kind == "fold"]
    assert len(folds) == 1 and folds[0].end is None and folds[0].criterion is None
    assert abs(scan.lambda_fold - 138.51) < 0.05
    assert scan.lambda_cr("coalescence") == scan.lambda_cr("damped") == scan.lambda_fold
    path = scan.fold_path
    assert len(path.limit_points) >= 1
    assert abs(np.max(path.p) - scan.lambda_fold) < 0.05
    assert scan.status == "complete"


def test_flutter_boundary_reports_fold_and_intervals():
    """flutter_boundary (scan="intervals") carries the scan: a fold is status 'fold' with
    lambda_fold and lambda_cr at it; the former grid driver (scan="grid") still reports it as
    static_not_converged below the fold, within 0.2 (test_flutter)."""
    m = build_model("paper-plate")
    r = flutter_boundary(m, 30.0)
    g = flutter_boundary(m, 30.0, scan="grid")
    assert r.status == "fold" and r.lambda_cr == r.lambda_fold
    assert g.status == "static_not_converged"
    assert r.lambda_fold - 0.2 < g.lambda_static_limit <= r.lambda_fold
    assert any(i.kind == "fold" for i in r.intervals)


def test_bad_input():
    """Negative, NaN or zero lam_max, a non-positive step, a bad criterion: SmahcInputError
    naming the field."""
    m = small_model("paper-plate", 4, 4)
    for kw, field in ((dict(lam_max=-1.0), "lam_max"), (dict(lam_max=float("nan")), "lam_max"),
                      (dict(dlam_max=0.0), "dlam_max"), (dict(dlam_min=-0.1), "dlam_min"),
                      (dict(stop_after="nope"), "stop_after"), (dict(n_modes=1), "n_modes")):
        with pytest.raises(SmahcInputError) as e:
            stability_along_lambda(m, 0.0, **kw)
        assert e.value.field == field


# ----------------------------------------------------------------------------- issue 20 case
@pytest.mark.slow
def test_issue_case_paper_shell_1_bicubic_first_instability_below_220():
    """Issue 20: paper-shell-1, nx = ny = 12, membrane bicubic, mu/M = 0.01, dT = 40. The
    former grid driver answered static_not_converged (no state beyond 229.9); the issue found
    by continuation in steps of 5 that the branch goes on smoothly (centre deflection 0.25 h
    at lambda = 210) and that the full problem already has a complex pair below 220. Now the
    first instability under both criteria is a flutter interval starting below 220 (measured
    207.7 coalescence, 209.6 damped: modes 3 and 4 merge before the lowest pair). Checked
    independently: at lambda_cr_damped + 1 the static state (Newton from the scan's nearest
    state) has the issue's centre deflection at lambda = 210 within 0.03 h (same branch) and
    the dense full eigenproblem has Re(Omega) > 0 among the lowest six roots."""
    from solver.flutter import growth_rates

    cfg = with_overrides(load_config("paper-shell-1"), {"mesh.nx": 12, "mesh.ny": 12,
                                                         "mesh.membrane": "bicubic",
                                                         "aero.mu_over_M": 0.01})
    m = build_model(cfg)
    r = flutter_boundary(m, 40.0, criterion="damped")
    assert r.status == "flutter"
    assert r.lambda_cr < 220.0 and r.lambda_cr_damped < 220.0
    assert r.intervals and min(i.start for i in r.intervals) < 220.0
    lam = r.lambda_cr_damped + 1.0
    W = None
    from solver.flutter import stability_along_lambda as sal

    scan = sal(m, 40.0, lam_max=lam + 1.0)
    lam_i, W = scan.state_near(lam)
    st = solve_static(m, 40.0, lam, W0=W)
    assert st.converged
    assert abs(st.w_center_over_h - 0.25) < 0.03, st.w_center_over_h
    k = aeroelastic_eigs(m, st.W, 40.0, lam, method="dense")[:6]
    assert growth_rates(k, aero_damping(m, lam))[0].max() > 0


def test_shell_fold_with_snap_through_confirmed_by_arc_length():
    """paper-shell-1 (preset mesh) at dT = 45: the aerostatic branch folds (the docstring of
    solver.flutter: lambda ~ 227). Kind 'fold', the arc-length path's largest lambda within
    0.05 of lambda_fold and a limit point on it, the last converged state of the branch within
    0.5 below the fold, and the path reaches a remote branch going on past the fold, which
    the scan then maps (branch 1): the fold interval is the snap-through point."""
    m = build_model("paper-shell-1")
    scan = stability_along_lambda(m, 45.0, lam_max=300.0)
    folds = [i for i in scan.intervals if i.kind == "fold"]
    assert len(folds) == 1
    f = folds[0]
    assert 220.0 < f.start < 235.0
    assert f.end == f.start and f.verified
    path = scan.fold_path
    assert len(path.limit_points) >= 1 and abs(np.max(path.p) - f.start) < 0.05
    assert 0 <= f.start - f.start_bracket[0] < 0.5
    assert path.message == "stopped: turned"  # the path to just past the limit point
    assert any("path beyond it: stopped: remote" in line for line in scan.log)
    assert np.any(scan.branch == 1) and scan.lam[scan.branch == 1].min() >= f.start - 1e-9


@pytest.mark.slow
def test_branch_beyond_a_fold_watched_where_newton_failed():
    """paper-shell-1 (preset mesh) at dT = 70: the branch the panel snaps onto at the second
    fold (252.09, branch 2) is steep where natural continuation fails, and the scan goes on
    through it by arc length. Its flutter intervals must start where an independent
    reference says: pseudo-arc-length continuation with fixed steps (ds = 0.01, at most 1.0
    in lambda) from the branch's first state, the full dense eigenproblem at every path
    point, starts by linear interpolation of each margin between path points. Both starts
    within 0.5 (the former driver, which evaluated only the ends of such an arc-length
    stretch, put them at 267.2 and 267.5; the reference has 256.6)."""
    m = build_model("paper-shell-1")
    scan = stability_along_lambda(m, 70.0, lam_max=275.0)
    on2 = np.flatnonzero(scan.branch == 2)
    assert on2.size, scan.log
    j0 = on2[0]
    start = solve_static(m, 70.0, float(scan.lam[j0]), W0=scan.states[j0])
    assert start.converged
    path = arc_length_path(m, "lam", start, 0.01, 5000, p_stop=275.0)
    assert path.converged and len(path.limit_points) == 0, path.message
    ref = {}
    prev = None
    for lam, W in zip(path.p, path.W, strict=True):
        k = aeroelastic_eigs(m, W, 70.0, lam, method="dense")
        ind = indicators(k[:9], lam, aero_damping(m, lam), 6)
        cur = {key: ind.margin(key) for key in ("coalescence", "damped")}
        for key, v in cur.items():
            if prev is not None and key not in ref and prev[1][key] <= 0 < v:
                lo, flo = prev[0], prev[1][key]
                ref[key] = float(lo - flo * (lam - lo) / (v - flo))
        prev = (lam, cur)
    assert set(ref) == {"coalescence", "damped"}, ref
    for key, s in ref.items():
        got = [i for i in scan.intervals if i.branch == 2 and i.criterion == key]
        assert got and abs(got[0].start - s) <= 0.5, (key, s, got)


def test_snap_onto_a_fluttering_branch_reports_the_confirmed_fold():
    """Where the branch folds and the panel lands on a branch already unstable (an interval
    that opens at the start of the remote branch, which no bracket can confirm), the
    boundary is the fold at that lambda, confirmed by the arc-length path: status
    ``fold``, converged, ``lambda_cr`` the fold (paper-smahc-shell-1, dT = 200, was
    ``not_converged``). Without a confirmed fold at the same lambda it stays
    ``not_converged``. A bracketed flutter of the remote branch at the fold's lambda does
    not take the fold's place; one that starts earlier does."""
    from solver.flutter.boundary import result_from_scan
    from solver.flutter.intervals import StabilityInterval, StabilityScan

    lam_f = 223.97
    fl = StabilityInterval("flutter", "coalescence", lam_f, 235.7, (0, 1), 0.0,
                           (lam_f, lam_f), (235.6, 235.8), False, 1,
                           "unstable from the start of the branch", (0, 1))
    fold = StabilityInterval("fold", None, lam_f, lam_f, None, float("nan"),
                             (lam_f - 3e-4, lam_f), (lam_f - 3e-4, lam_f), True, 0,
                             "snap-through onto branch 1", None)
    e = np.zeros(0)

    def scan(intervals):
        return StabilityScan(200.0, 1200.0, tuple(intervals), "complete", "", e, e.astype(int),
                             {}, np.zeros((0, 4), complex), e, lam_f)

    r = result_from_scan(None, scan([fl, fold]), "coalescence")
    assert r.status == "fold" and r.converged
    assert r.lambda_cr == lam_f and r.lambda_fold == lam_f
    r = result_from_scan(None, scan([fl]), "coalescence")
    assert r.status == "not_converged" and not r.converged
    # a bracketed (verified) flutter of the remote branch at the same lambda: the fold is
    # still first (the snap-through is the loss of stability), in either order
    flv = StabilityInterval("flutter", "coalescence", lam_f, 235.7, (0, 1), 0.0,
                            (lam_f - 1e-3, lam_f), (235.6, 235.8), True, 1, "", (0, 1))
    for ivs in ([flv, fold], [fold, flv]):
        r = result_from_scan(None, scan(ivs), "coalescence")
        assert r.status == "fold" and r.converged and r.lambda_cr == lam_f
    # a flutter that starts before the fold is first
    early = StabilityInterval("flutter", "coalescence", lam_f - 5.0, lam_f, (0, 1), 0.0,
                              (lam_f - 5.001, lam_f - 5.0), (lam_f - 1e-3, lam_f), True, 0,
                              "", (0, 1))
    r = result_from_scan(None, scan([early, fold]), "coalescence")
    assert r.status == "flutter" and r.lambda_cr == lam_f - 5.0
