r"""A saved agent as a controller: its files, its observation statistics, its policy.

``AgentSpec.locate("ppo-default")`` (a shipped agent of ``agents/models``, or a run
directory written by ``smahc train``, its ``agent.json`` or its model ``.zip``) reads
``agent.json`` (algorithm, action repeat, observation groups, structure, the ROM / table
keys of training); :meth:`AgentSpec.controller` loads the model (CPU) and the
observation statistics (``obs_norm.json``, :class:`NormStats`) and gives an
:class:`SB3Controller`, a deterministic :class:`agents.base.Controller`. A ``standby``
agent drives a :class:`agents.baselines.ScheduledController` through
:func:`standby_temperature`. Loading a model on a panel other than the one it was trained
on warns (:class:`AgentModelWarning`).

Why a module of its own: running a saved agent is what evaluation needs
(:func:`agents.evaluate.resolve_controller`) and what training writes
(:func:`agents.sb3.train`); it has nothing to do with training itself. Both import it,
so that ``agents.sb3 -> agents.evaluate -> agents.saved`` has no cycle. stable-baselines3
and torch are imported only inside the functions that load a model.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError

from .base import as_action, temperature_for_action

__all__ = [
    "ALGOS",
    "MODELS_DIR",
    "AgentModelWarning",
    "AgentSpec",
    "NormStats",
    "SB3Controller",
    "SHIPPED",
    "agent_digests",
    "file_sha256",
    "physics_keys",
    "shipped_agents",
    "standby_temperature",
]

#: Algorithms of a saved (and a trained) agent (``ppo-lagrangian``: SB3's PPO trained on the
#: penalised reward of :mod:`agents.lagrangian`; its model is a PPO model).
ALGOS = ("ppo", "sac", "ppo-lagrangian")
#: The shipped agents' names (``agents/models/<name>.json`` and the files it names).
SHIPPED = ("ppo-default", "sac-default", "ppo-lagrangian")
#: The directory of the shipped agents (:data:`SHIPPED`).
MODELS_DIR = Path(__file__).resolve().parent / "models"


class AgentModelWarning(UserWarning):
    """A saved agent is evaluated on a panel model other than the one it was trained on."""


# ----------------------------------------------------------------------------- normalisation
@dataclass(frozen=True, eq=False)
class NormStats:
    """Observation normalisation of ``VecNormalize``: ``clip((o - mean)/sqrt(var + eps))``.

    Attributes
    ----------
    mean, var : ndarray, shape (dim,)
    count : float
    clip_obs, epsilon : float
    enabled : bool
        False: observations pass unchanged (``norm_obs = false``).
    """

    mean: np.ndarray
    var: np.ndarray
    count: float
    clip_obs: float
    epsilon: float
    enabled: bool = True

    def __post_init__(self):
        for name in ("mean", "var"):
            a = np.array(getattr(self, name), dtype=np.float64).ravel()
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.mean.shape != self.var.shape:
            raise SmahcInputError("obs_norm", "mean and var have different lengths")

    @classmethod
    def from_vecnormalize(cls, vn) -> NormStats:
        rms = vn.obs_rms
        return cls(rms.mean.copy(), rms.var.copy(), float(rms.count), float(vn.clip_obs),
                   float(vn.epsilon), bool(vn.norm_obs))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        if not self.enabled:
            return o.astype(np.float32)
        return np.clip((o - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs,
                       self.clip_obs).astype(np.float32)

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": self.count,
                "clip_obs": self.clip_obs, "epsilon": self.epsilon, "enabled": self.enabled}

    @classmethod
    def load(cls, path) -> NormStats:
        """Read ``obs_norm.json``, validated: ``mean`` and ``var`` flat lists of the same
        length of finite numbers (``var >= 0``), ``count >= 0``, ``clip_obs > 0``,
        ``epsilon >= 0`` finite, ``enabled`` a bool.

        Raises
        ------
        SmahcInputError
            Naming ``obs_norm``, the file and the field.
        """
        try:
            d = json.loads(Path(path).read_bytes().decode("utf-8"))
        except (OSError, ValueError, RecursionError) as exc:  # ValueError: JSON, UTF-8
            raise SmahcInputError("obs_norm", f"cannot read {path}: {exc}") from None
        why = _norm_problem(d)
        if why is not None:
            raise SmahcInputError("obs_norm", f"{path}: {why}")
        return cls(d["mean"], d["var"], float(d["count"]), float(d["clip_obs"]),
                   float(d["epsilon"]), d.get("enabled", True))


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _norm_problem(d) -> str | None:
    """Why a parsed ``obs_norm.json`` is not valid statistics (None if it is)."""
    if not isinstance(d, dict):
        return "not a JSON object"
    for k in ("mean", "var"):
        v = d.get(k)
        if not (isinstance(v, list) and v and all(_finite(x) for x in v)):
            return f"{k} must be a non-empty list of finite numbers"
    if len(d["mean"]) != len(d["var"]):
        return "mean and var have different lengths"
    if any(x < 0 for x in d["var"]):
        return "var must be >= 0"
    for k, ok in (("count", lambda x: x >= 0), ("clip_obs", lambda x: x > 0),
                  ("epsilon", lambda x: x >= 0)):
        if not (_finite(d.get(k)) and ok(d[k])):
            return f"{k} must be a finite number ({'> 0' if k == 'clip_obs' else '>= 0'})"
    if not isinstance(d.get("enabled", True), bool):
        return "enabled must be true or false"
    return None


def file_sha256(path) -> str:
    """sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def agent_digests(directory, meta: dict) -> dict:
    """``{"model": sha256, "obs_norm": sha256}`` of the files ``meta`` names in
    ``directory`` (recorded in ``agent.json`` as ``sha256``; checked on load)."""
    base = Path(directory)
    return {k: file_sha256(base / meta[k]) for k in ("model", "obs_norm")}


