r"""``smahc/PanelFlutter-v2``: v1's panel with SMA fibres that behave like SMA (issue 34)."""

from __future__ import annotations

import bisect
import hashlib
import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from solver.errors import SmahcInputError

from .layout import (
    O_HEATING,
    O_LAM,
    O_LAMCR,
    O_MARGIN,
    O_R_HEAT,
    O_REWARD,
    O_T,
    O_TAMB,
    O_TCMD,
    O_TERMINATED,
    O_TRUNCATED,
    P_K,
    P_QS_DT,
    P_T,
    P_TCMD,
    PRM_TMAX,
    PRM_WH,
    info_dict,
)

__all__ = ["PanelFlutterV2Env", "RecoveryRomArrays", "column_physics", "recovery_rom_arrays",
           "table_at",
           "V2_OBSERVATION_LABELS", "DEFAULT_SIGMA_STEP"]

#: Spacing (Pa) of the recovery-stress columns of the v2 flutter table (docs/benchmark.md,
#: "v2: SMA hysteresis", has the interpolation error it gives).
DEFAULT_SIGMA_STEP = 25e6
#: Scale (Pa) of the privileged observation's ``sigma_r``.
SIGMA_SCALE = 300e6
#: Distance (Pa) of the probe column of the ROM's ``dK1/dsigma_r`` above the table's stress.
_SIGMA_PROBE = 1e8
#: The v2-only keyword arguments (beside v1's :class:`smahc_env.params.EnvParams`).
V2_KWARGS = ("P_max", "privileged", "sigma_r_grid")
#: The v1 keyword arguments v2 refuses (its thermal model and observation replace them).
_REFUSED = {"thermal_tau": "v2's thermal dynamics are the lumped model of the plant "
                           "(smahc_env.sma_plant), not a lag",
            "randomization": "v2 has no domain randomisation yet",
            "observation": "v2 has a fixed observation (use privileged=True for the SMA state)"}

_memo: dict = {}


def _lin(xg, yg, x: float) -> float:
    """:func:`smahc_env.flutter_table._interp` at one point (the same operations)."""
    n = len(xg)
    if n == 1:
        return float(yg[0]) if x == xg[0] else math.nan
    if not (xg[0] <= x <= xg[-1]):
        return math.nan
    i = min(max(bisect.bisect_right(xg, x) - 1, 0), n - 2)
    t = (x - xg[i]) / (xg[i + 1] - xg[i])
    y0, y1 = yg[i], yg[i + 1]
    return y0 if t == 0.0 else y1 if t == 1.0 else (1.0 - t) * y0 + t * y1


def table_at(dT_grid, sigma_grid, L, dT: float, sigma_r: float) -> float:
    """:meth:`smahc_env.flutter_table.RecoveryFlutterTable.at` at one point, in scalars
    (tuples of floats; ``L[j]`` the column at ``sigma_grid[j]``): the same value, about
    20 x faster (tests/test_env_v2.py compares them)."""
    sg = sigma_grid
    m = len(sg)
    if not (sg[0] <= sigma_r <= sg[-1]):
        return math.nan
    if m == 1:
        return _lin(dT_grid, L[0], dT)
    j = min(bisect.bisect_right(sg, sigma_r) - 1, m - 2)
    w = (sigma_r - sg[j]) / (sg[j + 1] - sg[j])
    cj = _lin(dT_grid, L[j], dT)
    if w == 0.0:
        return cj
    return (1.0 - w) * cj + w * _lin(dT_grid, L[j + 1], dT)


