r"""PPO-Lagrangian: the constrained baseline on the safety rule's per-step cost.

The constrained problem (a CMDP, Altman 1999): maximise the return ``J_r`` subject to the
expected episode cost ``J_c = E[sum_k c_k] <= d``, with ``c_k = info["cost"]`` (1.0 when
``lambda > lambda_s(T)`` after step ``k``, the safety rule of :mod:`smahc_env.safety`; the
Safety-Gymnasium convention). Its Lagrangian relaxation ``min_{nu >= 0} max_pi J_r - nu
(J_c - d)`` is solved by the primal-dual iteration of PPO-Lagrangian (Ray, Achiam &
Amodei 2019, "Benchmarking Safe Exploration in Deep RL", sec. 5): the policy is trained by
stable-baselines3's PPO on the penalised reward

.. math::

    \tilde r_k = r_k - \nu\, c_k ,

with ``nu`` held fixed during a rollout, and after each rollout the multiplier takes a
projected gradient step on the dual,

.. math::

    \nu \leftarrow \max\bigl(0,\ \nu + \eta\,(\bar J_c - d)\bigr),

``bar J_c`` the mean cost of the episodes that ended in that rollout (none ended: no
step). The cost limit ``d`` is in control steps beyond the rule per episode.

Why not OmniSafe: its release 0.5.0 needs safety-gymnasium 1.0.0, which pins
``gymnasium==0.28.1`` (this stack: 1.4), ``pygame==2.1.0`` (no wheel for Python 3.11; its
build fails without SDL), ``mujoco==2.3.3`` and OmniSafe itself ``pandas==2.0.3``
(checked with ``pip install --dry-run omnisafe`` in a throwaway venv).

The pure parts (:class:`LagrangianConfig`, :func:`dual_update`, :class:`DualState`) need
no stable-baselines3; :func:`cost_penalty_vec_env` imports it (deferred, at the edge).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from solver.errors import SmahcInputError, real_number

__all__ = [
    "DualState",
    "LagrangianConfig",
    "cost_penalty_vec_env",
    "dual_update",
]


@dataclass(frozen=True)
class LagrangianConfig:
    """The dual side of PPO-Lagrangian (the ``[lagrangian]`` table of the TOML file).

    Attributes
    ----------
    cost_limit : float
        ``d``: the allowed mean episode cost, in control steps beyond ``lambda_s(T)`` per
        episode (>= 0).
    lr : float
        ``eta``: the dual step size, multiplier units per step of excess cost (> 0).
    nu_init : float
        Initial multiplier ``nu_0 >= 0`` (reward units per unit cost).
    nu_max : float or None
        Optional upper bound on ``nu`` (None: none).
    """

    cost_limit: float = 1.0
    lr: float = 0.005
    nu_init: float = 0.0
    nu_max: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "cost_limit", real_number(
            "lagrangian.cost_limit", self.cost_limit, nonnegative=True))
        object.__setattr__(self, "lr", real_number("lagrangian.lr", self.lr, positive=True))
        n0 = real_number("lagrangian.nu_init", self.nu_init, nonnegative=True)
        object.__setattr__(self, "nu_init", n0)
        if self.nu_max is not None:
            nm = real_number("lagrangian.nu_max", self.nu_max, positive=True)
            if nm < n0:
                raise SmahcInputError("lagrangian.nu_max", f"must be >= nu_init (got {nm!r})")
            object.__setattr__(self, "nu_max", nm)

    @classmethod
    def from_dict(cls, d) -> LagrangianConfig:
        """From the TOML table; unknown keys are named in the error."""
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise SmahcInputError("lagrangian", f"must be a table (got {d!r})")
        known = {"cost_limit", "lr", "nu_init", "nu_max"}
        extra = sorted(set(d) - known)
        if extra:
            raise SmahcInputError(f"lagrangian.{extra[0]}", f"unknown key; known: {sorted(known)}")
        return cls(**dict(d))

    def to_dict(self) -> dict:
        return {"cost_limit": self.cost_limit, "lr": self.lr, "nu_init": self.nu_init,
                "nu_max": self.nu_max}


def dual_update(nu: float, mean_episode_cost: float, cfg: LagrangianConfig) -> float:
    """One projected dual step: ``max(0, nu + eta (J_c - d))``, capped at ``nu_max``.

    Parameters
    ----------
    nu : float
        The multiplier ``nu >= 0``.
    mean_episode_cost : float
        ``bar J_c``: the mean cost of the episodes of the rollout (control steps).
    cfg : LagrangianConfig

    Returns
    -------
    float
        The next multiplier (``>= 0``; ``nu`` itself when ``mean_episode_cost`` is NaN: no
        episode ended).
    """
    if not math.isfinite(mean_episode_cost):
        return float(nu)
    out = max(0.0, float(nu) + cfg.lr * (float(mean_episode_cost) - cfg.cost_limit))
    if cfg.nu_max is not None:
        out = min(out, cfg.nu_max)
    return out


class DualState:
    """The multiplier and what the rollouts saw (mutable, owned by the training loop).

    Attributes
    ----------
    nu : float
    episode_costs : list of float
        Costs of the episodes ended since the last :meth:`end_rollout`.
    steps, cost_sum : int, float
        Control steps and their summed cost since the last :meth:`end_rollout`.
    history : list of dict
        Per rollout: ``timesteps`` (control steps so far), ``nu`` (used in the rollout),
        ``episodes``, ``mean_episode_cost``, ``cost_rate`` (cost per control step),
        ``nu_next``.
    """

    def __init__(self, cfg: LagrangianConfig):
        self.cfg = cfg
        self.nu = cfg.nu_init
        self.episode_costs: list[float] = []
        self.steps = 0
        self.cost_sum = 0.0
        self.history: list[dict] = []

    def end_rollout(self, timesteps: int) -> dict:
        """Dual step on the rollout's ended episodes; returns (and records) its row."""
        costs = np.asarray(self.episode_costs, dtype=np.float64)
        mean = float(costs.mean()) if costs.size else float("nan")
        nxt = dual_update(self.nu, mean, self.cfg)
        row = {"timesteps": int(timesteps), "nu": self.nu, "episodes": int(costs.size),
               "mean_episode_cost": mean if costs.size else None,
               "cost_rate": self.cost_sum / self.steps if self.steps else None,
               "nu_next": nxt}
        self.history.append(row)
        self.nu = nxt
        self.episode_costs.clear()
        self.steps = 0
        self.cost_sum = 0.0
        return row


