"""The knots of a piecewise linear flight profile, inferred causally from its samples.

The benchmark's random scenario (:class:`smahc_env.scenarios.RandomPiecewiseScenario`) is
piecewise linear in time: a first hold, then ramps and holds, each at least
``min(ramp[0], hold[0])`` long (0.3 s by default, 30 control intervals). A controller that
sees ``lambda(t_k)`` at the control instants can therefore rebuild the knots of the past:

* in a hold, a sample off the level means a ramp started in the last interval; its rate
  is known from the next sample (both inside the ramp), and so is its start time
  (the two lines meet there). Until then the knot is *pending*;
* in a ramp, a sample off the line means the ramp ended in the last interval and the hold
  began at that sample's level (a ramp is always followed by a hold): the knot time is
  where the ramp's line reaches that level.

:class:`KnotTracker` does this sample by sample, without looking ahead.
:meth:`KnotTracker.knots` returns the past knots plus one knot ``dt`` ahead that continues
the segment in progress (its level or its rate), the form
:func:`admissible_continuations` reads: the knot sequences the scenario can still draw
given the past (used by :mod:`agents.causal_bound` and ``mpc-structure``).
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["KnotTracker", "admissible_continuations"]


class KnotTracker:
    """Causal knot inference for a piecewise linear profile (module docstring).

    Parameters
    ----------
    dt : float
        Sampling interval (s).
    tol : float
        A sample further than this from the segment's line starts a new segment (relative
        level units; the environment's ``lambda`` is exact, so round-off sized).
    """

    def __init__(self, dt: float, tol: float = 1e-9):
        self.dt = float(dt)
        self.tol = float(tol)
        self.reset(0.0)

    def reset(self, x0: float) -> None:
        """Start at ``t = 0`` in the first hold at level ``x0``."""
        self.t = [0.0]
        self.x = [float(x0)]
        self.slope = 0.0
        self.pending = False  # a ramp started in the last interval, its rate not yet known
        self._last = (0.0, float(x0))

    @property
    def in_ramp(self) -> bool:
        return self.slope != 0.0

    def update(self, t: float, x: float) -> None:
        """Take the sample ``x`` at ``t`` (the next control instant)."""
        t, x = float(t), float(x)
        t_prev, x_prev = self._last
        self._last = (t, x)
        if self.pending:  # the ramp's rate from two samples inside it
            rate = (x - x_prev) / (t - t_prev)
            start = t_prev - (x_prev - self.x[-1]) / rate if rate != 0.0 else t_prev
            self.t.append(min(max(start, self.t[-1]), t_prev))
            self.x.append(self.x[-1])
            self.slope = rate
            self.pending = False
            return
        pred = self.x[-1] + self.slope * (t - self.t[-1])
        if abs(x - pred) <= self.tol * max(1.0, abs(x)):
            return
        if self.in_ramp:  # the ramp ended in (t_prev, t]: a hold at level x
            end = self.t[-1] + (x - self.x[-1]) / self.slope
            self.t.append(min(max(end, t_prev), t))
            self.x.append(x)
            self.slope = 0.0
        else:
            self.pending = True

    def knots(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Past knots and one ``dt`` past ``t`` continuing the segment in progress, or None
        while a ramp's rate is pending."""
        if self.pending:
            return None
        ts = list(self.t)
        xs = list(self.x)
        if self.in_ramp:  # ts[-1] is the ramp's start: continue its line
            ts.append(t + self.dt)
            xs.append(xs[-1] + self.slope * (t + self.dt - ts[-2]))
        else:  # a hold: ts[-1] is its start
            ts.append(t + self.dt)
            xs.append(xs[-1])
        return np.asarray(ts), np.asarray(xs)


def _inside(lo: float, hi: float, eps: float) -> tuple[float, float]:
    """``[lo + eps, hi - eps]`` (the midpoint for a range narrower than ``2 eps``)."""
    if hi - lo <= 2 * eps:
        m = 0.5 * (lo + hi)
        return m, m
    return lo + eps, hi - eps