class RecoveryRomArrays:
    """The ROM's linear terms as affine functions of the recovery stress (kernel arrays).

    Above ``A_s`` the laminate's in-plane load is the host's thermal resultant minus the
    fibres' recovery resultant ``N_r = V_s sigma_r sum_k int {c^2, s^2, s c} dz``
    (:mod:`solver.laminate`), linear in ``sigma_r`` at fixed ``T``; the stiffnesses depend on
    ``T`` only (the modulus table ``E_s(T)``). So, on the nominal ROM's basis ``Phi``,
    ``K1(dT, sigma_r) = K1_0(dT) + sigma_r D1(dT)`` and ``r0`` alike, exactly, while ``K2``,
    ``K3`` do not depend on ``sigma_r``. ``D1`` is the difference quotient between v1's
    ``K1`` (the table's stress ``sigma_r(T)``) and the FE model projected with a constant
    ``sma.sigma_r`` 100 MPa above every node's table stress, and ``K1_0 = K1_v1 -
    sigma_r(T) D1``, on the grid nodes that cover the plant's temperatures (so v2 on the
    heating curve has v1's arrays at the nodes); the kernel interpolates them in ``dT`` as
    it does v1's.

    Attributes
    ----------
    T_grid : ndarray, shape (m,)
        The nominal ROM's ``dT`` nodes kept (deg C).
    K1_0, D1 : ndarray, shape (m, N, N)
        ``K1`` at ``sigma_r = 0`` and its derivative per Pa.
    r0_0, Dr : ndarray, shape (m, N)
    Kstg, Kbg, K2, K3 : ndarray
        The nominal kernel arrays on the kept nodes (``sigma_r``-independent).
    """

    def __init__(self, T_grid, K1_0, D1, r0_0, Dr, Kstg, Kbg, K2, K3):
        c = np.ascontiguousarray
        self.T_grid, self.K1_0, self.D1 = c(T_grid), c(K1_0), c(D1)
        self.r0_0, self.Dr = c(r0_0), c(Dr)
        self.Kstg, self.Kbg, self.K2, self.K3 = c(Kstg), c(Kbg), c(K2), c(K3)
        for a in vars(self).values():
            a.setflags(write=False)

    def K1(self, sigma_r: float) -> np.ndarray:
        """``K1`` on the kept nodes at recovery stress `sigma_r` (Pa), shape (m, N, N)."""
        return self.K1_0 + sigma_r * self.D1


#: Version of :func:`recovery_rom_arrays`' numbers and cache file (bump on a change).
ARRAYS_FORMAT_VERSION = 1


def _arrays_path(cache, key: str):
    if cache is False:
        return None
    from .flutter_table import table_cache_dir

    return table_cache_dir(None if cache is True else cache) / f"v2-sigma-rom-{key}.npz"


