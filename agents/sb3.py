r"""Training of stable-baselines3 agents (PPO, SAC) on the native vector environment.

``train(load_train_config(algo="ppo"), "out/ppo")`` (or ``smahc train --algo ppo ...``)
builds :class:`smahc_env.sb3.SB3VecEnv` (the batched numba kernel, same-step autoreset)
with ``n_envs`` panels, an action-repeat wrapper (:class:`ActionRepeatVecEnv`: the agent
decides every ``action_repeat`` control intervals, 50 ms by default, well below the 2 s
thermal lag; rewards are summed over the repeat), and ``VecNormalize`` (observations and
rewards), and trains with the hyperparameters of a TOML file (defaults in
``agents/hyperparams/<algo>.toml``, loaded with :mod:`importlib.resources`).

Budget: ``timesteps`` counts **environment control steps** summed over the panels (SB3's
own ``total_timesteps`` is ``timesteps / action_repeat``); ``time_limit_minutes`` stops
the run early on the wall clock (the run then records the steps it reached, so that the
reproduce command gives the same model).

Output directory
----------------
``DIR/final/``, ``DIR/best/``, ``DIR/checkpoints/step_<n>/`` each hold ``model.zip``
(SB3), ``vecnormalize.pkl`` (SB3's ``VecNormalize``, to resume training),
``obs_norm.json`` (the observation statistics as plain JSON, what evaluation reads) and
``agent.json`` (algorithm, action repeat, the environment keyword arguments of training,
the observation groups, the hyperparameters, the command that reproduces the run).
``DIR/evaluations.json`` holds the periodic evaluations: every ``eval.freq`` steps the
deterministic policy runs ``eval.episodes`` episodes from seeds ``eval.seed ..``
(:func:`agents.evaluate.evaluate` on the training environment ``cfg.env``, by default
the default environment; seeds held out from training and from the benchmark's);
``best`` is the highest flutter-free fraction, ties broken by the least heating energy.

Loading: :class:`agents.saved.AgentSpec` (``AgentSpec.locate("ppo-default")`` or a
directory / json / zip path) gives an :class:`agents.saved.SB3Controller`.

This module, :mod:`agents.saved` and :mod:`smahc_env.sb3` are the only ones importing
stable-baselines3/torch; importing it is deferred to the functions that need them.
"""

from __future__ import annotations

import copy
import json
import math
import shlex
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError, real_number

from .saved import (
    ALGOS,
    NormStats,
    SB3Controller,
    _algo_class,
    agent_digests,
    physics_keys,
    standby_temperature,
)

__all__ = [
    "TrainConfig",
    "TrainResult",
    "default_config_path",
    "load_train_config",
    "train",
]

