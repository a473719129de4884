"""Stability of a panel along ``lambda``: every unstable interval, with its kind and ends.

For one ``(config, dT)`` the aerostatic state ``W_s(dT, lambda)`` is continued from
``lambda = 0`` to ``lam_max`` and its linearised stability (formulation secs. 3, 6; paper
Eqs. 19-27; :mod:`solver.flutter`) is watched at every converged state. The result lists
every interval of ``lambda`` where the state is unstable:

* ``flutter`` under each criterion (``coalescence``: two eigenvalues ``kbar`` of the
  condensed problem merged into a complex pair; ``damped``: ``Re(Omega) > 0`` with the
  aerodynamic damping ``g_a = sqrt(lambda C_a)``), with the pair that merged (mode labels
  tracked by MAC from the start of the branch) and its frequency;
* ``divergence``: a real ``kbar < 0`` on a branch that goes on (criterion None: it
  counts under both criteria);
* ``fold``: the static branch turns back in ``lambda`` (a real eigenvalue of the
  condensed tangent crosses zero there, and plain continuation in ``lambda`` fails), located
  by pseudo-arc-length continuation (:func:`solver.static.arc_length_path`). When the path
  beyond the fold reaches a branch that goes on past ``lambda_fold`` (the state the panel
  snaps onto) that branch is mapped from ``lambda_fold`` on (its intervals carry its
  ``branch`` number) and the fold interval is the point ``[lambda_fold, lambda_fold]``;
  when none is found the fold interval stays open (``end`` None) and the scan ends there.

Algorithm
---------
1. **Continuation with an adaptive step.** From the last accepted state ``(lam_i, W_i)``
   a step ``h`` (``dlam_min <= h <= dlam_max``) is tried: the state at ``lam_i + h`` by
   Newton from a secant predictor (:class:`solver.flutter.aerostatic._StaticTracker`, which refuses
   a Newton solution that jumped to another equilibrium), then the eigenvalues of the
   projected problem (:class:`solver.flutter.ProjectedEigs`, basis rebuilt whenever the
   state has moved by more than ``0.25 h``). The step is **refused** (halved, or cut in
   proportion) when

   - any margin (every per-pair coalescence margin, every per-eigenvalue and per-pair
     damped margin, every real eigenvalue's divergence margin of the lowest ``n_modes``,
     clipped to ``[-1, 1]``) changes by more than ``margin_res``;
   - the MAC tracking is ambiguous: a tracked mode's best MAC with the previous state is
     below ``mac_min`` while its eigenvalue is not close to another one (near a merge the
     two merging vectors coincide, and which is which does not matter);
   - the static deflection changes by more than ``dw_max h`` at some node.

   At ``h = dlam_min`` the step is accepted whatever the change (counted in
   ``forced_steps``).
2. **Windows between evaluations.** After each accepted step every margin's parabola
   through the last three accepted states is checked on the last two intervals; when it
   rises above zero between two non-positive values an extra state is evaluated at its
   vertex (a window that opens and closes between two evaluations).
3. **Failures of the continuation.** The converged states the tracker found before a
   failure are all evaluated (the last one before the failure included). A flat panel
   whose buckled branch rejoins the flat state takes the flat state when it is stable
   there. Otherwise arc-length continuation starts from the last converged state, with
   steps that double (from ``arc_ds`` up to ``ARC_GROW arc_ds``) while the corrector
   converges in a few iterations. Where the path turns back in ``lambda`` the turn is
   traced again from the state before it with steps 4 times shorter, down to ``arc_ds``,
   and a limit point in ``lambda`` is a fold (``lambda_fold``: the vertex of the parabola
   through the three finest path points around the largest ``lambda``). The path's
   states before the fold, and all of them when the path goes on in ``lambda`` without
   turning (Newton only had trouble; the natural continuation then resumes from its last
   state), are evaluated as accepted states, with the margin control of step 1: where a
   margin changes by more than ``margin_res`` between two of them the interval is
   bisected (Newton from the mean of the two states) up to 5 times. Where one of these
   states has a real ``kbar < 0`` (the static tangent lost definiteness: the growing steps
   may have stepped over a pair of limit points) the stretch is traced again with steps of
   ``arc_ds``, as before the step control. A corrector failure
   ends the scan with ``static_failure`` (the only case of ``"static_not_converged"``).
   Beyond a fold the path is followed (steps from ``5 arc_ds``, growing, over an arc length
   of at most ``arc_steps x 5 arc_ds``) until it rises past ``lambda_fold`` again on a
   branch that is statically stable there (no real ``kbar < 0``; a remote branch, the
   state the panel snaps onto, its last step traced again with steps of ``5 arc_ds``), or
   goes back below ``lambda_fold / 2`` or ``0`` (no remote branch looked for further). An
   interval that closes where it opens (one flagged state) is logged, not reported.
4. **Interval ends.** Every sign change of a criterion's margin between consecutive
   evaluated states is shrunk on the projected problem (Illinois method, to ``tol / 2``)
   and verified on the full condensed problem (dense ``eig`` for ``n_b <= 400``), the end
   being the margin's linear interpolation in the final full-problem bracket of width
   ``<= tol`` (``verified`` False, and the projected estimate kept, when the full problem
   does not confirm it inside the scan's bracket).

What it may still miss
----------------------
A window is found whenever some accepted state, or the vertex of a margin's parabola
through three consecutive accepted states, lies inside it. It can be missed only when it
lies entirely between two accepted states (at most ``dlam_max`` apart) **and** the
parabola of its margin through the three states around it stays non-positive there, i.e.
when the margin is not locally quadratic at the scale of the step: a window narrower
than ``dlam_min`` (default ``0.05``) next to a kink, or one whose peak margin is smaller
than the parabola's error (of order ``margin_res``, default ``0.02``, times the relative
change of the margin's curvature over three steps). A window whose margin is a smooth
hump (a pair that merges and separates again) is found down to any width: the test
``tests/test_stability.py::test_narrow_windows_are_found`` places windows from 40 down
to 0.02 wide anywhere between evaluations of an analytic two-mode model and requires each
found, ends within ``tol``. The criteria look at the lowest ``n_modes`` eigenvalues of the
projected problem (all of them are watched, each pair and each eigenvalue on its own);
instabilities of higher modes, and any error of the projection between full-problem
verifications, are outside what it watches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from ..errors import SmahcInputError
from ..flutter_kernels import blas_threads
from ..model import PanelModel
from .aeroelastic import (
    EIG_METHODS,
    ProjectedEigs,
    _full_eigs,
    _mac,
    aero_damping,
    growth_rates,
)
from .aerostatic import _is_postbuckled, _StaticTracker, initial_static_state
from .criteria import _KEYS, CRITERIA, indicators, pair_frequency
from .intervals import StabilityInterval, StabilityScan
from .roots import _bracket_from, _bracket_outward, _interp_root, _shrink

#: largest arc-length step of the continuation at a failure, in units of ``arc_ds`` (the
#: steps grow where the corrector converges fast; a limit point is traced again with steps
#: of ``arc_ds``)
ARC_GROW = 16


# ----------------------------------------------------------------------------- points
@dataclass
class _Point:
    lam: float
    W: np.ndarray
    branch: str
    ind: object          # Indicators
    kbar: np.ndarray     # tracked window (n_track,)
    vecs: np.ndarray | None  # bending vectors (n_b, n_track), None until asked (_vecs)
    labels: np.ndarray   # mode label of each sorted eigenvalue (n_track,)
    mon: np.ndarray      # monitored margins (fixed length)
    mac: np.ndarray | None = None  # MAC with the previous point (n_track, n_track)
    w: np.ndarray | None = None    # nodal deflection (n_nodes,), see _Scanner._w
    Mvecs: np.ndarray | None = None  # M_b @ vecs (n_b, n_track), or Mr @ y (projected)
    vMv: np.ndarray | None = None    # Re(vecs^H M_b vecs) diagonal (n_track,)
    y: np.ndarray | None = None      # projected vectors (n_r, n_track): vecs = P.V @ y
    P: object = None                 # the ProjectedEigs of y (None: vecs are full)


def _vecs(p: _Point) -> np.ndarray:
    """Bending vectors of a point (from its projected vectors when not yet formed)."""
    if p.vecs is None:
        p.vecs = p.P.V @ p.y
    return p.vecs


def _monitored(ind, n_modes: int) -> np.ndarray:
    """Every per-pair and per-eigenvalue margin, NaN-padded to a fixed length, clipped."""
    out = np.full(4 * n_modes, np.nan)
    pm, dm, pdm = ind.pair_margins, ind.damped_margins, ind.pair_damped_margins
    out[:len(pm)] = pm
    out[n_modes:n_modes + len(dm)] = dm
    out[2 * n_modes:2 * n_modes + len(pdm)] = pdm
    k = ind.kbar
    if len(k):
        ak = np.abs(k)
        real = np.abs(k.imag) <= 1e-6 * np.maximum(ak, 1e-300)
        v = np.where(real, -k.real / max(ak.max(), 1e-300), np.nan)
        out[3 * n_modes:3 * n_modes + len(v)] = v
    return np.minimum(np.maximum(out, -1.0), 1.0)  # np.clip, NaN kept, without its dispatch


class _Evaluator:
    """Projected (or full) eigenvalues with eigenvectors at converged states."""

    def __init__(self, model, dT, tracker, n_modes, im_tol, n_basis, method):
        self.model, self.dT, self.tracker = model, dT, tracker
        self.n_modes, self.im_tol, self.n_basis, self.method = n_modes, im_tol, n_basis, method
        self.n_track = int(min(n_modes + 3, model.n_b))
        self.proj = None
        self.w_ref = None
        self._W_ref = None
        self.count = {"proj": 0, "full": 0}

    def _basis(self, W):
        m = self.model
        if self.proj is not None and W is self._W_ref:
            return self.proj
        w = m.nodal_deflection(W).ravel()
        self._W_ref = W
        if self.proj is None or np.max(np.abs(w - self.w_ref)) > 0.25 * m.h:
            self.proj = ProjectedEigs(m, W, self.dT, 0.0, self.n_basis,
                                      lin=self.tracker.linearisation(W))
            self.w_ref = w
        return self.proj

    def eigs(self, W, lam, vectors=False):
        """Sorted ``kbar`` (n_track,) and, with ``vectors``, bending vectors (n_b, n_track)."""
        lin = self.tracker.linearisation(W)
        nt = self.n_track
        if not self.n_basis or self.n_basis + 4 >= self.model.n_b:
            self.count["full"] += 1
            if vectors:
                k, phi = _full_eigs(lin, lam, nt, self.method, vectors=True)
                return k, phi
            return _full_eigs(lin, lam, nt, self.method), None
        P = self._basis(W)
        self.count["proj"] += 1
        hit = P._reduced.get(id(lin))
        if hit is None or hit[0] is not lin:  # V' Kbar_tan V once per state and basis
            if len(P._reduced) > 256:
                P._reduced.clear()
            hit = P._reduced[id(lin)] = (lin, lin.reduce(P.V))
        A = (hit[1] + lam * P.Ar) / self.model.omega0**2
        if vectors:
            k, y = sla.eig(A, check_finite=False)
            order = np.lexsort((k.imag, k.real))[:nt]
            if vectors == "reduced":
                return k[order], y[:, order], P
            return k[order], P.V @ y[:, order]
        k = sla.eigvals(A, check_finite=False)
        return k[np.lexsort((k.imag, k.real))][:nt], None

    def full_indicators(self, W, lam):
        self.count["full"] += 1
        k = _full_eigs(self.tracker.linearisation(W), lam, self.n_track, self.method)
        return indicators(k, lam, aero_damping(self.model, lam), self.n_modes, self.im_tol)

    def point(self, W, lam, branch, prev=None):
        out = self.eigs(W, lam, vectors="reduced")
        if len(out) == 3:
            # projected: the MAC in the basis' coordinates, phi' M_b phi = y' (V' M_b V) y
            # (the full vectors V y only when the basis changed between two points)
            k, y, P = out
            phi, My = None, P.Mr @ y
            yMy = np.real(np.einsum("ij,ij->j", y.conj(), My))
        else:
            (k, phi), y, P = out, None, None
            My = self.model.M_b @ phi
            yMy = np.real(np.einsum("ij,ij->j", phi.conj(), My))
        ind = indicators(k, lam, aero_damping(self.model, lam), self.n_modes, self.im_tol)
        cur = _Point(float(lam), W, branch, ind, k, phi, None, _monitored(ind, self.n_modes),
                     None, None, My, yMy, y, P)
        if prev is None or prev.branch != branch:
            cur.labels = np.arange(len(k))
            return cur
        if prev.P is P:
            # _mac(prev.vecs, phi, M_b) with the products of both states computed once (in
            # the basis' coordinates when projected)
            a = prev.vecs if P is None else prev.y
            mac = np.abs(a.conj().T @ My) ** 2 / np.outer(prev.vMv, yMy)
        else:  # the basis changed between the two states
            mac = _mac(_vecs(prev), _vecs(cur), self.model.M_b)
        _, col = linear_sum_assignment(-mac)
        cur.labels = np.empty(len(k), dtype=int)
        cur.labels[col] = prev.labels
        cur.mac = mac
        return cur


def _ambiguous(prev: _Point, cur: _Point, M, n_modes: int, mac_min: float,
               cluster: float = 0.05) -> bool:
    """A tracked mode of the lowest ``n_modes`` whose best MAC is below ``mac_min`` while its
    eigenvalue is not within ``cluster`` (relative) of another one."""
    if prev.branch != cur.branch:
        return False
    mac = cur.mac if cur.mac is not None else _mac(_vecs(prev), _vecs(cur), M)
    best = mac.max(axis=0)
    k = cur.kbar
    for j in range(min(n_modes, len(k))):
        if best[j] >= mac_min:
            continue
        others = np.delete(k, j)
        gap = np.min(np.abs(others - k[j])) / max(abs(k[j]), 1e-300) if len(others) else 1.0
        if gap > cluster:
            return True
    return False


# ----------------------------------------------------------------------------- driver
def _check(lam_max, tol, dlam_max, dlam_min, margin_res, mac_min, dw_max, n_modes, im_tol,
           n_basis, method, dT):
    for name, v in (("lam_max", lam_max), ("tol", tol), ("dlam_max", dlam_max),
                    ("dlam_min", dlam_min), ("margin_res", margin_res), ("mac_min", mac_min),
                    ("dw_max", dw_max), ("im_tol", im_tol)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not np.isfinite(v) or v <= 0:
            raise SmahcInputError(name, f"must be a positive finite number (got {v!r})")
    if dlam_min > dlam_max:
        raise SmahcInputError("dlam_min", f"must be <= dlam_max = {dlam_max} (got {dlam_min})")
    if mac_min >= 1 or im_tol >= 1:
        raise SmahcInputError("mac_min" if mac_min >= 1 else "im_tol", "must be < 1")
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


def stability_along_lambda(model: PanelModel, dT: float = 0.0, *, lam_max: float = 1200.0,
                           tol: float = 0.1, n_modes: int = 6, im_tol: float = 1e-6,
                           W0: np.ndarray | None = None, n_basis: int = 30,
                           method: str = "auto", dlam_max: float = 25.0,
                           dlam_min: float = 0.05, margin_res: float = 0.02,
                           mac_min: float = 0.9, dw_max: float = 0.02,
                           stop_after=None, arc_steps: int = 200,
                           arc_ds: float = 0.02) -> StabilityScan:
    """Every interval of ``lambda`` in ``[0, lam_max]`` where the aerostatic state is unstable.

    See the module docstring for the algorithm and what it may still miss.

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise (deg C).
    lam_max : float
        End of the scan (nondimensional ``lambda``).
    tol : float
        Width of the full-problem brackets of the interval ends in ``lambda``.
    n_modes : int
        Lowest eigenvalues the criteria look at (>= 2).
    im_tol : float
        Relative ``|Im kbar|`` that counts as complex.
    W0 : ndarray, shape (n,), optional
        Static state at ``lambda = 0`` (continued in ``dT`` from rest when absent).
    n_basis : int
        In-vacuo modes of the projected problem (0: the full problem at every state).
    method : {"auto", "dense", "arnoldi"}
        Full eigensolver of the verifications.
    dlam_max, dlam_min : float
        Largest and smallest step in ``lambda``.
    margin_res : float
        Largest change of any margin (clipped to ``[-1, 1]``) over an accepted step.
    mac_min : float
        Smallest MAC of a tracked mode with itself over a step (unless it is close to
        another eigenvalue).
    dw_max : float
        Largest change of the static deflection per unit of ``lambda``, in ``h``.
    stop_after : str or sequence of {"coalescence", "damped"}, optional
        Stop once an interval under each of these criteria has started (the first
        boundaries only, faster): ``lam_scanned`` then says where the scan stopped, and
        an interval still open there has ``end`` None with a note saying so.
    arc_steps, arc_ds : int, float
        Budget and step (scaled) of the arc-length continuation at a failure.

    Returns
    -------
    StabilityScan
    """
    _check(lam_max, tol, dlam_max, dlam_min, margin_res, mac_min, dw_max, n_modes, im_tol,
           n_basis, method, dT)
    if isinstance(stop_after, str):
        stop_after = (stop_after,)
    stop_after = tuple(stop_after or ())
    if any(c not in CRITERIA for c in stop_after):
        raise SmahcInputError("stop_after", f"must hold criteria of {CRITERIA} (got "
                              f"{stop_after!r})")
    if W0 is not None:
        W0 = np.asarray(W0, dtype=float)
        if W0.shape != (model.n,):
            raise SmahcInputError("W0", f"must have shape ({model.n},) (got {W0.shape})")
    with blas_threads(1):
        return _Scanner(model, float(dT), float(lam_max), float(tol), int(n_modes),
                        float(im_tol), int(n_basis), method, float(dlam_max), float(dlam_min),
                        float(margin_res), float(mac_min), float(dw_max), stop_after,
                        int(arc_steps), float(arc_ds)).run(W0)


class _Scanner:
    def __init__(self, model, dT, lam_max, tol, n_modes, im_tol, n_basis, method, dlam_max,
                 dlam_min, margin_res, mac_min, dw_max, stop_after, arc_steps, arc_ds):
        self.model, self.dT, self.lam_max, self.tol = model, dT, lam_max, tol
        self.n_modes, self.im_tol, self.n_basis, self.method = n_modes, im_tol, n_basis, method
        self.dlam_max, self.dlam_min, self.res = dlam_max, dlam_min, margin_res
        self.mac_min, self.dw_max, self.stop_after = mac_min, dw_max, stop_after
        self.arc_steps, self.arc_ds = arc_steps, arc_ds
        self.log: list[str] = []
        self.refused = self.forced = self.inserted = 0
        self.intervals: list[StabilityInterval] = []
        self.branches: list[list[_Point]] = []
        self.fold_path = None
        self.lambda_fold = float("nan")
        self.stopped_at = None
        self._seen: set = set()
        self._checked: dict = {}

    # -- helpers
    def _w(self, p):
        """Nodal deflection of a point (computed once)."""
        if p.w is None:
            p.w = self.model.nodal_deflection(p.W).ravel()
        return p.w

    def _stable_full(self, W, lam):
        r = self.ev.full_indicators(W, lam)
        bad = [key for key in _KEYS if r.flag(key)]
        why = f"lowest kbar {np.array2string(r.kbar[:3], precision=4)}"
        return (not bad), (why if not bad else f"{', '.join(bad)}; {why}")

    def _result(self, status, failure=""):
        pts = [p for br in self.branches for p in br]
        n = self.n_modes
        kb = np.full((len(pts), n), np.nan + 0j)
        for i, p in enumerate(pts):
            kk = p.ind.kbar[:n]
            kb[i, :len(kk)] = kk
        margins = {key: np.array([{"coalescence": p.ind.coalescence_margin,
                                   "damped": p.ind.damped_margin,
                                   "divergence": p.ind.divergence_margin}[key] for p in pts])
                   for key in _KEYS}
        return StabilityScan(
            self.dT, self.lam_max, tuple(sorted(self.intervals, key=lambda i: (i.start, i.kind))),
            status, failure, np.array([p.lam for p in pts]),
            np.array([bi for bi, br in enumerate(self.branches) for _ in br], dtype=int),
            margins, kb, np.array([self._w(p)[np.argmax(np.abs(self._w(p)))] / self.model.h
                                   for p in pts]),
            self.lambda_fold, self.fold_path, self.tol, self.res, self.dlam_max,
            self.dlam_min, self.mac_min, self.n_modes,
            self.ev.count["proj"] + self.ev.count["full"], self.ev.count["full"],
            self.refused, self.forced, self.inserted, tuple(self.log), self.postbuckled,
            float(max((p.lam for p in pts), default=0.0)), tuple(p.W for p in pts))

    # -- main
    def run(self, W0):
        model, dT = self.model, self.dT
        self.postbuckled = False
        if W0 is None:
            W0, self.postbuckled = initial_static_state(model, dT, self.log)
        elif np.all(np.isfinite(W0)):
            self.postbuckled = _is_postbuckled(model, W0)
        self.tracker = _StaticTracker(model, dT, W0, self.log, stable=self._stable_full,
                                      min_step=min(self.tol / 2, 0.5))
        self.ev = _Evaluator(model, dT, self.tracker, self.n_modes, self.im_tol, self.n_basis,
                             self.method)
        if W0 is None or not np.all(np.isfinite(W0)):
            self.log.append("no static state at lambda = 0")
            return self._result("no_initial_state", "no static state at lambda = 0")
        return self._run_with(W0, self.tracker, self.ev)

    def _run_with(self, W0, tracker, evaluator):
        """The scan with given static tracker and evaluator (tests inject analytic ones)."""
        self.tracker, self.ev = tracker, evaluator
        if not hasattr(self, "postbuckled"):
            self.postbuckled = False
        status, failure = self._scan_branch("initial", 0.0, W0, 0)
        return self._result(status, failure)

    def _scan_branch(self, label, lam0, W0, bi):
        """Scan one branch from ``(lam0, W0)``; recurse onto the branch beyond a fold."""
        ev, tr = self.ev, self.tracker
        pts: list[_Point] = [ev.point(W0, lam0, label)]
        self.branches.append(pts)
        h = self.dlam_max  # refused (and cut) at once where the margins move fast
        while pts[-1].lam < self.lam_max:
            if self._stop_early(pts):
                break
            prev = pts[-1]
            target = min(prev.lam + h, self.lam_max)
            W = tr.state(target, prev.branch)
            if W is None:
                out = self._failure(pts, target, bi)
                if out is None:        # natural continuation resumed (arc length went on)
                    continue
                return out
            near = tr._nearest(target, None)
            br = near[2] if near[1] is W else prev.branch
            cur = ev.point(W, target, br, prev)
            ratio, why = self._change(prev, cur, h)
            if ratio > 1.0 and h > self.dlam_min * (1 + 1e-9):
                self.refused += 1
                h = max(self.dlam_min, h * max(0.2, 0.8 / ratio))
                continue
            if ratio > 1.0:
                self.forced += 1
            pts.append(cur)
            self._windows(pts)
            h = min(self.dlam_max, max(self.dlam_min, h * min(2.0, 0.8 / max(ratio, 1e-3))),
                    max(self.lam_max - cur.lam, self.dlam_min))
        self._close(pts, bi)
        return "complete", ""

    def _stop_early(self, pts):
        if not self.stop_after or len(pts) < 2:
            return False
        # every point accepted since the last check (arc-length stretches add several at once)
        # but the branch's first
        i0 = max(1, self._checked.get(id(pts), 1))
        for p in pts[i0:]:
            keys = [key for key in self.stop_after if p.ind.flag(key) or p.ind.divergent]
            if keys and p.P is not None:
                # a flag of the projected problem counts once the full problem confirms it
                # at that state (the projection can lag where the static state moves fast:
                # paper-shell-3 at dT = 110 merged at 238.96 projected, 239.80 in full)
                full = self.ev.full_indicators(p.W, p.lam)
                keys = [key for key in keys if full.flag(key) or full.divergent]
            self._seen.update(keys)
        self._checked[id(pts)] = len(pts)
        if len(self._seen) == len(self.stop_after):
            self.stopped_at = pts[-1].lam
            return True
        return False

    def _change(self, prev, cur, h):
        """``max(change / allowed)`` over the step, and why."""
        d = np.abs(cur.mon - prev.mon)
        d = d[np.isfinite(d)]
        rm = float(d.max() / self.res) if d.size else 0.0
        m = self.model
        dw = float(np.max(np.abs(self._w(cur) - self._w(prev)))) / m.h
        rw = dw / (self.dw_max * max(h, 1e-12) + 0.05)
        ratio = max(rm, rw)
        why = "margin" if rm >= rw else "deflection"
        if ratio <= 1.0 and cur.branch == prev.branch and _ambiguous(
                prev, cur, m.M_b, self.n_modes, self.mac_min):
            ratio, why = 2.0, "MAC"
        return ratio, why

    def _windows(self, pts):
        """Insert a state at a parabola vertex when a margin's parabola through the last three
        states rises above zero between two non-positive values."""
        if len(pts) < 3:
            return
        a, b, c = pts[-3], pts[-2], pts[-1]
        if not (a.branch == b.branch == c.branch):
            return
        x0, x1, x2 = a.lam, b.lam, c.lam
        ok = (a.mon <= 0) & (b.mon <= 0) & (c.mon <= 0)  # NaN compares False
        if not ok.any():
            return
        y0, y1, y2 = a.mon[ok], b.mon[ok], c.mon[ok]
        # Newton form: y = y0 + d1 (x - x0) + d2 (x - x0)(x - x1)
        d1 = (y1 - y0) / (x1 - x0)
        d2 = ((y2 - y1) / (x2 - x1) - d1) / (x2 - x0)
        neg = d2 < 0
        if not neg.any():
            return
        y0, d1, d2 = y0[neg], d1[neg], d2[neg]
        # y = d2 x^2 + (d1 - d2 (x0 + x1)) x + ...: vertex at -B / (2 d2)
        xv = -(d1 - d2 * (x0 + x1)) / (2 * d2)
        yv = y0 + d1 * (xv - x0) + d2 * (xv - x0) * (xv - x1)
        hit = (yv > 0) & (xv > x0) & (xv < x2) & (np.abs(xv - x1) > 1e-9)
        if not hit.any():
            return
        todo = [float(v) for v in xv[hit]]
        for xv in sorted(set(np.round(todo, 9))):
            W = self.tracker.state(xv, c.branch)
            if W is None:
                continue
            i = int(np.searchsorted([p.lam for p in pts], xv))
            if 0 < i < len(pts) and abs(pts[i].lam - xv) > 1e-9 and abs(pts[i - 1].lam - xv) > 1e-9:
                pts.insert(i, self.ev.point(W, xv, c.branch, pts[i - 1]))
                self.inserted += 1

    # -- failure of the natural continuation
    def _failure(self, pts, target, bi):
        tr, model = self.tracker, self.model
        last = pts[-1]
        # every converged state the tracker found beyond the last accepted one
        extra = sorted((p for p in tr.points if p[2] == last.branch and last.lam < p[0] < target),
                       key=lambda p: p[0])
        for lam, W, br in extra:
            pts.append(self.ev.point(W, lam, br, pts[-1]))
        last = pts[-1]
        self.log.append(f"lambda = {target:.6g}: natural continuation failed (last state at "
                        f"lambda = {last.lam:.6g}); arc-length continuation from there")
        from ..static import solve_static

        start = solve_static(model, self.dT, last.lam, W0=last.W)
        if not start.converged:
            self._close(pts, bi)
            return "static_not_converged", (f"the last state (lambda = {last.lam:.6g}) did not "
                                            f"re-converge for arc length ({start.status})")
        n0, m0, ok0 = len(pts), len(tr.points), tr.last_ok
        out = self._arc(pts, target, bi, last, start, fine=False)
        if out is _REDO:
            # a real eigenvalue went negative between the states of the growing steps: a
            # limit point may have been stepped over; the stretch is traced again with steps
            # of arc_ds
            del pts[n0:]
            del tr.points[m0:]
            tr.last_ok = ok0
            self.log.append(f"lambda = {last.lam:.6g}: a state between the arc-length steps is "
                            f"divergent (real kbar < 0): traced again with steps of arc_ds")
            out = self._arc(pts, target, bi, last, start, fine=True)
        return out

    def _arc(self, pts, target, bi, last, start, fine):
        """Arc length from ``start`` (the last converged state ``last``) after a failure of
        the natural continuation at ``target``: growing steps (``fine`` False) or steps of
        ``arc_ds``; returns ``_REDO`` when growing steps may have stepped over a limit point."""
        from ..static import arc_length_path, solve_static

        tr, model = self.tracker, self.model
        n0 = len(pts)
        state = {"pmax": last.lam, "turned": False}

        def stop(p, W):
            if p > state["pmax"]:
                state["pmax"] = p
                if p > target + self.dlam_max:
                    return "through"
            elif p < state["pmax"] - 1e-9 * max(1.0, abs(state["pmax"])):
                state["turned"] = True
                return "turned"
            return None

        state["stop"] = stop  # reused (with state reset) by _fine_turn
        # 1. up to just past the limit point: steps that grow where the corrector converges
        # fast (up to ARC_GROW arc_ds); a turn is then located again with steps of arc_ds
        path = arc_length_path(model, "lam", start, self.arc_ds, self.arc_steps, stop=stop,
                               sparse_above=0, ds_max=None if fine else ARC_GROW * self.arc_ds)
        early = []  # states before the turn of the coarser paths
        if state["turned"] and not fine:
            path, early = self._fine_turn(path, state)
        P = path.p
        beyond = None
        if state["turned"]:
            # 2. beyond it, steps 5 times longer (growing), until a remote branch rises past
            # the fold, for an arc length of at most arc_steps x 5 arc_ds
            reach = {"W": path.W[-1], "p": float(P[-1]), "s": 0.0, "above": False}

            def stop2(p, W):
                reach["s"] += float(np.linalg.norm(np.concatenate(
                    [(W - reach["W"]) / model.dof_scale, [(p - reach["p"]) / 100.0]])))
                reach["W"], reach["p"] = W, p
                if p > state["pmax"]:
                    # a branch rising past the fold is where the panel snaps to only when it
                    # is statically stable there (no real kbar < 0): else passed by
                    if not reach["above"]:
                        reach["above"] = True
                        if not self.ev.full_indicators(W, p).flag("divergence"):
                            return "remote"
                        self.log.append(f"path beyond the fold at lambda = {state['pmax']:.6g}:"
                                        f" the branch it reached at lambda = {p:.6g} is "
                                        f"statically unstable (divergent) there; passed by")
                    return None
                reach["above"] = False
                if p < 0.0:
                    return "below zero"
                if p < 0.5 * state["pmax"]:
                    return "back below half the fold's lambda"
                if reach["s"] >= self.arc_steps * 5 * self.arc_ds:
                    return "arc length budget used"
                return None

            st2 = solve_static(model, self.dT, float(P[-1]), W0=path.W[-1])
            if st2.converged:
                beyond = arc_length_path(model, "lam", st2, 5 * self.arc_ds, self.arc_steps,
                                         direction=-1.0, stop=stop2, sparse_above=0,
                                         ds_max=2 * ARC_GROW * self.arc_ds)
        if len(path.limit_points) == 0 or not state["turned"]:
            if path.message.startswith("stopped: through") or (path.converged and P[-1] > target):
                # Newton had trouble only: the path's states are watched, and the natural
                # continuation resumes from the last one
                self._watch(pts, list(zip(P[1:], path.W[1:], strict=True)), last.branch)
                if not fine and _divergent_after(pts, n0):
                    return _REDO
                lam_r = float(P[-1])
                self.log.append(f"arc length went on through lambda = {target:.6g} without a "
                                f"limit point; continuing from lambda = {lam_r:.6g}")
                if lam_r > self.lam_max or pts[-1].lam < lam_r:
                    self._close(pts, bi)
                    return "complete", ""
                return None
            self._close(pts, bi)
            why = (f"arc-length continuation from lambda = {last.lam:.6g} failed before a limit "
                   f"point: {path.message}")
            self.log.append(why)
            return "static_not_converged", why
        i = int(np.argmax(P))
        before = i  # path points up to this one lie before the limit point
        if 0 < i < len(P) - 1:
            s = np.arange(3.0)
            c = np.polyfit(s, P[i - 1:i + 2], 2)
            lam_f = float(np.polyval(c, -c[1] / (2 * c[0]))) if c[0] < 0 else float(P[i])
            if c[0] < 0 and -c[1] / (2 * c[0]) < 1.0:
                before = i - 1  # the largest lambda is already past the limit point
        else:
            lam_f = float(P[i])
        lam_f = max(lam_f, last.lam)
        # the paths' states up to the fold are converged states of this branch: watched too
        upto = list(zip(P[1:before + 1], path.W[1:before + 1], strict=True))
        self._watch(pts, early + upto, last.branch)
        if not fine and _divergent_after(pts, n0):
            return _REDO
        last = pts[-1]
        if not np.isfinite(self.lambda_fold):
            self.lambda_fold, self.fold_path = lam_f, path
        msg = "no path beyond it" if beyond is None else beyond.message
        self.log.append(f"fold of the aerostatic branch at lambda = {lam_f:.6g} (arc length: "
                        f"limit point after the last converged lambda = {last.lam:.6g}; "
                        f"path beyond it: {msg})")
        self._close(pts, bi)
        remote = beyond is not None and beyond.message.startswith("stopped: remote")
        if remote:
            reach.update(W=beyond.W[-2], p=float(beyond.p[-2]), s=0.0, above=False)
            beyond = self._fine_remote(beyond, stop2)
        if remote and lam_f < self.lam_max:
            j = len(beyond.p) - 1
            W_r = beyond.W[j].copy()
            W_r.setflags(write=False)
            label = f"beyond-fold-{len(self.branches)}"
            tr.points.append((float(beyond.p[j]), W_r, label))
            W_f = tr.state(lam_f, label)
            if W_f is not None:
                self.intervals.append(StabilityInterval(
                    "fold", None, lam_f, lam_f, None, float("nan"), (last.lam, lam_f),
                    (last.lam, lam_f), True, bi,
                    f"snap-through onto branch {len(self.branches)} "
                    f"(w/h = {_wmaxh(model, W_f):+.3f} there)"))
                return self._scan_branch(label, lam_f, W_f, len(self.branches))
        self.intervals.append(StabilityInterval(
            "fold", None, lam_f, None, None, float("nan"), (last.lam, lam_f),
            (float("nan"), float("nan")), True, bi,
            "no static state found beyond the fold (arc length: " + msg + ")"))
        return "complete", ""

    def _watch(self, pts, states, branch):
        """Evaluate converged path states ``[(lambda, W), ...]`` (increasing ``lambda``)
        after ``pts[-1]`` (those up to ``lam_max``) as accepted states of ``branch``, with
        the natural continuation's control of the margins (:meth:`_watch_to`)."""
        for lam, W in states:
            lam = float(lam)
            if pts[-1].lam + 1e-9 < lam <= self.lam_max:
                W = np.array(W)
                W.setflags(write=False)
                self._watch_to(pts, lam, W, branch, 0)

    def _watch_to(self, pts, lam, W, branch, depth, max_depth=5):
        """Append the state ``(lam, W)`` to ``pts``; while a margin changes by more than
        ``margin_res`` from ``pts[-1]`` the interval is bisected first (at most
        ``max_depth`` times, not below ``2 dlam_min``): the state at the middle by Newton
        from the mean of the two states, kept when it stays within ``jump_tol h + half
        their difference`` of it (the tracker's test that it is the same branch)."""
        prev = pts[-1]
        cur = self.ev.point(W, lam, branch, prev)
        d = np.abs(cur.mon - prev.mon)
        d = d[np.isfinite(d)]
        if d.size and d.max() > self.res and depth < max_depth \
                and lam - prev.lam > 2 * self.dlam_min and prev.branch == branch:
            m, tr = self.model, self.tracker
            mid, pred = 0.5 * (prev.lam + lam), 0.5 * (prev.W + W)
            Wm = tr._newton(mid, pred)
            if Wm is not None:
                half = 0.5 * np.max(np.abs(m.nodal_deflection(W) - m.nodal_deflection(prev.W)))
                err = np.max(np.abs(m.nodal_deflection(Wm) - m.nodal_deflection(pred)))
                if err <= tr.jump_tol * m.h + half:
                    self._watch_to(pts, mid, Wm, branch, depth + 1, max_depth)
                    self._watch_to(pts, lam, W, branch, depth + 1, max_depth)
                    return
        self.tracker._add(lam, W, branch)
        pts.append(cur)
        self._windows(pts)

    def _fine_remote(self, beyond, stop2):
        """The last step of the path beyond a fold (onto a remote branch, past the fold's
        ``lambda``) traced again with steps of ``5 arc_ds``, so that the remote branch's
        first state lies close above the fold."""
        from ..static import arc_length_path, solve_static

        q = beyond.p
        if len(q) < 3:
            return beyond
        st = solve_static(self.model, self.dT, float(q[-2]), W0=beyond.W[-2])
        if not st.converged:
            return beyond
        fine = arc_length_path(self.model, "lam", st, 5 * self.arc_ds, self.arc_steps,
                               toward=(beyond.W[-1], float(q[-1])), stop=stop2,
                               sparse_above=0)
        return fine if fine.message.startswith("stopped: remote") else beyond

    def _fine_turn(self, path, state):
        """The turn of ``path`` (a limit point in ``lambda``) traced again with shorter steps:
        from the path state before its largest ``lambda``, steps of ``ARC_GROW / 4``, ...,
        down to ``arc_ds`` (the last path, which ends just past the limit point, is
        returned with the states of the coarser paths before their restart points, as
        ``(lambda, W)``; a finer path that does not turn keeps the coarser one)."""
        from ..static import arc_length_path, solve_static

        ds = ARC_GROW * self.arc_ds
        early = []
        while ds > self.arc_ds * (1 + 1e-9):
            ds = max(self.arc_ds, ds / 4)
            i = int(np.argmax(path.p))
            j = max(i - 1, 0)
            st = solve_static(self.model, self.dT, float(path.p[j]), W0=path.W[j])
            if not st.converged:
                break
            state["pmax"], state["turned"] = float(path.p[j]), False
            fine = arc_length_path(self.model, "lam", st, ds, self.arc_steps,
                                   stop=state["stop"], sparse_above=0,
                                   toward=(path.W[j + 1], float(path.p[j + 1])))
            if not state["turned"] or len(fine.limit_points) == 0:
                state["turned"] = True   # keep the coarser turn (the finer path did not turn)
                state["pmax"] = float(np.max(path.p))
                break
            early += list(zip(path.p[1:j + 1], path.W[1:j + 1], strict=True))
            path = fine
        return path, early

    # -- intervals of one branch
    def _close(self, pts, bi):
        """Intervals of a finished branch: every sign change refined and verified."""
        if not pts:
            return
        for key in _KEYS:
            flags = [p.ind.flag(key) for p in pts]
            start = None if not flags[0] else ("open", pts[0], None)
            for i in range(1, len(pts)):
                if flags[i] and not flags[i - 1]:
                    start = self._refine(key, pts[i - 1], pts[i], rising=True)
                elif flags[i - 1] and not flags[i] and start is not None:
                    end = self._refine(key, pts[i - 1], pts[i], rising=False)
                    self._add_interval(key, start, end, pts, bi)
                    start = None
            if start is not None:
                self._add_interval(key, start, None, pts, bi)

    def _refine(self, key, a, b, rising):
        """Bracket of a sign change of ``key``'s margin between points ``a`` and ``b``:
        (estimate, (lo, hi), inside-point indicators, verified)."""
        tr, ev = self.tracker, self.ev
        inside = b if rising else a
        ref = inside.ind.crossing(key)
        sign = 1.0 if rising else -1.0
        branch = a.branch

        def proj(x):
            W = tr.state(x, branch)
            if W is None:
                return None
            k, _ = ev.eigs(W, x)
            r = indicators(k, x, aero_damping(self.model, x), self.n_modes, self.im_tol)
            return sign * r.margin(key, ref)

        fa, fb = sign * a.ind.margin(key, ref), sign * b.ind.margin(key, ref)
        if fa <= 0 < fb:
            lo, flo, hi, fhi, _ = _shrink(proj, a.lam, fa, b.lam, fb, self.tol / 2, 40)
            guess = _interp_root(lo, flo, hi, fhi)
        else:
            guess = 0.5 * (a.lam + b.lam)
        inds = {}

        def full(x):
            W = tr.state(x, branch)
            if W is None:
                return None
            r = ev.full_indicators(W, x)
            inds[x] = r
            return sign * r.margin(key, ref)

        # the full problem's crossing may lie outside the scan's (projected) bracket: search
        # from the branch's start to lam_max (states beyond the scanned ones are continued)
        lo_b = min(p[0] for p in tr.points if p[2] == branch)
        hi_b = self.lam_max
        ok = False
        if b.lam - a.lam <= self.tol:
            fa_f, fb_f = full(a.lam), full(b.lam)
            ok = fa_f is not None and fb_f is not None and fa_f <= 0 < fb_f
            lo, flo, hi, fhi = a.lam, fa_f, b.lam, fb_f
            if not ok and fa_f is not None and fb_f is not None:
                # the full problem's crossing lies just outside the narrow bracket: walk
                # out from its nearer end (a fold may end the branch just beyond it, where
                # the symmetric search of _bracket_from finds no state)
                lo, flo, hi, fhi, ok = _bracket_outward(full, a.lam, fa_f, b.lam, fb_f,
                                                        self.tol, lo_b, hi_b, 20)
        else:
            lo, flo, hi, fhi, ok, _ = _bracket_from(full, guess, self.tol, lo_b, hi_b, 30)
        if ok:
            est = _interp_root(lo, flo, hi, fhi)
            ind_in = inds.get(hi if rising else lo, inside.ind)
            return est, (lo, hi), ind_in, True
        self.log.append(f"{key}: the full eigenproblem did not confirm the change between "
                        f"lambda = {a.lam:.6g} and {b.lam:.6g}; projected estimate kept")
        return guess, (a.lam, b.lam), inside.ind, False

    def _add_interval(self, key, start, end, pts, bi):
        if start[0] == "open":
            s_lam, s_br, s_ind, s_ok = pts[0].lam, (pts[0].lam, pts[0].lam), pts[0].ind, True
            s_pt = pts[0]
        else:
            s_lam, s_br, s_ind, s_ok = start
            s_pt = min(pts, key=lambda p: abs(p.lam - s_br[1]) if p.lam >= s_br[0] else np.inf)
        kind = "divergence" if key == "divergence" else "flutter"
        crit = None if key == "divergence" else key
        pair, freq, sorted_pair = None, float("nan"), None
        labels = s_pt.labels
        if key == "coalescence" and s_ind.pair is not None:
            i, j = s_ind.pair
            sorted_pair = (int(i), int(j))
            pair = _labelled(labels, (i, j))
            freq = pair_frequency(s_ind.kbar[[i, j]])
        elif key == "damped" and len(s_ind.kbar):
            re, im = growth_rates(s_ind.kbar, s_ind.g_a)
            j = int(np.argmax(re))
            freq = float(im[j])
            ref = s_ind.crossing("damped")
            sorted_pair = (ref, ref + 1) if ref is not None else (j, j)
            pair = _labelled(labels, sorted_pair)
        elif key == "divergence" and len(s_ind.kbar):
            j = int(np.argmin(s_ind.kbar.real))
            pair = _labelled(labels, (j, j))
        if end is None:
            e_lam, e_br, e_ok = None, (float("nan"), float("nan")), True
        else:
            e_lam, e_br, _, e_ok = end
            if e_lam <= s_lam + 1e-9:  # unstable at one state only: not an interval
                self.log.append(f"{key}: flagged at lambda = {s_lam:.6g} only (the change "
                                f"closes at {e_lam:.6g}): no interval")
                return
        note = "" if start[0] != "open" else "unstable from the start of the branch"
        if end is None and self.stopped_at is not None:
            note = (note + "; " if note else "") + (f"open where the scan stopped "
                                                     f"(lambda = {self.stopped_at:.6g})")
        self.intervals.append(StabilityInterval(kind, crit, float(s_lam), e_lam, pair, freq,
                                                tuple(map(float, s_br)),
                                                tuple(map(float, e_br)), bool(s_ok and e_ok),
                                                bi, note, sorted_pair))


#: what :meth:`_Scanner._arc` returns when the stretch must be traced again with fine steps
_REDO = object()


def _divergent_after(pts, n0) -> bool:
    """A point of ``pts[n0:]`` has a real ``kbar < 0`` (the static tangent lost definiteness
    there: between two folds, or on a branch that is divergent)."""
    return any(p.ind.flag("divergence") for p in pts[n0:])


def _labelled(labels, idx):
    out = []
    for i in idx:
        out.append(int(labels[i]) if 0 <= i < len(labels) else int(i))
    return tuple(sorted(out))


def _wmaxh(model, W):
    from .aerostatic import _wmax_over_h
    return _wmax_over_h(model, W)


