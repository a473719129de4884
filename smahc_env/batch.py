r"""The batched panel core: ``B`` panels of one configuration as arrays.

Contract
--------
:class:`PanelBatch` holds ``B`` independent panels of one configuration as arrays (laid
out as :mod:`smahc_env.layout` says), resets a panel from its generator
(:meth:`PanelBatch.reset_panel`) and advances them by one control interval with one
numba kernel, :func:`smahc_env.kernel._step` (called once, or for many panels in several
threads at once); it builds the info dicts and the observed (noisy) observations. The
single environment (:class:`smahc_env.env.PanelFlutterEnv`) is a batch of one, so both
environments run the same arithmetic per panel and give bit-identical results.
:func:`warm_kernels` compiles (or loads) the kernels on a small panel (``smahc compile``).

Why a module of its own: this is the Python wrapper of the kernel, the state both
environments share; the Gymnasium API around it (:mod:`smahc_env.env`,
:mod:`smahc_env.vector_env`) and the kernel's arithmetic (:mod:`smahc_env.kernel`) are
separate concerns.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from solver.errors import SmahcInputError, real_number
from solver.limits import MAX_ABS_DT
from solver.rom.integrator import run_chunks

from .family import panel_family
from .kernel import _COUNTER_AT, CHUNKS_PER_THREAD, _observe, _step, check_engine, work_sizes
from .layout import (
    _INFO_BATCH_KEYS,
    _REGIMES,
    _STATUS_OBJ,
    N_INFO,
    N_OUT,
    N_PAN,
    N_PRM,
    O_AMPLITUDE,
    O_LAM,
    O_LAMCR,
    O_MARGIN,
    O_STATIC,
    O_STATUS,
    O_T,
    O_TAMB,
    O_TCMD,
    P_K,
    PRM_CDT,
    PRM_DIST,
    PRM_H,
    PRM_LIMIT,
    PRM_MAXIT,
    PRM_MODE,
    PRM_MU,
    PRM_NEP,
    PRM_NS,
    PRM_NSUB,
    PRM_OFLAGS,
    PRM_OSCALES,
    PRM_PRED,
    PRM_QSCALE,
    PRM_RHO,
    PRM_SMAXIT,
    PRM_STOL,
    PRM_STOP,
    PRM_TAU,
    PRM_TMAX,
    PRM_TOL,
    PRM_TREF,
    PRM_WH,
    PRM_WM,
    PRM_WTERM,
    info_dict,
)
from .physics import load_physics

#: info keys of the randomised values of an episode (:meth:`PanelBatch.drawn_info`)
_DRAWN_KEYS = ("V_s", "prestrain", "thermal_tau", "T_amb_offset")
#: memo of the safety tables: ``(id(physics), rms, control_dt, episode_time) -> (physics,
#: SafetyTable)`` (the physics kept, so that its id is not reused)
_SAFETY: dict = {}

__all__ = [
    "PanelBatch",
    "WARM_UP_PARAMS",
    "warm_kernels",
]


class PanelBatch:
    """``B`` panels of one configuration as arrays, stepped by one kernel call.

    Parameters
    ----------
    params : EnvParams
    num_envs : int
    parallel : bool, optional
        Step the panels in several threads (default: when ``num_envs > 1``; at most
        ``numba.get_num_threads()``, see :meth:`step`).

    Attributes
    ----------
    X : ndarray, shape (B, 4, N)
        ``q, q', q'', q_s`` per panel.
    SC : ndarray, shape (B, 2 [+ N], n_ep + 1)
        Scenario ``lambda`` and ``T_amb`` at the control instants, then (``disturbance >
        0``) the velocity kick of each interval.
    pan : ndarray, shape (B, N_PAN)
        Temperature, step count, last command, flags, cached static-state key.
    out : ndarray, shape (B, N_OUT)
        Last step's reward, terms and diagnostics (see :data:`INFO_KEYS`).
    obs : ndarray, shape (B, dim), float32
        Last observation.
    """

    def __init__(self, params, num_envs: int, parallel: bool | None = None):
        from .observations import observation_spec
        from .scenarios import make_scenario

        check_engine()
        self.params = params
        self.num_envs = B = int(num_envs)
        if B < 1:
            raise SmahcInputError("num_envs", f"must be >= 1 (got {num_envs})")
        self.physics = ph = load_physics(params)
        #: the configuration's own panel (``physics`` is the episode's member's under panel
        #: randomisation with one panel)
        self.nominal_physics = ph
        self.rom = ph.rom
        # domain randomisation of the panel (smahc_env.family): one member per episode
        self.family = panel_family(params)
        self.scenario = make_scenario(params.scenario)
        self.T_ref = ph.T_ref
        if params.lambda_ref is not None:
            self.lambda_ref = float(params.lambda_ref)
        else:
            self.lambda_ref = float(ph.table.at_dT(0.0))
            if not (math.isfinite(self.lambda_ref) and self.lambda_ref > 0):
                raise SmahcInputError("lambda_ref", "the flutter table has no boundary at T_ref; "
                                      "give lambda_ref explicitly")
        if not params.T_max > self.T_ref:
            raise SmahcInputError("T_max", f"must exceed T_ref = {self.T_ref:g} C "
                                  f"(got {params.T_max:g})")
        g = ph.rom.dT_grid
        lo, hi = self.scenario.T_amb_bounds()
        if params.randomization is not None:
            hi += params.randomization.max_T_amb_offset
        for name, T in (("T_max", params.T_max), ("scenario T_amb", lo), ("scenario T_amb", hi),
                        ("T_init", params.T_init)):
            if T is not None and not (g[0] <= T - self.T_ref <= g[-1]):
                raise SmahcInputError(name, f"{T:g} C is outside the ROM's temperature range "
                                      f"[{self.T_ref + g[0]:g}, {self.T_ref + g[-1]:g}] C")
        self.spec = observation_spec(
            ph.rom, params.observation, params.sensors, T_ref=self.T_ref, T_max=params.T_max,
            lambda_ref=self.lambda_ref, velocity_scale=params.velocity_scale,
            obs_clip=params.obs_clip)
        n = ph.N
        self.n_episode = params.episode_steps
        self.W = np.ascontiguousarray(np.vstack([self.spec.S, ph.W_nodes]))
        self.parallel = (B > 1) if parallel is None else bool(parallel)
        self.X = np.zeros((B, 4, n))
        # exogenous inputs per control instant: lambda, T_amb, then the disturbance kicks
        kicks = params.disturbance > 0 or params.excitation is not None
        self.SC = np.zeros((B, 2 + (n if kicks else 0), self.n_episode + 1))
        # v1: the excitation's kick factor and the observation noise (drawn at reset)
        self._exc_L = None
        if params.excitation is not None:
            from .disturbance import excitation_factor

            self._exc_L = excitation_factor(ph.rom.w_nodes, ph.MA[0], params.excitation.rms)
        # the nominal panel's sensor map and kick factor (for its safety table)
        self._nominal_SL = (self.spec.S, self._exc_L)
        self.noise = None  # (B, n_episode + 1, dim) float32, added to the observations
        self._noise_std = None
        if params.sensor_noise is not None:
            self.noise = np.zeros((B, self.n_episode + 1, self.spec.dim), dtype=np.float32)
            self._noise_std = self._noise_scales(params.sensor_noise)
        self.pan = np.zeros((B, N_PAN))
        self.out = np.zeros((B, N_OUT))
        self.obs = np.zeros((B, self.spec.dim), dtype=np.float32)
        self.act = np.zeros(B)
        self.prm = self._kernel_params(params, ph)
        n_slots = int(numba.config.NUMBA_NUM_THREADS) if self.parallel else 1
        nf, ni = work_sizes(n, ph.Kstg.shape[1], ph.Kstg.shape[2], params.substeps,
                            max(self.spec.dim, self.spec.n_sensors))
        self._wf = np.zeros((n_slots, nf))
        self._wi = np.zeros((n_slots, ni), dtype=np.int64)
        self._counter = np.zeros(2 * _COUNTER_AT, dtype=np.int64)  # _step's chunk counter
        self._args = (self.X, self.SC, self.pan, self.out, self.obs, ph.T_grid, ph.K1g, ph.r0g,
                      ph.Kstg, ph.Kbg, ph.rom.K2, ph.rom.K3, ph.MA, ph.pq, self.W, ph.tab, self.prm,
                      self._wf, self._wi, self._counter)
        # the whole call of one thread advancing every panel in order (slot 0, one chunk):
        # the unthreaded step, and the single environment's (bound once, no tuple per step)
        self._kernel = _step
        self._serial_args = self._args + (0, B)
        self._Wn_q = ph.W_nodes
        # the episode's randomised values per panel: V_s, prestrain, thermal_tau, T_amb offset
        self.drawn = None
        self._members = None
        if params.randomization is not None:
            sma = ph.config.sma
            self.drawn = np.full((B, 4), math.nan)
            if sma is not None:
                self.drawn[:, 0] = sma.volume_fraction
                self.drawn[:, 1] = sma.prestrain
            self.drawn[:, 2] = params.thermal_tau
            self.drawn[:, 3] = 0.0
        if self.family is not None:
            self._members = [self._member_state(m) for m in self.family]
            self._member = -1
            #: member of each panel's episode
            self.lane_member = np.zeros(B, dtype=np.int64)
            if B > 1:  # every panel on its own member: the members' arrays stacked
                self._stack_members()

    def _stack_members(self) -> None:
        """The members' kernel arrays on a leading member axis, the argument tuple of
        :func:`smahc_env.kernel_members._step_members` (several panels, own members)."""
        from .kernel_members import _step_members

        st = [m[6] for m in self._members]  # each member's _step argument tuple

        def stack(i):
            return np.ascontiguousarray(np.stack([a[i] for a in st]))

        self._prm_members = np.stack([self.prm] * len(st))
        for j, (_, _, _, _, h, mu, _) in enumerate(self._members):
            self._prm_members[j, PRM_H] = h
            self._prm_members[j, PRM_MU] = mu
        self._args = (self.X, self.SC, self.pan, self.out, self.obs,
                      *(stack(i) for i in range(5, 16)), self._prm_members, self.lane_member,
                      self._wf, self._wi, self._counter)
        self._kernel = _step_members
        self._serial_args = self._args + (0, self.num_envs)

    def sync_params(self) -> None:
        """Copy ``prm`` (e.g. a changed ``PRM_NEP``) to the members' rows (keeping each
        member's ``h`` and ``mu/M``); nothing to do without a stacked family."""
        P = getattr(self, "_prm_members", None)
        if P is None:
            return
        for j in range(P.shape[0]):
            h, mu = P[j, PRM_H], P[j, PRM_MU]
            P[j] = self.prm
            P[j, PRM_H], P[j, PRM_MU] = h, mu

    def lane_physics(self, b: int):
        """The :class:`~smahc_env.physics.PanelPhysics` panel ``b``'s episode runs on."""
        if self.family is None:
            return self.physics
        return self.family[int(self.lane_member[b])].physics

    # ---- the safety rule (v1: the excited boundary, smahc_env.safety) ------------------
    def safety_table(self, b: int | None = 0):
        """The excited boundary ``lambda_s(T)`` (:func:`smahc_env.safety.excited_boundary`)
        of panel ``b``'s episode (its member's under panel randomisation; ``b = None``: the
        nominal panel's), memoised per panel and cached on disk beside the flutter tables
        (:func:`smahc_env.safety.cached_excited_boundary`); None without the excitation or
        with a correlated one (the rule assumes white kicks)."""
        exc = self.params.excitation
        if exc is None or exc.correlation > 0.0:
            return None
        if b is None or self.family is None:
            ph, (S, L) = self.nominal_physics, self._nominal_SL
        else:
            m = int(self.lane_member[b])
            ph, S, L = self._members[m][0], self._members[m][1].S, self._members[m][3]
        from .safety import SafetyRule, cached_excited_boundary

        p = self.params
        key = (id(ph), exc.rms, p.control_dt, p.episode_time)
        tab = _SAFETY.get(key)
        if tab is None or tab[0] is not ph:
            tab = (ph, cached_excited_boundary(ph, S, L, p.control_dt, p.episode_time,
                                               SafetyRule(), cache=p.cache))
            _SAFETY[key] = tab
        return tab[1]

    def member_safety_tables(self) -> list:
        """:meth:`safety_table` of every member of the panel family (the nominal panel's
        alone without one); empty without the rule."""
        if self.safety_table(None) is None:
            return []
        if self.family is None:
            return [self.safety_table(None)]
        keep = int(self.lane_member[0])
        try:
            out = []
            for m in range(len(self.family)):
                self.lane_member[0] = m
                out.append(self.safety_table(0))
        finally:
            self.lane_member[0] = keep
        return out

    # ---- panel members (domain randomisation) -----------------------------------------
    def _member_state(self, member) -> tuple:
        """What one member changes: its physics, observation spec, ``W``, ``exc_L``, ``h``,
        ``mu/M`` and the kernel's argument tuple (the member's arrays, the batch's state)."""
        from .observations import observation_spec

        ph, p, nom = member.physics, self.params, self.physics
        for name in ("T_grid", "K1g", "r0g", "Kstg", "Kbg", "pq", "MA", "W_nodes", "tab"):
            if getattr(ph, name).shape != getattr(nom, name).shape:
                raise SmahcInputError("randomization", f"panel member V_s = "
                                      f"{member.volume_fraction:g}, prestrain = "
                                      f"{member.prestrain:g}: its {name} has shape "
                                      f"{getattr(ph, name).shape}, the nominal panel's "
                                      f"{getattr(nom, name).shape}")
        spec = observation_spec(
            ph.rom, p.observation, p.sensors, T_ref=self.T_ref, T_max=p.T_max,
            lambda_ref=self.lambda_ref, velocity_scale=p.velocity_scale, obs_clip=p.obs_clip)
        W = np.ascontiguousarray(np.vstack([spec.S, ph.W_nodes]))
        L = None
        if p.excitation is not None:
            from .disturbance import excitation_factor

            L = excitation_factor(ph.rom.w_nodes, ph.MA[0], p.excitation.rms)
        args = (self.X, self.SC, self.pan, self.out, self.obs, ph.T_grid, ph.K1g, ph.r0g,
                ph.Kstg, ph.Kbg, ph.rom.K2, ph.rom.K3, ph.MA, ph.pq, W, ph.tab, self.prm,
                self._wf, self._wi, self._counter)
        return (ph, spec, W, L, ph.rom.omega0 * p.dt, ph.rom.mu_over_M, args)

    def _use_member(self, m: int) -> None:
        """Run the next episode on panel member ``m`` (binds its arrays; no copies)."""
        if m == self._member:
            return
        ph, spec, W, L, h, mu, args = self._members[m]
        self.physics, self.rom, self.spec, self.W, self._exc_L = ph, ph.rom, spec, W, L
        self._Wn_q = ph.W_nodes
        self.prm[PRM_H] = h
        self.prm[PRM_MU] = mu
        self._args = args
        self._serial_args = args + (0, self.num_envs)
        self._member = m

    @staticmethod
    def _stepper_defaults(ph) -> dict:
        """Kernel codes of :class:`NewmarkStepper`'s default Newton policy (followed)."""
        from solver.rom import integrator as _it

        st = _it.NewmarkStepper(ph.system, 1.0, n_slots=1)
        return {"mode": _it.JACOBIAN_MODES[st.jacobian], "rho": st.rho,
                "predictor": _it.PREDICTORS[st.predictor],
                "stop": _it.STOP_RULES[st.stop]}

    def _kernel_params(self, p, ph) -> np.ndarray:
        prm = np.zeros(N_PRM)
        prm[PRM_H] = ph.rom.omega0 * p.dt
        prm[PRM_NSUB] = p.substeps
        prm[PRM_TAU] = p.thermal_tau
        prm[PRM_CDT] = p.control_dt
        prm[PRM_TMAX] = p.T_max
        prm[PRM_LIMIT] = p.amplitude_limit
        prm[PRM_WM] = p.reward.motion
        prm[PRM_WH] = p.reward.heating
        prm[PRM_WTERM] = -1.0 if p.reward.termination is None else p.reward.termination
        prm[PRM_NEP] = self.n_episode
        prm[PRM_TREF] = ph.T_ref
        prm[PRM_TOL] = p.newton_tol
        prm[PRM_QSCALE] = 1.0
        prm[PRM_MAXIT] = p.newton_max_iter
        stepper = self._stepper_defaults(ph)
        prm[PRM_MODE] = stepper["mode"]
        prm[PRM_RHO] = stepper["rho"]
        prm[PRM_PRED] = stepper["predictor"]
        prm[PRM_STOP] = stepper["stop"]
        prm[PRM_MU] = ph.rom.mu_over_M
        prm[PRM_STOL] = 1e-10
        prm[PRM_SMAXIT] = 30
        prm[PRM_NS] = self.spec.n_sensors
        prm[PRM_OFLAGS:PRM_OFLAGS + 5] = self.spec.flags
        prm[PRM_OSCALES:PRM_OSCALES + 5] = self.spec.scales
        prm[PRM_DIST] = 1.0 if p.excitation is not None else p.disturbance
        return prm

    def _noise_scales(self, sn) -> np.ndarray:
        """Std of each observation component (observation units), shape (dim,)."""
        from .observations import SC_TSPAN

        sp = self.spec
        std = np.zeros(sp.dim)
        k = 0
        if sp.flags[0]:
            std[:sp.n_sensors] = sn.w
            std[sp.n_sensors:2 * sp.n_sensors] = sn.v
            k = 2 * sp.n_sensors
        self._iT = None
        if sp.flags[1]:
            std[k:k + 2] = sn.T / sp.scales[SC_TSPAN]
            self._iT = k
        return std

    # ---- observation noise (v1) --------------------------------------------------------
    def observed(self, rows=None) -> np.ndarray:
        """The observations the agents see: ``obs`` plus this instant's noise, clipped (a copy).

        ``rows``: panel indices (default all). Without sensor noise, ``obs[rows]`` copied.
        """
        idx = np.arange(self.num_envs) if rows is None else np.asarray(rows, dtype=np.int64)
        o = self.obs[idx]
        if self.noise is None:
            return o.copy()
        k = np.minimum(self.pan[idx, P_K].astype(np.int64), self.n_episode)
        o = o + self.noise[idx, k]
        c = np.float32(self.params.obs_clip)
        return np.clip(o, -c, c, out=o)

    def measured(self, b: int) -> dict:
        """``{"T_measured", "T_amb_measured"}`` of panel ``b`` (deg C; empty without noise)."""
        if self.noise is None or self._iT is None:
            return {}
        from .observations import SC_TSPAN

        k = min(int(self.pan[b, P_K]), self.n_episode)
        span = float(self.spec.scales[SC_TSPAN])
        o = self.out[b]
        return {"T_measured": float(o[O_T]) + float(self.noise[b, k, self._iT]) * span,
                "T_amb_measured": float(o[O_TAMB]) + float(self.noise[b, k, self._iT + 1]) * span}

    # ---- reset ---------------------------------------------------------------------
    def reset_panel(self, b: int, rng: np.random.Generator, options: dict | None = None) -> None:
        """Start a new episode of panel ``b`` from the generator ``rng``.

        Draws, in this order: the scenario trace, then (``randomization``, v1) the episode's
        thermal lag and ``T_amb`` offset and (panel randomisation) its member of the panel
        family (:mod:`smahc_env.family`; with one panel its arrays are bound to the
        kernel's call, with several the panel's entry of ``lane_member`` selects them in
        :func:`smahc_env.kernel_members._step_members`), then the perturbation direction
        (standard normal over the modes, scaled so its largest nodal ``|w|/h`` is
        ``perturbation``), then, if ``disturbance > 0``, one velocity kick per control
        interval (standard normal over the modes, scaled so its largest nodal
        ``(dw/dtau)/h`` is ``disturbance``), then (v1) the excitation's kicks and the
        observation noise of every instant (:mod:`smahc_env.disturbance`). ``options`` may
        hold ``scenario``, ``T_init``, ``perturbation`` for this episode.
        """
        from .scenarios import make_scenario

        p = self.params
        opts = options or {}
        unknown = set(opts) - {"scenario", "T_init", "perturbation", "reset_mask"}
        if unknown:
            raise SmahcInputError("options", f"unknown reset option(s) {sorted(unknown)}; known: "
                                  "scenario, T_init, perturbation")
        scen = make_scenario(opts["scenario"]) if "scenario" in opts else self.scenario
        trace = scen.sample(rng, self.n_episode, p.control_dt, self.lambda_ref)
        self.SC[b, 0] = trace.lam
        self.SC[b, 1] = trace.T_amb
        tau = p.thermal_tau
        if p.randomization is not None:  # v1: the episode's lag and T_amb offset
            tau, offset = p.randomization.sample(rng, p.thermal_tau)
            self.SC[b, 1] += offset
            self.drawn[b, 2:] = (tau, offset)
            if self.family is not None:  # and its panel member
                m = p.randomization.sample_member(rng, len(self.family))
                self.lane_member[b] = m
                if self.num_envs == 1:  # the serial kernel on the member's arrays
                    self._use_member(m)
                self.drawn[b, :2] = (self.family[m].volume_fraction, self.family[m].prestrain)
        ph, W, L = self.physics, self.W, self._exc_L
        if self.family is not None and self.num_envs > 1:
            ph, _, W, L = self._members[int(self.lane_member[b])][:4]
        Wn = ph.W_nodes
        ta0, lam0 = float(self.SC[b, 1, 0]), float(trace.lam[0])
        T_init = opts.get("T_init", p.T_init)
        T0 = ta0 if T_init is None else max(real_number("T_init", T_init), ta0)
        dT0 = T0 - self.T_ref
        qs, ok = ph.static_state(dT0, lam0)
        pert = real_number("perturbation", opts.get("perturbation", p.perturbation),
                           nonnegative=True)
        if pert > p.amplitude_limit:
            raise SmahcInputError("perturbation", f"must be <= amplitude_limit = "
                                  f"{p.amplitude_limit:g} (got {pert:g})")
        if abs(T0) > MAX_ABS_DT:
            raise SmahcInputError("T_init", f"must be within +-{MAX_ABS_DT:g} C (got {T0:g})")
        n = ph.N
        u = rng.standard_normal(n)
        wmax = float(np.max(np.abs(Wn @ u)))
        q = qs + (pert / wmax) * u if (pert > 0 and wmax > 0) else qs.copy()
        v = np.zeros(n)
        if p.disturbance > 0:
            # kick k: standard normal over the modes, scaled to a largest nodal
            # (dw/dtau)/h of `disturbance`
            U = rng.standard_normal((self.n_episode, n))
            vmax = np.max(np.abs(U @ Wn.T), axis=1)
            vmax[vmax == 0.0] = 1.0
            self.SC[b, 2:, :self.n_episode] = (U * (p.disturbance / vmax)[:, None]).T
        if p.excitation is not None:
            from .disturbance import sample_excitation

            self.SC[b, 2:, :self.n_episode] = sample_excitation(
                rng, L, self.n_episode, p.excitation.correlation).T
        if self.noise is not None:
            self.noise[b] = (rng.standard_normal((self.n_episode + 1, self.spec.dim))
                             * self._noise_std).astype(np.float32)
        R = ph.rom.force(q, dT0, lam0)
        acc = -np.linalg.solve(ph.MA[0], R)
        self.X[b, 0] = q
        self.X[b, 1] = v
        self.X[b, 2] = acc
        self.X[b, 3] = qs
        self.pan[b] = (T0, 0.0, T0, 0.0, 0.0, dT0, lam0, tau)
        lcr = float(ph.table.at_dT(dT0))
        margin = lcr / lam0 if lam0 > 0 else (math.inf if lcr == lcr else math.nan)
        o = self.out[b]
        o[:] = 0.0
        o[O_T] = T0
        o[O_TCMD] = T0
        o[O_TAMB] = ta0
        o[O_LAM] = lam0
        o[O_LAMCR] = lcr
        o[O_MARGIN] = margin
        o[O_AMPLITUDE] = float(np.max(np.abs(Wn @ q)))
        o[O_STATIC] = 0.0 if ok else 1.0
        if not _observe(self.obs[b], q, v, W[:self.spec.n_sensors], T0, ta0, lam0, 0.0,
                        self.prm):
            raise SmahcInputError("reset", "the initial state is not finite")

    # ---- step ----------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> None:
        """Advance every panel (``pan[:, P_SKIP] == 0``) one control interval.

        Threaded (``parallel``): ``numba.get_num_threads()`` threads at most (one per work
        slot, the calling one and a shared pool's, :func:`solver.rom.integrator.run_chunks`),
        taking about :data:`~smahc_env.kernel.CHUNKS_PER_THREAD` chunks of panels each from
        :func:`smahc_env.kernel._step`'s counter.
        """
        B = self.num_envs
        nth = max(1, min(B, numba.get_num_threads(), self._wf.shape[0])) if self.parallel else 1
        kernel = self._kernel
        if nth == 1:
            kernel(actions, *self._serial_args)
            return
        size = max(1, B // (CHUNKS_PER_THREAD * nth))
        args = self._args
        self._counter[_COUNTER_AT] = 0

        def chunk(s):
            kernel(actions, *args, s, size)

        run_chunks(chunk, nth)

    # ---- info ----------------------------------------------------------------------
    def info(self, b: int) -> dict:
        """The info dict of panel ``b`` (new objects every call)."""
        o = self.out[b].tolist()
        d = info_dict(o)
        if self.noise is not None:
            d.update(self.measured(b))
        if self.drawn is not None:
            d.update(self.drawn_info(b))
        st = self.safety_table(b)
        if st is not None:
            d["cost"] = 0.0 if o[O_LAM] <= st.at(o[O_T]) else 1.0
        return d

    def drawn_info(self, b: int) -> dict:
        """``{"V_s", "prestrain", "thermal_tau", "T_amb_offset"}`` of panel ``b``'s episode
        (with ``randomization``; else empty): the member's SMA volume fraction and
        prestrain (the configuration's when the panel is not randomised), the lag (s) and
        the ``T_amb`` offset (deg C)."""
        if self.drawn is None:
            return {}
        v = self.drawn[b].tolist()
        return dict(zip(_DRAWN_KEYS, v, strict=True))

    def info_batch(self) -> dict:
        """Vector info: ``{key: array (B,)}`` and Gymnasium's ``_key`` masks (new arrays)."""
        out = self.out
        B = out.shape[0]
        cols = out[:, :N_INFO].T.copy()
        masks = np.ones((N_INFO + 3, B), dtype=bool)
        d = dict(zip(_INFO_BATCH_KEYS, (*cols, *masks[:N_INFO]), strict=True))
        st = out[:, O_STATUS]
        mg = out[:, O_MARGIN]
        # regime code: 0 stable, 1 flutter, 2 unknown (NaN margin), 3 diverged
        code = (mg < 1.0).view(np.int8)
        code[np.isnan(mg)] = 2
        bad = st != 0.0
        code[bad] = 3
        d["regime"] = _REGIMES[code]
        d["_regime"] = masks[N_INFO]
        if bad.any():
            d["integration_status"] = _STATUS_OBJ[st.astype(np.int64)]
        else:
            d["integration_status"] = np.full(B, "ok", dtype=object)
        d["_integration_status"] = masks[N_INFO + 1]
        d["static_converged"] = out[:, O_STATIC] == 0.0
        d["_static_converged"] = masks[N_INFO + 2]
        if self.noise is not None and self._iT is not None:
            from .observations import SC_TSPAN

            k = np.minimum(self.pan[:, P_K].astype(np.int64), self.n_episode)
            span = float(self.spec.scales[SC_TSPAN])
            nz = self.noise[np.arange(B), k]
            d["T_measured"] = out[:, O_T] + nz[:, self._iT].astype(np.float64) * span
            d["T_amb_measured"] = out[:, O_TAMB] + nz[:, self._iT + 1].astype(np.float64) * span
            d["_T_measured"] = masks[N_INFO]
            d["_T_amb_measured"] = masks[N_INFO]
        if self.drawn is not None:
            for j, key in enumerate(_DRAWN_KEYS):
                d[key] = self.drawn[:, j].copy()
                d["_" + key] = masks[N_INFO].copy()
        if self.safety_table(None) is not None:  # v1: the safety rule's cost per panel
            ls = np.empty(B)
            if self.family is None:
                ls[:] = self.safety_table(None)(out[:, O_T])
            else:
                for m in np.unique(self.lane_member):
                    rows = np.flatnonzero(self.lane_member == m)
                    ls[rows] = self.safety_table(int(rows[0]))(out[rows, O_T])
            d["cost"] = np.where(out[:, O_LAM] <= ls, 0.0, 1.0)
            d["_cost"] = masks[N_INFO].copy()
        return d

    def deflection(self, b: int) -> np.ndarray:
        """``w/h`` at the FE nodes of panel ``b``, shape (ny + 1, nx + 1)."""
        return self.lane_physics(b).rom.deflection_over_h(self.X[b, 0])


#: the small panel :func:`warm_kernels` builds (the kernels' argument types do not depend on
#: the mesh, the number of modes or the scenario)
WARM_UP_PARAMS = {"config_overrides": {"mesh.nx": 4, "mesh.ny": 4},
                  "table": {"dT": (0.0, 10.0, 20.0)}, "T_max": 41.0, "episode_time": 0.05,
                  "cache": False}


def warm_kernels() -> None:
    """Compile (or load from numba's cache) the environments' kernels.

    Builds a 4 x 4 panel in memory (:data:`WARM_UP_PARAMS`; no ROM or table written to
    disk), then resets and steps a batch of one (the single environment's call) and a
    threaded batch of 4; the same kernel, :func:`smahc_env.kernel._step`, serves both, and
    :meth:`smahc_env.physics.PanelPhysics.static_state`'s static Newton runs at reset.
    ``smahc compile`` runs this after the Newmark engines
    (:func:`solver.rom.precompile.precompile`), whose serial kernel the step calls.
    """
    from .params import make_params

    params = make_params(**WARM_UP_PARAMS)
    rng = np.random.default_rng(0)
    for B, parallel in ((1, False), (4, True)):
        batch = PanelBatch(params, B, parallel=parallel)
        for b in range(B):
            batch.reset_panel(b, rng)
        batch.step(np.zeros(B))