# ----------------------------------------------------------------------------- controller
class SB3Controller:
    """A trained SB3 policy as a :class:`agents.base.Controller` (deterministic actions).

    Parameters
    ----------
    model : stable_baselines3 BaseAlgorithm
    norm : NormStats
        Observation statistics of training.
    action_repeat : int
        Control intervals per decision (the action is held in between, as in training).
    observation : tuple of str
        Observation groups the policy was trained on (its ``env_overrides``).
    scheduler : ScheduledController, optional
        ``structure = "standby"``: the policy's action sets the scheduler's stand-by
        temperature (held over ``action_repeat`` intervals), the scheduler acts.
    name : str
    """

    def __init__(self, model, norm: NormStats, *, action_repeat: int = 1,
                 observation=None, scheduler=None, name: str = "sb3"):
        self.model = model
        self.norm = norm
        self.action_repeat = int(action_repeat)
        self.scheduler = scheduler
        self.name = name
        self.env_overrides = {} if observation is None else {"observation": tuple(observation)}
        self._k = 0
        self._a = as_action(-1.0)

    def reset(self, seed=None, info=None) -> None:
        self._k = 0
        if self.scheduler is not None:
            self.scheduler.reset(seed, info)

    def act(self, obs, info) -> np.ndarray:
        if self._k % self.action_repeat == 0:
            a, _ = self.model.predict(self.norm(obs), deterministic=True)
            self._a = as_action(np.asarray(a).reshape(-1)[0])
        self._k += 1
        if self.scheduler is None:
            return self._a
        self.scheduler.standby = standby_temperature(float(self._a[0]), float(info["T_amb"]),
                                                     self.scheduler.T_max)
        return self.scheduler.act(obs, info)


def standby_temperature(a: float, T_amb: float, T_max: float) -> float:
    """Stand-by temperature of the ``standby`` structure: the temperature the action ``a``
    commands (:func:`agents.base.temperature_for_action`)."""
    return temperature_for_action(a, T_amb, T_max)


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC, "ppo-lagrangian": PPO}[algo]


