r"""The identifying floors: the member-robust floor narrowed by what the sensors reveal.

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
to the lag; :class:`KnownFloor` the same told any of the lag, the ambient offset and the
member.

:class:`AdaptiveFloor` identifies what the references are told: the lag and the offset
from the temperature channel (:class:`agents.thermal_id.LagIdentifier`, a likelihood
region over a grid) and, optionally, the member from the sensors' likelihood under each
member's linear model (:class:`agents.mmae.MemberIdentifier`, a Kalman filter per
member), and keeps the floor robust only over what is left.
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import SmahcInputError

from .floor import FloorController, robust_boundary

__all__ = ["ALPHA_ERROR", "IdentifyingFloor", "KnownFloor", "MemberKnownFloor", "decay_table"]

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


class KnownFloor(FloorController):
    """The floor told some of the episode's draws: a reference, not a causal controller an
    agent can be (it reads the environment at each reset).

    ``know`` is a subset of :data:`KNOWABLE`:

    * ``"lag"``: the episode's ``thermal_tau`` (``info`` at reset): the floor's observer of
      ``T`` and the exact lag instead of the preset's range;
    * ``"offset"``: the ``T_amb`` offset, i.e. the true ambient ``info["T_amb"]`` instead of
      ``T_amb_measured`` (the offset's running mean and the command's mapping are exact);
    * ``"member"``: the member's safety rule (:attr:`~smahc_env.env.PanelFlutterEnv.
      safety_table`) instead of the family's least.

    The temperature ``T`` stays the measured one (``T_measured``) in every case.

    Parameters
    ----------
    env : gymnasium.Env
    know : iterable of str
    name : str, optional
        Default ``"floor-known-<know joined by +>"``.
    **kwargs
        :meth:`FloorController.from_env`'s.
    """

    #: what a :class:`KnownFloor` may be told
    KNOWABLE = ("lag", "offset", "member")

    def __init__(self, env, know=("member",), name: str | None = None, **kwargs):
        know = tuple(know)
        bad = [k for k in know if k not in self.KNOWABLE]
        if bad or not know:
            raise SmahcInputError("know", f"must be a non-empty subset of {self.KNOWABLE} "
                                  f"(got {know!r})")
        self.know = frozenset(know)
        self._env = env.unwrapped
        proto = FloorController.from_env(env, **kwargs)
        self._tau_range = (proto.dt / -math.log(proto.e_fast), proto.tau_slow)
        kw = {k: v for k, v in kwargs.items() if k not in ("tau", "noise_T")}
        super().__init__(proto.T_grid, proto.lam_grid, scenario=proto.scenario,
                         T_max=proto.T_max, control_dt=proto.dt, tau=self._tau_range,
                         lambda_ref=proto.lambda_ref, noise_T=proto.noise_T,
                         name=name or "floor-known-" + "+".join(
                             k for k in self.KNOWABLE if k in self.know), **kw)
        self._robust = (proto.T_grid, proto.lam_grid)

    def reset(self, seed=None, info=None) -> None:
        if hasattr(self, "_robust"):  # not during the constructor
            if "member" in self.know:
                st = self._env.safety_table
                self.T_grid = np.asarray(st.T, dtype=float)
                self.lam_grid = np.asarray(st.lambda_s, dtype=float)
            if "lag" in self.know:
                if info is None or "thermal_tau" not in info:
                    raise SmahcInputError("info", "a floor told the lag needs the reset's info "
                                          "with 'thermal_tau' (a randomised episode)")
                tau = float(info["thermal_tau"])
                self.set_lag((tau, tau))
        super().reset(seed, info)

    def _told(self, info):
        if "offset" in self.know:
            return {**info, "T_amb_measured": float(info["T_amb"])}
        return info

    def command(self, info) -> float:
        return super().command(self._told(info))

    def act(self, obs, info) -> np.ndarray:
        return super().act(obs, self._told(info))


class MemberKnownFloor(KnownFloor):
    """The floor with the episode's own member's rule (a reference, not a causal controller
    an agent can be: it reads the environment's :attr:`safety_table` at each reset), still
    robust to the lag: ``KnownFloor(env, know=("member",))``."""

    def __init__(self, env, name: str = "floor-member-known", **kwargs):
        super().__init__(env, know=("member",), name=name, **kwargs)


class AdaptiveFloor(FloorController):
    r"""The floor robust only over the thermal lag and ambient offset the temperature channel
    still allows (:class:`agents.thermal_id.LagIdentifier`), and (``member_level``) over the
    members a multiple-model test on the sensors has not ruled out
    (:class:`agents.mmae.MemberIdentifier`).

    At each instant, after the identifier has taken the last interval's command and this
    instant's measurements, the confidence region ``Theta_k`` of ``(tau, d)`` gives

    * the lag range of the backward requirement and of the continuations (its projection),
    * for each ``theta`` of the region, the model's temperature ``T_k(theta)`` and its lag
      ``e(theta)``: the command fraction ``s`` is the least that brings every one of them
      to the next floor ``G_{k+1}`` through the environment's exact command rule,

      .. math:: s = \max_{\theta \in \Theta_k} \frac{G_{k+1} - e\,T_k(\theta) - (1 - e)
                \,T_{amb,k}(\theta)}{(1 - e)(T_{max} - T_{amb,k}(\theta))}, \quad
                T_{amb,k}(\theta) = a(\lambda_k) + d,

      clipped to ``[0, 1]`` (the action ``2 s - 1``),

    so it needs no margin on the measured ``T``: the region is its uncertainty. Its safety
    is statistical: the region's level (``lag_level``) and, with ``member_level``, the
    member test's.

    Parameters
    ----------
    T_grid, lam_grid : array_like
        The boundary while no member is ruled out (the family's least).
    tau_range, offset_range : (float, float)
        The preset's ranges of the lag (s) and the offset (deg C).
    lag_level : float
        ``p`` of the lag identifier's region.
    n_tau, n_offset : int
        Its grid.
    members : MemberIdentifier, optional
        The member test; None: member-robust.
    **kwargs
        :class:`FloorController`'s (``scenario``, ``T_max``, ``control_dt``, ``lambda_ref``,
        ``noise_T``, ...; ``tau`` is ``tau_range``).
    """

    def __init__(self, T_grid, lam_grid, *, tau_range, offset_range, lag_level: float = 1e-6,
                 n_tau: int = 121, n_offset: int = 121, members=None,
                 name: str = "floor-adaptive", **kwargs):
        from .thermal_id import LagIdentifier

        if kwargs.get("scenario") is None:
            raise SmahcInputError("scenario", "the adaptive floor needs a 'random' scenario "
                                  "(its ambient law)")
        noise = float(kwargs.get("noise_T", 0.0))
        if not noise > 0:
            raise SmahcInputError("noise_T", f"the lag identifier needs a temperature noise > 0 "
                                  f"(got {noise})")
        self.lag_id = LagIdentifier(tau_range, offset_range, T_max=kwargs["T_max"],
                                    control_dt=kwargs["control_dt"], noise_T=noise,
                                    level=lag_level, n_tau=n_tau, n_offset=n_offset)
        self.members = members
        self._robust = (np.asarray(T_grid, dtype=float), np.asarray(lam_grid, dtype=float))
        self._tau_range = tuple(tau_range)
        super().__init__(T_grid, lam_grid, tau=tau_range, name=name, **kwargs)

    @classmethod
    def from_env(cls, env, *, member_level: float | None = None, member_burn_in=None,
                 **kwargs) -> AdaptiveFloor:
        """Bound to ``env``: the member-robust boundary, the preset's lag and offset ranges,
        the temperature noise; with ``member_level`` the member test
        (:meth:`agents.mmae.MemberIdentifier.from_env`) at that level (and
        ``member_burn_in``, default the identifier's)."""
        base = env.unwrapped
        p = base.params
        rnd = p.randomization
        tau = rnd.thermal_tau if (rnd is not None and rnd.thermal_tau is not None) \
            else (p.thermal_tau, p.thermal_tau)
        off = rnd.T_amb_offset if (rnd is not None and rnd.T_amb_offset is not None) \
            else (0.0, 0.0)
        proto = FloorController.from_env(env)
        members = None
        if member_level is not None:
            from .mmae import MemberIdentifier

            mkw = {} if member_burn_in is None else {"burn_in": int(member_burn_in)}
            members = MemberIdentifier.from_env(env, level=member_level, **mkw)
            kwargs.setdefault("name", "floor-adaptive-member")
        kw = {"scenario": proto.scenario, "T_max": proto.T_max, "control_dt": proto.dt,
              "lambda_ref": proto.lambda_ref, "noise_T": proto.noise_T, **kwargs}
        return cls(proto.T_grid, proto.lam_grid, tau_range=tau, offset_range=off,
                   members=members, **kw)

    def reset(self, seed=None, info=None) -> None:
        if hasattr(self, "_robust"):
            self.T_grid, self.lam_grid = self._robust
            self.set_lag(self._tau_range)
            self._s = 1.0
            self._ta_meas = math.nan
            self._started = False
            self.lag_estimate = None
            if self.members is not None:
                self.members.reset()
        super().reset(seed, info)
        if info is not None and hasattr(self, "_robust"):
            self._start(info)

    def _ambient_law(self, info) -> float:
        return float(self.scenario.ambient(float(info["lambda"]) / self._scale()))

    def _start(self, info) -> None:
        self.lag_estimate = self.lag_id.reset(float(info["T_measured"]),
                                              float(info["T_amb_measured"]),
                                              self._ambient_law(info))
        self._started = True

    def command(self, info) -> float:
        if "T_measured" not in info or "T_amb_measured" not in info:
            raise SmahcInputError("info", "the adaptive floor needs the measured temperatures "
                                  "(T_measured, T_amb_measured: v1 with sensor noise)")
        if not self._started:
            self._start(info)
        elif self._k > 0:
            self.lag_estimate = self.lag_id.update(self._s, float(info["T_measured"]),
                                                   float(info["T_amb_measured"]),
                                                   self._ambient_law(info))
        if self.members is not None:
            self._narrow_members(info)
        self.set_lag(self.lag_estimate.tau_interval)
        self._ta_meas = float(info["T_amb_measured"])
        self._lam_rel = float(info["lambda"]) / self._scale()
        return super().command(info)

    def _narrow_members(self, info) -> None:
        changed = self.members.update_from_info(info, self.lag_estimate)
        if changed:
            from .floor import robust_boundary

            self.T_grid, self.lam_grid = robust_boundary(
                [tb for tb, ok in zip(self.members.tables, self.members.admissible,
                                      strict=True) if ok])

    def _estimate(self, T_meas: float, ta: float) -> float:
        return self.lag_estimate.T_low

    def _heat_fully(self) -> float:
        self._s = 1.0
        return super()._heat_fully()

    def _track(self, G: float, T: float, ta: float) -> float:
        tau, off, Tk, e = self.lag_id.members()
        a = float(self.scenario.ambient(self._lam_rel))
        tam = a + off
        span = self.T_max - tam
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (G - e * Tk - (1.0 - e) * tam) / ((1.0 - e) * span)
        s = np.where(span > 0, s, 0.0)
        self._s = min(max(float(np.max(s)), 0.0), 1.0)
        ta_m = self._ta_meas
        u = ta_m + self._s * (self.T_max - ta_m) if self.T_max > ta_m else ta_m
        self._u_prev = u
        return u

    def played(self, u: float) -> None:
        ta = self._ta_meas
        self._s = min(max((float(u) - ta) / (self.T_max - ta), 0.0), 1.0) \
            if self.T_max > ta else 0.0
        self._u_prev = float(u)

    def observe(self, obs) -> None:
        """Keep this instant's observation for the member test (call before
        :meth:`command`; :meth:`act` and :class:`agents.floor.Shield` do)."""
        if self.members is not None:
            self.members.observe(obs)

    def act(self, obs, info) -> np.ndarray:
        self.observe(obs)
        self.command(info)
        return np.array([2.0 * self._s - 1.0], dtype=np.float64)