STRUCTURES = ("direct", "standby")
_TOP_KEYS = {"algo", "env_id", "timesteps", "seed", "n_envs", "action_repeat", "time_limit_minutes",
             "parallel", "structure", "env", "normalize", "eval", "checkpoint", "algo_kwargs",
             "policy", "lagrangian", "shield"}


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (from a TOML file, then CLI overrides).

    Attributes
    ----------
    algo : {"ppo", "sac", "ppo-lagrangian"}
        ``ppo-lagrangian``: PPO on the reward ``r - nu c`` with the dual step on ``nu``
        after each rollout (:mod:`agents.lagrangian`; needs v1's ``info["cost"]``).
    timesteps : int
        Environment control steps (summed over panels).
    seed : int
        Seeds the algorithm (torch, numpy) and the training panels (``seed + i``).
    n_envs : int
        Panels of the vector environment.
    action_repeat : int
        Control intervals per agent decision.
    time_limit_minutes : float or None
        Wall-clock limit (None: none). The run stops at the first rollout boundary past
        it and records the steps reached then (statistics as they were at that boundary),
        so that ``--timesteps <reached>`` without a limit reproduces the same model.
    parallel : bool or None
        Threaded vector kernel (None: when ``n_envs > 1``).
    structure : {"direct", "standby"}
        ``direct``: the policy's action is the environment's (commanded temperature).
        ``standby``: the policy commands the stand-by temperature ``T_sb = T_amb + (a +
        1)/2 (T_max - T_amb)`` of the model-based scheduler
        (:class:`agents.baselines.ScheduledController` with ``standby = T_sb``), which
        turns it into the environment's action every control interval (table look-up,
        lag inversion); :class:`StandbySchedulerVecEnv`.
    env : dict
        Environment keyword arguments of training (``observation``, reward weights, ...).
    normalize : dict
        ``VecNormalize`` options (``norm_obs``, ``norm_reward``, ``clip_obs``,
        ``clip_reward``); its ``gamma`` is the algorithm's.
    eval : dict
        ``freq`` (control steps), ``episodes``, ``seed``.
    checkpoint : dict
        ``freq`` (control steps).
    algo_kwargs : dict
        Keyword arguments of ``PPO`` / ``SAC``.
    policy : dict
        ``policy_kwargs`` (``net_arch``, ``activation_fn`` as ``"tanh"``/``"relu"``, ...).
    source : str
        Where the configuration came from.
    env_id : str
        Registered environment version (:data:`smahc_env.ENV_VERSIONS`); ``env`` is applied
        on top of its keyword arguments. Default ``smahc/PanelFlutter-v1``.
    lagrangian : dict
        ``ppo-lagrangian`` only: :class:`agents.lagrangian.LagrangianConfig`'s fields
        (``cost_limit``, ``lr``, ``nu_init``, ``nu_max``); filled with its defaults.
    shield : bool
        Train (and evaluate the snapshots) with every control interval's action raised to
        the floor's (:class:`agents.floor.Shield`; :mod:`agents.shielded`). ``"damping"`` in
        ``env["observation"]`` adds the estimated damping (:mod:`agents.shielded`).
    """

    algo: str
    timesteps: int
    seed: int = 0
    n_envs: int = 16
    action_repeat: int = 5
    time_limit_minutes: float | None = None
    parallel: bool | None = None
    structure: str = "direct"
    env: dict = field(default_factory=dict)
    normalize: dict = field(default_factory=dict)
    eval: dict = field(default_factory=dict)
    checkpoint: dict = field(default_factory=dict)
    algo_kwargs: dict = field(default_factory=dict)
    policy: dict = field(default_factory=dict)
    source: str = ""
    env_id: str = "smahc/PanelFlutter-v1"
    lagrangian: dict = field(default_factory=dict)
    shield: bool = False

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise SmahcInputError("algo", f"must be one of {ALGOS} (got {self.algo!r})")
        from smahc_env import env_version_kwargs

        env_version_kwargs(self.env_id)  # a known version
        for name, lo in (("timesteps", 1), ("seed", 0), ("n_envs", 1), ("action_repeat", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise SmahcInputError(name, f"must be an integer >= {lo} (got {v!r})")
            object.__setattr__(self, name, int(v))
        tl = self.time_limit_minutes
        if tl is not None:
            tl = real_number("time_limit_minutes", tl, positive=True)
            object.__setattr__(self, "time_limit_minutes", tl)
        if self.structure not in STRUCTURES:
            raise SmahcInputError("structure", f"must be one of {STRUCTURES} (got "
                                  f"{self.structure!r})")
        if not isinstance(self.shield, bool):
            raise SmahcInputError("shield", f"must be true or false (got {self.shield!r})")
        if self.parallel is not None and not isinstance(self.parallel, bool):
            raise SmahcInputError("parallel", f"must be true, false or absent (got "
                                  f"{self.parallel!r})")
        for name in ("env", "normalize", "eval", "checkpoint", "algo_kwargs", "policy",
                     "lagrangian"):
            v = getattr(self, name)
            if not isinstance(v, Mapping):
                raise SmahcInputError(name, f"must be a table (got {v!r})")
            object.__setattr__(self, name, dict(v))
        if self.algo == "ppo-lagrangian":
            from .lagrangian import LagrangianConfig

            object.__setattr__(self, "lagrangian",
                               LagrangianConfig.from_dict(self.lagrangian).to_dict())
        elif self.lagrangian:
            raise SmahcInputError("lagrangian", f"only for algo 'ppo-lagrangian' (got "
                                  f"{self.algo!r})")
        if "gamma" in self.normalize:
            raise SmahcInputError("normalize.gamma", "set [algo_kwargs].gamma instead (the "
                                  "reward normalisation uses the algorithm's discount)")
        ev = {"freq": 50_000, "episodes": 10, "seed": 5000}
        ev.update(self.eval)
        object.__setattr__(self, "eval", ev)
        ck = {"freq": 100_000}
        ck.update(self.checkpoint)
        object.__setattr__(self, "checkpoint", ck)
        for name, v in (("eval.freq", ev["freq"]), ("eval.episodes", ev["episodes"]),
                        ("checkpoint.freq", ck["freq"])):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise SmahcInputError(name, f"must be an integer >= 0 (got {v!r})")

    @property
    def gamma(self) -> float:
        return float(self.algo_kwargs.get("gamma", 0.99))

    def replace(self, **changes) -> TrainConfig:
        from dataclasses import replace

        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "algo", "env_id", "timesteps", "seed", "n_envs", "action_repeat", "time_limit_minutes",
            "parallel", "structure", "env", "normalize", "eval", "checkpoint", "algo_kwargs",
            "policy", "source", "lagrangian", "shield")}


def default_config_path(algo: str) -> Path:
    """``agents/hyperparams/<algo>.toml`` (read through :mod:`importlib.resources`)."""
    if algo not in ALGOS:
        raise SmahcInputError("algo", f"must be one of {ALGOS} (got {algo!r})")
    return Path(str(resources.files("agents").joinpath("hyperparams", f"{algo}.toml")))


def load_train_config(path=None, *, algo: str | None = None, **overrides) -> TrainConfig:
    """A :class:`TrainConfig` from a TOML file (default: the algorithm's shipped one).

    Parameters
    ----------
    path : str or Path, optional
        TOML file; default :func:`default_config_path` of ``algo``.
    algo : str, optional
        Required without ``path``; with it, must match the file's ``algo`` if given.
    **overrides
        Top-level fields (``timesteps``, ``seed``, ``n_envs``, ...); None values ignored.

    Raises
    ------
    SmahcInputError
        Unreadable file, unknown key, bad value (named).
    """
    if path is None:
        if algo is None:
            raise SmahcInputError("algo", "give an algorithm or a configuration file")
        p = default_config_path(algo)
    else:
        p = Path(path)
    from solver.config import read_toml_document
    from solver.errors import ConfigError

    if not p.exists():
        raise SmahcInputError("config", f"file not found: {p}")
    try:  # size, UTF-8, syntax and nesting depth (solver.limits)
        d = read_toml_document(p, what="training configuration")
    except ConfigError as exc:
        raise SmahcInputError("config", f"{p}: invalid TOML ({exc.reason})") from None
    unknown = sorted(set(d) - _TOP_KEYS)
    if unknown:
        raise SmahcInputError(f"config.{unknown[0]}", f"unknown key in {p}; known: "
                              f"{sorted(_TOP_KEYS)}")
    file_algo = d.get("algo")
    if algo is not None and file_algo is not None and file_algo != algo:
        raise SmahcInputError("algo", f"--algo {algo} but {p} is for {file_algo!r}")
    d["algo"] = algo or file_algo
    if d["algo"] is None:
        raise SmahcInputError("algo", f"{p} has no 'algo' key; pass --algo")
    d.setdefault("timesteps", 100_000)
    d.update({k: v for k, v in overrides.items() if v is not None})
    d["source"] = str(p)
    return TrainConfig(**d)


# ----------------------------------------------------------------------------- env wrappers
def _action_repeat_class():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ActionRepeatVecEnv(VecEnvWrapper):
        """Hold each action for ``k`` steps of the wrapped VecEnv; rewards summed.

        A sub-environment whose episode ends at repeat ``j < k`` reports ``done`` with the
        terminal observation and episode info of that step; its reward sum stops there
        (the remaining repeats run in its next episode with the same action, uncredited).
        """

        def __init__(self, venv, k: int):
            super().__init__(venv)
            self.k = int(k)
            self._actions = None

        def reset(self):
            return self.venv.reset()

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            n = self.num_envs
            total = np.zeros(n, dtype=np.float64)
            done_any = np.zeros(n, dtype=bool)
            out_infos: list = [None] * n
            obs = infos = None
            for _ in range(self.k):
                self.venv.step_async(self._actions)
                obs, rew, dones, infos = self.venv.step_wait()
                total += np.where(done_any, 0.0, rew)
                new = dones & ~done_any
                for i in np.flatnonzero(new):
                    out_infos[i] = infos[i]
                done_any |= dones
            for i in range(n):
                if out_infos[i] is None:
                    out_infos[i] = infos[i]
            return obs, total.astype(np.float32), done_any, out_infos

    return ActionRepeatVecEnv


def _standby_class():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from .baselines import ScheduledController

    class StandbySchedulerVecEnv(VecEnvWrapper):
        """The ``standby`` structure: agent action -> stand-by temperature -> scheduler.

        One :class:`ScheduledController` per panel (the vector env's table, ``T_max``,
        ``control_dt``, ``thermal_tau``) turns the held stand-by temperature into the
        environment's action every control interval, from the panel's last info
        (``lambda``, ``T``, ``T_amb``; the SB3 adapter copies them with
        ``info_keywords``). A panel that starts a new episode resets its scheduler.
        """

        def __init__(self, venv):
            super().__init__(venv)
            core = _panel_core(venv)
            tab, p = core.nominal_physics.table, core.params
            self.ctrls = [ScheduledController(tab.T, tab.lambda_cr, T_max=p.T_max,
                                              control_dt=p.control_dt,
                                              thermal_tau=p.thermal_tau)
                          for _ in range(venv.num_envs)]
            self._infos = None
            self._env_actions = np.zeros((venv.num_envs, 1), dtype=np.float32)

        def reset(self):
            obs = self.venv.reset()
            self._infos = list(self.venv.reset_infos)
            for c, info in zip(self.ctrls, self._infos, strict=True):
                c.reset(None, info)
            return obs

        def step_async(self, actions):
            a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
            for i, (c, info) in enumerate(zip(self.ctrls, self._infos, strict=True)):
                c.standby = standby_temperature(float(a[i]), float(info["T_amb"]), c.T_max)
                self._env_actions[i, 0] = c.act(None, info)[0]
            self.venv.step_async(self._env_actions)

        def step_wait(self):
            obs, rew, dones, infos = self.venv.step_wait()
            self._infos = infos
            for i in np.flatnonzero(dones):
                self.ctrls[i].reset(None, infos[i])
            return obs, rew, dones, infos

    return StandbySchedulerVecEnv


def build_train_env(cfg: TrainConfig, *, training: bool = True, dual=None):
    """``VecNormalize(ActionRepeatVecEnv([CostPenalty]([StandbySchedulerVecEnv]([Estimator]([Shield](SB3VecEnv(...)))))))``.

    ``dual`` (:class:`agents.lagrangian.DualState`, required for ``ppo-lagrangian``): the
    rewards are penalised per control step by ``nu c`` before the repeat and the
    normalisation.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from smahc_env import env_version_kwargs
    from smahc_env.observations import DAMPING_ITEM
    from smahc_env.sb3 import SB3VecEnv

    kw = env_version_kwargs(cfg.env_id, cfg.env)
    damping = DAMPING_ITEM in tuple(kw.get("observation") or ())
    if damping:
        kw["observation"] = tuple(x for x in kw["observation"] if x != DAMPING_ITEM)
    keys = ("lambda", "T", "T_amb") if cfg.structure == "standby" else ()
    if cfg.shield:
        from .shielded import FLOOR_INFO_KEYS

        keys = FLOOR_INFO_KEYS
    if cfg.algo == "ppo-lagrangian":
        keys = (*keys, "cost")
    venv = SB3VecEnv(num_envs=cfg.n_envs, parallel=cfg.parallel, info_keywords=keys, **kw)
    if cfg.shield:
        from smahc_env.env import PanelFlutterEnv

        from .floor import FloorController
        from .shielded import shield_vec_env

        single = PanelFlutterEnv(**kw)
        venv = shield_vec_env(venv, [FloorController.from_env(single)
                                     for _ in range(cfg.n_envs)])
        single.close()
    if damping:
        from .shielded import estimator_vec_env

        core = _panel_core(venv)
        venv = estimator_vec_env(venv, core.spec.n_sensors, core.params.control_dt,
                                 core.params.obs_clip)
    if cfg.structure == "standby":
        venv = _standby_class()(venv)
    if cfg.algo == "ppo-lagrangian":
        from .lagrangian import cost_penalty_vec_env

        if dual is None:
            raise SmahcInputError("dual", "ppo-lagrangian needs the multiplier's state")
        venv = cost_penalty_vec_env(venv, dual)
    if cfg.action_repeat > 1:
        venv = _action_repeat_class()(venv, cfg.action_repeat)
    nkw = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0, "clip_reward": 10.0}
    nkw.update(cfg.normalize)
    return VecNormalize(venv, training=training, gamma=cfg.gamma, **nkw)