def _chains(scen, t0: float, level: float, ramp_index: int, t_end: float, eps: float,
            branch: int = 2) -> list[tuple[list, list]]:
    """Future knots from the start of ramp ``ramp_index`` at ``t0`` (from ``level``) to past
    ``t_end``: the first ``branch`` ramp+hold pairs take each extreme duration, later ones one
    of two patterns (climbs short, holds at the top long; descents short or long)."""
    r_lo, r_hi = _inside(*scen.ramp, eps)
    h_lo, h_hi = _inside(*scen.hold, eps)
    out = []
    n_lev = len(scen.levels)

    tops = [_inside(*lv, eps)[1] for lv in scen.levels]

    def top(i):
        return tops[i % n_lev]

    def extend(t, i, depth, ts, ls, pattern):
        while t <= t_end:
            up = top(i) >= (ls[-1] if ls else level)
            if depth < branch:
                for r, h in itertools.product((r_lo, r_hi), (h_lo, h_hi)):
                    extend(t + r + h, i + 1, depth + 1, ts + [t + r, t + r + h],
                           ls + [top(i)] * 2, pattern)
                return
            r = r_lo if (up or pattern == 0) else r_hi
            h = h_hi if up else h_lo
            ts = ts + [t + r, t + r + h]
            ls = ls + [top(i)] * 2
            t, i = t + r + h, i + 1
        out.append((ts, ls))

    for pattern in (0, 1):
        extend(t0, ramp_index, 0, [], [], pattern)
    # the branched prefixes are shared by both patterns: keep each distinct chain once
    seen, uniq = set(), []
    for ts, ls in out:
        key = (tuple(ts), tuple(ls))  # shared prefixes: the same arithmetic, equal floats
        if key not in seen:
            seen.add(key)
            uniq.append((ts, ls))
    return uniq


def admissible_continuations(scen, kt, kl, t: float, span: float, eps: float = 1e-3,
                             chains=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Knot sequences the scenario can draw that coincide with ``(kt, kl)`` on ``[0, t]``.

    Parameters
    ----------
    scen : RandomPiecewiseScenario
    kt, kl : ndarray
        The episode's knots (times in s, relative levels).
    t : float
        The instant (s).
    span : float
        How far past ``t`` the continuations must reach (s).
    eps : float
        Margin inside every range (s or relative level).
    chains : callable, optional
        Replaces :func:`_chains` (same signature and result; e.g. a memoised one).

    Returns
    -------
    list of (times, levels)
        Each piecewise linear through its knots; equal to the episode on ``[0, t]``.
    """
    _chains_ = _chains if chains is None else chains
    kt = np.asarray(kt, dtype=float)
    kl = np.asarray(kl, dtype=float)
    s = int(np.searchsorted(kt, t, side="right") - 1)  # kt[s] <= t < kt[s + 1]
    s = min(max(s, 0), kt.size - 2)
    past_t, past_l = list(kt[:s + 1]), list(kl[:s + 1])
    t_end = t + span
    n_lev = len(scen.levels)
    cands = []
    if s == 0 or s % 2 == 0:  # a hold (the first, or the one after ramp s/2 - 1)
        lo, hi = scen.first_hold if s == 0 else scen.hold
        lo, hi = _inside(lo, hi, eps)
        start = kt[s]
        ends = sorted({max(t, start + lo), max(t, start + hi)})
        ramp_index = 0 if s == 0 else s // 2
        for e in ends:
            for ts, ls in _chains_(scen, e, kl[s], ramp_index, t_end, eps):
                cands.append((past_t + [e] + ts, past_l + [kl[s]] + ls))
    else:  # ramp i = (s - 1) // 2 from (kt[s], kl[s]) to (kt[s + 1], kl[s + 1])
        i = (s - 1) // 2
        rate = (kl[s + 1] - kl[s]) / (kt[s + 1] - kt[s])
        d_lo, d_hi = _inside(*scen.ramp, eps)
        l_lo, l_hi = _inside(*scen.levels[i % n_lev], eps)
        d_lo = max(d_lo, t - kt[s])
        if rate != 0.0:  # the level kl[s] + rate d must be in [l_lo, l_hi]
            a, b = sorted(((l_lo - kl[s]) / rate, (l_hi - kl[s]) / rate))
            d_lo, d_hi = max(d_lo, a), min(d_hi, b)
        elif not (l_lo <= kl[s] <= l_hi):
            d_hi = -1.0
        if d_lo <= d_hi:
            for d in sorted({d_lo, d_hi}):
                lev = kl[s] + rate * d
                e = kt[s] + d
                h_lo, h_hi = _inside(*scen.hold, eps)
                for h in sorted({h_lo, h_hi}):
                    for ts, ls in _chains_(scen, e + h, lev, i + 1, t_end, eps):
                        cands.append((past_t + [e, e + h] + ts, past_l + [lev, lev] + ls))
    cands.append((list(kt), list(kl)))  # the episode itself
    return [(np.asarray(a), np.asarray(b)) for a, b in cands]
