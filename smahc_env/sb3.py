"""stable-baselines3 adapter: an SB3 ``VecEnv`` over the native vector environment.

``SB3VecEnv(num_envs=64, **env_kwargs)`` (or ``SB3VecEnv(venv)`` around a
:class:`smahc_env.vector_env.PanelFlutterVectorEnv` built with same-step autoreset) lets
stable-baselines3 train on the batched kernel directly, without ``DummyVecEnv``'s Python
loop over sub-environments::

    from stable_baselines3 import PPO
    from smahc_env.sb3 import SB3VecEnv

    venv = SB3VecEnv(num_envs=64)
    model = PPO("MlpPolicy", venv, seed=0).learn(100_000)

SB3 conventions (``stable_baselines3.common.vec_env.VecEnv``): ``reset()`` returns the
observations only (seeds from :meth:`seed`, used once); ``step_wait()`` returns
``(obs, rewards, dones, infos)`` with ``infos`` a list of dicts holding
``"TimeLimit.truncated"`` (truncated and not terminated) and, when an episode ended,
``"terminal_observation"`` (the observation before the automatic reset) and, like SB3's
``Monitor``, ``"episode": {"r", "l", "t"}``. ``info_keywords`` copies selected entries of
the environment's info (``"flutter_margin"``, ``"heating"``, ...) into every dict.

This is the only module of the package that imports stable_baselines3.
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from solver.errors import SmahcInputError

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """stable-baselines3 ``VecEnv`` over :class:`~smahc_env.vector_env.PanelFlutterVectorEnv`.

    Parameters
    ----------
    venv : PanelFlutterVectorEnv, optional
        An existing vector environment with ``AutoresetMode.SAME_STEP``.
    num_envs : int
        Number of panels when ``venv`` is not given.
    episode_stats : bool
        Add ``"episode"`` statistics to the info of finished episodes (as SB3's Monitor).
    info_keywords : sequence of str
        Environment info keys copied into every step's info dict.
    **kwargs
        Environment parameters for a new vector environment.

    Attributes
    ----------
    venv : PanelFlutterVectorEnv
    env_time : float
        Wall time spent stepping and resetting the environment (s).
    """

    def __init__(self, venv=None, *, num_envs: int = 1, episode_stats: bool = True,
                 info_keywords=(), **kwargs):
        from gymnasium.vector import AutoresetMode

        from .vector_env import PanelFlutterVectorEnv

        if venv is None:
            venv = PanelFlutterVectorEnv(num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                         **kwargs)
        elif kwargs:
            raise SmahcInputError("kwargs", "give either a vector environment or its parameters")
        if not isinstance(venv, PanelFlutterVectorEnv):
            raise SmahcInputError("venv", f"expected a PanelFlutterVectorEnv (got "
                                  f"{type(venv).__name__})")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise SmahcInputError("venv", "SB3 needs same-step autoreset: build it with "
                                  "autoreset_mode=AutoresetMode.SAME_STEP")
        self.venv = venv
        self.render_mode = venv.render_mode
        self.episode_stats = bool(episode_stats)
        self.info_keywords = tuple(str(k) for k in info_keywords)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self._ep_return = np.zeros(self.num_envs)
        self._ep_length = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.time()
        self.env_time = 0.0

    # ---- core API --------------------------------------------------------------------
    def reset(self):
        t0 = time.perf_counter()
        seeds = list(self._seeds)
        opts = self._options
        same = all(o == opts[0] for o in opts)
        if same:
            obs, info = self.venv.reset(seed=None if all(s is None for s in seeds) else seeds,
                                        options=dict(opts[0]) if opts[0] else None)
            infos = [info]
        else:
            infos = []
            for i in range(self.num_envs):
                mask = np.zeros(self.num_envs, dtype=bool)
                mask[i] = True
                s = [None] * self.num_envs
                s[i] = seeds[i]
                obs, info = self.venv.reset(seed=s, options={**opts[i], "reset_mask": mask})
                infos.append(info)
        self.reset_infos = [self._env_info(infos[0] if same else infos[i], i)
                            for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        self.env_time += time.perf_counter() - t0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        t0 = time.perf_counter()
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        self._ep_return += rew
        self._ep_length += 1
        infos = [{"TimeLimit.truncated": bool(trunc[i] and not term[i])}
                 for i in range(self.num_envs)]
        if self.info_keywords:
            for k in self.info_keywords:
                col = info[k]
                for i in range(self.num_envs):
                    infos[i][k] = col[i].item() if hasattr(col[i], "item") else col[i]
        if dones.any():
            final_obs = info["final_obs"]
            now = round(time.time() - self._t0, 6)
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = final_obs[i]
                if self.episode_stats:
                    infos[i]["episode"] = {"r": float(self._ep_return[i]),
                                           "l": int(self._ep_length[i]), "t": now}
                self._ep_return[i] = 0.0
                self._ep_length[i] = 0
        self.env_time += time.perf_counter() - t0
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ---- attribute access (one shared environment: the same value for every index) ------
    def _env_info(self, info: dict, i: int) -> dict:
        return {k: (v[i].item() if hasattr(v[i], "item") else v[i])
                for k, v in info.items() if not k.startswith("_")}

    def get_attr(self, attr_name: str, indices=None) -> list:
        n = len(list(self._get_indices(indices)))
        if attr_name == "render_mode":
            return [self.venv.render_mode] * n
        return [getattr(self.venv, attr_name)] * n

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        """Call ``method_name`` of the vector environment once; its result for each index."""
        n = len(list(self._get_indices(indices)))
        res = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [res] * n

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self):
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.venv.render())