def _policy_kwargs(policy: dict) -> dict:
    import torch

    pk = dict(policy)
    act = pk.get("activation_fn")
    if isinstance(act, str):
        table = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}
        if act not in table:
            raise SmahcInputError("policy.activation_fn", f"must be one of {list(table)}")
        pk["activation_fn"] = table[act]
    return pk


# ----------------------------------------------------------------------------- training
@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did.

    Attributes
    ----------
    out_dir : str
    final_dir, best_dir : str
        ``best_dir`` is None without periodic evaluation.
    timesteps : int
        Control steps run (summed over panels).
    requested_timesteps : int
    stopped_by : str
        ``"timesteps"`` or ``"time_limit"``.
    wall_time : float
        Seconds.
    evaluations : tuple of dict
        ``{"timesteps", "flutter_free_fraction", "heating_energy", ...}`` per evaluation.
    best : dict or None
        The best evaluation.
    reproduce : str
        Command line that reproduces the run.
    """

    out_dir: str
    final_dir: str
    best_dir: str | None
    timesteps: int
    requested_timesteps: int
    stopped_by: str
    wall_time: float
    evaluations: tuple
    best: dict | None
    reproduce: str

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def reproduce_command(cfg: TrainConfig, out_dir, timesteps: int | None = None) -> str:
    """``smahc train ...`` that reruns ``cfg`` exactly: ``timesteps`` (default the config's;
    the steps a time-limited run reached) and no wall-clock limit."""
    parts = ["smahc", "train", "--algo", cfg.algo, "--timesteps",
             str(timesteps if timesteps is not None else cfg.timesteps), "--seed", str(cfg.seed),
             "--n-envs", str(cfg.n_envs), "--out", str(out_dir)]
    if cfg.source:
        src = Path(cfg.source)
        try:
            src = src.resolve().relative_to(Path(__file__).resolve().parents[1])
        except ValueError:
            pass
        parts += ["--config", str(src)]
    parts += ["--time-limit", "0"]  # exact: these steps, whatever the machine's speed
    if cfg.parallel is not None:
        parts += ["--parallel" if cfg.parallel else "--serial"]
    if cfg.structure != "direct":
        parts += ["--structure", cfg.structure]
    return shlex.join(parts)


def _panel_core(venv):
    """The :class:`PanelBatch` under a stack of SB3 VecEnv wrappers."""
    v = venv
    for _ in range(10):
        if hasattr(v, "core"):
            return v.core
        v = getattr(v, "venv", None)
        if v is None:
            break
    return None



def code_version() -> dict:
    """``{"git_commit", "git_dirty"}`` of the source tree (empty outside a git checkout)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "solver", "smahc_env",
                                "agents"], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return {}
    if head.returncode != 0:
        return {}
    return {"git_commit": head.stdout.strip(), "git_dirty": bool(dirty.stdout.strip())}


