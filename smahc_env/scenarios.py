r"""Flight scenarios: the dynamic pressure ``lambda(t)`` and the ambient temperature ``T_amb(t)``.

A scenario draws one :class:`ScenarioTrace` per episode from the environment's own
seeded generator (``env.np_random``): the values of ``lambda`` and ``T_amb`` at the control
instants ``t_k = k * control_dt``, ``k = 0 .. n``. Over the control interval
``[t_k, t_k+1]`` the environment holds the average of the two ends (exact for a profile
linear over the interval: zero-order hold of the interval mean).

Units: ``lambda`` is nondimensional (``2 q a^3 / (beta D110)``); a scenario with
``relative=True`` gives it in units of the environment's ``lambda_ref`` (by default the
unheated panel's flutter boundary). Temperatures are in deg C (absolute).

Kinds
-----
``constant``  :class:`ConstantScenario`: fixed ``lambda`` and ``T_amb``.
``ramp``      :class:`RampScenario`: linear from ``(lam0, T_amb0)`` at ``t0`` to
              ``(lam1, T_amb1)`` at ``t1``, held outside.
``random``    :class:`RandomPiecewiseScenario`: a cruise hold, then random ramps and
              holds; ``T_amb`` rises with ``lambda`` (aerodynamic heating).
``table``     :class:`TableScenario`: a user table ``(t, lambda, T_amb)``, linear.
``default``   :data:`DEFAULT_SCENARIO`, the benchmark's (a ``random`` one).

The default scenario (why these numbers)
----------------------------------------
Clamped flat SMAHC plate, damped boundary (8 x 8 FE, formulation sec. 6): ``lambda_cr``
is 547 at ``T = 21 C``, 638 at 26 C, 755 at 31 C, 935 at 41 C and about 1017 at
51-56 C, then falls. After a cruise of 1-1.8 s at 0.5-0.9 ``lambda_ref`` (the unheated
boundary), ``lambda`` ramps (0.3-1 s) alternately up to a climb level in
``[1.15, 1.6]`` and down to a descent level in ``[0.5, 1.0]``, holding 0.3-1 s at each;
``T_amb`` rises linearly from 21 C to 28 C with ``lambda`` over ``[0.5, 1.6]``. Then

* no heating flutters whenever ``lambda`` exceeds about 1.13 ``lambda_ref`` (``T_amb``
  alone raises the boundary that far at those levels): every climb does;
* full heating (``T_max = 55 C``: boundary about 1.86 ``lambda_ref``) is stable at every
  level once the panel is warm, and the cruise leaves the time to warm it;
* the least sufficient temperature runs from ``T_amb`` (descents) to about 38 C
  (``lambda = 1.6 lambda_ref``), and the 2 s thermal lag means heating must start a
  second or more before a climb.

Measured (8 x 8, 40 episodes): no heating flutters in 37, full heating in none, a
constant half command in 5.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from solver.errors import SmahcInputError, real_number

__all__ = [
    "DEFAULT_SCENARIO",
    "ConstantScenario",
    "RampScenario",
    "RandomPiecewiseScenario",
    "Scenario",
    "ScenarioTrace",
    "TableScenario",
    "make_scenario",
]


def _f(name: str, v, *, positive=False, nonnegative=False) -> float:
    return real_number(name, v, positive=positive, nonnegative=nonnegative)


def _range(name: str, v, *, positive=False, nonnegative=False) -> tuple[float, float]:
    try:
        lo, hi = v
    except (TypeError, ValueError):
        raise SmahcInputError(name, f"must be a (low, high) pair (got {v!r})") from None
    lo = _f(name, lo, positive=positive, nonnegative=nonnegative)
    hi = _f(name, hi, positive=positive, nonnegative=nonnegative)
    if hi < lo:
        raise SmahcInputError(name, f"high < low ({hi:g} < {lo:g})")
    return lo, hi


@dataclass(frozen=True, eq=False)
class ScenarioTrace:
    """One episode's ``lambda`` and ``T_amb`` at the control instants (arrays read-only).

    Attributes
    ----------
    t : ndarray, shape (n + 1,)
        Control instants ``k * control_dt`` (s).
    lam : ndarray, shape (n + 1,)
        Absolute nondimensional dynamic pressure at ``t`` (>= 0).
    T_amb : ndarray, shape (n + 1,)
        Ambient temperature at ``t`` (deg C).
    """

    t: np.ndarray
    lam: np.ndarray
    T_amb: np.ndarray

    def __post_init__(self):
        for name in ("t", "lam", "T_amb"):
            a = np.array(getattr(self, name), dtype=np.float64).ravel()
            if not np.all(np.isfinite(a)):
                raise SmahcInputError(f"scenario.{name}", "must be finite")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not (self.t.size == self.lam.size == self.T_amb.size) or self.t.size < 2:
            raise SmahcInputError("scenario", "t, lam and T_amb need the same length >= 2")
        if np.any(self.lam < 0):
            raise SmahcInputError("scenario.lam", "must be >= 0")

    @property
    def n_steps(self) -> int:
        return int(self.t.size - 1)

    def held(self) -> tuple[np.ndarray, np.ndarray]:
        """Interval-mean ``(lambda, T_amb)`` held over each control interval, shape (n,)."""
        return 0.5 * (self.lam[1:] + self.lam[:-1]), 0.5 * (self.T_amb[1:] + self.T_amb[:-1])


class Scenario:
    """Base class: :meth:`sample` one episode; :meth:`T_amb_bounds` for the flutter table."""

    kind = "base"
    relative = True

    def sample(self, rng: np.random.Generator, n_steps: int, control_dt: float,
               lambda_ref: float) -> ScenarioTrace:  # pragma: no cover - abstract
        """Draw the trace of one episode (``n_steps`` control intervals)."""
        raise NotImplementedError

    def T_amb_bounds(self) -> tuple[float, float]:  # pragma: no cover - abstract
        """Lowest and highest ambient temperature the scenario can produce (deg C)."""
        raise NotImplementedError

    def _scale(self, lambda_ref: float) -> float:
        return float(lambda_ref) if self.relative else 1.0

    @staticmethod
    def _times(n_steps: int, control_dt: float) -> np.ndarray:
        return control_dt * np.arange(n_steps + 1, dtype=np.float64)


@dataclass(frozen=True)
class ConstantScenario(Scenario):
    """Constant ``lambda`` and ``T_amb``.

    Attributes
    ----------
    lam : float
        Dynamic pressure (times ``lambda_ref`` when ``relative``), >= 0.
    T_amb : float
        Ambient temperature (deg C).
    relative : bool
    """

    lam: float = 1.0
    T_amb: float = 21.0
    relative: bool = True
    kind = "constant"

    def __post_init__(self):
        object.__setattr__(self, "lam", _f("scenario.lam", self.lam, nonnegative=True))
        object.__setattr__(self, "T_amb", _f("scenario.T_amb", self.T_amb))
        object.__setattr__(self, "relative", bool(self.relative))

    def sample(self, rng, n_steps, control_dt, lambda_ref):
        t = self._times(n_steps, control_dt)
        return ScenarioTrace(t, np.full(t.size, self.lam * self._scale(lambda_ref)),
                             np.full(t.size, self.T_amb))

    def T_amb_bounds(self):
        return self.T_amb, self.T_amb


@dataclass(frozen=True)
class RampScenario(Scenario):
    """Linear ramp of ``lambda`` and ``T_amb`` between ``t0`` and ``t1`` (held outside).

    Attributes
    ----------
    lam0, lam1 : float
        Dynamic pressure before ``t0`` and after ``t1`` (times ``lambda_ref`` if relative).
    t0, t1 : float
        Ramp start and end (s), ``t1 >= t0 >= 0``.
    T_amb0, T_amb1 : float
        Ambient temperature before and after (deg C).
    relative : bool
    """

    lam0: float = 0.6
    lam1: float = 1.5
    t0: float = 1.0
    t1: float = 2.0
    T_amb0: float = 21.0
    T_amb1: float = 28.0
    relative: bool = True
    kind = "ramp"

    def __post_init__(self):
        for name in ("lam0", "lam1"):
            object.__setattr__(self, name, _f(f"scenario.{name}", getattr(self, name),
                                              nonnegative=True))
        for name in ("t0", "t1"):
            object.__setattr__(self, name, _f(f"scenario.{name}", getattr(self, name),
                                              nonnegative=True))
        if self.t1 < self.t0:
            raise SmahcInputError("scenario.t1", f"must be >= t0 (got {self.t1:g} < {self.t0:g})")
        for name in ("T_amb0", "T_amb1"):
            object.__setattr__(self, name, _f(f"scenario.{name}", getattr(self, name)))
        object.__setattr__(self, "relative", bool(self.relative))

    def sample(self, rng, n_steps, control_dt, lambda_ref):
        t = self._times(n_steps, control_dt)
        if self.t1 > self.t0:
            s = np.clip((t - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        else:
            s = (t >= self.t0).astype(float)
        lam = (self.lam0 + (self.lam1 - self.lam0) * s) * self._scale(lambda_ref)
        return ScenarioTrace(t, lam, self.T_amb0 + (self.T_amb1 - self.T_amb0) * s)

    def T_amb_bounds(self):
        return min(self.T_amb0, self.T_amb1), max(self.T_amb0, self.T_amb1)


def _ranges(name: str, v) -> tuple:
    """One ``(lo, hi)`` pair or a sequence of them -> tuple of pairs."""
    try:
        first = v[0]
    except (TypeError, IndexError, KeyError):
        raise SmahcInputError(name, f"must be a (low, high) pair or a sequence of pairs "
                              f"(got {v!r})") from None
    if isinstance(first, int | float) and not isinstance(first, bool):
        return (_range(name, v, nonnegative=True),)
    out = tuple(_range(name, r, nonnegative=True) for r in v)
    if not out:
        raise SmahcInputError(name, "needs at least one (low, high) pair")
    return out


@dataclass(frozen=True)
class RandomPiecewiseScenario(Scenario):
    """Cruise, then random ramps and holds; ``T_amb`` rises linearly with ``lambda``.

    The profile is piecewise linear through knots: ``lambda`` starts at a level drawn
    in ``start`` and holds for a time drawn in ``first_hold``; then, until the episode
    ends, a ramp (duration in ``ramp``) to a level drawn in the next range of ``levels``
    (cycled: by default a climb to ``[1.0, 1.6]``, then a descent to ``[0.5, 1.0]``, ...)
    and a hold (duration in ``hold``). All draws are uniform, from the generator passed
    to :meth:`sample`, in a fixed order (deterministic for a seeded generator).

    ``T_amb = T_amb_range[0] + (T_amb_range[1] - T_amb_range[0]) * s`` with
    ``s = clip((lam - lam_lo) / (lam_hi - lam_lo), 0, 1)`` over the lowest and highest
    level of ``start`` and ``levels`` (aerodynamic heating rises with dynamic pressure).

    Attributes
    ----------
    levels : (float, float) or sequence of them
        Ranges of the successive ramp levels (times ``lambda_ref`` if relative).
    start : (float, float)
        Range of the initial (cruise) level.
    first_hold, hold, ramp : (float, float)
        Duration ranges (s).
    T_amb_range : (float, float)
        Ambient temperature at the lowest and highest level (deg C).
    relative : bool
    """

    levels: tuple = ((1.15, 1.6), (0.5, 1.0))
    start: tuple = (0.5, 0.9)
    first_hold: tuple = (1.0, 1.8)
    hold: tuple = (0.3, 1.0)
    ramp: tuple = (0.3, 1.0)
    T_amb_range: tuple = (21.0, 28.0)
    relative: bool = True
    kind = "random"

    def __post_init__(self):
        object.__setattr__(self, "levels", _ranges("scenario.levels", self.levels))
        object.__setattr__(self, "start", _range("scenario.start", self.start, nonnegative=True))
        for name in ("first_hold", "hold", "ramp"):
            object.__setattr__(self, name, _range(f"scenario.{name}", getattr(self, name),
                                                  positive=True))
        object.__setattr__(self, "T_amb_range", _range("scenario.T_amb_range", self.T_amb_range))
        object.__setattr__(self, "relative", bool(self.relative))

    @property
    def level_bounds(self) -> tuple[float, float]:
        """Lowest and highest level of ``start`` and ``levels``."""
        lo = min([self.start[0]] + [r[0] for r in self.levels])
        hi = max([self.start[1]] + [r[1] for r in self.levels])
        return lo, hi

    def knots(self, rng: np.random.Generator, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Knot times (s) and levels (relative if ``relative``) covering ``[0, duration]``."""
        ts = [0.0]
        ls = [float(rng.uniform(*self.start))]
        t = float(rng.uniform(*self.first_hold))
        ts.append(t)
        ls.append(ls[0])
        i = 0
        while t < duration:
            t += float(rng.uniform(*self.ramp))
            level = float(rng.uniform(*self.levels[i % len(self.levels)]))
            i += 1
            ts.append(t)
            ls.append(level)
            t += float(rng.uniform(*self.hold))
            ts.append(t)
            ls.append(level)
        return np.array(ts), np.array(ls)

    def sample(self, rng, n_steps, control_dt, lambda_ref):
        t = self._times(n_steps, control_dt)
        kt, kl = self.knots(rng, float(t[-1]))
        rel = np.interp(t, kt, kl)
        return ScenarioTrace(t, rel * self._scale(lambda_ref), self.ambient(rel))

    def ambient(self, rel) -> np.ndarray:
        """``T_amb`` (deg C) at the levels ``rel`` (relative if ``relative``; the class
        docstring's rule, without any randomised offset)."""
        rel = np.asarray(rel, dtype=float)
        lo, hi = self.level_bounds
        s = np.clip((rel - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(rel)
        T_lo, T_hi = self.T_amb_range
        return T_lo + (T_hi - T_lo) * s

    def T_amb_bounds(self):
        return self.T_amb_range


@dataclass(frozen=True)
class TableScenario(Scenario):
    """A user table, linear between rows, held beyond the last (and before the first).

    Attributes
    ----------
    t : sequence of float
        Times (s), strictly increasing.
    lam : sequence of float
        Dynamic pressure at ``t`` (times ``lambda_ref`` if ``relative``), >= 0.
    T_amb : sequence of float
        Ambient temperature at ``t`` (deg C).
    relative : bool
        Default False (absolute ``lambda``).
    """

    t: tuple = (0.0, 1.0)
    lam: tuple = (500.0, 500.0)
    T_amb: tuple = (21.0, 21.0)
    relative: bool = False
    kind = "table"

    def __post_init__(self):
        vals = {}
        for name in ("t", "lam", "T_amb"):
            v = getattr(self, name)
            if isinstance(v, str) or not isinstance(v, Sequence | np.ndarray):
                raise SmahcInputError(f"scenario.{name}", "must be a sequence of numbers")
            vals[name] = tuple(_f(f"scenario.{name}", x) for x in v)
            object.__setattr__(self, name, vals[name])
        n = len(vals["t"])
        if n < 1 or len(vals["lam"]) != n or len(vals["T_amb"]) != n:
            raise SmahcInputError("scenario.t", "t, lam and T_amb need the same non-zero length")
        if any(b <= a for a, b in zip(vals["t"], vals["t"][1:], strict=False)):
            raise SmahcInputError("scenario.t", "must be strictly increasing")
        if any(x < 0 for x in vals["lam"]):
            raise SmahcInputError("scenario.lam", "must be >= 0")
        object.__setattr__(self, "relative", bool(self.relative))

    def sample(self, rng, n_steps, control_dt, lambda_ref):
        t = self._times(n_steps, control_dt)
        lam = np.interp(t, self.t, self.lam) * self._scale(lambda_ref)
        return ScenarioTrace(t, lam, np.interp(t, self.t, self.T_amb))

    def T_amb_bounds(self):
        return min(self.T_amb), max(self.T_amb)


#: The benchmark's default scenario (see the module docstring).
DEFAULT_SCENARIO = RandomPiecewiseScenario()

_KINDS = {"constant": ConstantScenario, "ramp": RampScenario, "random": RandomPiecewiseScenario,
          "table": TableScenario}


def make_scenario(spec) -> Scenario:
    """A scenario from a name, a mapping ``{"kind": name, **fields}`` or a scenario object.

    Raises
    ------
    SmahcInputError
        Unknown kind or field, or an invalid value (named).
    """
    if isinstance(spec, Scenario):
        return spec
    if spec is None or spec == "default":
        return DEFAULT_SCENARIO
    if isinstance(spec, str):
        cls = _KINDS.get(spec)
        if cls is None:
            raise SmahcInputError("scenario", f"unknown kind {spec!r}; choose from "
                                  f"{['default', *_KINDS]}")
        return cls()
    if isinstance(spec, Mapping):
        d = dict(spec)
        kind = d.pop("kind", None)
        cls = _KINDS.get(kind)
        if cls is None:
            raise SmahcInputError("scenario.kind", f"unknown kind {kind!r}; choose from "
                                  f"{list(_KINDS)}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise SmahcInputError(f"scenario.{unknown[0]}", f"unknown field of a {kind} "
                                  f"scenario; known: {sorted(names)}")
        return cls(**d)
    raise SmahcInputError("scenario", f"must be a name, a mapping or a Scenario (got {spec!r})")
