r"""A Gymnasium wrapper that records ``PanelFlutter-v0`` episodes to rerun.

:class:`RerunRecorderWrapper` wraps a :class:`smahc_env.env.PanelFlutterEnv` (possibly
wrapped itself) and logs, through :class:`smahc_env.viz.PanelRecorder`:

* once: the panel topology (``panel/deformed`` triangles, ``panel/initial_shape``), the
  legend, and the default blueprint on the ``step`` timeline;
* at every ``reset``: a new episode (``episode`` timeline) and a frame at ``t = 0``;
* at every ``step``: the deflection ``w`` at the FE nodes (m; a mesh frame every
  ``mesh_every`` steps) and the scalars ``series/T``, ``series/T_cmd``, ``series/T_amb``
  (deg C), ``series/lambda``, ``series/lambda_cr`` (``lambda_cr(T)`` from the table),
  ``series/flutter_margin``, ``series/amplitude`` (largest ``|w|/h``), ``series/action``,
  ``series/reward``, ``series/heating``.

Frames are on the ``time`` (episode time, s), ``step`` (running over episodes) and
``episode`` timelines. The deflection colour scale is fixed for the whole recording
(``color_limit``, default one thickness ``h``), so frames of different episodes compare.
``w`` is the nodal deflection from the initial shape ``w_o`` (``w/h`` of the ROM times
``h``); ``w_o = 4 H x (a - x) / a^2`` (Eq. 4, ``H`` the initial rise).

``finish()`` writes the file and returns the :class:`RecordingSummary`; ``close()``
finishes and closes the environment; ``abort()`` leaves nothing behind.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from .rerun_logger import PanelRecorder, RecordingSummary

__all__ = ["SERIES_KEYS", "RerunRecorderWrapper"]

#: info keys logged as ``series/<key>`` every step (plus ``action`` and ``reward``).
SERIES_KEYS = ("T", "T_cmd", "T_amb", "lambda", "lambda_cr", "flutter_margin", "amplitude",
               "heating")


class RerunRecorderWrapper(gym.Wrapper):
    """Record every reset and step of a panel-flutter environment to a rerun ``.rrd``.

    Parameters
    ----------
    env : gymnasium.Env
        Its ``unwrapped`` is a :class:`smahc_env.env.PanelFlutterEnv`.
    path : str or Path, optional
        Output ``.rrd`` (written atomically by :meth:`finish`).
    spawn : bool
        Stream to a live viewer too.
    application_id : str
    mesh_every : int
        A mesh frame every ``mesh_every`` steps (the scalars are logged every step).
    color_limit : float, optional
        Symmetric colour limit of ``w`` (m); default ``h``.
    z_per_h : float, optional
        Display height of a 1-``h`` deflection (m); default the recorder's.
    flush_every : int
        Steps buffered before sending.

    Attributes
    ----------
    recorder : PanelRecorder
    summary : RecordingSummary or None
        After :meth:`finish`.
    """

    def __init__(self, env, path=None, *, spawn: bool = False,
                 application_id: str = "smahc-env", mesh_every: int = 1,
                 color_limit: float | None = None, z_per_h: float | None = None,
                 flush_every: int = 1000):
        super().__init__(env)
        base = env.unwrapped
        try:
            rom = base.rom
            self._core = base.core
        except AttributeError:
            raise ValueError("env: expected a smahc PanelFlutterEnv (needs .rom and .core)") \
                from None
        ny1, nx1, _ = rom.w_nodes.shape
        self._h = float(rom.h)
        x = np.linspace(0.0, float(rom.a), nx1)
        y = np.linspace(0.0, float(rom.b), ny1)
        w0 = np.broadcast_to(4.0 * float(rom.H) * x * (rom.a - x) / rom.a**2, (ny1, nx1))
        self.recorder = PanelRecorder(path, spawn=spawn, application_id=application_id,
                                      mesh_every=mesh_every, flush_every=flush_every)
        try:
            self.recorder.log_panel_topology(
                x, y, w0, rom.a, rom.b, rom.h, z_per_h=z_per_h,
                color_limit=self._h if color_limit is None else color_limit)
            self.recorder.send_default_blueprint(timeline="step")
        except BaseException:
            self.recorder.abort()
            raise
        self._episodes = 0
        self.summary: RecordingSummary | None = None

    # ---- logging -----------------------------------------------------------------
    def _w(self) -> np.ndarray:
        w = self._core.deflection(0) * self._h
        return w if np.all(np.isfinite(w)) else None

    def _log(self, info: dict, action: float, reward: float) -> None:
        scalars = {}
        for k in SERIES_KEYS:
            v = float(info.get(k, math.nan))
            if math.isfinite(v):
                scalars[k] = v
        if math.isfinite(action):
            scalars["action"] = action
        if math.isfinite(reward):
            scalars["reward"] = reward
        self.recorder.log_step(float(info["time"]), self._w(), scalars)

    # ---- Gymnasium API -----------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        if self.summary is None:
            self.recorder.start_episode(self._episodes)
            self._episodes += 1
            self._log(info, math.nan, math.nan)
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        if self.summary is None:
            a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
            self._log(info, min(max(a, -1.0), 1.0), float(r))
        return obs, r, term, trunc, info

    def finish(self) -> RecordingSummary:
        """Write the recording (idempotent); later steps are not recorded."""
        if self.summary is None:
            self.summary = self.recorder.close()
        return self.summary

    def abort(self) -> RecordingSummary:
        """Drop the recording (nothing written at ``path``)."""
        if self.summary is None:
            self.summary = self.recorder.abort()
        return self.summary

    def close(self):
        try:
            self.finish()
        finally:
            super().close()
