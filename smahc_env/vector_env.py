r"""The native vector environment of ``PanelFlutter-v0`` and ``-v1``.

Contract
--------
:class:`PanelFlutterVectorEnv` is a :class:`gymnasium.vector.VectorEnv` over a
:class:`smahc_env.batch.PanelBatch`, with next-step (default), same-step or disabled
autoreset (``metadata["autoreset_mode"]``). Sub-environment ``i`` owns its own generator,
seeded ``seed + i`` by ``reset(seed=seed)``, so the vector environment equals ``N`` single
environments (:class:`smahc_env.env.PanelFlutterEnv`) reset with those seeds, step for
step. The arithmetic of one control interval is :mod:`smahc_env.kernel`'s.

Why a module of its own: the Gymnasium vector API (seeding, autoreset, spaces, the batched
info) is the only concept here; the batch and the kernel serve the single environment too.
"""

from __future__ import annotations

import time

import numpy as np

from solver.errors import SmahcInputError

from .batch import PanelBatch
from .layout import (
    O_REWARD,
    O_TERMINATED,
    O_TRUNCATED,
    P_SKIP,
    PRM_NEP,
)

__all__ = [
    "PanelFlutterVectorEnv",
]


def _vector_env_base():
    import gymnasium as gym  # noqa: F401  (keeps the import local to the env classes)
    from gymnasium.vector import VectorEnv

    return VectorEnv


