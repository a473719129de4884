r"""Evaluation of controllers on fixed seeds, against the analytic flutter boundary.

Episode ``i`` of an evaluation with seed ``S`` is ``env.reset(seed=S + i)``: the same
scenario trace ``lambda(t), T_amb(t)`` and the same initial perturbation for every
controller (the observation groups a controller asks for do not change the draws), so
the numbers of two controllers on the same seeds are paired, and the same seed gives the
same numbers.

Metrics (per episode, then over episodes)
-----------------------------------------
Let ``t_k = k dt`` (``dt = control_dt``), ``k = 1 .. n`` the control instants after each
step, ``w_i(t)/h`` the deflection at sensor ``i`` and ``w_s,i/h`` its static value
``S q_s(T, lambda)`` at the same instant.

``A_k`` (amplitude about the static state)
    ``max_i max_t |w_i(t) - w_s,i| / h`` over the Newmark steps of control interval ``k``
    (the environment's ``info["motion_peak"]``; an interval holds two flutter periods, so
    ``A_k`` is the limit-cycle amplitude to the sampling of 20 steps a period).
flutter-free
    The episode was not terminated (structural limit ``|w|/h > amplitude_limit`` or a
    failed integration) **and** ``max_k A_k < amplitude_threshold`` (default ``0.1``) over
    ``t_k >= transient`` (default 0.5 s; the initial perturbation is 0.01 ``h``).
``mean_amplitude_over_h``
    Mean of ``A_k`` over ``t_k >= transient`` (time average); the evaluation reports the
    mean over episodes.
``max_amplitude_over_h``
    Largest ``A_k`` over ``t_k >= transient``; the evaluation reports the largest over
    episodes.
``heating_energy``
    ``integral (T - T_amb) dt`` in deg C s, by the rectangle rule on the control instants:
    ``sum_k (T(t_k) - T_amb(t_k)) dt`` (``T`` the panel/SMA temperature, ``T_amb`` the
    ambient one; proportional to the electric energy of a resistive heater holding the
    panel above ambient through a linear heat loss). Mean over episodes.
``time_beyond_lambda_cr``
    ``sum_k dt [lambda(t_k) > lambda_cr(T(t_k))]`` (s), with ``lambda_cr(T)`` the
    frequency-domain (FE, damped criterion) boundary of the cached table; instants where
    the table has no boundary (NaN) are counted in ``unknown_boundary_time``, not here.
    Mean over episodes.

Diagnostics: every episode carries its termination cause (``"truncated"``: ran to the
time limit, ``"amplitude_limit"``, ``"diverged"``: Newton not converged or non-finite,
from ``info["integration_status"]``) and the evaluation counts them; an episode that
diverged is reported as such and never counted flutter-free.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError

from .base import Controller, check_env_overrides
from .saved import AgentSpec, shipped_agents

__all__ = [
    "DEFAULT_EVAL_SEED",
    "EpisodeResult",
    "EvaluationResult",
    "FlutterCriteria",
    "controller_names",
    "evaluate",
    "make_env",
    "randomization_label",
    "resolve_controller",
    "run_episode",
]

#: Default first seed of evaluations (episodes ``seed, seed + 1, ...``): held out from
#: training, whose environments are reset with seeds ``0 .. n_envs - 1`` (+ offsets below
#: 1000) and then continue their own streams.
DEFAULT_EVAL_SEED = 1000


@dataclass(frozen=True)
class FlutterCriteria:
    """What counts as flutter-free.

    Attributes
    ----------
    amplitude_threshold : float
        Largest allowed sensor amplitude about the static state, in units of the
        thickness ``h`` (default 0.1).
    transient : float
        Initial time (s) not counted in the amplitude statistics (default 0.5).
    """

    amplitude_threshold: float = 0.1
    transient: float = 0.5

    def __post_init__(self):
        a = float(self.amplitude_threshold)
        if not (math.isfinite(a) and a > 0):
            raise SmahcInputError("amplitude_threshold", f"must be finite and > 0 (got {a})")
        t = float(self.transient)
        if not (math.isfinite(t) and t >= 0):
            raise SmahcInputError("transient", f"must be finite and >= 0 (got {t})")
        object.__setattr__(self, "amplitude_threshold", a)
        object.__setattr__(self, "transient", t)


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """One evaluated episode.

    Attributes
    ----------
    seed : int
    steps : int
        Control steps run.
    end : str
        ``"truncated"`` (time limit), ``"amplitude_limit"`` or ``"diverged"``.
    integration_status : str
        ``info["integration_status"]`` of the last step (``"ok"``, ...).
    flutter_free : bool
    max_amplitude_over_h, mean_amplitude_over_h : float
        Over ``t >= transient`` (NaN if the episode ended before it).
    heating_energy : float
        ``integral (T - T_amb) dt`` (deg C s).
    time_beyond_lambda_cr : float
        Time (s) with ``lambda > lambda_cr(T)``.
    unknown_boundary_time : float
        Time (s) where the table had no boundary at ``T``.
    total_reward : float
    oracle_heating_energy : float
        The oracle's heating of the same episode (:mod:`agents.oracle`; NaN if not solved).
    traces : dict or None
        Per-step arrays (shape (steps,)): ``t`` (s), ``T``, ``T_cmd``, ``T_amb`` (deg C),
        ``lambda``, ``lambda_cr``, ``amplitude`` (``A_k``), ``action``, ``reward``.
    drawn : dict or None
        With domain randomisation, the episode's draws (``V_s``, ``prestrain``,
        ``thermal_tau``, ``T_amb_offset``, from the reset's ``info``); else None.
    """

    seed: int
    steps: int
    end: str
    integration_status: str
    flutter_free: bool
    max_amplitude_over_h: float
    mean_amplitude_over_h: float
    heating_energy: float
    time_beyond_lambda_cr: float
    unknown_boundary_time: float
    total_reward: float
    traces: dict | None = None
    oracle_heating_energy: float = math.nan
    oracle_traces: dict | None = None
    drawn: dict | None = None

    @property
    def heating_over_oracle(self) -> float:
        """``heating_energy / oracle_heating_energy`` (NaN without the oracle or if it is 0)."""
        o = self.oracle_heating_energy
        return self.heating_energy / o if (math.isfinite(o) and o > 0) else math.nan

    def to_dict(self) -> dict:
        """JSON-able summary (without the traces)."""
        d = {k: getattr(self, k) for k in (
            "seed", "steps", "end", "integration_status", "flutter_free",
            "max_amplitude_over_h", "mean_amplitude_over_h", "heating_energy",
            "time_beyond_lambda_cr", "unknown_boundary_time", "total_reward",
            "oracle_heating_energy")}
        d["heating_over_oracle"] = self.heating_over_oracle
        if self.drawn is not None:
            d["drawn"] = dict(self.drawn)
        return d


#: resamples and seed of the bootstrap interval of :func:`ratio_statistics` (fixed: the
#: interval of the same ratios is the same in every run)
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_SEED = 20260101


def ratio_statistics(r, name: str) -> dict:
    """Mean of per-episode ratios with a 95 % interval that respects their sign.

    ``name``: the mean of the finite ratios ``r``; ``name_ci95``: the 95 % percentile
    bootstrap interval of that mean (:data:`BOOTSTRAP_RESAMPLES` resamples of the episodes
    with replacement, generator seeded with :data:`BOOTSTRAP_SEED`, so deterministic); it
    lies inside ``[min r, max r]``, so it is never negative for ratios ``>= 0`` (the normal
    interval ``mean -+ 1.96 s / sqrt(n)`` was, for a few spread-out ratios);
    ``name_range95``: the 2.5 and 97.5 percentiles of the ratios. NaN where there are too
    few ratios (the interval needs two).
    """
    r = np.asarray(r, dtype=float)
    r = r[np.isfinite(r)]
    out = {name: float(r.mean()) if r.size else math.nan,
           f"{name}_ci95": [math.nan, math.nan], f"{name}_range95": [math.nan, math.nan]}
    if r.size:
        out[f"{name}_range95"] = [float(np.percentile(r, 2.5)), float(np.percentile(r, 97.5))]
    if r.size > 1:
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        means = np.empty(BOOTSTRAP_RESAMPLES)
        for i0 in range(0, BOOTSTRAP_RESAMPLES, 500):  # blocks: memory <= 500 n indices
            n_b = min(500, BOOTSTRAP_RESAMPLES - i0)
            means[i0:i0 + n_b] = r[rng.integers(0, r.size, size=(n_b, r.size))].mean(axis=1)
        lo, hi = np.percentile(means, [2.5, 97.5])
        out[f"{name}_ci95"] = [float(lo), float(hi)]
    return out


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """A controller evaluated on episodes ``seed .. seed + episodes - 1``.

    Attributes
    ----------
    controller : str
    seed : int
    episodes : tuple of EpisodeResult
    criteria : FlutterCriteria
    env_kwargs : dict
        Environment keyword arguments used (with the controller's overrides).
    wall_time : float
        Seconds.
    rrd : dict or None
        :class:`smahc_env.viz.RecordingSummary` fields of the recorded first episode.
    """

    controller: str
    seed: int
    episodes: tuple
    criteria: FlutterCriteria
    env_kwargs: dict = field(default_factory=dict)
    wall_time: float = 0.0
    rrd: dict | None = None

    @property
    def n(self) -> int:
        return len(self.episodes)

    def _mean(self, name: str) -> float:
        v = np.array([getattr(e, name) for e in self.episodes], dtype=float)
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else math.nan

    @property
    def flutter_free_fraction(self) -> float:
        return float(np.mean([e.flutter_free for e in self.episodes])) if self.n else math.nan

    def oracle_statistics(self) -> dict:
        """Heating against the oracle and the flutter-free confidence interval.

        ``flutter_free_ci95``: Wilson score interval of the flutter-free fraction;
        ``heating_over_oracle``: mean over episodes of the per-episode ratio,
        ``heating_over_oracle_ci95``: the mean's 95 % percentile bootstrap interval
        (:func:`ratio_statistics`),
        ``heating_over_oracle_range95``: 2.5 and 97.5 percentiles of the ratios;
        ``heating_over_oracle_total``: total heating over the total oracle heating;
        ``oracle_heating_energy``: the oracle's mean heating (C s);
        ``oracle_feasible_fraction``: the episodes where the oracle found a trajectory that
        never exceeds ``lambda_cr`` (elsewhere no controller can: under domain
        randomisation a weak panel with a slow lag may meet an early climb; NaN without
        the oracle).
        """
        n = self.n
        k = sum(e.flutter_free for e in self.episodes)
        z = 1.959963984540054
        if n:
            p = k / n
            den = 1 + z * z / n
            mid = (p + z * z / (2 * n)) / den
            half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
            ci = [max(0.0, mid - half), min(1.0, mid + half)]
        else:
            ci = [math.nan, math.nan]
        r = np.array([e.heating_over_oracle for e in self.episodes], dtype=float)
        r = r[np.isfinite(r)]
        oh = np.array([e.oracle_heating_energy for e in self.episodes], dtype=float)
        h = np.array([e.heating_energy for e in self.episodes], dtype=float)
        ok = np.isfinite(oh)
        out = {"flutter_free_ci95": ci,
               "oracle_heating_energy": float(oh[ok].mean()) if ok.any() else math.nan,
               "oracle_feasible_fraction": float(ok.mean()) if (n and ok.any()) else math.nan,
               "heating_over_oracle_total": (float(h[ok].sum() / oh[ok].sum())
                                             if ok.any() and oh[ok].sum() > 0 else math.nan)}
        out.update(ratio_statistics(r, "heating_over_oracle"))
        return out

    def summary(self) -> dict:
        """The evaluation's JSON contract (see the module docstring for definitions)."""
        amax = [e.max_amplitude_over_h for e in self.episodes
                if not math.isnan(e.max_amplitude_over_h)]
        ends: dict[str, int] = {}
        for e in self.episodes:
            ends[e.end] = ends.get(e.end, 0) + 1
        return {
            "flutter_free_fraction": self.flutter_free_fraction,
            "mean_amplitude_over_h": self._mean("mean_amplitude_over_h"),
            "max_amplitude_over_h": float(max(amax)) if amax else math.nan,
            "heating_energy": self._mean("heating_energy"),
            "time_beyond_lambda_cr": self._mean("time_beyond_lambda_cr"),
            "episodes": self.n,
            "controller": self.controller,
            "seed": self.seed,
            "ends": ends,
            "unknown_boundary_time": self._mean("unknown_boundary_time"),
            "mean_reward": self._mean("total_reward"),
            "amplitude_threshold": self.criteria.amplitude_threshold,
            "transient": self.criteria.transient,
            "wall_time": self.wall_time,
            "randomization": randomization_label(self.env_kwargs),
            **self.oracle_statistics(),
        }

    def to_dict(self) -> dict:
        d = self.summary()
        d["per_episode"] = [e.to_dict() for e in self.episodes]
        if self.rrd is not None:
            d["rrd"] = self.rrd
        return d


def randomization_label(env_kwargs: Mapping | None) -> str | None:
    """The domain randomisation of ``env_kwargs``: its preset name (``"test"``, ...),
    ``"custom"`` for a mapping or an instance, None without."""
    r = (env_kwargs or {}).get("randomization")
    if r is None or r is False:
        return None
    return r if isinstance(r, str) else "custom"


# ----------------------------------------------------------------------------- env access
def make_env(env_kwargs: Mapping | None = None, overrides: Mapping | None = None):
    """A bare :class:`smahc_env.env.PanelFlutterEnv` (no Gymnasium wrappers).

    ``overrides`` (a controller's ``env_overrides``, observation keys only) are applied on
    top of ``env_kwargs``.
    """
    from smahc_env.env import PanelFlutterEnv

    kw = dict(env_kwargs or {})
    kw.update(check_env_overrides(overrides))
    return PanelFlutterEnv(**kw)


# ----------------------------------------------------------------------------- episodes
#: the reset info's randomised values (:meth:`smahc_env.batch.PanelBatch.drawn_info`)
_DRAWN_KEYS = ("V_s", "prestrain", "thermal_tau", "T_amb_offset")
_TRACE_KEYS = ("t", "T", "T_cmd", "T_amb", "lambda", "lambda_cr", "amplitude", "action",
               "reward")


def run_episode(env, controller: Controller, seed: int, *,
                criteria: FlutterCriteria | None = None, keep_traces: bool = False,
                oracle: bool = False) -> EpisodeResult:
    """Run one episode of ``controller`` on ``env`` from ``env.reset(seed=seed)``.

    Parameters
    ----------
    env : gymnasium.Env
        A ``PanelFlutterEnv``, possibly wrapped (e.g. by the rerun recorder).
    controller : Controller
    seed : int
    criteria : FlutterCriteria, optional
    keep_traces : bool
        Keep the per-step arrays (for plots).
    oracle : bool
        Solve the episode's oracle LP after the reset (``oracle_heating_energy``; with
        ``keep_traces`` also ``oracle_traces``: ``t``, ``T``, ``T_cmd``, ``T_amb``).

    Returns
    -------
    EpisodeResult
    """
    crit = criteria or FlutterCriteria()
    dt = float(env.unwrapped.params.control_dt)
    obs, info = env.reset(seed=int(seed))
    drawn = {k: float(info[k]) for k in _DRAWN_KEYS} if _DRAWN_KEYS[0] in info else None
    oracle_heat = math.nan
    oracle_tr = None
    if oracle:
        from .oracle import episode_problem, solve_oracle

        prob = episode_problem(env)
        ores = solve_oracle(prob)
        if ores.feasible:
            oracle_heat = ores.played_heating_energy
        if keep_traces:
            oracle_tr = {"t": dt * np.arange(1, prob.n + 1), "T": ores.T[1:],
                         "T_cmd": ores.T_cmd, "T_amb": prob.T_amb[1:]}
    controller.reset(int(seed), info)
    rec: dict[str, list] = {k: [] for k in _TRACE_KEYS} if keep_traces else {}
    amps: list[float] = []
    heat = beyond = unknown = total = 0.0
    steps = 0
    term = False
    while True:
        a = controller.act(obs, info)
        obs, r, term, trunc, info = env.step(a)
        steps += 1
        total += float(r)
        t = float(info["time"])
        A = float(info["motion_peak"])  # sensor |w - w_s|/h, peak over the interval
        if not math.isfinite(A):
            A = math.inf
        if t >= crit.transient - 1e-9 * dt:
            amps.append(A)
        T, Ta, lam, lcr = float(info["T"]), float(info["T_amb"]), float(info["lambda"]), \
            float(info["lambda_cr"])
        heat += (T - Ta) * dt
        if math.isnan(lcr):
            unknown += dt
        elif lam > lcr:
            beyond += dt
        if keep_traces:
            for k, v in (("t", t), ("T", T), ("T_cmd", info["T_cmd"]), ("T_amb", Ta),
                         ("lambda", lam), ("lambda_cr", lcr), ("amplitude", A),
                         ("action", float(np.asarray(a).reshape(-1)[0])), ("reward", float(r))):
                rec[k].append(float(v))
        if term or trunc:
            break
    status = str(info.get("integration_status", "ok"))
    end = ("diverged" if status != "ok" else "amplitude_limit") if term else "truncated"
    amax = float(max(amps)) if amps else math.nan
    amean = float(np.mean(amps)) if amps else math.nan
    free = (not term) and bool(amps) and amax < crit.amplitude_threshold
    traces = {k: np.array(v) for k, v in rec.items()} if keep_traces else None
    return EpisodeResult(seed=int(seed), steps=steps, end=end, integration_status=status,
                         flutter_free=bool(free), max_amplitude_over_h=amax,
                         mean_amplitude_over_h=amean, heating_energy=heat,
                         time_beyond_lambda_cr=beyond, unknown_boundary_time=unknown,
                         total_reward=total, traces=traces, oracle_heating_energy=oracle_heat,
                         oracle_traces=oracle_tr, drawn=drawn)


# ----------------------------------------------------------------------------- controllers
def controller_names() -> tuple[str, ...]:
    """Names accepted by :func:`resolve_controller` (shipped agents only when present)."""
    from .baselines import BASELINES

    return tuple(BASELINES) + tuple(shipped_agents())


def resolve_controller(spec):
    """``(factory, overrides, name)`` for a controller name, an agent path or a controller.

    Parameters
    ----------
    spec : str or Path or Controller or callable
        A baseline name (``none``, ``max``, ``scheduled``, ``scheduled-standby``,
        ``feedback``), a shipped agent
        (``ppo-default``, ``sac-default``), a trained agent (a directory written by
        ``smahc train``, or its ``agent.json`` / model ``.zip``), a controller object, or
        a factory ``env -> Controller`` (its ``env_overrides`` / ``name`` attributes read
        if present).

    Returns
    -------
    factory : callable
        ``env -> Controller`` (model-based controllers read the env's table and lag).
    overrides : dict
        The controller's ``env_overrides``.
    name : str
    """
    from .baselines import BASELINES, make_baseline

    if not isinstance(spec, str | Path):
        over = check_env_overrides(getattr(spec, "env_overrides", {}))
        name = str(getattr(spec, "name", getattr(spec, "__name__", type(spec).__name__)))
        if isinstance(spec, Controller) and not isinstance(spec, type):
            return (lambda env: spec), over, name
        if callable(spec):  # a factory env -> Controller (e.g. a class)
            return spec, over, name
        raise SmahcInputError("controller", f"expected a name, a path, a Controller or a "
                              f"factory (got {type(spec).__name__})")
    s = str(spec)
    if s in BASELINES:
        return (lambda env: make_baseline(s, env)), {}, s
    agent = AgentSpec.locate(s)
    return agent.controller, check_env_overrides(agent.env_overrides), agent.name


def evaluate(controller, *, episodes: int = 20, seed: int = DEFAULT_EVAL_SEED,
             env_kwargs: Mapping | None = None, criteria: FlutterCriteria | None = None,
             rrd=None, keep_traces: bool = False, progress: bool = False,
             env_id: str | None = None, oracle: bool = True) -> EvaluationResult:
    """Evaluate a controller on episodes ``seed, seed + 1, ..., seed + episodes - 1``.

    Parameters
    ----------
    controller : str or Path or Controller
        See :func:`resolve_controller`.
    episodes : int
        >= 1.
    seed : int
        First seed.
    env_kwargs : Mapping, optional
        Environment keyword arguments (default: the benchmark's default environment).
    criteria : FlutterCriteria, optional
    rrd : str or Path or PanelRecorder, optional
        Record the first episode to this ``.rrd`` file
        (:class:`smahc_env.viz.gym_wrapper.RerunRecorderWrapper`), or into this
        :meth:`smahc_env.viz.PanelRecorder.child` (as :func:`agents.benchmark.benchmark` does).
    keep_traces : bool
        Keep per-step traces in every :class:`EpisodeResult`.
    progress : bool
        tqdm bar over episodes (stderr).
    env_id : str, optional
        Environment version (default ``smahc/PanelFlutter-v1``, :data:`smahc_env.
        DEFAULT_ENV_ID`); ``env_kwargs`` apply on top of its keyword arguments.
    oracle : bool
        Solve the oracle LP of every episode (:mod:`agents.oracle`, tens of ms each) for
        ``heating_over_oracle``.

    Returns
    -------
    EvaluationResult
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise SmahcInputError("episodes", f"must be an integer >= 1 (got {episodes!r})")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise SmahcInputError("seed", f"must be an integer >= 0 (got {seed!r})")
    from smahc_env import env_version_kwargs

    crit = criteria or FlutterCriteria()
    factory, overrides, name = resolve_controller(controller)
    kw = env_version_kwargs(env_id, env_kwargs)
    t0 = time.perf_counter()
    env = make_env(kw, overrides)
    T_ep = env.unwrapped.params.episode_steps * env.unwrapped.params.control_dt
    if crit.transient >= T_ep:
        env.close()
        raise SmahcInputError("transient", f"must be shorter than the episode ({crit.transient:g}"
                              f" s >= episode_time {T_ep:g} s)")
    ctrl = factory(env)
    results = []
    rrd_summary = None
    it = range(int(episodes))
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"evaluate {name}", unit="ep", leave=False)
    try:
        for i in it:
            s = int(seed) + i
            if i == 0 and rrd is not None:
                from smahc_env.viz.gym_wrapper import RerunRecorderWrapper

                wrapped = RerunRecorderWrapper(env, rrd, application_id="smahc-evaluate")
                try:
                    results.append(run_episode(wrapped, ctrl, s, criteria=crit,
                                               keep_traces=keep_traces, oracle=oracle))
                except BaseException:
                    wrapped.abort()
                    raise
                summ = wrapped.finish()
                rrd_summary = {"path": summ.path, "status": summ.status,
                               "n_mesh_frames": summ.n_mesh_frames,
                               "entity_paths": list(summ.entity_paths),
                               "size_bytes": summ.size_bytes}
            else:
                results.append(run_episode(env, ctrl, s, criteria=crit, keep_traces=keep_traces,
                                           oracle=oracle))
    finally:
        env.close()
    kw.update(overrides)
    return EvaluationResult(controller=name, seed=int(seed), episodes=tuple(results),
                            criteria=crit, env_kwargs=kw, wall_time=time.perf_counter() - t0,
                            rrd=rrd_summary)

