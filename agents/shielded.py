r"""Training in the loop of the shield, with the estimated damping in the observation.

Two stable-baselines3 ``VecEnvWrapper`` s over :class:`smahc_env.sb3.SB3VecEnv` (below the
action repeat and the normalisation, so that they act at every control interval, as the
single environment and :class:`agents.floor.Shield` do at evaluation):

* :func:`shield_vec_env`: one :class:`agents.floor.FloorController` per panel (the
  member-robust floor of the training family, :meth:`FloorController.from_env` on a single
  environment of the same keywords); each panel's action is raised to its floor's,
  ``max(a, a_floor)``, exactly :class:`agents.floor.Shield`'s rule, and the floor's observer
  told the command played. The floor reads the step's info (``lambda``, ``T``,
  ``T_measured``, ``T_amb``, ``T_amb_measured``; with same-step autoreset the info of a
  panel that starts a new episode is the new episode's, and its floor is reset on it).
* :func:`estimator_vec_env`: one :func:`smahc_env.observations.damping_estimator` per panel,
  fed the panel's observed sensor components at every step and reset with its episode; the
  observation gains the ``"damping"`` feature, computed as
  :class:`smahc_env.env.PanelFlutterEnv` computes it (also for ``terminal_observation``), so
  that a policy trained here sees at evaluation what it saw in training.

This module imports stable-baselines3 only inside the factories (an optional dependency).
"""

from __future__ import annotations

import math

import numpy as np

from .base import action_for_temperature, temperature_for_action

__all__ = ["FLOOR_INFO_KEYS", "estimator_vec_env", "shield_vec_env"]

#: the info keys the floor reads (:meth:`agents.floor.FloorController.command`)
FLOOR_INFO_KEYS = ("lambda", "T", "T_amb", "T_measured", "T_amb_measured")


def shield_vec_env(venv, floors):
    """``venv`` (an :class:`smahc_env.sb3.SB3VecEnv` with :data:`FLOOR_INFO_KEYS` among its
    ``info_keywords``) with every panel's action raised to its floor's (module docstring).

    Parameters
    ----------
    venv : SB3VecEnv
    floors : sequence of FloorController
        One per panel.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ShieldVecEnv(VecEnvWrapper):
        def __init__(self, venv, floors):
            super().__init__(venv)
            self.floors = list(floors)
            self._infos = None
            self.interventions = 0
            self.decisions = 0

        def reset(self):
            obs = self.venv.reset()
            self.reset_infos = list(self.venv.reset_infos)
            self._infos = list(self.reset_infos)
            for f, info in zip(self.floors, self._infos, strict=True):
                f.reset(None, info)
            return obs

        def step_async(self, actions):
            a = np.array(actions, dtype=np.float32).reshape(self.num_envs, -1)
            for i, (f, info) in enumerate(zip(self.floors, self._infos, strict=True)):
                x = float(a[i, 0])
                x = min(max(x, -1.0), 1.0) if math.isfinite(x) else 1.0
                ta = float(info.get("T_amb_measured", info["T_amb"]))
                af = action_for_temperature(f.command(info), ta, f.T_max)
                self.decisions += 1
                if af > x:
                    self.interventions += 1
                    x = af
                else:
                    f.played(temperature_for_action(x, ta, f.T_max))
                a[i, 0] = x
            self.venv.step_async(a)

        def step_wait(self):
            obs, rew, dones, infos = self.venv.step_wait()
            self._infos = infos
            for i in np.flatnonzero(dones):
                self.floors[i].reset(None, infos[i])
            return obs, rew, dones, infos

    return ShieldVecEnv(venv, floors)


def estimator_vec_env(venv, n_sensors: int, control_dt: float, obs_clip: float):
    """``venv`` with the ``"damping"`` feature appended to every observation (module
    docstring); ``n_sensors`` of the observation's ``sensors`` group (its first ``2 n_s``
    components)."""
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from smahc_env.observations import damping_estimator

    class EstimatorVecEnv(VecEnvWrapper):
        def __init__(self, venv):
            c = float(obs_clip)
            dim = venv.observation_space.shape[0] + 1
            super().__init__(venv, observation_space=spaces.Box(-c, c, (dim,), np.float32))
            self.est = [damping_estimator(n_sensors, control_dt) for _ in range(venv.num_envs)]
            self.clip = c

        def _feature(self, i, o):
            e = self.est[i]
            e.update(o[: e.ns])
            return np.float32(min(max(e.feature(), 0.0), self.clip))

        def reset(self):
            obs = self.venv.reset()
            self.reset_infos = list(self.venv.reset_infos)
            out = np.empty((obs.shape[0], obs.shape[1] + 1), dtype=np.float32)
            out[:, :-1] = obs
            for i, e in enumerate(self.est):
                e.reset()
                out[i, -1] = self._feature(i, obs[i])
            return out

        def step_async(self, actions):
            self.venv.step_async(actions)

        def step_wait(self):
            obs, rew, dones, infos = self.venv.step_wait()
            out = np.empty((obs.shape[0], obs.shape[1] + 1), dtype=np.float32)
            out[:, :-1] = obs
            for i in range(obs.shape[0]):
                if dones[i]:
                    term = infos[i].get("terminal_observation")
                    if term is not None:
                        infos[i]["terminal_observation"] = np.append(
                            term, self._feature(i, term)).astype(np.float32)
                    self.est[i].reset()
                out[i, -1] = self._feature(i, obs[i])
            return out, rew, dones, infos

    return EstimatorVecEnv(venv)
