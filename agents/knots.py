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
:func:`agents.causal_bound.admissible_continuations` reads.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KnotTracker"]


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