def cost_penalty_vec_env(venv, dual: DualState):
    """``venv`` with rewards ``r - nu c`` (``c`` its infos' ``"cost"``), episodes' costs
    collected in ``dual``.

    Parameters
    ----------
    venv : stable_baselines3 VecEnv
        One control step per step (below the action repeat), whose infos carry ``"cost"``
        (:class:`smahc_env.sb3.SB3VecEnv` with ``info_keywords`` including it).
    dual : DualState

    Returns
    -------
    VecEnvWrapper
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class CostPenaltyVecEnv(VecEnvWrapper):
        """Penalised reward ``r - nu c`` per control step; episode costs into ``dual``."""

        def __init__(self, inner):
            super().__init__(inner)
            self.dual = dual
            self._ep_cost = np.zeros(inner.num_envs, dtype=np.float64)

        def reset(self):
            self._ep_cost[:] = 0.0
            return self.venv.reset()

        def step_async(self, actions):
            self.venv.step_async(actions)

        def step_wait(self):
            obs, rew, dones, infos = self.venv.step_wait()
            try:
                c = np.array([float(i["cost"]) for i in infos], dtype=np.float64)
            except KeyError:
                raise SmahcInputError("env", "PPO-Lagrangian needs info['cost'] (v1's safety "
                                      "rule; v0 has none)") from None
            self._ep_cost += c
            self.dual.steps += c.size
            self.dual.cost_sum += float(c.sum())
            for i in np.flatnonzero(dones):
                self.dual.episode_costs.append(float(self._ep_cost[i]))
                infos[i]["episode_cost"] = float(self._ep_cost[i])
                self._ep_cost[i] = 0.0
            return obs, (rew - self.dual.nu * c).astype(np.float32), dones, infos

    return CostPenaltyVecEnv(venv)
