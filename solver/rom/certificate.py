r"""Certificate of a reduced-order model's flutter boundary (issue 21).

A ROM knows its own error: at each temperature it serves, the ROM's *own* linear
aeroelastic eigenvalues, over its whole basis, are followed along ``lambda`` and its
first instability is compared with the FE one (:func:`solver.flutter.flutter_boundary`).

ROM linear problem
------------------
About the ROM static state ``q_s(dT, lambda)`` (continued in ``lambda`` from
:func:`solver.rom.static.rom_static_state_at`), motion ``~ exp(Omega tau)`` of
``Mq q'' + g_a Mq q' + (J(q_s) + lambda Aq) q = 0`` gives the eigenvalues ``kbar`` of
``Mq^-1 (J + lambda Aq)`` and ``Omega = (-g_a +- sqrt(g_a^2 - 4 kbar)) / 2``, the same
``kbar`` as the FE's ``kappa / omega0^2`` (formulation sec. 6). All ``N`` eigenvalues
count (no window of lowest modes): a spurious pair anywhere in the basis is seen.

Criteria (the FE's, :func:`solver.flutter.indicators`, on every eigenvalue):

* ``damped`` (what a time integration sees): some ``Im(kbar)^2 - g_a^2 Re(kbar) >
  im_tol^2 |kbar|^2`` (``Re Omega > 0``), ``g_a = sqrt(lambda mu/M)``;
* ``coalescence``: some ``|Im kbar| > im_tol |kbar|``.

Both boundaries are bracketed on a grid of ``lambda`` and bisected to ``tol``; every
``lambda`` interval of the grid where a criterion holds below the FE boundary of that
criterion is an *instability below the FE boundary*, reported with its pair (indices in
the ``Re kbar`` order, 0-based), ``lambda`` range and ``kbar``. Such an interval is
*spurious* when the full FE eigenproblem at its mid-point (at the FE static state there)
has no eigenvalue within ``1e-2 |kbar|`` of the ROM's at that same mid-point (its most
unstable one) that satisfies the criterion.

Certificate
-----------
:func:`certify` returns a :class:`Certificate` (JSON-able, stored in the ROM and its
cache file): per temperature the FE and ROM boundaries (both criteria), their relative
differences and the instabilities below the FE boundary. A temperature *passes* when
``|rel_diff| <= tolerance`` for the damped boundary and no spurious *damped*
instability (one a time integration would see) lies below the FE boundary. The
coalescence boundary, its difference and any coalescence below the FE one (spurious or
not) are reported but do not fail the certificate: with ``mu/M > 0`` a merge of two
nearly degenerate higher modes with ``|Im kbar| / |kbar| ~ 1e-4`` is no instability
(formulation sec. 6), and whether such a merge occurs at a given ``lambda`` is
sensitive to the representation of those modes; with ``mu/M = 0`` the two criteria
coincide. A ROM
boundary *below* the FE one whose instability the full FE eigenproblem confirms is not
a failure: the FE driver looks at its lowest ``n_modes`` eigenvalues only, and higher
FE modes can merge earlier (with ``mu/M = 0`` such a merge is a genuine, slow,
instability; with damping a coalescence of higher modes usually is not one); the entry
then says so (``fe_window_missed``).

Time-domain check
-----------------
:func:`time_domain_onset` bisects on the growth of a small perturbation integrated by
the Newmark kernels. With ``mu/M = 0`` the stable side is *neutral* (growth exactly 0,
the average-acceleration rule maps the imaginary axis onto the unit circle), so the
sign of a fitted growth rate is noise; the onset is instead where the growth rate per
unit ``tau`` exceeds ``growth_tol`` over a record of ``tau_end`` (long against the beat
period of the merging pair). Because that rule is the trapezoidal rule of the
first-order system, its stability boundary is the ROM's linear boundary exactly, for
any step: the check tests the integrator and the static state, not the step size.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field

import numpy as np

from solver.errors import ConvergenceError, SmahcInputError

__all__ = [
    "CERTIFICATE_VERSION",
    "CRITERIA",
    "DEFAULT_TOLERANCE",
    "Certificate",
    "RomBoundary",
    "certify",
    "rom_linear_boundary",
    "rom_linear_eigs",
    "time_domain_onset",
]

#: Version of the certificate's contents (stored with it).
CERTIFICATE_VERSION = 1
#: Default tolerance on ``|lambda_rom - lambda_fe| / lambda_fe`` (the issue's 0.5 %).
DEFAULT_TOLERANCE = 5e-3
CRITERIA = ("damped", "coalescence")
IM_TOL = 1e-6


# ----------------------------------------------------------------------------- ROM eigenvalues
def rom_linear_eigs(rom, dT: float, lam: float, q_s=None, vectors: bool = False):
    """Eigenvalues ``kbar`` of ``Mq^-1 (J(q_s; dT) + lam Aq)``, sorted by (Re, Im).

    Parameters
    ----------
    rom : ReducedModel
    dT, lam : float
    q_s : ndarray (N,), optional
        Static state (default 0).
    vectors : bool
        Also return the eigenvectors (columns, modal coordinates).

    Returns
    -------
    kbar : ndarray of complex, shape (N,)
    Y : ndarray of complex, shape (N, N), only with ``vectors``
    """
    q = np.zeros(rom.N) if q_s is None else np.asarray(q_s, float)
    J = rom.tangent(q, float(dT), float(lam))
    A = np.linalg.solve(rom.Mq, J)
    if vectors:
        k, Y = np.linalg.eig(A)
        o = np.lexsort((k.imag, k.real))
        return k[o], Y[:, o]
    k = np.linalg.eigvals(A)
    return k[np.lexsort((k.imag, k.real))]


def _margins(k: np.ndarray, g2: float, im_tol: float = IM_TOL) -> dict:
    """Per-eigenvalue margins of both criteria (positive: the criterion holds)."""
    mag2 = np.maximum(np.abs(k) ** 2, 1e-300)
    return {"damped": (k.imag**2 - g2 * k.real) / mag2 - im_tol**2,
            "coalescence": k.imag**2 / mag2 - im_tol**2}


def _pair_of(k: np.ndarray, j: int) -> tuple[int, int]:
    """The conjugate pair (indices in the sorted order) of eigenvalue ``j``."""
    if j + 1 < len(k) and abs(k[j + 1] - np.conj(k[j])) <= 1e-8 * max(abs(k[j]), 1e-300):
        return (j, j + 1)
    if j >= 1 and abs(k[j - 1] - np.conj(k[j])) <= 1e-8 * max(abs(k[j]), 1e-300):
        return (j - 1, j)
    return (j, j)


def _fe_start(rom, model, dT: float):
    """The FE static state at ``(dT, 0)`` projected on the ROM's basis (``M_b``-orthogonal
    least squares, ``q`` in units of ``h``), or None when the FE state did not converge."""
    from solver.flutter.aerostatic import initial_static_state

    W, _ = initial_static_state(model, float(dT), [])
    if W is None:
        return None
    Phi = rom.basis
    rhs = Phi.T @ (model.M_b @ np.asarray(W[: model.n_b], dtype=float))
    return np.linalg.solve(rom.Mq * rom.m_ref, rhs)


def _static_branch(rom, dT: float, model=None):
    """The ROM's static branch at ``dT`` (:class:`solver.rom.static.StaticBranch`).

    A ROM built at the certified temperatures only (the enrichment's trial ROM) cannot
    walk from ``dT = 0``; given the FE ``model``, its branch then starts from the FE
    static state at ``(dT, 0)`` projected on the basis, so that the ROM's state lies on
    the FE branch the certificate compares with.
    """
    from solver.rom.static import StaticBranch

    q0 = None
    if model is not None and not rom.dT_grid[0] <= 0.0 <= rom.dT_grid[-1]:
        q0 = _fe_start(rom, model, dT)
    return StaticBranch(rom, dT, q0)


def _is_fold(rom, dT: float, track, lo: float) -> bool:
    """Whether the ROM branch that ends just past ``lo`` ends at a limit point.

    At a fold ``R(q, lambda) = 0`` has a singular tangent: a real eigenvalue ``kbar`` of
    ``Mq^-1 (J(q_s) + lambda Aq)`` reaches 0, like ``sqrt(lambda_fold - lambda)``. The
    branch is taken to end at one when the smallest ``|kbar|`` at ``lo`` is below a tenth
    of the smallest at ``lambda = 0`` (within the bisection's ``tol`` of the fold it is
    ``O(sqrt(tol / lambda))`` of it); a branch lost for another reason keeps its scale.
    """
    q, q0 = track.at(lo), track.at(0.0)
    if q is None or q0 is None:
        return False
    k = rom_linear_eigs(rom, dT, lo, q)
    k0 = rom_linear_eigs(rom, dT, 0.0, q0)
    return bool(np.min(np.abs(k)) <= 0.1 * max(float(np.min(np.abs(k0))), 1e-300))


@dataclass(frozen=True)
class RomBoundary:
    """The ROM's linear flutter boundary at one temperature, one criterion.

    Attributes
    ----------
    criterion : str
        ``damped`` or ``coalescence``.
    dT : float
    lambda_cr : float
        First ``lambda`` where the criterion holds (NaN: none up to ``lam_max``).
    bracket : tuple of float
        ``(lo, hi)``, ``hi - lo <= tol``.
    pair : tuple of int or None
        Eigenvalue indices (sorted by ``Re kbar``) of the pair that drives it.
    kbar : complex or None
        That eigenvalue (``Im > 0`` member) at ``hi``.
    intervals : tuple of dict
        Every grid interval where the criterion holds: ``{lam_lo, lam_hi, pair, kbar}``.
    status : str
        ``flutter``, ``stable`` (none up to ``lam_max``), ``fold`` (the static branch
        ends at a limit point before any instability: ``lambda_cr`` is the fold,
        bracketed to ``tol`` on the existence of the state) or ``static_not_converged``.
    converged : bool
    """

    criterion: str
    dT: float
    lambda_cr: float
    bracket: tuple
    pair: tuple | None
    kbar: complex | None
    intervals: tuple = ()
    status: str = "stable"
    converged: bool = False


def rom_linear_boundary(rom, dT: float, criterion: str = "damped", *, lam_max: float = 3000.0,
                        lam_step: float = 10.0, tol: float = 0.05, im_tol: float = IM_TOL,
                        _track=None) -> RomBoundary:
    """The ROM's linear boundary over its whole basis (module docstring).

    Parameters
    ----------
    rom : ReducedModel
    dT : float
        Temperature rise (deg C), inside ``rom.dT_grid``.
    criterion : {"damped", "coalescence"}
    lam_max, lam_step : float
        Grid ``0, lam_step, ..., lam_max`` on which the criterion is tested.
    tol : float
        Width of the final bracket in ``lambda``.
    im_tol : float

    Returns
    -------
    RomBoundary
    """
    if criterion not in CRITERIA:
        raise SmahcInputError("criterion", f"must be one of {CRITERIA} (got {criterion!r})")
    if not (lam_step > 0 and lam_max > lam_step and tol > 0):
        raise SmahcInputError("lam_step", "need 0 < lam_step < lam_max and tol > 0")
    rom.locate(dT)
    track = _static_branch(rom, dT) if _track is None else _track
    nan = float("nan")
    if not track.ok:
        return RomBoundary(criterion, float(dT), nan, (nan, nan), None, None, (),
                           "static_not_converged", False)

    memo = track.eigs_memo

    def evaluate(lam):
        k = memo.get(lam)
        if k is None:
            q = track.at(lam)
            if q is None:
                return None
            k = memo[lam] = rom_linear_eigs(rom, dT, lam, q)
        m = _margins(k, lam * rom.mu_over_M, im_tol)[criterion]
        j = int(np.argmax(m))
        if m[j] <= 0:
            return False, None, None
        pair = _pair_of(k, j)
        kk = k[pair[1]] if k[pair[1]].imag >= 0 else k[pair[0]]
        return True, pair, complex(kk)

    grid = np.arange(0.0, lam_max + 0.5 * lam_step, lam_step)
    intervals, first = [], None
    prev_lam, prev_unstable = None, False
    last_ok = 0.0
    for lam in grid:
        e = evaluate(float(lam))
        if e is None:
            if first is None and prev_lam is not None:
                # the static branch ends in (last_ok, lam): a fold (limit point) unless
                # the state was lost for another reason; bisect on its existence
                lo, hi = last_ok, float(lam)
                while hi - lo > tol:
                    mid = 0.5 * (lo + hi)
                    if track.at(mid) is None:
                        hi = mid
                    else:
                        lo = mid
                if _is_fold(rom, dT, track, lo):
                    e_lo = evaluate(lo)
                    if e_lo is not None and e_lo[0] and lo > last_ok:
                        # the criterion holds between the last grid point and the fold:
                        # an instability opens first (bisected like any other)
                        a, b, p_b, k_b = last_ok, lo, e_lo[1], e_lo[2]
                        while b - a > tol:
                            mid = 0.5 * (a + b)
                            em = evaluate(mid)
                            if em is None or em[0]:
                                if em is not None:
                                    b, p_b, k_b = mid, em[1], em[2]
                                else:
                                    b = mid
                            else:
                                a = mid
                        intervals.append({"lam_lo": a, "lam_hi": lo, "pair": list(p_b),
                                          "kbar": [k_b.real, k_b.imag]})
                        return RomBoundary(criterion, float(dT), 0.5 * (a + b), (a, b),
                                           tuple(p_b), k_b, tuple(intervals),
                                           "static_not_converged", True)
                    return RomBoundary(criterion, float(dT), 0.5 * (lo + hi), (lo, hi), None,
                                       None, tuple(intervals), "fold", True)
            return RomBoundary(criterion, float(dT), nan if first is None else first[0],
                               (last_ok, float(lam)) if first is None else first[1],
                               None if first is None else first[2],
                               None if first is None else first[3], tuple(intervals),
                               "static_not_converged", first is not None)
        last_ok = float(lam)
        un, pair, kk = e
        if un:
            if not prev_unstable:
                intervals.append({"lam_lo": float(lam), "lam_hi": float(lam),
                                  "pair": list(pair), "kbar": [kk.real, kk.imag]})
            else:
                intervals[-1]["lam_hi"] = float(lam)
            if first is None:
                lo, hi = (prev_lam if prev_lam is not None else 0.0), float(lam)
                p_hi, k_hi = pair, kk
                if prev_lam is None:
                    first = (0.0, (0.0, 0.0), pair, kk)
                else:
                    while hi - lo > tol:
                        mid = 0.5 * (lo + hi)
                        em = evaluate(mid)
                        if em is None:
                            break
                        if em[0]:
                            hi, p_hi, k_hi = mid, em[1], em[2]
                        else:
                            lo = mid
                    first = (0.5 * (lo + hi), (lo, hi), p_hi, k_hi)
                intervals[-1]["lam_lo"] = first[1][0]
        prev_lam, prev_unstable = float(lam), un
    if first is None:
        return RomBoundary(criterion, float(dT), nan, (nan, nan), None, None, (), "stable",
                           True)
    return RomBoundary(criterion, float(dT), float(first[0]), tuple(map(float, first[1])),
                       tuple(first[2]), first[3], tuple(intervals), "flutter",
                       first[1][1] - first[1][0] <= tol * (1 + 1e-9))


# ----------------------------------------------------------------------------- the certificate
@dataclass(frozen=True)
class Certificate:
    """Comparison of a ROM's linear flutter boundaries with the FE ones.

    Attributes
    ----------
    tolerance : float
        Allowed ``|rel_diff|``.
    entries : tuple of dict
        Per temperature: ``dT``; ``fe`` (``lambda_damped``, ``lambda_coalescence``,
        ``pair``, ``status``); ``rom`` (``lambda_damped``, ``lambda_coalescence``,
        ``pair_damped``, ``pair_coalescence``, ``kbar_damped``, ``status``);
        ``rel_diff_damped``, ``rel_diff_coalescence`` (``(rom - fe) / fe``, None when
        either is missing); ``below_fe`` (instabilities below the FE boundary:
        ``criterion, lam_lo, lam_hi, pair, kbar, spurious``); ``passed``; ``reasons``.
    passed : bool
    N : int
        Basis size certified.
    version : int
    """

    tolerance: float
    entries: tuple
    passed: bool
    N: int
    version: int = CERTIFICATE_VERSION
    notes: tuple = field(default=())

    @property
    def worst_rel_diff(self) -> float:
        """Largest ``|rel_diff_damped|`` over the temperatures (NaN when none)."""
        v = [abs(e["rel_diff_damped"]) for e in self.entries
             if e.get("rel_diff_damped") is not None]
        return float(max(v)) if v else float("nan")

    def to_dict(self) -> dict:
        return {"version": self.version, "tolerance": self.tolerance, "passed": self.passed,
                "N": self.N, "worst_rel_diff": _num(self.worst_rel_diff),
                "entries": [dict(e) for e in self.entries], "notes": list(self.notes)}

    @classmethod
    def from_dict(cls, d: dict) -> Certificate:
        return cls(float(d["tolerance"]), tuple(d["entries"]), bool(d["passed"]), int(d["N"]),
                   int(d.get("version", CERTIFICATE_VERSION)), tuple(d.get("notes", ())))

    def summary(self) -> str:
        """One line: pass/fail, worst difference, spurious instabilities."""
        spur = sum(1 for e in self.entries for b in e["below_fe"] if b["spurious"])
        w = self.worst_rel_diff
        return (f"ROM certificate {'PASSED' if self.passed else 'FAILED'} (N = {self.N}): "
                f"worst |lambda_rom - lambda_fe| / lambda_fe = "
                f"{'n/a' if not np.isfinite(w) else f'{100 * w:.3g} %'} (tolerance "
                f"{100 * self.tolerance:.3g} %), {spur} spurious instabilities below the FE "
                f"boundary over dT = {[e['dT'] for e in self.entries]} C")


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def _rel(a, b):
    a, b = _num(a), _num(b)
    if a is None or b is None or b == 0:
        return None
    return (a - b) / b


def _fe_has(model, dT, lam, kbar, criterion, g2) -> bool:
    """Does the full FE problem at ``(dT, lam)`` have ``kbar`` (1e-2) satisfying ``criterion``?"""
    from solver.flutter import aeroelastic_eigs
    from solver.rom.basis import _fe_static_W

    try:
        W = _fe_static_W(model, dT, lam, "certificate")
    except (ConvergenceError, SmahcInputError):  # no FE state: cannot confirm: spurious
        return False
    k = aeroelastic_eigs(model, W, dT, lam)
    m = _margins(k, g2)[criterion]
    close = np.abs(k - kbar) <= 1e-2 * abs(kbar)
    return bool(np.any(close & (m > 0)))


def _rom_kbar_at(rom, track, dT, lam, criterion) -> complex | None:
    """The ROM eigenvalue (``Im >= 0``) with the largest ``criterion`` margin at ``lam``
    (what the FE problem at the same ``lam`` must have); None without a static state."""
    q = track.at(lam)
    if q is None:
        return None
    k = rom_linear_eigs(rom, dT, lam, q)
    j = int(np.argmax(_margins(k, lam * rom.mu_over_M)[criterion]))
    return complex(k[j].real, abs(k[j].imag))


def certify(rom, model, temperatures, *, tolerance: float = DEFAULT_TOLERANCE,
            fe_results=None, lam_max: float = 3000.0, lam_step: float = 10.0,
            tol: float = 0.05) -> Certificate:
    """Certificate of ``rom`` at ``temperatures`` against the FE model it came from.

    Parameters
    ----------
    rom : ReducedModel
    model : PanelModel
        The FE model (its ``config.aero`` must give ``rom.mu_over_M``).
    temperatures : sequence of float
        Temperature rises (deg C) to certify.
    tolerance : float
        Allowed relative difference of the boundaries.
    fe_results : dict, optional
        ``{dT: FlutterResult}`` already computed (else :func:`solver.flutter.
        flutter_boundary` with ``criterion="damped"`` and its defaults, memoised).
    lam_max, lam_step, tol : float
        ROM sweep and bisection (:func:`rom_linear_boundary`).

    Returns
    -------
    Certificate
    """
    from solver.rom.basis import fe_boundary

    entries = []
    fe_results = {} if fe_results is None else fe_results
    for dT in temperatures:
        dT = float(dT)
        fe = fe_results.get(dT)
        if fe is None:
            fe = fe_boundary(model, dT)
            fe_results[dT] = fe
        track = _static_branch(rom, dT, model)
        fe_top = [x for x in (fe.lambda_cr_damped, fe.lambda_cr) if np.isfinite(x)]
        # the sweep reaches 25 % past the FE boundary (the instabilities that matter
        # lie below it), the whole lam_max when the FE has none
        top = min(lam_max, 1.25 * max(fe_top)) if fe_top else lam_max
        # a boundary within a few grid steps of 0 (a heated thin panel): a finer grid
        step = min(lam_step, max(top, 1e-6) / 20.0)
        rb = {c: rom_linear_boundary(rom, dT, c, lam_max=max(top, 2 * step), lam_step=step,
                                     tol=min(tol, 0.5 * step), _track=track)
              for c in CRITERIA}
        fe_lam = {"damped": _num(fe.lambda_cr_damped), "coalescence": _num(fe.lambda_cr)}
        below = []
        for c in CRITERIA:
            ref = fe_lam[c]
            for iv in rb[c].intervals:
                if ref is not None and iv["lam_lo"] >= ref * (1 - tolerance):
                    continue
                lo = iv["lam_lo"]
                hi = iv["lam_hi"] if ref is None else min(iv["lam_hi"], ref)
                mid = 0.5 * (lo + hi)
                kk = _rom_kbar_at(rom, track, dT, mid, c)
                kk = complex(*iv["kbar"]) if kk is None else kk
                spurious = not _fe_has(model, dT, mid, kk, c, mid * rom.mu_over_M)
                below.append({"criterion": c, "lam_lo": lo, "lam_hi": iv["lam_hi"],
                              "pair": iv["pair"], "kbar": iv["kbar"], "spurious": spurious})
        rel_d = _rel(rb["damped"].lambda_cr, fe_lam["damped"])
        rel_c = _rel(rb["coalescence"].lambda_cr, fe_lam["coalescence"])
        if fe.status == "unstable_at_zero":
            # both unstable from lambda = 0 on: the boundaries agree at 0 (no ratio exists)
            rel_d = 0.0 if rb["damped"].lambda_cr <= tol else rel_d
            rel_c = 0.0 if rb["coalescence"].lambda_cr <= tol else rel_c
        reasons = []
        if fe_lam["damped"] is None:
            if rb["damped"].status in ("flutter", "fold"):
                what = "flutters" if rb["damped"].status == "flutter" else "folds"
                reasons.append(f"the FE has no damped boundary (status {fe.status}) but the "
                               f"ROM {what} at lambda = {rb['damped'].lambda_cr:.6g}")
        elif rel_d is None:
            reasons.append(f"no ROM damped boundary (status {rb['damped'].status})")
        confirmed = {c: any(b["criterion"] == c and not b["spurious"] for b in below)
                     for c in CRITERIA}
        for c, rel in (("damped", rel_d),):
            if rel is None or abs(rel) <= tolerance:
                continue
            if rel < 0 and confirmed[c] and not any(
                    b["criterion"] == c and b["spurious"] for b in below):
                # the ROM's earlier instability is in the full FE eigenproblem too: the FE
                # driver's window of lowest modes left it out (formulation sec. 6)
                continue
            reasons.append(f"{c} boundary differs by {100 * rel:+.3g} %")
        if any(b["spurious"] and b["criterion"] == "damped" for b in below):
            reasons.append("spurious ROM instability below the FE boundary")
        k_d = rb["damped"].kbar
        entries.append({
            "dT": dT,
            "fe": {"lambda_damped": fe_lam["damped"], "lambda_coalescence": fe_lam["coalescence"],
                   "pair": None if fe.pair is None else list(fe.pair),
                   "omega_cr_damped": _num(fe.omega_cr_damped), "status": fe.status,
                   "converged": bool(fe.converged), "tol": float(fe.tol)},
            "rom": {"lambda_damped": _num(rb["damped"].lambda_cr),
                    "lambda_coalescence": _num(rb["coalescence"].lambda_cr),
                    "pair_damped": None if rb["damped"].pair is None else list(rb["damped"].pair),
                    "pair_coalescence": (None if rb["coalescence"].pair is None
                                         else list(rb["coalescence"].pair)),
                    "kbar_damped": None if k_d is None else [k_d.real, k_d.imag],
                    "status": rb["damped"].status, "tol": float(tol)},
            "rel_diff_damped": rel_d, "rel_diff_coalescence": rel_c,
            "below_fe": below, "passed": not reasons, "reasons": reasons,
            "fe_window_missed": {c: confirmed[c] for c in CRITERIA},
        })
    return Certificate(float(tolerance), tuple(entries), all(e["passed"] for e in entries),
                       int(rom.N))


def warn_if_failed(cert: Certificate, what: str = "smahc") -> None:
    """One line on stderr when the certificate failed (never silent)."""
    if not cert.passed:
        print(f"{what}: warning: {cert.summary()}", file=sys.stderr)


# ----------------------------------------------------------------------------- time domain
@dataclass(frozen=True)
class TimeOnset:
    """Time-domain flutter onset (bisection on the growth of a small perturbation).

    Attributes
    ----------
    dT, lambda_cr : float
        ``lambda_cr`` NaN when the bracket was not stable/unstable at its ends.
    bracket : tuple of float
    growth : tuple of float
        Growth rates (per unit ``tau``) at the bracket's ends.
    frequency : float
        Oscillation frequency ``omega / omega0`` of the growing perturbation at the upper end.
    growth_tol : float
    simulations : int
    tau_end, dtau : float
    """

    dT: float
    lambda_cr: float
    bracket: tuple
    growth: tuple
    frequency: float
    growth_tol: float
    simulations: int
    tau_end: float
    dtau: float

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else _num(v) if isinstance(v, float) else v)
                for k, v in dataclasses.asdict(self).items()}


def linear_growth(t: np.ndarray, e: np.ndarray, factor: float = 1e3, n_windows: int = 8
                  ) -> tuple[float, bool]:
    """Growth rate (per unit ``t``) of a perturbation's size ``e(t)`` in the linear regime.

    When ``e`` grows past ``factor * e[0]`` the record is unstable and the rate is
    ``log(e_x / e[0]) / t_x`` at the first such sample (the record after it is
    nonlinear). When the last window's maximum is below ``e[0] / 100`` the record is
    stable and the rate is ``log(max_last / e[0]) / t_end`` (its tail may sit at the
    round-off floor of the static state, whose slope is noise). Otherwise the slope of
    ``log`` of the maxima of ``e`` over ``n_windows`` equal windows (the first two left
    out: the initial transient): a neutral oscillation with beats gives nearly equal
    maxima (slope ~1e-6 on the panels tested).

    Returns
    -------
    rate : float
    crossed : bool
        ``e`` exceeded ``factor * e[0]``.
    """
    e0 = max(float(e[0]), 1e-300)
    idx = np.flatnonzero(e > factor * e0)
    if idx.size:
        i = int(idx[0])
        return float(np.log(e[i] / e0) / max(t[i] - t[0], 1e-300)), True
    L = len(t) // n_windows
    if L < 2:
        return float("nan"), False
    wm = np.array([e[k * L:(k + 1) * L].max() for k in range(n_windows)])
    if wm[-1] < e0 / 100.0:
        # decayed by more than 100: stable; the record's tail may sit at the round-off
        # floor of the static state (whose log slope is noise), so the rate is the mean
        # decay over the record
        return float(np.log(wm[-1] / e0) / max(t[-1] - t[0], 1e-300)), False
    tw = np.array([t[k * L + int(np.argmax(e[k * L:(k + 1) * L]))] for k in range(n_windows)])
    return float(np.polyfit(tw[2:], np.log(np.maximum(wm[2:], 1e-300)), 1)[0]), False


def time_domain_onset(rom, dT: float, lam_lo: float, lam_hi: float, *, rtol: float = 2e-4,
                      tau_end: float | None = None, steps_per_period: int = 40,
                      growth_tol: float = 1e-3, perturbation: float = 1e-6,
                      omega_hint: float | None = None, seed: int = 0,
                      sigma_at: float | None = None) -> TimeOnset:
    """Flutter onset of the ROM in the time domain (Newmark kernels, cubic system).

    Each trial integrates ``tau_end`` (nondimensional time) from the ROM static state
    (continued along its branch, :class:`solver.rom.static.StaticBranch`, which refuses
    jumps to a remote branch; past the branch's fold, its last state: the panel snaps
    away) plus
    a perturbation of size ``perturbation`` (``w/h``, seeded random direction) with
    ``dtau = 2 pi / (steps_per_period omega_hint)``; its growth is
    :func:`linear_growth` of the ``Mq``-norm of ``q - q_s``; unstable when that exceeds
    ``growth_tol`` per unit ``tau`` (or the run diverges). Bisection until
    ``hi - lo <= rtol hi``.

    Parameters
    ----------
    rom : ReducedModel
    dT : float
    lam_lo, lam_hi : float
        Must be stable and unstable (else ``lambda_cr`` is NaN, the growths say why).
    rtol : float
    tau_end : float, optional
        Record length (the beat period of a merging pair must be much shorter). Default
        (None): set from the ROM's linear growth ``sigma`` predicted at ``sigma_at`` when
        it is positive, ``12 / sigma`` clipped to ``[30, 1500]`` (``[150, 1500]`` when
        ``mu/M = 0``: the neutral stable side needs the long record), else 150. A number
        is used as given.
    steps_per_period : int
    growth_tol : float
        Growth per unit ``tau`` that counts as unstable; lowered to ``sigma / 4`` when
        the predicted ``sigma`` is positive: the prediction sets the threshold (and, by
        default, the record length), the decision is the integration's.
    perturbation : float
    omega_hint : float, optional
        Frequency ``omega / omega0`` that sets the step (default: ``|Im Omega|`` of the
        ROM's least stable eigenvalue at ``lam_hi``).
    seed : int
    sigma_at : float, optional
        Where the predicted growth that sets ``tau_end`` and ``growth_tol`` is taken
        (default ``lam_hi``); a bisection that must resolve 0.1 % passes
        ``1.001 lambda_rom`` (the growth there is what the record must see).

    Returns
    -------
    TimeOnset
    """
    from solver.flutter import growth_rates
    from solver.rom.integrator import NewmarkStepper
    from solver.rom.simulate import rom_static

    if not (0 <= lam_lo < lam_hi):
        raise SmahcInputError("lam_lo", f"need 0 <= lam_lo < lam_hi (got {lam_lo}, {lam_hi})")
    rom.locate(dT)
    lam_s = float(lam_hi if sigma_at is None else sigma_at)
    track = _static_branch(rom, dT)
    qs = track.at(lam_s)
    ok = qs is not None
    if not ok:
        qs, ok = rom_static(rom, dT, lam_s)
    k = rom_linear_eigs(rom, dT, lam_s, qs if ok else None)
    re, im = growth_rates(k, float(np.sqrt(lam_s * rom.mu_over_M)))
    if omega_hint is None:
        omega_hint = float(max(im[int(np.argmax(re))], 1.0))
    sigma_hi = float(np.max(re))
    auto = tau_end is None
    if auto:
        tau_end = 150.0
    if sigma_hi > 0:
        # record 12 e-foldings of the growth predicted at sigma_at (tau in [30, 1500], at
        # least 150 when mu/M = 0): a
        # slow instability (two nearly degenerate modes merging) beats as slowly on the
        # stable side; count a quarter of the predicted growth as unstable
        # without damping the stable side is neutral: its beats need the full 150
        if auto:
            lo_tau = tau_end if rom.mu_over_M == 0.0 else 30.0
            tau_end = float(np.clip(12.0 / sigma_hi, lo_tau, max(lo_tau, 1500.0)))
        growth_tol = float(min(growth_tol, 0.25 * sigma_hi))
    tau_end = float(tau_end)
    dtau = 2 * np.pi / (steps_per_period * omega_hint)
    stepper = NewmarkStepper(rom.cubic_system(), dtau, n_slots=1)
    n_steps = int(np.ceil(tau_end / dtau))
    every = max(1, steps_per_period // 20)
    row = _w075_row(rom)
    d0 = np.random.default_rng(seed).standard_normal(rom.N)
    d0 *= perturbation / np.linalg.norm(d0)
    count = [0]
    freq = [np.nan]

    def centre(lam):
        """The branch's static state at ``lam``; past the branch's end (a fold) its last
        state below ``lam``: there the panel has no equilibrium nearby and leaves it (the
        snap-through), which the record sees as growth."""
        q = track.at(lam)
        if q is not None:
            return q
        end = track.last_below(lam)
        if end is not None:
            return end[1]
        q, ok = rom_static(rom, dT, lam)
        return q if ok else np.zeros(rom.N)

    def rate(lam):
        count[0] += 1
        qs = centre(lam)
        res = stepper.integrate(qs + d0, np.zeros(rom.N), dT, lam, n_steps=n_steps,
                                record_every=every)
        d = res.q_recorded - qs
        if not np.all(np.isfinite(d)):
            return np.inf
        e = np.sqrt(np.maximum(np.einsum("ti,ij,tj->t", d, rom.Mq, d), 0.0))
        g, _ = linear_growth(res.t_recorded, e)
        y = d @ row
        m = int(np.argmax(e > 1e2 * e[0])) if np.any(e > 1e2 * e[0]) else len(y)
        y = y[:m]
        sgn = np.signbit(y)
        cross = np.flatnonzero(sgn[1:] != sgn[:-1])
        tt = res.t_recorded
        freq[0] = (np.pi * (len(cross) - 1) / (tt[cross[-1]] - tt[cross[0]])
                   if len(cross) > 2 else np.nan)
        return g

    g_lo, g_hi = rate(lam_lo), rate(lam_hi)
    f_hi = freq[0]
    nan = float("nan")
    if not (g_lo <= growth_tol < g_hi):
        return TimeOnset(float(dT), nan, (float(lam_lo), float(lam_hi)),
                         (float(g_lo), float(g_hi)), float(f_hi), growth_tol, count[0],
                         tau_end, dtau)
    lo, hi = float(lam_lo), float(lam_hi)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        g = rate(mid)
        if g > growth_tol:
            hi, g_hi, f_hi = mid, g, freq[0]
        else:
            lo, g_lo = mid, g
    return TimeOnset(float(dT), 0.5 * (lo + hi), (lo, hi), (float(g_lo), float(g_hi)),
                     float(f_hi), growth_tol, count[0], tau_end, dtau)


def _w075_row(rom) -> np.ndarray:
    from solver.rom.simulate import _node_index

    j, i = _node_index(rom, 0.75 * rom.a, 0.5 * rom.b)
    return rom.w_nodes[j, i, :]


def pair_of_frequency(rom, dT: float, lam: float, omega: float) -> dict:
    """The ROM eigenpair whose ``Im Omega`` is nearest ``omega`` at ``(dT, lam)``."""
    from solver.flutter import growth_rates
    from solver.rom.static import rom_static_state_at

    st, _ = rom_static_state_at(rom, dT, lam)
    k = rom_linear_eigs(rom, dT, lam, st.q if st.converged else None)
    re, im = growth_rates(k, float(np.sqrt(lam * rom.mu_over_M)))
    j = int(np.argmin(np.abs(im - omega)))
    pair = _pair_of(k, j)
    return {"pair": list(pair), "kbar": [float(k[j].real), float(abs(k[j].imag))],
            "omega": float(im[j]), "growth": float(re[j])}