def _save_agent(model, vn, cfg: TrainConfig, d: Path, meta: dict) -> None:
    d.mkdir(parents=True, exist_ok=True)
    model.save(str(d / "model.zip"))
    vn.save(str(d / "vecnormalize.pkl"))
    write_atomic(d / "obs_norm.json", json.dumps(NormStats.from_vecnormalize(vn).to_dict()))
    m = {"name": meta.get("name", d.name), "algo": cfg.algo, "model": "model.zip",
         "obs_norm": "obs_norm.json", "vecnormalize": "vecnormalize.pkl",
         "action_repeat": cfg.action_repeat, "observation": list(_observation(cfg)),
         "env_id": cfg.env_id,
         "structure": cfg.structure,
         "train_env": _jsonable(cfg.env), "config": _jsonable(cfg.to_dict()),
         **physics_keys(_panel_core(vn)), **_CODE_VERSION}
    if _DUAL:
        m["lagrangian"] = _dual_record(_DUAL[0])
    m.update(meta)
    m["sha256"] = agent_digests(d, m)  # checked before the files are loaded
    write_atomic(d / "agent.json", json.dumps(m, indent=1, sort_keys=True))


_CODE_VERSION: dict = {}
_DUAL: list = []  # the running ppo-lagrangian's DualState, recorded with each saved agent


