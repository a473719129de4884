r"""The identifying floor: the member-robust floor narrowed by the estimated damping.

Under panel randomisation the floor (:class:`agents.floor.FloorController`) keeps the
pointwise least safety rule ``min_m lambda_s,m(T)`` over the family's members, since the
observations do not say which one flies. :class:`IdentifyingFloor` rules members out from
the sensors, and keeps the least rule of the members left.

The test
--------
Each member ``m`` predicts, at the observed ``(T, lambda)``, the decay rate ``a_m(T,
lambda)`` of its least-damped pole (the linearisation of :mod:`smahc_env.safety`,
:func:`agents.estimator.true_decay_rate`, tabulated by :func:`decay_table` on the
member's rule nodes times fractions of ``lambda_s,m(T)``, bilinear between them). The
estimator (:func:`smahc_env.observations.damping_estimator`, on the observation's sensor
components) gives ``hat alpha_k``, whose error against the true ``alpha`` was measured on
the held-out members (docs/benchmark.md, section 12) to have the standard deviation
``sigma`` and an autocorrelation such that the mean of ``n`` consecutive errors has the
standard deviation ``sigma sqrt(tau_c / n)`` (``tau_c`` in instants). Member ``m`` is
ruled out (for the rest of the episode: the member does not change) when, after at least
``n_min`` instants,

.. math:: \bar e_m = \frac1n \sum_k (\hat\alpha_k - a_m(\underline T_k, \lambda_k))
          > z\, \sigma \sqrt{\tau_c / n}:

the panel is more damped than ``m`` would be, by ``z`` standard deviations of the mean
(``a_m`` taken at the lower temperature estimate and clamped to its table's range; the
fraction of the rule clamped at 1 beyond it, which overstates ``a_m`` and makes the test
conservative). A member whose boundary is the least where the panel flies is the one at
risk; ruling it out lifts the boundary. The members left are never empty (a test that
would rule them all out rules none). Its guarantee is statistical, at the level ``z``
(one-sided, about ``3e-5`` per member and look at ``z = 4``), not the floor's: the price
of the heating it saves, measured on the held-out seeds.

:class:`MemberKnownFloor` is the reference of what identification can gain at most: the
floor with the episode's own member's rule (it reads the environment's
:attr:`~smahc_env.env.PanelFlutterEnv.safety_table`, which an agent may not), still robust
to the lag.
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import SmahcInputError

from .floor import FloorController, robust_boundary

__all__ = ["ALPHA_ERROR", "IdentifyingFloor", "MemberKnownFloor", "decay_table"]

#: the estimator's error measured on 24 held-out episodes (docs/benchmark.md, section 12):
#: standard deviation (1/s) and the correlation length of its running mean (instants)
ALPHA_ERROR = {"sigma": 7.27, "tau_c": 61.0}

#: fractions of ``lambda_s,m(T)`` of :func:`decay_table`
FRACTIONS = (0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 1.0)

_TABLES: dict = {}


def decay_table(physics, safety, T_range=None, fractions=FRACTIONS):
    """``(T, f, a)``: the decay rate ``a[i, j]`` (1/s) of the least-damped pole of the
    linearisation of ``physics`` at ``T[i]`` and ``lambda = f[j] lambda_s(T[i])``
    (:func:`agents.estimator.true_decay_rate`), on the rule's nodes within ``T_range``
    (deg C; default all of them); memoised per ``(physics, safety)``."""
    from .estimator import true_decay_rate

    key = (id(physics), id(safety), None if T_range is None else tuple(T_range),
           tuple(fractions))
    hit = _TABLES.get(key)
    if hit is not None and hit[0] is physics and hit[1] is safety:
        return hit[2]
    T = np.asarray(safety.T, dtype=float)
    ls = np.asarray(safety.lambda_s, dtype=float)
    keep = np.isfinite(ls) & (ls > 0)
    if T_range is not None:
        keep &= (T >= T_range[0] - 1.0) & (T <= T_range[1] + 1.0)
    T, ls = T[keep], ls[keep]
    f = np.asarray(fractions, dtype=float)
    a = np.array([[true_decay_rate(physics, t, fj * lj) for fj in f] for t, lj in zip(T, ls,
                                                                                      strict=True)])
    out = (T, f, a)
    _TABLES[key] = (physics, safety, out)
    return out


def _interp2(T, f, a, t, fr) -> float:
    t = min(max(t, T[0]), T[-1])
    fr = min(max(fr, f[0]), f[-1])
    i = min(max(int(np.searchsorted(T, t)) - 1, 0), T.size - 2) if T.size > 1 else 0
    j = min(max(int(np.searchsorted(f, fr)) - 1, 0), f.size - 2)
    s = 0.0 if T.size == 1 else (t - T[i]) / (T[i + 1] - T[i])
    r = (fr - f[j]) / (f[j + 1] - f[j])
    if T.size == 1:
        return float((1 - r) * a[0, j] + r * a[0, j + 1])
    return float((1 - s) * ((1 - r) * a[i, j] + r * a[i, j + 1])
                 + s * ((1 - r) * a[i + 1, j] + r * a[i + 1, j + 1]))


class IdentifyingFloor(FloorController):
    """The floor with the boundary of the members the estimated damping has not ruled out.

    Parameters
    ----------
    members : sequence of (SafetyTable, PanelPhysics)
        The family's rules and panels (what an agent may know: the family, not the member).
    n_sensors : int
        Sensors of the observation (its first ``2 n_s`` components feed the estimator).
    z : float
        Level of the test (module docstring), > 0.
    n_min : int
        Instants of estimates before any member is ruled out.
    sigma, tau_c : float
        The estimator's error model (default :data:`ALPHA_ERROR`).
    T_range : (float, float), optional
        Temperatures (deg C) of the decay tables (default: the rule's nodes).
    fractions : sequence of float
        Fractions of ``lambda_s`` of the decay tables (:func:`decay_table`).
    **kwargs
        :class:`FloorController`'s (``scenario``, ``T_max``, ``control_dt``, ``tau``, ...).
    """

    def __init__(self, members, n_sensors: int, *, z: float = 4.0, n_min: int = 100,
                 sigma: float | None = None, tau_c: float | None = None, T_range=None,
                 fractions=FRACTIONS, name: str = "floor-identifying", **kwargs):
        from smahc_env.observations import damping_estimator

        members = list(members)
        if not members:
            raise SmahcInputError("members", "needs at least one member")
        if not (math.isfinite(float(z)) and float(z) > 0):
            raise SmahcInputError("z", f"must be finite and > 0 (got {z})")
        self.tables = [m[0] for m in members]
        self.z = float(z)
        self.n_min = int(n_min)
        self.sigma = float(ALPHA_ERROR["sigma"] if sigma is None else sigma)
        self.tau_c = float(ALPHA_ERROR["tau_c"] if tau_c is None else tau_c)
        self.decay = [decay_table(ph, st, T_range, fractions) for st, ph in members]
        self._robust = robust_boundary(self.tables)
        self.estimator = damping_estimator(int(n_sensors), float(kwargs["control_dt"]))
        self.ns = int(n_sensors)
        super().__init__(*self._robust, name=name, **kwargs)

    @classmethod
    def from_env(cls, env, **kwargs) -> IdentifyingFloor:
        """Bound to ``env`` (its family's members; :meth:`FloorController.from_env`'s
        lag range, noise and scenario)."""
        base = env.unwrapped
        core = base.core
        tables = core.member_safety_tables()
        if core.family is None:
            phys = [core.nominal_physics]
        else:
            phys = [m.physics for m in core.family]
        p = base.params
        rng = getattr(core.scenario, "T_amb_range", None)
        T_range = None if rng is None else (float(rng[0]) - 5.0, float(p.T_max))
        proto = FloorController.from_env(env)
        return cls(list(zip(tables, phys, strict=True)), core.spec.n_sensors,
                   scenario=proto.scenario, T_max=proto.T_max, control_dt=proto.dt,
                   tau=(proto.dt / -math.log(proto.e_fast), proto.tau_slow),
                   lambda_ref=proto.lambda_ref, noise_T=proto.noise_T, T_range=T_range,
                   **kwargs)

    def reset(self, seed=None, info=None) -> None:
        if hasattr(self, "_robust"):
            self.T_grid, self.lam_grid = self._robust
            self.admissible = [True] * len(self.tables)
            self._sum = np.zeros(len(self.tables))
            self._n = 0
            self.estimator.reset()
            self.ruled_out_at = [math.nan] * len(self.tables)
        super().reset(seed, info)

    def observe(self, obs) -> None:
        """Feed the estimator this instant's observation (its sensor components)."""
        self.estimator.update(np.asarray(obs, dtype=float)[: 2 * self.ns])

    def _identify(self, info) -> None:
        est = self.estimator.last
        if not est.ready:
            return
        lam = float(info["lambda"])
        T = float(info.get("T_measured", info["T"])) - 5.0 * self.noise_T
        self._n += 1
        for m, (Tg, f, a) in enumerate(self.decay):
            ls = self.tables[m].at(min(max(T, Tg[0]), Tg[-1]))
            fr = lam / ls if (math.isfinite(ls) and ls > 0) else 1.0
            self._sum[m] += est.alpha - _interp2(Tg, f, a, T, min(fr, 1.0))
        if self._n < self.n_min:
            return
        thr = self.z * self.sigma * math.sqrt(self.tau_c / self._n)
        out = [ok and (self._sum[m] / self._n > thr) for m, ok in enumerate(self.admissible)]
        left = [ok and not o for ok, o in zip(self.admissible, out, strict=True)]
        if any(out) and any(left):
            t = self._k * self.dt
            for m, o in enumerate(out):
                if o:
                    self.ruled_out_at[m] = t
            self.admissible = left
            self.T_grid, self.lam_grid = robust_boundary(
                [tb for tb, ok in zip(self.tables, left, strict=True) if ok])

    def command(self, info) -> float:
        self._identify(info)
        return super().command(info)

    def act(self, obs, info) -> np.ndarray:
        self.observe(obs)
        return super().act(obs, info)


class MemberKnownFloor(FloorController):
    """The floor with the episode's own member's rule (a reference, not a causal controller
    an agent can be: it reads the environment's :attr:`safety_table` at each reset)."""

    def __init__(self, env, name: str = "floor-member-known", **kwargs):
        self._env = env.unwrapped
        proto = FloorController.from_env(env, **kwargs)
        st = self._env.nominal_safety_table
        super().__init__(st.T, st.lambda_s, scenario=proto.scenario, T_max=proto.T_max,
                         control_dt=proto.dt,
                         tau=(proto.dt / -math.log(proto.e_fast), proto.tau_slow),
                         lambda_ref=proto.lambda_ref, noise_T=proto.noise_T, name=name)

    def reset(self, seed=None, info=None) -> None:
        if hasattr(self, "_env"):
            st = self._env.safety_table
            self.T_grid = np.asarray(st.T, dtype=float)
            self.lam_grid = np.asarray(st.lambda_s, dtype=float)
        super().reset(seed, info)
