r"""``smahc/PanelFlutter-v0`` and ``-v1``: supersonic panel flutter suppressed by SMA heating."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from solver.errors import SmahcInputError

from .batch import PanelBatch
from .layout import O_LAM, O_REWARD, O_T, O_TAMB, O_TERMINATED, O_TRUNCATED, info_dict
from .observations import DAMPING_ITEM
from .params import make_params

__all__ = ["PanelFlutterEnv"]


def _split_damping(kwargs: dict):
    """``(kwargs without DAMPING_ITEM in observation, True or None)``."""
    obs = kwargs.get("observation")
    if obs is None or isinstance(obs, str) or DAMPING_ITEM not in tuple(obs):
        return kwargs, None
    kw = dict(kwargs)
    kw["observation"] = tuple(x for x in obs if x != DAMPING_ITEM)
    return kw, True


def _damping_estimator(spec, params):
    """The estimator of the ``"damping"`` feature (needs the ``sensors`` group)."""
    from .observations import damping_estimator

    if "sensors" not in spec.items:
        raise SmahcInputError("observation", f"{DAMPING_ITEM!r} is estimated from the "
                              "sensors: add the 'sensors' group")
    return damping_estimator(spec.n_sensors, params.control_dt)


def action_value(action) -> float:
    """The scalar of a step's action (a number or an array of shape (1,)), unclipped.

    Raises
    ------
    SmahcInputError
        ``action`` complex, not numeric, of another size, or not finite.
    """
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind in "fiub":
        x = action.item()
    else:
        if np.iscomplexobj(action):
            raise SmahcInputError("action", f"must be real (got {action!r})")
        try:
            arr = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise SmahcInputError("action", f"must be a number or an array of shape (1,) "
                                  f"(got {action!r})") from None
        if arr.size != 1:
            raise SmahcInputError("action", f"expected shape (1,), got {arr.shape}")
        x = float(arr.reshape(-1)[0])
    if not math.isfinite(x):
        raise SmahcInputError("action", f"must be finite (got {x})")
    return x


class PanelFlutterEnv(gym.Env):
    r"""
    ## Description

    A thin clamped shape-memory-alloy hybrid composite (SMAHC) panel in supersonic flow
    (first-order piston theory) flutters when the nondimensional dynamic pressure
    ``lambda = 2 q a^3 / (beta D110)`` exceeds the flutter boundary ``lambda_cr(T)``.
    Heating the embedded pre-strained Nitinol fibres above their austenite start
    temperature makes them pull (recovery stress) and raises the boundary, from about
    545 unheated to about 1000 near ``T = 51-56 C`` for the default panel; hotter than
    that the thermal compression wins and the boundary falls again (to zero at the
    panel's buckling temperature, ``dT`` about 135 C). The agent commands the SMA activation
    temperature; the panel follows it through a thermal lag of seconds while the flight
    condition ``lambda(t)``, ``T_amb(t)`` changes, so it must heat *ahead* of a climb in
    ``lambda``, and no more than needed.

    The structure is the exact cubic reduced-order model of the FE panel (formulation
    sec. 7; ``n_modes`` in-vacuo modes, von Karman membrane condensed exactly), in
    nondimensional time ``tau = omega0 t``::

        Mq q'' + g_a Mq q' + r(q; dT) + lambda (Aq q + pq) = 0,   g_a = sqrt(lambda mu/M),

    integrated over each control interval by Newmark's average-acceleration rule with
    Newton iterations, ``T`` and ``lambda`` held (zero-order hold). The integration
    carries the total ``q``; the static state ``q_s(T, lambda)`` moves with ``T`` and the
    reward measures the motion about it.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the commanded activation temperature
    ``T_cmd = T_amb + (a + 1)/2 (T_max - T_amb)`` (``-1``: no heating beyond ambient,
    ``+1``: ``T_max``). Out-of-range actions are clipped; NaN or inf raise
    ``ValueError`` (:class:`solver.errors.SmahcInputError` naming ``action``).

    ## Observation Space

    ``Box(-obs_clip, obs_clip, (dim,), float32)`` (default ``obs_clip = 10``), groups
    chosen by ``observation`` (:mod:`smahc_env.observations`):

    | group         | size  | components                                               |
    |---------------|-------|----------------------------------------------------------|
    | `sensors`     | 2 n_s | `w/h` at the sensors, then `(dw/dtau)/h / velocity_scale` |
    | `temperature` | 2     | `(T - T_ref)/(T_max - T_ref)`, same for `T_amb`           |
    | `lambda`      | 1     | `lambda / lambda_ref`                                    |
    | `lambda_rate` | 1     | `(d lambda/dt) / lambda_ref` (1/s), optional             |
    | `modal`       | 2 N   | `q`, `q' / velocity_scale`, optional                     |
    | `damping`     | 1     | estimated decay per interval `alpha Delta`, optional (last) |

    Default: sensors at ``(a/4, b/2)``, ``(a/2, b/2)``, ``(3a/4, b/2)`` (moved to the
    nearest FE node), ``T``, ``T_amb``, ``lambda``: ``dim = 9``. ``lambda_ref`` is the
    unheated boundary ``lambda_cr(T_ref)`` (about 547). Every component is clipped to
    the box; observations are always finite (after a failed integration step, the last
    finite state).

    ``"damping"`` (needs ``sensors``) appends one component, always last: the online
    estimate of the least-damped pole's decay per control interval, ``alpha Delta =
    -ln rho``, from a recursive least-squares AR(6) fit to the first differences of the
    ``2 n_s`` noisy sensor components (deflections and velocities, exactly as observed), the
    polynomial shared by the sensors, forgetting 0.99 per interval, 0 for the first 20
    instants (:class:`smahc_env.observations.DampingEstimator`, which names the method and
    its sources; :attr:`damping_estimator` holds its state). It reads only the observation,
    so it is seeded by the episode's seed and causal; 0.1-0.4 ms a step (docs/benchmark.md,
    section 12). Without ``"damping"`` the observation is unchanged, bit for bit.

    ## Rewards

    ``r = -w_motion * motion - w_heating * heating - penalty`` (:mod:`smahc_env.rewards`):
    ``motion`` is the mean square of the sensor deflections over ``h`` about the static
    ones, averaged over the interval's time steps; ``heating = (T - T_amb)/(T_max -
    T_amb)`` in ``[0, 1]``; on termination ``penalty = w_motion * amplitude_limit^2 *
    remaining_steps`` (or the fixed ``termination_penalty``). Defaults ``w_motion = 10``,
    ``w_heating = 0.1``: full heating costs as much as a sensor rms of 0.1 h, a flutter
    limit cycle (rms 0.3-0.6 h) 10-35 times more. Every term is in ``info``.

    ## Starting State

    The scenario's ``lambda(0)``, ``T_amb(0)``; panel temperature ``T = T_amb(0)`` (or
    ``T_init``); the ROM static state ``q_s`` there plus a random perturbation (standard
    normal over the modes, scaled to a largest nodal ``|w|/h`` of ``perturbation``,
    default 0.01), at rest. With ``disturbance > 0`` the panel also receives a random
    velocity kick at the start of every control interval (drawn at reset), so a stable
    panel keeps moving instead of decaying to round-off. All draws come from
    ``self.np_random``.

    ## Episode End

    1. Termination: ``|w|/h`` exceeds ``amplitude_limit`` (default 3) at a sensor
       during the interval or at an FE node at its end, or the integration fails
       (Newton not converged / non-finite; ``info["regime"] == "diverged"``).
    2. Truncation: only the time limit, ``episode_time`` (default 4 s: 400 steps, the
       registered ``max_episode_steps``).

    ## Arguments

    Every physics knob is a keyword argument of ``gym.make("smahc/PanelFlutter-v0",
    ...)`` (:class:`smahc_env.params.EnvParams`):

    | parameter          | default               | meaning                                  |
    |--------------------|-----------------------|------------------------------------------|
    | `config`           | `"paper-smahc-plate"` | preset, TOML path, mapping or PanelConfig |
    | `config_overrides` | `{}`                  | dotted keys, e.g. `{"mesh.nx": 4}`        |
    | `scenario`         | `"default"`           | a kind (`"constant"`, `"ramp"`, `"random"`, |
    |                    |                       | `"table"`), a mapping or a Scenario      |
    | `control_dt`       | `0.01` s              | control interval                         |
    | `dt`               | `2e-4` s              | Newmark step (`control_dt/dt` integer)    |
    | `n_modes`          | `8`                   | in-vacuo modes of the ROM basis          |
    | `rom_flutter_shapes_dT` | `(0, 30)` C      | FE flutter modes added (re, im): N = 12   |
    | `rom_basis_dT`     | `0.0` C               | temperature of the ROM's modal basis     |
    | `thermal_tau`      | `2.0` s               | thermal lag time constant (0: none)      |
    | `T_max`            | `55.0` C              | highest commanded temperature            |
    | `T_init`           | `None`                | initial panel temperature (None: ambient)|
    | `amplitude_limit`  | `3.0`                 | structural limit on `|w|/h`              |
    | `episode_time`     | `4.0` s               | episode length                           |
    | `reward`           | `{motion: 10, heating: 0.1, termination: None}` | weights |
    | `observation`      | `("sensors", "temperature", "lambda")` | groups          |
    | `sensors`          | `((.25,.5),(.5,.5),(.75,.5))` | `(x/a, y/b)`                      |
    | `lambda_ref`       | `None`                | lambda scale (None: unheated boundary)   |
    | `velocity_scale`   | `50`                  | velocity normalisation (`omega/omega0`)  |
    | `obs_clip`         | `10`                  | observation bound                        |
    | `perturbation`     | `0.01`                | initial `|w|/h`                          |
    | `disturbance`      | `0`                   | velocity kick each interval (`(dw/dtau)/h`) |
    | `excitation`       | v0 None, v1 `"default"` | TBL pressure (`smahc_env.disturbance`)   |
    | `sensor_noise`     | v0 None, v1 `"default"` | observation noise                        |
    | `randomization`    | `None`                | `"train"`, `"test"`: lag, `T_amb` offset,  |
    |                    |                       | panel `V_s`, prestrain (`"train-actuator"`, |
    |                    |                       | `"test-actuator"`: lag and offset only)   |
    | `table`            | damped, `tol = 0.5`   | flutter-table options (`TableOptions`)   |
    | `cache`            | `True`                | ROM/table disk cache (or a dir, False)   |
    | `render_mode`      | `None`                | or `"rgb_array"`                         |

    Why these defaults (accuracy against speed) is in :mod:`smahc_env.params`: 8 modes
    plus the real and imaginary parts of the FE critical flutter modes at ``dT = 0`` and
    30 C (N = 12; the ROM's damped boundary is within 0.2 % of the FE one over dT = 0-40
    C, so ``flutter_margin = 1`` is where the simulated panel starts to flutter),
    ``dt = 0.2 ms`` (the average-acceleration rule keeps the onset exact for any step; 20
    steps per flutter period), ``control_dt = 10 ms``. The flutter table (FE, damped
    criterion) is computed once per configuration and cached (minutes at 8 x 8;
    :mod:`smahc_env.flutter_table`).

    ``reset(options=...)`` accepts ``scenario``, ``T_init`` and ``perturbation`` for
    one episode.

    Domain randomisation (``randomization``, :mod:`smahc_env.disturbance`): per episode
    the thermal lag, an offset of ``T_amb`` and (``"train"``, ``"test"``) the panel, one
    member of a finite family of FE panels, ``V_s`` x prestrain (:mod:`smahc_env.family`:
    each member has its own ROM and flutter table, built once and cached, about a minute
    each on 8 x 8 with an empty cache). The scenario and the observed ``lambda`` stay
    relative to the nominal panel's ``lambda_ref`` and every member sees the nominal
    flight (its ``D110`` and mass ratio are set so that ``lambda`` is the same dynamic
    pressure): a weaker member is really at risk, and the observation does not say which
    member runs. ``info`` adds the episode's ``V_s``, ``prestrain``, ``thermal_tau`` (s) and
    ``T_amb_offset`` (C); ``flutter_table``, ``rom`` and ``info["lambda_cr"]`` are the
    episode's member's. The native vector env runs every sub-environment on its own
    member (:mod:`smahc_env.kernel_members`), bit for bit as the single envs.

    ``info`` (values at the end of the step; the step itself held the interval means of
    ``lambda``, ``T_amb`` and ``T``): ``time``, ``lambda``, ``T``, ``T_cmd``, ``T_amb``,
    ``lambda_cr``
    (``lambda_cr(T)`` from the table, NaN where it has none), ``flutter_margin``
    (``lambda_cr / lambda``), ``regime`` (``"stable"``/``"flutter"`` from the margin,
    ``"diverged"``, ``"unknown"``), ``reward_motion``, ``reward_heating``,
    ``reward_termination``, ``motion``, ``heating``, ``amplitude`` (largest ``|w|/h``),
    ``motion_peak`` (largest sensor ``|w - w_s|/h`` about the static state over the
    interval: the flutter amplitude), ``newton_iterations`` (mean per Newmark step),
    ``integration_status``, ``static_converged``; with the excitation (v1) also ``cost``:
    1.0 when ``lambda > lambda_s(T)`` (the benchmark's safety rule, the excited boundary
    of :mod:`smahc_env.safety`, :attr:`safety_table`, the episode's panel's), else 0.0:
    the per-step cost of the Safety-Gymnasium convention, so that constrained-RL
    libraries read it as they are.

    ## Vectorized environment

    ``gym.make_vec("smahc/PanelFlutter-v0", num_envs=N,
    vectorization_mode="vector_entry_point")`` gives
    :class:`smahc_env.vector_env.PanelFlutterVectorEnv` (batched numba kernel, next-step
    autoreset by default); :class:`smahc_env.sb3.SB3VecEnv` lets stable-baselines3 train on
    it directly.

    ## Version History

    * v0: initial version (the optional ``disturbance``, off by default, and
      ``info["motion_peak"]`` were added before the first release; with the defaults
      the dynamics are unchanged). A stable panel is perfectly quiet: the initial
      perturbation decays to round-off (about 1e-30 h after 4 s), so the sensors carry
      a clock and no information about the margin; kept registered, unchanged, so that
      published v0 results stay reproducible.
    * v1: v0's panel, scenario, reward and spaces with, by default, a persistent
      turbulent-boundary-layer excitation (``excitation="default"``: rain-on-the-roof
      wall pressure, white over the panel's band, kicks of area-rms 0.05 ``(dw/dtau)/h``
      per interval) and sensor noise (``sensor_noise="default"``: 1e-3 ``h`` on the
      deflections, 1e-3 on the velocities, 0.1 C on ``T`` and ``T_amb``), both from
      ``self.np_random`` (:mod:`smahc_env.disturbance`, which documents the models, their
      spectra and variances); ``info`` adds ``T_measured`` / ``T_amb_measured`` (the noisy
      temperatures of the observation). Optional domain randomisation
      (``randomization="train"`` or the held-out ``"test"``: thermal lag and ``T_amb``
      offset per episode). Every knob is also accepted by v0 (off there).
    * v1, later (issue 22, panel randomisation): ``"train"`` and ``"test"`` also draw the
      panel (``V_s`` in {0.095, 0.10, 0.105} x prestrain in {3, 3.25, 3.5} % for training;
      the held-out {0.0925, 0.0975, 0.1075} x {3.375, 3.625} %), after the lag and the
      offset (which are drawn as before); the former lag-and-offset distributions are
      ``"train-actuator"`` / ``"test-actuator"``; ``info`` adds the drawn values. The
      defaults (no randomisation) and v0 are unchanged, bit for bit.
    * v1, later (issue 22, causally feasible randomisation): the presets were retuned so that
      every episode they can draw admits a causal controller safe against every flight the
      scenario could still draw (on the default panel the nominal lag of 2 s is within 2 %
      of the slowest one that survives the scenario's earliest climb): lag U[1.2, 1.65] s,
      ``V_s`` in {0.10, 0.105, 0.11} x prestrain in {3, 3.25} % for training; lag U[1.0,
      1.6] s, {0.1025, 0.1075, 0.1125} x {3.125, 3.375} % held out (offsets unchanged);
      ``"train-actuator"`` / ``"test-actuator"`` take the new lags.
    * v1, later (issue 33, one safety rule): ``info["cost"]`` (Safety-Gymnasium's per-step
      cost: 1.0 beyond the excited boundary ``lambda_s(T)`` of :mod:`smahc_env.safety`,
      0.3-0.6 % below ``lambda_cr`` on the default panel, else 0.0), also in the vector
      env's info and at reset; :attr:`safety_table`, :attr:`nominal_safety_table`. The
      observations, rewards, terminations, truncations and every other info key are
      unchanged, bit for bit (v0, v1, v1 randomised, single and vector env). v0 has no
      cost.
    * v1, later (issue 33, the flutter-margin estimator): the optional observation feature
      ``"damping"``; the default observations are unchanged, bit for bit.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode not in (None, "rgb_array"):
            raise SmahcInputError("render_mode", f"must be None or 'rgb_array' (got "
                                  f"{render_mode!r})")
        kwargs, self._estimator = _split_damping(kwargs)
        self.params = make_params(**kwargs)
        self.core = PanelBatch(self.params, 1, parallel=False)
        self.render_mode = render_mode
        self.metadata = {"render_modes": ["rgb_array"],
                         "render_fps": int(round(1.0 / self.params.control_dt))}
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = self.core.spec.space()
        if self._estimator is not None:
            self._estimator = _damping_estimator(self.core.spec, self.params)
            c = float(self.params.obs_clip)
            self.observation_space = spaces.Box(-c, c, (self.core.spec.dim + 1,), np.float32)
        self._act = np.zeros(1)
        # the kernel and its whole argument tuple, bound once (no tuple built per step)
        self._kernel = self.core._kernel
        self._kernel_args = (self._act, *self.core._serial_args)
        self._obs = self.core.obs
        self._obs0 = self.core.obs[0]
        self._out = self.core.out[0]
        self._renderer = None
        self._noisy = self.core.noise is not None
        self._drawn = self.core.drawn is not None
        # v1: the per-step cost of the safety rule (the episode's table, bound at reset)
        self._costed = self.core.safety_table(None) is not None
        self._safety = None

    # ---- convenience -----------------------------------------------------------------
    @property
    def rom(self):
        """The :class:`solver.rom.model.ReducedModel`."""
        return self.core.rom

    @property
    def flutter_table(self):
        """The :class:`smahc_env.flutter_table.FlutterTable` of the panel (the episode's
        member's under panel randomisation)."""
        return self.core.physics.table

    @property
    def nominal_flutter_table(self):
        """The flutter table of the configuration's own panel (the same as
        :attr:`flutter_table` unless the episode runs another member of a panel family)."""
        return self.core.nominal_physics.table

    @property
    def safety_table(self):
        """The safety rule's excited boundary ``lambda_s(T)`` of the episode's panel
        (:class:`smahc_env.safety.SafetyTable`; the member's under panel randomisation);
        None without the excitation (v0) or with a correlated one."""
        return self.core.safety_table(0)

    @property
    def nominal_safety_table(self):
        """:attr:`safety_table` of the configuration's own panel (what an agent may know)."""
        return self.core.safety_table(None)

    @property
    def lambda_ref(self) -> float:
        return self.core.lambda_ref

    @property
    def observation_labels(self) -> tuple:
        if self._estimator is not None:
            return (*self.core.spec.labels, DAMPING_ITEM)
        return self.core.spec.labels

    @property
    def damping_estimator(self):
        """The :class:`smahc_env.observations.DampingEstimator` of the ``"damping"``
        feature (None without it)."""
        return self._estimator

    def _damped(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` with the estimator fed its sensors and its feature appended."""
        est = self._estimator
        est.update(obs[: est.ns])
        c = float(self.params.obs_clip)
        return np.append(obs, np.float32(min(max(est.feature(), 0.0), c)))

    @property
    def sensor_positions(self) -> np.ndarray:
        """Sensor positions (m), shape (n_s, 2)."""
        return self.core.spec.sensor_xy.copy()

    def commanded_temperature(self, action) -> float:
        """``T_cmd`` (deg C) that ``action`` would command now."""
        x = min(max(float(np.asarray(action).reshape(-1)[0]), -1.0), 1.0)
        ta = float(self._out[O_TAMB])
        tmax = self.params.T_max
        return ta + 0.5 * (x + 1.0) * (tmax - ta) if tmax > ta else ta

    # ---- Gymnasium API -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and (type(seed) is not int or seed < 0):
            raise SmahcInputError("seed", f"must be a non-negative integer or None (got "
                                  f"{seed!r})")
        super().reset(seed=seed)
        self.core.reset_panel(0, self.np_random, options)
        if self.core.family is not None:  # the episode's panel member: its arrays
            self._kernel_args = (self._act, *self.core._serial_args)
        if self._costed:
            self._safety = self.core.safety_table(0)
        if self._estimator is not None:
            self._estimator.reset()
            return self._damped(self.core.observed((0,))[0]), self.core.info(0)
        return self.core.observed((0,))[0], self.core.info(0)

    def step(self, action):
        if self._estimator is None:
            return self._step(action)
        obs, r, term, trunc, info = self._step(action)
        return self._damped(obs), r, term, trunc, info

    def _step(self, action):
        self._act[0] = action_value(action)
        self._kernel(*self._kernel_args)
        o = self._out.tolist()
        if self._noisy:  # v1: the observation carries the sensor noise
            info = info_dict(o)
            info.update(self.core.measured(0))
            if self._drawn:
                info.update(self.core.drawn_info(0))
            if self._costed:  # the safety rule as a cost (Safety-Gymnasium's convention)
                info["cost"] = 0.0 if o[O_LAM] <= self._safety.at(o[O_T]) else 1.0
            return (self.core.observed((0,))[0], o[O_REWARD], o[O_TERMINATED] != 0.0,
                    o[O_TRUNCATED] != 0.0, info)
        if self._costed:
            info = info_dict(o)
            if self._drawn:
                info.update(self.core.drawn_info(0))
            info["cost"] = 0.0 if o[O_LAM] <= self._safety.at(o[O_T]) else 1.0
            return (self._obs0.copy(), o[O_REWARD], o[O_TERMINATED] != 0.0,
                    o[O_TRUNCATED] != 0.0, info)
        if self._drawn:
            info = info_dict(o)
            info.update(self.core.drawn_info(0))
            return (self._obs0.copy(), o[O_REWARD], o[O_TERMINATED] != 0.0,
                    o[O_TRUNCATED] != 0.0, info)
        return (self._obs0.copy(), o[O_REWARD], o[O_TERMINATED] != 0.0,
                o[O_TRUNCATED] != 0.0, info_dict(o))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import PanelRenderer

        if self._renderer is None:
            self._renderer = PanelRenderer.for_rom(self.core.rom)
        return self._renderer.draw_panel(self.core, 0)

    def close(self):
        self._renderer = None
        super().close()