def _dual_record(dual) -> dict:
    """The multiplier's configuration, present value and per-rollout history."""
    return {"config": dual.cfg.to_dict(), "nu": dual.nu, "history": list(dual.history)}


def _observation(cfg: TrainConfig) -> tuple:
    from smahc_env.observations import DAMPING_ITEM
    from smahc_env.params import make_params

    env = dict(cfg.env)
    obs = tuple(env.get("observation") or ())
    if DAMPING_ITEM not in obs:
        return make_params(**env).observation
    env["observation"] = tuple(x for x in obs if x != DAMPING_ITEM)
    return (*make_params(**env).observation, DAMPING_ITEM)


def _jsonable(x):
    from solver.io import to_jsonable

    return to_jsonable(x)


def write_atomic(path, text: str) -> None:
    from solver.io import write_atomic as _w

    _w(path, text)


def train(cfg: TrainConfig, out_dir, *, progress: bool = True, verbose: int = 0) -> TrainResult:
    """Train ``cfg.algo`` and write models, statistics and evaluations to ``out_dir``.

    Parameters
    ----------
    cfg : TrainConfig
    out_dir : str or Path
        Created if missing; existing files are overwritten.
    progress : bool
        tqdm progress bar (stderr).
    verbose : int
        SB3 verbosity.

    Returns
    -------
    TrainResult
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from .evaluate import evaluate

    torch.set_num_threads(1)
    _CODE_VERSION.clear()
    _CODE_VERSION.update(code_version())
    _DUAL.clear()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    dual = None
    if cfg.algo == "ppo-lagrangian":
        from .lagrangian import DualState, LagrangianConfig

        dual = DualState(LagrangianConfig.from_dict(cfg.lagrangian))
    venv = build_train_env(cfg, dual=dual)
    if dual is not None:
        _DUAL.append(dual)
    ar = cfg.action_repeat
    algo_cls = _algo_class(cfg.algo)
    model = algo_cls("MlpPolicy", venv, seed=cfg.seed, device="cpu", verbose=verbose,
                     policy_kwargs=_policy_kwargs(cfg.policy), **cfg.algo_kwargs)
    obs_groups = _observation(cfg)
    evals: list[dict] = []
    best: dict = {}
    eval_env = dict(cfg.env)  # the training task (the default environment by default)

    def env_steps(m) -> int:
        return int(m.num_timesteps) * ar

    class _Snapshot:
        """Controller of the current policy and statistics (built on the eval env)."""

        name = cfg.algo
        env_overrides = {"observation": obs_groups}

        def __init__(self, env):
            sched = None
            if cfg.structure == "standby":
                from .baselines import ScheduledController

                sched = ScheduledController.from_env(env)
            self._c = SB3Controller(model, NormStats.from_vecnormalize(venv), action_repeat=ar,
                                    observation=obs_groups, scheduler=sched, name=cfg.algo)
            if cfg.shield:
                from .floor import FloorController, Shield

                self._c = Shield(self._c, FloorController.from_env(env))

        def reset(self, seed=None, info=None):
            self._c.reset(seed, info)

        def act(self, obs, info):
            return self._c.act(obs, info)

    class _Callback(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None
            self.next_eval = cfg.eval["freq"] if cfg.eval["freq"] > 0 else None
            self.next_ckpt = cfg.checkpoint["freq"] if cfg.checkpoint["freq"] > 0 else None
            self.stopped_by = "timesteps"
            self.last = 0
            self.stop = False
            self.boundary = None  # (env steps, obs_rms, ret_rms) at the last rollout end

        def _on_training_start(self):
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(total=cfg.timesteps, unit="step", desc=f"train {cfg.algo}",
                                smoothing=0.05)

        def _evaluate(self, n):
            res = evaluate(_Snapshot, episodes=cfg.eval["episodes"], seed=cfg.eval["seed"],
                           env_kwargs=eval_env, env_id=cfg.env_id, oracle=False)
            s = res.summary()
            row = {"timesteps": n, "wall_time": time.perf_counter() - t_start,
                   **{k: s[k] for k in ("flutter_free_fraction", "heating_energy",
                                        "max_amplitude_over_h", "time_beyond_lambda_cr",
                                        "mean_reward")}}
            evals.append(row)
            write_atomic(out / "evaluations.json", json.dumps(_jsonable(evals), indent=1))
            key = (row["flutter_free_fraction"], -row["heating_energy"])
            if not best or key > (best["flutter_free_fraction"], -best["heating_energy"]):
                best.clear()
                best.update(row)
                _save_agent(model, venv, cfg, out / "best",
                            {"name": f"{cfg.algo}-best", "timesteps": n, "evaluation": row})
            if self.bar is not None:
                self.bar.set_postfix(free=f"{row['flutter_free_fraction']:.2f}",
                                     heat=f"{row['heating_energy']:.1f}")

        def _on_rollout_start(self):
            if cfg.time_limit_minutes is not None and self.boundary is not None and \
                    time.perf_counter() - t_start > 60.0 * cfg.time_limit_minutes:
                self.stop = True
                self.stopped_by = "time_limit"

        def _on_rollout_end(self):
            if dual is not None:  # the dual step, then the rollout's row on disk
                dual.end_rollout(env_steps(self.model))
                write_atomic(out / "lagrangian.json", json.dumps(
                    _jsonable(_dual_record(dual)), indent=1))
            self.boundary = (env_steps(self.model), copy.deepcopy(venv.obs_rms),
                             copy.deepcopy(venv.ret_rms))

        def _on_step(self) -> bool:
            if self.stop:  # first step of a rollout past the time limit: not counted
                return False
            n = env_steps(self.model)
            if self.bar is not None:
                self.bar.update(n - self.last)
            self.last = n
            if self.next_eval is not None and n >= self.next_eval:
                self._evaluate(n)
                while self.next_eval <= n:
                    self.next_eval += cfg.eval["freq"]
            if self.next_ckpt is not None and n >= self.next_ckpt:
                _save_agent(self.model, venv, cfg, out / "checkpoints" / f"step_{n}",
                            {"name": f"{cfg.algo}-step-{n}", "timesteps": n})
                while self.next_ckpt <= n:
                    self.next_ckpt += cfg.checkpoint["freq"]
            return True

        def _on_training_end(self):
            if self.bar is not None:
                self.bar.close()

    cb = _Callback()
    total_agent_steps = max(1, math.ceil(cfg.timesteps / ar))
    try:
        model.learn(total_timesteps=total_agent_steps, callback=cb, progress_bar=False)
    finally:
        venv.close()
    n = env_steps(model)
    if cb.stop:  # back to the rollout boundary: what `--timesteps n` reproduces
        n, venv.obs_rms, venv.ret_rms = cb.boundary
    if cfg.eval["freq"] > 0 and cfg.eval["episodes"] > 0 and (not evals or
                                                              evals[-1]["timesteps"] != n):
        cb._evaluate(n)
    wall = time.perf_counter() - t_start
    cmd = reproduce_command(cfg, out, None if cb.stopped_by == "timesteps" else n)
    meta = {"name": f"{cfg.algo}-final", "timesteps": n, "requested_timesteps": cfg.timesteps,
            "stopped_by": cb.stopped_by, "wall_time": wall, "reproduce": cmd,
            "final_evaluation": evals[-1] if evals else None}
    _save_agent(model, venv, cfg, out / "final", meta)
    if best:
        bmeta = json.loads((out / "best" / "agent.json").read_text())
        bmeta["reproduce"] = cmd
        bmeta["run_wall_time"] = wall
        write_atomic(out / "best" / "agent.json", json.dumps(bmeta, indent=1, sort_keys=True))
    result = TrainResult(out_dir=str(out), final_dir=str(out / "final"),
                         best_dir=str(out / "best") if best else None, timesteps=n,
                         requested_timesteps=cfg.timesteps, stopped_by=cb.stopped_by,
                         wall_time=wall, evaluations=tuple(evals),
                         best=dict(best) if best else None, reproduce=cmd)
    write_atomic(out / "train_result.json", json.dumps(_jsonable(result.to_dict()), indent=1))
    _DUAL.clear()
    return result