@dataclass(frozen=True)
class AgentSpec:
    """A saved agent: ``agent.json`` and the files it names (``model``, ``obs_norm``).

    Attributes
    ----------
    path : Path
        The ``agent.json`` (or ``<name>.json`` of a shipped agent).
    name : str
    algo : str
    action_repeat : int
    observation : tuple of str
    meta : dict
        The whole JSON.
    """

    path: Path
    name: str
    algo: str
    action_repeat: int
    observation: tuple
    meta: dict

    @classmethod
    def load(cls, path) -> AgentSpec:
        p = Path(path)
        try:
            meta = json.loads(p.read_text())
        except (OSError, ValueError) as exc:  # ValueError: bad JSON or not UTF-8
            raise SmahcInputError("controller", f"cannot read agent file {p}: {exc}") from None
        if not isinstance(meta, dict):
            raise SmahcInputError("controller", f"{p}: agent file is not a JSON object")
        for k in ("algo", "model", "obs_norm", "action_repeat", "observation"):
            if k not in meta:
                raise SmahcInputError("controller", f"{p}: agent file lacks {k!r}")
        ar, obs = meta["action_repeat"], meta["observation"]
        if type(ar) is not int or ar < 1:
            raise SmahcInputError("controller", f"{p}: action_repeat must be an integer >= 1 "
                                  f"(got {ar!r})")
        if not (isinstance(obs, list) and all(isinstance(x, str) for x in obs)):
            raise SmahcInputError("controller", f"{p}: observation must be a list of group "
                                  f"names (got {obs!r})")
        for k in ("algo", "model", "obs_norm"):
            if not isinstance(meta[k], str):
                raise SmahcInputError("controller", f"{p}: {k} must be a string "
                                      f"(got {meta[k]!r})")
        digests = meta.get("sha256")
        if digests is None and p.parent == MODELS_DIR:
            raise SmahcInputError("controller", f"{p}: a shipped agent must record the sha256 "
                                  "of its files")
        if digests is not None and not (
                isinstance(digests, dict) and set(digests) == {"model", "obs_norm"}
                and all(isinstance(v, str) and len(v) == 64 for v in digests.values())):
            raise SmahcInputError("controller", f"{p}: sha256 must be {{'model': hex, "
                                  f"'obs_norm': hex}} (got {digests!r})")
        return cls(p, str(meta.get("name", p.parent.name)), str(meta["algo"]),
                   int(meta["action_repeat"]), tuple(meta["observation"]), meta)

    @classmethod
    def locate(cls, spec: str) -> AgentSpec:
        """A shipped agent name, a run directory (``final/`` inside), a json or a model zip."""
        shipped = shipped_agents()
        if spec in shipped:
            return cls.load(shipped[spec])
        p = Path(spec)
        if p.is_dir():
            for cand in (p / "agent.json", p / "final" / "agent.json"):
                if cand.is_file():
                    return cls.load(cand)
            raise SmahcInputError("controller", f"{p}: no agent.json (nor final/agent.json)")
        if p.suffix == ".zip" and p.is_file():
            for cand in (p.with_suffix(".json"), p.parent / "agent.json"):
                if cand.is_file():
                    return cls.load(cand)
            raise SmahcInputError("controller", f"{p}: no agent json next to the model")
        if p.suffix == ".json" and p.is_file():
            return cls.load(p)
        from .baselines import BASELINES

        raise SmahcInputError("controller", f"unknown controller {spec!r}: not one of "
                              f"{list(BASELINES) + list(shipped)} nor an agent path")

    def verify_files(self) -> None:
        """Check the model and statistics files against the sha256 that ``agent.json``
        records (``sha256``; required for the shipped agents), before anything loads them.

        Raises
        ------
        SmahcInputError
            A file is missing or its digest differs (corrupt or replaced).
        """
        digests = self.meta.get("sha256")
        if not digests:
            return
        base = self.path.parent
        for k in ("model", "obs_norm"):
            f = base / self.meta[k]
            try:
                got = file_sha256(f)
            except OSError as exc:
                raise SmahcInputError("controller", f"{self.path}: cannot read {k} file {f}: "
                                      f"{exc.strerror or exc}") from None
            if got != digests[k]:
                raise SmahcInputError("controller", f"{self.path}: {k} file {f} does not match "
                                      "the sha256 recorded in the agent file (corrupt or "
                                      "replaced)")

    @property
    def env_overrides(self) -> dict:
        return {"observation": self.observation}

    def controller(self, env=None):
        """Load the model (CPU) and statistics; ``env`` only checks the observation size.
        An agent trained with the shield (``config.shield``, :mod:`agents.shielded`) comes
        as ``Shield(agent, FloorController.from_env(env))``, as it was trained."""
        base = self.path.parent
        self.verify_files()
        import torch

        torch.set_num_threads(1)
        model = _algo_class(self.algo).load(str(base / self.meta["model"]), device="cpu")
        norm = NormStats.load(base / self.meta["obs_norm"])
        if env is not None:
            got = physics_keys(getattr(env.unwrapped, "core", None))
            for k, v in got.items():
                want = self.meta.get(k)
                if want and v and want != v:
                    warnings.warn(f"{self.name}: trained on another panel model ({k} "
                                  f"{want[:12]}..., this environment {v[:12]}...): the solver "
                                  "or configuration changed since training; retrain for "
                                  "trustworthy numbers", AgentModelWarning, stacklevel=2)
            dim = env.observation_space.shape[0]
            if model.observation_space.shape[0] != dim or norm.mean.size != dim:
                raise SmahcInputError("controller", f"{self.name}: trained on observations of "
                                      f"size {norm.mean.size}, the environment gives {dim}")
        scheduler = None
        if self.meta.get("structure", "direct") == "standby":
            if env is None:
                raise SmahcInputError("controller", f"{self.name}: a 'standby' agent needs the "
                                      "environment (its flutter table and thermal lag)")
            from .baselines import ScheduledController

            scheduler = ScheduledController.from_env(env, **self.meta.get("scheduler", {}))
        ctrl = SB3Controller(model, norm, action_repeat=self.action_repeat,
                             observation=self.observation, scheduler=scheduler, name=self.name)
        if (self.meta.get("config") or {}).get("shield"):  # trained in the shield's loop
            if env is None:
                raise SmahcInputError("controller", f"{self.name}: a shielded agent needs the "
                                      "environment (its floor)")
            from .floor import FloorController, Shield

            return Shield(ctrl, FloorController.from_env(env), name=self.name)
        return ctrl


def shipped_agents() -> dict[str, Path]:
    """``{"ppo-default": path, ...}``: the agents shipped in ``agents/models`` (json present)."""
    out = {}
    for name in SHIPPED:
        p = MODELS_DIR / f"{name}.json"
        if p.is_file():
            out[name] = p
    return out


def physics_keys(core) -> dict:
    """Cache keys of the ROM and the flutter table an environment runs on."""
    if core is None:
        return {}
    return {"rom_key": str(getattr(core.rom, "key", "")),
            "table_key": str(getattr(core.physics.table, "key", ""))}
