"""Root finding on a scalar margin: linear interpolation, Illinois shrink, bracketing.

Contract: ``F(x)`` is a margin (positive when unstable) that may return ``None`` where it
cannot be evaluated; :func:`_bracket_from` finds a sign change from ``x0`` by secant steps
and shrinks it, :func:`_shrink` narrows a bracket ``[a, b]`` to width ``<= tol`` by the
Illinois (modified regula-falsi) method with steps kept ``0.49 tol`` inside the bracket,
and :func:`_interp_root` interpolates the root inside a bracket.

Why a module: both flutter drivers locate the ends of instability windows with these same
steps; they do not depend on the physics.
"""

from __future__ import annotations

import numpy as np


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




def _bracket_outward(F, a, fa, b, fb, tol, lo_bound, hi_bound, max_eval):
    """A bracket ``F(lo) <= 0 < F(hi)`` next to ``[a, b]`` when ``[a, b]`` is none.

    ``fa > 0``: the sign change lies below ``a``; steps of ``tol / 2``, doubling, are
    taken down from ``a`` until ``F <= 0``. ``fb <= 0``: the same upwards from ``b``.
    The bracket found is shrunk to ``tol`` (:func:`_shrink`). Returns
    ``(lo, flo, hi, fhi, ok)``; ``ok`` is False when ``F`` returned None (no static state,
    e.g. beyond a fold), a bound was reached, or ``max_eval`` ran out.
    """
    fail = (np.nan, np.nan, np.nan, np.nan, False)
    step = 0.5 * tol
    if fa > 0:
        hi, fhi = a, fa
        for _ in range(max_eval):
            x = max(hi - step, lo_bound)
            if x >= hi:
                return fail
            fx = F(x)
            if fx is None:
                return fail
            if fx <= 0:
                lo, flo = x, fx
                break
            hi, fhi, step = x, fx, 2 * step
        else:
            return fail
    elif fb <= 0:
        lo, flo = b, fb
        for _ in range(max_eval):
            x = min(lo + step, hi_bound)
            if x <= lo:
                return fail
            fx = F(x)
            if fx is None:
                return fail
            if fx > 0:
                hi, fhi = x, fx
                break
            lo, flo, step = x, fx, 2 * step
        else:
            return fail
    else:
        return fail
    lo, flo, hi, fhi, ok = _shrink(F, lo, flo, hi, fhi, tol, max_eval)
    return lo, flo, hi, fhi, ok