def _load_arrays(path, key: str, n: int, N: int):
    """The cached ``(D1, Dr)`` if the file is this key's and well formed, else None."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            D1, Dr = np.array(z["D1"], dtype=float), np.array(z["Dr"], dtype=float)
    except (OSError, KeyError, ValueError):
        return None
    if D1.shape != (n, N, N) or Dr.shape != (n, N) or not (np.all(np.isfinite(D1))
                                                          and np.all(np.isfinite(Dr))):
        return None
    return D1, Dr


def recovery_rom_arrays(physics, dT_lo: float, dT_hi: float, cache=False) -> RecoveryRomArrays:
    """:class:`RecoveryRomArrays` of an environment's physics on ``[dT_lo, dT_hi]``
    (widened to the enclosing grid nodes; memoised in the process, and on disk with
    `cache`).

    Parameters
    ----------
    physics : smahc_env.physics.PanelPhysics
        v1's physics of the panel (its ROM's basis and grid are kept).
    dT_lo, dT_hi : float
        Temperature rises the plant can reach (deg C).
    cache : bool or str
        As the env's ``cache``: the derivatives ``D1``, ``Dr`` in
        ``v2-sigma-rom-<key>.npz`` beside the flutter tables, keyed by the configuration,
        the ROM's key, its basis, the nodes, :func:`solver.rom.cache.fe_code_fingerprint`
        and :data:`ARRAYS_FORMAT_VERSION`; a file of another key or malformed is
        recomputed and rewritten (atomically).
    """
    from solver.config import config_hash, with_overrides
    from solver.materials import recovery_stress
    from solver.model import build_model
    from solver.rom.coefficients import coefficients_at, reduction_operators

    g = np.asarray(physics.T_grid, dtype=float)
    i0 = max(int(np.searchsorted(g, dT_lo, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(g, dT_hi, side="left")), g.size - 1)
    rom = physics.rom
    from solver.rom.cache import fe_code_fingerprint

    key = hashlib.sha256("|".join((
        config_hash(physics.config), rom.key, hashlib.sha256(rom.basis.tobytes()).hexdigest(),
        g[i0:i1 + 1].tobytes().hex(), fe_code_fingerprint(), str(ARRAYS_FORMAT_VERSION),
        repr(_SIGMA_PROBE))).encode()).hexdigest()
    hit = _memo.get(key)
    if hit is not None:
        return hit
    path = _arrays_path(cache, key)
    cfg = physics.config
    sma = cfg.sma
    nodes = g[i0:i1 + 1]
    sl = slice(i0, i1 + 1)
    # the laminate's stress along v1's path: the table's at T >= A_s, none below
    s_nom = np.array([float(recovery_stress(cfg.T_ref + d, sma.prestrain, sma.recovery))
                      if cfg.T_ref + d >= sma.A_s else 0.0 for d in nodes])
    K1n, r0n = physics.K1g[sl], physics.r0g[sl]
    got = None if path is None or not path.is_file() else _load_arrays(
        path, key, nodes.size, K1n.shape[1])
    if got is not None:
        D1, Dr = got
    else:
        s1 = float(np.max(s_nom)) + _SIGMA_PROBE  # a probe well away from every node's
        m1 = build_model(with_overrides(cfg, {"sma.sigma_r": s1}))
        op = reduction_operators(m1, rom.basis)
        D1 = np.empty_like(K1n)
        Dr = np.empty_like(r0n)
        for t, dT in enumerate(nodes):
            co = coefficients_at(op, m1, float(dT))
            K1s = 0.5 * (co.K1 + co.K1.T)  # the CubicSystem symmetrises K1 too
            D1[t] = (K1s - K1n[t]) / (s1 - s_nom[t])
            Dr[t] = (co.r0 - r0n[t]) / (s1 - s_nom[t])
        if path is not None:
            _save_arrays(path, key, D1, Dr)
    out = RecoveryRomArrays(nodes, K1n - s_nom[:, None, None] * D1, D1,
                            r0n - s_nom[:, None] * Dr, Dr, physics.Kstg[sl], physics.Kbg[sl],
                            rom.K2[sl], rom.K3[sl])
    _memo[key] = out
    return out


def _save_arrays(path, key: str, D1, Dr) -> None:
    import io
    import warnings

    from solver.io import write_atomic

    buf = io.BytesIO()
    np.savez(buf, key=np.array(key), D1=D1, Dr=Dr)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, buf.getvalue())
    except OSError as exc:  # a read-only cache: keep going, say so
        warnings.warn(f"could not write the v2 ROM arrays cache {path} ({exc})", stacklevel=3)


def column_physics(physics, arrays: RecoveryRomArrays, sigma_r: float, table):
    """v1's :class:`~smahc_env.physics.PanelPhysics` with the ROM's linear terms at a fixed
    recovery stress `sigma_r` (Pa) on the kept nodes and `table` (that column's
    :class:`FlutterTable`) as its table: what :func:`smahc_env.safety.excited_boundary`
    needs for the rule along one column of the 2-D table."""
    import dataclasses

    rom = physics.rom
    idx = [int(np.flatnonzero(rom.dT_grid == d)[0]) for d in arrays.T_grid]
    K1, r0 = np.array(rom.K1), np.array(rom.r0)
    K1g, r0g = np.array(physics.K1g), np.array(physics.r0g)
    K1[idx] = K1g[idx] = arrays.K1(sigma_r)
    r0[idx] = r0g[idx] = arrays.r0_0 + sigma_r * arrays.Dr
    for x in (K1g, r0g):
        x.setflags(write=False)
    rom_s = dataclasses.replace(rom, K1=K1, r0=r0)
    return dataclasses.replace(physics, rom=rom_s, table=table, K1g=K1g, r0g=r0g,
                               _anchors={})


#: The observation's components (``n_s`` sensors; the last three only with ``privileged``).
V2_OBSERVATION_LABELS = ("w_i/h (n_s)", "(dw_i/dtau)/h / velocity_scale (n_s)",
                         "(T - T_ref)/(T_max - T_ref)", "(T_amb - T_ref)/(T_max - T_ref)",
                         "(T_fibre - T_ref)/(T_max - T_ref)", "lambda/lambda_ref",
                         "sigma_r / 300 MPa", "xi", "lambda_cr(T, sigma_r)/lambda")


class PanelFlutterV2Env(gym.Env):
    r"""
    ## Description

    v1's panel (the same reduced-order model, scenarios, persistent excitation, sensor
    noise, reward structure and safety rule) whose Nitinol fibres behave like SMA: their
    recovery stress ``sigma_r`` is a state, the restrained-recovery model of
    :mod:`solver.sma` (Brinson 1993: heating on the table, the stress held on cooling
    until martensite forms again at the stress-raised ``M_s``, inner loops with
    return-point memory), driven by the fibres' temperature from a two-node lumped
    thermal model (:mod:`solver.sma_thermal`: resistively heated fibres, conduction to the
    host, convection of the host). The plant is :mod:`smahc_env.sma_plant`, whose
    docstring states its choices: the heater delivers the saturated deadbeat power
    ``P in [0, P_max]`` that takes the fibres to the command at the interval's end, and
    the laminate's thermal load sees the host temperature ``T`` (``T_h``) with the fibres'
    ``sigma_r``. A controller that heats and then lets the panel cool keeps much of the
    stress (on the default panel 212 MPa after heating to 55 C stay down to about 30 C,
    and 154 MPa remain at 21 C, where the heating branch has none), and pays for
    electrical energy, not for degrees.

    The structure: v1's ROM (``Mq q'' + g_a Mq q' + r(q; dT, sigma_r) + lambda (Aq q + pq)
    = 0``) with its linear terms affine in ``sigma_r`` (exactly: :class:`RecoveryRomArrays`),
    on v1's basis; over each control interval ``dT`` and ``sigma_r`` are held at the means
    of the interval's ends, ``lambda`` at its interval mean (zero-order hold). The flutter
    boundary is the 2-D table ``lambda_cr(dT, sigma_r)``
    (:func:`smahc_env.flutter_table.recovery_flutter_table`: one FE flutter table per
    ``sigma_r`` column, on v1's ``dT`` grid, bilinear, NaN outside).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the activation temperature command, as in v1:
    ``T_cmd = T_amb + (a + 1)/2 (T_max - T_amb)``; ``a = -1`` (and any command at or below
    the interval's mean ambient) switches the heater off. Out-of-range actions are clipped; NaN,
    inf, complex or mis-shaped actions raise :class:`solver.errors.SmahcInputError`
    (a ``ValueError``) naming ``action``.

    ## Observation Space

    ``Box(-obs_clip, obs_clip, (2 n_s + 4 [+ 3],), float32)``: only what a real system
    measures:

    | component                          | size | note                                     |
    |------------------------------------|------|------------------------------------------|
    | `w/h` at the sensors, velocities   | 2 n_s| as v1's `sensors` group, with v1's noise |
    | `(T - T_ref)/(T_max - T_ref)`      | 1    | laminate (host) temperature, 0.1 C noise |
    | `(T_amb - T_ref)/(T_max - T_ref)`  | 1    | ambient, 0.1 C noise                     |
    | `(T_fibre - T_ref)/(T_max - T_ref)`| 1    | a thermocouple on a fibre, 0.1 C noise   |
    | `lambda / lambda_ref`              | 1    | as v1                                    |

    ``privileged=True`` appends what no sensor gives: ``sigma_r / 300 MPa``, the
    martensite fraction ``xi``, and the flutter margin ``lambda_cr(T, sigma_r) / lambda``
    of the 2-D table (0 where the table has no boundary), without noise. Default sensors
    as v1: ``dim = 10`` (13 privileged). The temperature noise of ``T`` and ``T_amb`` is
    v1's draw (same stream), the fibre's a further draw after it.

    ## Rewards

    ``r = -w_motion * motion - w_heating * P / P_max - penalty``: v1's motion and
    termination terms; the heating term is the heater's power as a fraction of its limit
    (electrical, not degrees). ``info["heating"]`` is ``P / P_max``.

    ## Starting State

    As v1 (``T_amb(0)`` or ``T_init``, the static state there plus the perturbation); the
    fibres and the host at that temperature, the fibres on the major heating branch there
    (heated monotonically from the table's first temperature, full martensite at 21 C).

    ## Episode End

    As v1: termination on ``|w|/h > amplitude_limit`` or a failed integration; truncation at
    ``episode_time`` (the registered ``max_episode_steps = 400``).

    ## Arguments

    v1's keyword arguments (:class:`smahc_env.params.EnvParams`; the excitation and the
    sensor noise are on by default) except ``thermal_tau``, ``randomization`` and
    ``observation`` (refused, naming the field), and:

    | parameter      | default     | meaning                                              |
    |----------------|-------------|------------------------------------------------------|
    | `P_max`        | `30000` W/m^2 | heater limit per unit area (sma_plant.DEFAULT_P_MAX) |
    | `privileged`   | `False`     | append `sigma_r`, `xi`, the margin to the observation |
    | `sigma_r_grid` | `None`      | columns of the 2-D table (Pa); None: 0 to above the  |
    |                |             | heating curve's stress at `T_max`, every 25 MPa      |

    ``reset(options=...)`` accepts v1's ``scenario``, ``T_init`` and ``perturbation``.

    ``info``: v1's keys (``T`` the laminate temperature ``T_h``, ``T_cmd``, ``lambda_cr``
    and ``flutter_margin`` from the 2-D table at ``(T, sigma_r)``, ``regime`` from that
    margin, ``reward_heating`` and ``heating`` the power terms, ``T_measured`` and
    ``T_amb_measured``), and ``T_fibre``, ``T_fibre_measured`` (deg C), ``sigma_r`` (Pa),
    ``xi``, ``power`` (W, the whole panel, over the step), ``electrical_energy`` (J, this
    step's: ``power * control_dt``; the episode's is their sum), ``lambda_s`` and
    ``cost``: 1.0 when ``lambda > lambda_s(T, sigma_r)``, else 0.0. The safety rule on the
    2-D table: v1's excited boundary (:mod:`smahc_env.safety`) computed along every
    ``sigma_r`` column (the ROM's linear terms at that stress, :func:`column_physics`;
    :attr:`safety_tables`, cached on disk), linear in ``sigma_r`` between columns; NaN,
    hence cost 1, outside the grids. Without the excitation (no rule) ``lambda_s`` is
    ``lambda_cr``.

    Not in v2 (yet): a native vector environment (the kernel holds one set of ROM arrays
    per batch, and v2's ``sigma_r`` is per panel; Gymnasium's
    ``vectorization_mode="sync"`` works), domain randomisation.

    ## Version History

    * v2 (issue 34): v1's panel with the SMA plant (hysteresis, lumped thermal model,
      electrical power), the 2-D flutter table and the power-based heating reward. v0 and
      v1 are unchanged (their modules are not touched).
    """

    metadata = {"render_modes": [], "render_fps": 100}

    def __init__(self, render_mode: str | None = None, *, P_max: float | None = None,
                 privileged: bool = False, sigma_r_grid=None, **kwargs):
        from solver.materials import recovery_stress

        from .batch import PanelBatch
        from .flutter_table import recovery_flutter_table
        from .params import make_params
        from .sma_plant import DEFAULT_P_MAX, plant_params

        if render_mode is not None:
            raise SmahcInputError("render_mode", f"v2 has no renderer (got {render_mode!r})")
        for k, why in _REFUSED.items():
            if k in kwargs:
                raise SmahcInputError(k, why)
        if not isinstance(privileged, bool):
            raise SmahcInputError("privileged", f"must be True or False (got {privileged!r})")
        kwargs.setdefault("excitation", "default")
        kwargs.setdefault("sensor_noise", "default")
        self.params = make_params(thermal_tau=0.0, **kwargs)
        p = self.params
        self.core = core = PanelBatch(p, 1, parallel=False)
        ph = core.physics
        cfg = ph.config
        if cfg.sma is None:
            raise SmahcInputError("config", "v2 needs a panel with SMA fibres ([sma])")
        Pm = DEFAULT_P_MAX if P_max is None else P_max
        if isinstance(Pm, bool) or not isinstance(Pm, int | float | np.integer | np.floating) \
                or not math.isfinite(Pm) or Pm <= 0:
            raise SmahcInputError("P_max", f"must be a positive finite power in W/m^2 (got "
                                           f"{P_max!r})")
        self.plant = plant_params(cfg, P_max=float(Pm))
        lo, hi = self.plant.T_range
        s_lo, s_hi = core.scenario.T_amb_bounds()
        for name, T in (("scenario T_amb", s_lo), ("scenario T_amb", s_hi), ("T_max", p.T_max),
                        ("T_init", p.T_init)):
            if T is not None and not (lo <= T <= hi):
                raise SmahcInputError(name, f"{T:g} C is outside the SMA tables "
                                            f"[{lo:g}, {hi:g}] C")
        self.T_ref = float(ph.T_ref)
        T_top = max(p.T_max, s_hi, lo if p.T_init is None else p.T_init)
        self._T_top = T_top
        # the 2-D flutter table on v1's dT grid
        if sigma_r_grid is None:
            s_top = float(recovery_stress(T_top, cfg.sma.prestrain, cfg.sma.recovery))
            n = int(math.floor(s_top / DEFAULT_SIGMA_STEP)) + 2
            sigma_r_grid = DEFAULT_SIGMA_STEP * np.arange(n)
        tb = p.table
        self.recovery_table = recovery_flutter_table(
            cfg, sigma_r_grid, ph.table.dT, criterion=tb.criterion, tol=tb.tol,
            lam_step=tb.lam_step, lam_max=tb.lam_max, n_modes=tb.n_modes, cache=p.cache)
        rt = self.recovery_table
        self._tab = (tuple(rt.dT.tolist()), tuple(rt.sigma_r.tolist()),
                     tuple(tuple(r) for r in rt.lambda_cr.tolist()))
        # the ROM's sigma_r-affine arrays, private copies the kernel reads
        self.rom_arrays = ra = recovery_rom_arrays(ph, lo - self.T_ref, T_top - self.T_ref,
                                                   cache=p.cache)
        self._K1 = np.array(ra.K1_0)
        self._r0 = np.array(ra.r0_0)
        args = list(core._serial_args)
        # positions in _step's arguments: T_grid, K1g, r0g, Kstg, Kbg, K2, K3 (batch.py)
        for i, a in zip(range(5, 12), (ra.T_grid, self._K1, self._r0, ra.Kstg, ra.Kbg, ra.K2,
                                       ra.K3), strict=True):
            if not args[i].flags.writeable and a.flags.writeable:
                a = a.view()  # the kernel's compiled types: read-only arrays, as v1's
                a.setflags(write=False)
            if a.dtype != args[i].dtype or a.ndim != args[i].ndim:
                raise RuntimeError(f"v2 kernel argument {i}: {a.dtype}/{a.ndim} for "
                                   f"{args[i].dtype}/{args[i].ndim}")
            args[i] = a
        self._act = np.zeros(1)
        self._kernel = core._kernel
        self._kernel_args = (self._act, *args)
        # the kernel's temperature is the structural one, commanded through its action
        self._T_lo, self._T_hi = lo - 1.0, hi + 1.0
        core.prm[PRM_TMAX] = self._T_hi
        core.prm[PRM_WH] = 0.0  # the heating term is the power's, added here
        self._wh = float(p.reward.heating)
        # the safety rule on every column of the 2-D table (cached on disk like v1's)
        self.safety_tables = None
        exc = p.excitation
        if exc is not None and exc.correlation == 0.0:  # v1's condition for its rule
            from .safety import SafetyRule, cached_excited_boundary

            S, L = core._nominal_SL
            self.safety_tables = tuple(
                cached_excited_boundary(column_physics(ph, ra, float(sj), tj), S, L,
                                        p.control_dt, p.episode_time, SafetyRule(),
                                        cache=p.cache)
                for sj, tj in zip(rt.sigma_r, rt.tables, strict=True))
        self.privileged = privileged
        ns = core.spec.n_sensors
        self._ns = ns
        dim = 2 * ns + 4 + (3 if privileged else 0)
        c = float(p.obs_clip)
        self.observation_space = spaces.Box(-c, c, (dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.metadata = {"render_modes": [], "render_fps": int(round(1.0 / p.control_dt))}
        self._span = float(p.T_max - self.T_ref)
        self._noise_T = 0.0 if p.sensor_noise is None else float(p.sensor_noise.T)
        self._state = None
        self._Tamb = None
        self._fnoise = None
        self._obs = np.zeros(dim, dtype=np.float32)

    # ---- convenience ---------------------------------------------------------------
    @property
    def rom(self):
        """v1's :class:`solver.rom.model.ReducedModel` (the basis v2's arrays are on)."""
        return self.core.rom

    @property
    def flutter_table(self):
        """v1's heating-curve table ``lambda_cr(T)`` (:class:`FlutterTable`)."""
        return self.core.physics.table

    nominal_flutter_table = flutter_table

    @property
    def safety_table(self):
        """v1's excited boundary of the heating-curve panel (:class:`SafetyTable`; computed
        on first use, cached on disk; None without the rule). v2's cost uses
        :attr:`safety_tables`."""
        return self.core.safety_table(None)

    nominal_safety_table = safety_table

    @property
    def lambda_ref(self) -> float:
        return self.core.lambda_ref

    @property
    def sensor_positions(self) -> np.ndarray:
        """Sensor positions (m), shape (n_s, 2)."""
        return self.core.spec.sensor_xy.copy()

    @property
    def plant_state(self):
        """The :class:`smahc_env.sma_plant.PlantState` after the last step or reset."""
        return self._state

    def lambda_s(self, T: float, sigma_r: float) -> float:
        """The safety rule's boundary ``lambda_s(T, sigma_r)`` (class docstring): the
        columns' excited boundaries at `T` (deg C), linear in `sigma_r` (Pa); NaN outside."""
        T, s = float(T), float(sigma_r)
        if self.safety_tables is None:
            return table_at(*self._tab, T - self.T_ref, s)
        sg = self._tab[1]
        m = len(sg)
        if not (sg[0] <= s <= sg[-1]):
            return math.nan
        st = self.safety_tables
        if m == 1:
            return float(st[0].at(T))
        j = min(bisect.bisect_right(sg, s) - 1, m - 2)
        w = (s - sg[j]) / (sg[j + 1] - sg[j])
        lj = st[j].at(T)
        return float(lj if w == 0.0 else (1.0 - w) * lj + w * st[j + 1].at(T))

    # ---- Gymnasium API -------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        from .sma_plant import plant_initial_state

        if seed is not None and (type(seed) is not int or seed < 0):
            raise SmahcInputError("seed", f"must be a non-negative integer or None (got "
                                  f"{seed!r})")
        super().reset(seed=seed)
        core = self.core
        lo = self.plant.T_range[0]
        T_init = (options or {}).get("T_init")
        if T_init is not None and not (
                isinstance(T_init, int | float | np.integer | np.floating)
                and not isinstance(T_init, bool) and lo <= T_init <= self._T_top):
            raise SmahcInputError("T_init", f"{T_init!r} is outside v2's temperatures "
                                            f"[{lo:g}, {self._T_top:g}] C")
        self._state = None  # until this reset succeeds, step() refuses
        core.reset_panel(0, self.np_random, options)
        Ta = core.SC[0, 1]
        if not (lo <= float(Ta.min()) and float(Ta.max()) <= self._T_top):
            raise SmahcInputError("scenario T_amb", f"{float(Ta.min()):g}-{float(Ta.max()):g} C"
                                  f" leaves v2's temperatures [{lo:g}, {self._T_top:g}] C")
        n_ep = core.n_episode
        self._fnoise = (self.np_random.standard_normal(n_ep + 1) * self._noise_T
                        if core.noise is not None else np.zeros(n_ep + 1))
        self._Tamb = core.SC[0, 1].copy()  # the true ambient; the kernel gets a constant
        core.SC[0, 1] = self._T_lo
        T0 = float(core.pan[0, P_T])
        self._state = plant_initial_state(self.plant, T0)
        self._set_sigma(self._state.sigma_r)
        lam = float(core.out[0, O_LAM])
        lcr = self._lambda_cr(self._state)
        info = self._info(core.out[0].tolist(), self._state, 0.0, 0, lam, lcr)
        return self._observe(0, self._state, lam, lcr), info

    def _lambda_cr(self, st) -> float:
        return table_at(*self._tab, st.T_h - self.T_ref, st.sigma_r)

    def _set_sigma(self, s: float) -> None:
        ra = self.rom_arrays
        np.multiply(ra.D1, s, out=self._K1)
        self._K1 += ra.K1_0
        np.multiply(ra.Dr, s, out=self._r0)
        self._r0 += ra.r0_0

    def _observe(self, k: int, st, lam: float, lcr: float) -> np.ndarray:
        core = self.core
        raw = core.observed((0,))[0]  # v1's layout: sensors, T, T_amb, lambda (+ noise)
        ns2 = 2 * self._ns
        o = self._obs
        o[:ns2] = raw[:ns2]
        kk = min(k, core.n_episode)
        nT = nTa = 0.0
        if core.noise is not None:
            from .observations import SC_TSPAN

            span_in = float(core.spec.scales[SC_TSPAN])
            nT = float(core.noise[0, kk, ns2]) * span_in
            nTa = float(core.noise[0, kk, ns2 + 1]) * span_in
        Ta = float(self._Tamb[kk])
        c = float(self.params.obs_clip)
        vals = [(st.T_h + nT - self.T_ref) / self._span, (Ta + nTa - self.T_ref) / self._span,
                (st.T_f + float(self._fnoise[kk]) - self.T_ref) / self._span, raw[ns2 + 2]]
        if self.privileged:
            m = lcr / lam if (lam > 0 and math.isfinite(lcr)) else 0.0
            vals += [st.sigma_r / SIGMA_SCALE, st.xi, m]
        o[ns2:] = np.clip(np.asarray(vals, dtype=np.float64), -c, c)
        return o.copy()

    def _info(self, o: list, st, power: float, k: int, lam: float, lcr: float) -> dict:
        kk = min(k, self.core.n_episode)
        Ta = float(self._Tamb[kk])
        o[O_T] = st.T_h
        o[O_TAMB] = Ta
        o[O_LAMCR] = lcr
        o[O_MARGIN] = float(lcr / lam if lam > 0.0 else (math.inf if lcr == lcr else math.nan))
        if k == 0:
            o[O_TCMD] = st.T_f
        info = info_dict(o)
        info["T_fibre"] = st.T_f
        info["sigma_r"] = st.sigma_r
        info["xi"] = st.xi
        info["power"] = power
        info["electrical_energy"] = power * self.params.control_dt
        ls = self.lambda_s(st.T_h, st.sigma_r)
        info["lambda_s"] = ls
        info["cost"] = 0.0 if lam <= ls else 1.0
        if self.core.noise is not None:
            T_m, Ta_m, Tf_m = self._measured(kk, st, Ta)
            info["T_measured"], info["T_amb_measured"], info["T_fibre_measured"] = \
                T_m, Ta_m, Tf_m
        return info

    def _measured(self, kk, st, Ta):
        from .observations import SC_TSPAN

        core = self.core
        ns2 = 2 * self._ns
        span_in = float(core.spec.scales[SC_TSPAN])
        return (st.T_h + float(core.noise[0, kk, ns2]) * span_in,
                Ta + float(core.noise[0, kk, ns2 + 1]) * span_in,
                st.T_f + float(self._fnoise[kk]))

    def step(self, action):
        from .env import action_value
        from .sma_plant import interval_command, plant_step

        if self._state is None:
            raise SmahcInputError("reset", "call reset() before step()")
        x = min(max(action_value(action), -1.0), 1.0)
        core = self.core
        p = self.params
        k = int(core.pan[0, P_K])
        kk = min(k, core.n_episode - 1)
        ta0, ta1 = float(self._Tamb[kk]), float(self._Tamb[kk + 1])
        # a = -1 ("no heating beyond ambient"): the heater is off
        T_cmd, command, ta_h = interval_command(x, ta0, ta1, p.T_max)
        st0 = self._state
        st1, power = plant_step(self.plant, st0, command, ta_h, p.control_dt)
        # the structure over the interval: the means of its ends (zero-order hold)
        T_mid = 0.5 * (st0.T_h + st1.T_h)
        self._set_sigma(0.5 * (st0.sigma_r + st1.sigma_r))
        core.pan[0, P_QS_DT] = math.nan  # the arrays changed: the static state is re-solved
        core.pan[0, P_T] = T_mid
        self._act[0] = 2.0 * (T_mid - self._T_lo) / (self._T_hi - self._T_lo) - 1.0
        self._kernel(*self._kernel_args)
        core.pan[0, P_T] = st1.T_h
        core.pan[0, P_TCMD] = T_cmd
        self._state = st1
        o = core.out[0].tolist()
        heat = power / (self.plant.P_max * self.plant.thermal.area)
        o[O_TCMD] = T_cmd
        o[O_HEATING] = heat
        o[O_R_HEAT] = -self._wh * heat
        o[O_REWARD] = o[O_REWARD] - self._wh * heat
        lam = float(o[O_LAM])
        lcr = self._lambda_cr(st1)
        info = self._info(o, st1, power, k + 1, lam, lcr)
        obs = self._observe(k + 1, st1, lam, lcr)
        return obs, o[O_REWARD], o[O_TERMINATED] != 0.0, o[O_TRUNCATED] != 0.0, info

    def render(self):
        return None
