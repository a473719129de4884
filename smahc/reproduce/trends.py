"""Trend checks of the paper's figures: pure functions of computed series -> :class:`Check`.

Contract
--------
:func:`check_fig4_shape`, :func:`check_shells_no_buckling`, :func:`check_smahc_crossover`,
:func:`check_plate_boundary_trend`, :func:`check_smahc_flutter_trend` each take the series
(arrays over ``dT``) and return a :class:`~smahc.reproduce.targets.Check` with the
outcome, the computed values and the criterion applied (its tolerance stated).

Why a module of its own: the paper states these rows as trends, not numbers; each check is
a small pure function that the tests exercise on synthetic series.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from smahc.reproduce.targets import Check, _f


def check_fig4_shape(dT, wmax) -> Check:
    """Fig. 4 shape: ``w/h`` starts at 0, grows monotonically without a bifurcation (a
    curved panel deflects from the first degree), and flattens (concave) at high ``dT``.

    Criteria: ``w(0) = 0``; all increments ``> 0``; ``w > 0.01 h`` at the first ``dT > 0``;
    mean second difference over the upper half of the grid ``< 0``.
    """
    dT = np.asarray(dT, float)
    w = np.asarray(wmax, float)
    if not np.all(np.isfinite(w)):
        return Check("fail", "static path did not converge everywhere", "converged path",
                     "Newton failed at some dT", {})
    d = np.diff(w)
    half = len(w) // 2
    d2 = np.diff(w[half:], 2) if len(w) - half >= 3 else np.array([np.nan])
    ok = {"starts_at_zero": bool(abs(w[0]) < 1e-9), "monotone": bool(np.all(d > 0)),
          "no_bifurcation": bool(w[1] > 0.01), "concave_upper_half": bool(np.mean(d2) < 0)}
    comp = (f"w/h = {w[1]:.3f} at {dT[1]:g} C, {w[len(w) // 2]:.3f} at {dT[len(w) // 2]:g} C, "
            f"{w[-1]:.3f} at {dT[-1]:g} C")
    passed = all(ok.values())
    note = "" if passed else "failed: " + ", ".join(k for k, v in ok.items() if not v)
    return Check("pass" if passed else "fail", comp,
                 "w(0) = 0, monotone increase, w > 0.01 h at the first step (no bifurcation), "
                 "concave over the upper half of the dT range", note, ok)


def check_shells_no_buckling(dT, w_plate, w_shell1, w_shell3, high_dT: float = 80.0) -> Check:
    """Fig. 5: curved panels deflect from the first heating step (no bifurcation) and, at
    high ``dT``, the deflection decreases with ``H/h`` (plate > H/h = 1 > H/h = 3).

    Criteria: at the first ``dT > 0``, the shells' ``|w|/h > 0.01`` while the plate's
    ``< 1e-6``; at every grid ``dT >= high_dT``, ``w_plate > w_1 > w_3``.
    """
    dT = np.asarray(dT, float)
    wp, w1, w3 = (np.asarray(v, float) for v in (w_plate, w_shell1, w_shell3))
    first = 1
    prompt = bool(abs(w1[first]) > 0.01 and abs(w3[first]) > 0.01 and abs(wp[first]) < 1e-6)
    hi = dT >= high_dT
    ordered = bool(np.any(hi) and np.all((wp[hi] > w1[hi]) & (w1[hi] > w3[hi])))
    k = len(dT) - 1
    comp = (f"at {dT[first]:g} C: w/h = {wp[first]:.2g} (plate), {w1[first]:.3f} (H/h=1), "
            f"{w3[first]:.3f} (H/h=3); at {dT[k]:g} C: {wp[k]:.3f}, {w1[k]:.3f}, {w3[k]:.3f}")
    passed = prompt and ordered
    note = "" if passed else ("shells do not deflect promptly" if not prompt
                              else f"deflection not decreasing with H/h for dT >= {high_dT:g} C")
    return Check("pass" if passed else "fail", comp,
                 f"prompt shell deflection at the first step (> 0.01 h, plate < 1e-6 h); "
                 f"w(plate) > w(H/h=1) > w(H/h=3) for dT >= {high_dT:g} C", note,
                 {"prompt": prompt, "ordered_at_high_dT": ordered})


def check_smahc_crossover(dT, w1, w3, x1: float, x3: float, target: float = 103.0,
                          rtol: float = 0.05) -> Check:
    """Fig. 6: inward (``w_center < 0``) below the crossover, outward above; crossover
    within ``rtol`` of ``target``; H/h = 3 deflects more than H/h = 1 below it.

    Parameters
    ----------
    dT : sequence, shape (m,)
    w1, w3 : sequence, shape (m,)
        Centre deflections ``w/h`` of the SMAHC shells H/h = 1 and 3.
    x1, x3 : float
        Their sign-change temperatures (C), refined.
    """
    dT = np.asarray(dT, float)
    w1, w3 = np.asarray(w1, float), np.asarray(w3, float)
    xs = np.array([_f(x1), _f(x3)])
    found = bool(np.all(np.isfinite(xs)))
    cross_ok = bool(found and np.all(np.abs(xs - target) <= rtol * target))
    if found:
        below = (dT > 0) & (dT < min(xs.min(), target))
        above = dT > max(xs.max(), target)
    else:
        below = above = np.zeros(dT.shape, dtype=bool)
    inward = bool(np.any(below) and np.all(w1[below] < 0) and np.all(w3[below] < 0))
    outward = bool(np.any(above) and np.all(w1[above] > 0) and np.all(w3[above] > 0))
    # both deflections vanish at the (common) crossover: compare away from it
    away = below & (dT <= 0.9 * (xs.min() if found else 0.0))
    more = bool(np.any(away) and np.all(np.abs(w3[away]) > np.abs(w1[away]))
                and np.min(w3[below]) < np.min(w1[below]))
    passed = cross_ok and inward and outward and more
    comp = f"crossover {xs[0]:.1f} C (H/h=1), {xs[1]:.1f} C (H/h=3)"
    if np.any(below):
        j = int(np.flatnonzero(below)[len(np.flatnonzero(below)) // 2])
        comp += f"; at {dT[j]:g} C w/h = {w1[j]:.3f} (H/h=1), {w3[j]:.3f} (H/h=3)"
    fails = [k for k, v in (("crossover", cross_ok), ("inward below", inward),
                            ("outward above", outward), ("H/h=3 deeper", more)) if not v]
    if np.any(below):
        comp += (f"; inward peak {np.min(w1[below]):.3f} (H/h=1), {np.min(w3[below]):.3f} "
                 "(H/h=3)")
    return Check("pass" if passed else "fail", comp,
                 f"w_center < 0 below and > 0 above the crossover, crossover within "
                 f"{rtol:.0%} of {target:g} C; |w(H/h=3)| > |w(H/h=1)| at every grid dT up to "
                 f"0.9 x the crossover (both vanish at it) and a deeper inward peak",
                 "" if passed else "failed: " + ", ".join(fails),
                 {"crossover_1": xs[0], "crossover_3": xs[1], "inward": inward, "outward": outward,
                  "H3_deeper_below": more, "crossover_within_tol": cross_ok})


def check_plate_boundary_trend(dT, lam, status, dT_cr: float, fail_target: float = 45.0,
                               fail_tol: float = 5.0, static_limit=None,
                               fold=None) -> Check:
    """Fig. 10, composite plate: ``lambda_cr`` decreases from ``dT = 0`` (up to the
    buckling temperature) and the aerostatic state is first lost within ``fail_tol`` of
    ``fail_target`` (the paper: "Newton fails near 45 C").

    The aerostatic state is lost at a point whose status is ``"fold"`` (the branch turns
    back: snap-through, located by arc length, issue 20) or ``"static_not_converged"``
    (the former driver's Newton failure).

    Parameters
    ----------
    dT, lam, status : sequences, shape (m,)
        The boundary series.
    dT_cr : float
        Buckling temperature rise of the plate (C).
    fail_target, fail_tol : float
        The paper's 45 C and the tolerance of "near" (C).
    static_limit : sequence, shape (m,), optional
        ``lambda_static_limit`` per point (where a Newton continuation ended).
    fold : sequence, shape (m,), optional
        ``lambda_fold`` per point (the fold of the aerostatic branch; None or NaN if none).
    """
    dT = np.asarray(dT, float)
    lam = np.asarray(lam, float)
    pre = (dT <= dT_cr) & np.isfinite(lam)
    dec = bool(np.count_nonzero(pre) >= 2 and np.all(np.diff(lam[pre]) < 0))

    def per_point(values):
        if values is None:
            return np.full(len(dT), np.nan)
        return np.array([np.nan if v is None else float(v) for v in values])

    lim, folds = per_point(static_limit), per_point(fold)
    failed = [i for i, s in enumerate(status) if s in ("fold", "static_not_converged")]
    first = float(dT[failed[0]]) if failed else float("nan")
    fail_ok = bool(np.isfinite(first) and abs(first - fail_target) <= fail_tol)
    ends = float("nan")
    if failed:
        i = failed[0]
        ends = folds[i] if status[i] == "fold" else lim[i]
    comp = (", ".join(f"{t:g}: {v:.0f}" for t, v in zip(dT[pre], lam[pre], strict=True))
            + f"; aerostatic state first lost at dT = {first:g} C")
    if np.isfinite(ends):
        comp += f" (its branch folds at lambda = {ends:.1f})"
    note = ""
    if not fail_ok:
        prev = dT[failed[0] - 1] if failed and failed[0] > 0 else float("nan")
        if not failed:
            where, why = "nowhere on the grid", "no fold or static failure was found"
        else:
            where = f"between {prev:g} and {first:g} C (grid)"
            why = ("the postbuckled aerostatic branch folds (snap-through, an arc-length "
                   "limit point) below any flutter boundary" if np.isfinite(ends)
                   else "Newton did not converge")
        note = f"the aerostatic state is first lost {where}, not near 45 C: {why}"
    if not dec:
        note = "lambda_cr does not decrease up to the buckling temperature; " + note
    passed = dec and fail_ok
    return Check("pass" if passed else "fail", comp,
                 f"lambda_cr strictly decreasing for dT <= dT_cr = {dT_cr:.1f} C; the "
                 f"aerostatic state first lost (fold or static failure) within {fail_tol:g} C "
                 f"of {fail_target:g} C", note,
                 {"decreasing_below_dT_cr": dec, "first_static_failure": first})


def check_smahc_flutter_trend(plate: Mapping, smahc: Sequence[Mapping], shells: Mapping,
                              dT_lo: float, dT_hi: float, factor: float = 1.5) -> Check:
    """Figs. 10-11: SMAHC boundaries far above the composite ones at elevated ``dT``, and
    larger ``H/h`` more stable.

    Parameters
    ----------
    plate : Mapping
        Composite plate series (``dT``, ``lambda_cr``, ``status``).
    smahc : sequence of Mapping
        SMAHC plate series (3 % and 5 % prestrain).
    shells : Mapping
        ``{"composite": (H/h=1 series, H/h=3 series), "smahc": (...)}``.
    dT_lo, dT_hi : float
        The elevated range: above the composite plate's buckling temperature and up to the
        SMAHC plate's (where the SMA tension acts; above it both plates are postbuckled).
    factor : float
        "Far above": ``lambda_SMAHC >= factor * lambda_composite`` where the composite has a
        boundary, or the composite has no static state / no boundary there.

    Criteria: part A over every common grid ``dT`` in ``(dT_lo, dT_hi]``; part B at every
    common ``dT`` where both shells have a boundary: ``lambda(H/h=3) > lambda(H/h=1)``.
    """
    def series(s):
        lam = np.asarray(s["lambda_cr"], dtype=float).tolist()
        pts = zip(lam, s["status"], strict=True)
        return dict(zip(np.asarray(s["dT"], dtype=float).tolist(), pts, strict=True))

    p = series(plate)
    a_ok, ratios = True, []
    for s in smahc:
        for t, (lam_s, _) in series(s).items():
            if not (dT_lo < t <= dT_hi) or t not in p:
                continue
            lam_p, st_p = p[t]
            if not np.isfinite(lam_s):
                a_ok = False
                ratios.append((t, float("nan")))
            elif np.isfinite(lam_p):
                ratios.append((t, lam_s / lam_p))
                a_ok &= lam_s >= factor * lam_p
            else:
                ratios.append((t, float("inf")))  # composite: no static state / boundary
    b_res = {}
    for kind, (s1, s3) in shells.items():
        d1, d3 = series(s1), series(s3)
        common = [t for t in d1 if t in d3 and np.isfinite(d1[t][0]) and np.isfinite(d3[t][0])]
        wins = [t for t in common if d3[t][0] > d1[t][0]]
        b_res[kind] = (len(wins), len(common), [t for t in common if t not in wins])
    b_ok = all(w == c and c > 0 for w, c, _ in b_res.values())
    finite = [r for _, r in ratios if np.isfinite(r)]
    n_none = sum(1 for _, r in ratios if r == float("inf"))
    comp = f"{len(ratios)} SMAHC-composite comparisons in ({dT_lo:.1f}, {dT_hi:.1f}] C: "
    comp += (f"ratio min {min(finite):.2f}" if finite else "no composite boundary")
    comp += f", composite without a boundary at {n_none}"
    comp += "; H/h=3 > H/h=1 at " + ", ".join(f"{w}/{c} dT ({k})" for k, (w, c, _) in b_res.items())
    notes = []
    if not a_ok:
        notes.append(f"SMAHC not >= {factor:g}x composite everywhere in the elevated range")
    for k, (w, c, bad) in b_res.items():
        if w != c:
            notes.append(f"{k}: H/h=3 below H/h=1 at dT = " + ", ".join(f"{t:g}" for t in bad))
    passed = a_ok and b_ok
    return Check("pass" if passed else "fail", comp,
                 f"A: lambda_SMAHC >= {factor:g} lambda_composite (or composite without a "
                 f"boundary) for {dT_lo:.1f} < dT <= {dT_hi:.1f} C; B: lambda(H/h=3) > "
                 f"lambda(H/h=1) at every common dT", "; ".join(notes),
                 {"A_far_above": a_ok, "B_larger_H_more_stable": b_ok,
                  "ratios": [[t, r] for t, r in ratios],
                  "B": {k: {"wins": w, "common": c, "exceptions": bad}
                        for k, (w, c, bad) in b_res.items()}})