class PanelFlutterVectorEnv(_vector_env_base()):
    """Native vector environment of ``smahc/PanelFlutter-v0`` (batched Newmark kernel).

    Created by ``gym.make_vec("smahc/PanelFlutter-v0", num_envs=N,
    vectorization_mode="vector_entry_point", **kwargs)`` or directly. Sub-environment
    ``i`` is :class:`smahc_env.env.PanelFlutterEnv` with the same keyword arguments,
    reset with seed ``seed + i``: observations, rewards, terminations, truncations and
    infos agree bit for bit (the same kernel arithmetic per panel).

    Parameters
    ----------
    num_envs : int
    render_mode : {None, "rgb_array"}
        ``render()`` returns a tuple of ``num_envs`` images.
    autoreset_mode : gymnasium.vector.AutoresetMode or str
        ``NEXT_STEP`` (default, Gymnasium's convention: the step after an episode ends
        resets that sub-environment, with reward 0), ``SAME_STEP`` (reset at once; the
        final observation and info are in ``info["final_obs"]`` / ``info["final_info"]``),
        or ``DISABLED`` (reset with ``options={"reset_mask": mask}``).
    max_episode_steps : int, optional
        Truncate episodes after that many steps (at most the scenario's length,
        ``episode_time / control_dt``); ``gym.make_vec`` passes the registered value.
    parallel : bool, optional
        Step in several threads (default when ``num_envs > 1``; see
        :meth:`smahc_env.batch.PanelBatch.step`).
    **kwargs
        Environment parameters (:func:`smahc_env.params.make_params`). A panel
        randomisation (``randomization="train"`` / ``"test"``, :mod:`smahc_env.family`)
        runs each sub-environment on its own panel member (the members' arrays stacked,
        :func:`smahc_env.kernel_members._step_members`; compiled on first use).

    Attributes
    ----------
    num_envs, single_observation_space, single_action_space, observation_space,
    action_space, metadata (``autoreset_mode``, ``render_modes``, ``render_fps``)
    step_time : float
        Wall time spent in :meth:`step` (s), for benchmarks.
    """

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode=None, max_episode_steps: int | None = None,
                 parallel: bool | None = None, **kwargs):
        from gymnasium import spaces
        from gymnasium.vector import AutoresetMode
        from gymnasium.vector.utils import batch_space

        from .params import make_params

        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) \
                or num_envs < 1:
            raise SmahcInputError("num_envs", f"must be a positive integer (got {num_envs!r})")
        self._autoreset_modes = AutoresetMode  # the enum, for step() (no import per step)
        mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else autoreset_mode
        if isinstance(mode, str):
            try:
                mode = AutoresetMode(mode)
            except ValueError:
                try:
                    mode = AutoresetMode[mode.upper()]
                except KeyError:
                    raise SmahcInputError("autoreset_mode", f"unknown mode {autoreset_mode!r}; "
                                          "use NEXT_STEP, SAME_STEP or DISABLED") from None
        if not isinstance(mode, AutoresetMode):
            raise SmahcInputError("autoreset_mode", f"unknown mode {autoreset_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise SmahcInputError("render_mode", f"must be None or 'rgb_array' (got "
                                  f"{render_mode!r})")
        self.params = make_params(**kwargs)
        self.core = PanelBatch(self.params, int(num_envs), parallel)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {"render_modes": ["rgb_array"], "autoreset_mode": mode,
                         "render_fps": int(round(1.0 / self.params.control_dt))}
        self.max_episode_steps = self.core.n_episode
        if max_episode_steps is not None:
            m = int(max_episode_steps)
            if m < 1:
                raise SmahcInputError("max_episode_steps",
                                      f"must be >= 1 (got {max_episode_steps})")
            self.max_episode_steps = min(m, self.core.n_episode)
        self.core.prm[PRM_NEP] = self.max_episode_steps
        self.core.sync_params()  # the members' rows too (panel randomisation)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.single_observation_space = self.core.spec.space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list = [None] * self.num_envs
        self._seeds: list = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._act = np.zeros(self.num_envs)
        self._renderer = None
        self._reset_called = False
        self.step_time = 0.0

    # ---- seeding -------------------------------------------------------------------
    @property
    def np_random(self) -> tuple:
        """Generators of the sub-environments."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple:
        return tuple(self._seeds)

    def _rng(self, i):
        if self._rngs[i] is None:
            from gymnasium.utils import seeding

            self._rngs[i], self._seeds[i] = seeding.np_random()
        return self._rngs[i]

    def _seed(self, i, seed):
        from gymnasium.utils import seeding

        self._rngs[i], self._seeds[i] = seeding.np_random(seed)

    # ---- API -----------------------------------------------------------------------
    def reset(self, *, seed=None, options: dict | None = None):
        """Reset sub-environments; ``seed`` an int (``seed + i``), a list, or None.

        ``options["reset_mask"]`` (bool array) resets only those sub-environments; the
        other options (``scenario``, ``T_init``, ``perturbation``) apply to each reset.
        """
        B = self.num_envs
        if seed is None:
            seeds = [None] * B
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise SmahcInputError("seed", f"a list of seeds needs {B} entries (got "
                                      f"{len(seeds)})")
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(B, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (B,) or mask.dtype != np.bool_ or not mask.any():
                raise SmahcInputError("options.reset_mask", f"must be a bool array of shape "
                                      f"({B},) with at least one True")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._seed(i, seeds[i])
            self.core.reset_panel(int(i), self._rng(int(i)), opts)
            self.core.pan[i, P_SKIP] = 0.0
        self._autoreset[mask] = False
        self._reset_called = True
        info = self.core.info_batch()
        if not mask.all():
            for k in list(info):
                if k.startswith("_"):
                    info[k] = mask.copy()
        return self.core.observed(), info

    def _actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        if a.size != self.num_envs:
            raise SmahcInputError("actions", f"expected shape ({self.num_envs}, 1), got "
                                  f"{np.shape(actions)}")
        a = a.reshape(self.num_envs)
        if not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise SmahcInputError("action", f"must be finite (sub-environment {i} got {a[i]})")
        return np.clip(a, -1.0, 1.0, out=self._act)

    def step(self, actions):
        """Step every sub-environment (autoreset per ``metadata["autoreset_mode"]``)."""
        AutoresetMode = self._autoreset_modes
        t0 = time.perf_counter()
        if not self._reset_called:
            raise SmahcInputError("step", "call reset() before step()")
        act = self._actions(actions)
        core = self.core
        mode = self.autoreset_mode
        reset_now = None
        if mode == AutoresetMode.NEXT_STEP and self._autoreset.any():
            reset_now = np.flatnonzero(self._autoreset)
            for i in reset_now:
                core.reset_panel(int(i), self._rng(int(i)))
                core.pan[i, P_SKIP] = 1.0
        elif mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise SmahcInputError("step", "autoreset is disabled and some sub-environments "
                                  "have ended: reset them with options={'reset_mask': mask}")
        core.step(act)
        if reset_now is not None:
            core.pan[reset_now, P_SKIP] = 0.0
        out = core.out
        rewards = out[:, O_REWARD].copy()
        terminated = out[:, O_TERMINATED] != 0.0
        truncated = out[:, O_TRUNCATED] != 0.0
        if reset_now is not None:
            rewards[reset_now] = 0.0
            terminated[reset_now] = False
            truncated[reset_now] = False
        done = terminated | truncated
        obs = core.observed()
        if mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = obs[i].copy()
            final_info = core.info_batch()
            for k in list(final_info):
                if k.startswith("_"):
                    final_info[k] = done.copy()
            for i in idx:
                core.reset_panel(int(i), self._rng(int(i)))
            obs[idx] = core.observed(idx)
            info = core.info_batch()
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
            self._autoreset[:] = False
        else:
            info = core.info_batch()
            self._autoreset = done.copy()
        self.step_time += time.perf_counter() - t0
        return obs, rewards, terminated, truncated, info

    def render(self):
        """A tuple of ``num_envs`` images (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from .render import PanelRenderer

        if self._renderer is None:
            self._renderer = PanelRenderer.for_rom(self.core.rom)
        return tuple(self._renderer.draw_panel(self.core, i) for i in range(self.num_envs))

    def close_extras(self, **kwargs):
        self._renderer = None
