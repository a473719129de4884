r"""Gymnasium wrappers that record ``PanelFlutter-v0`` episodes to rerun.

:class:`RerunRecorderWrapper` wraps a :class:`smahc_env.env.PanelFlutterEnv` (possibly
wrapped itself), :class:`RerunVectorRecorderWrapper` a
:class:`smahc_env.vector_env.PanelFlutterVectorEnv` (a batch of panels, each its own panel
in the recording, ``env_<i>/...``). They log, through :class:`smahc_env.viz.PanelRecorder`:

* once: the panel topology (``panel/deformed`` triangles, ``panel/initial_shape``), the
  legend and colour bar; the viewer layout (blueprint ``episode`` or ``batch``) is sent
  when the file is written, with a view for each quantity logged;
* at every ``reset``: a new episode (``episode`` timeline) and a frame at ``t = 0``;
* at every ``step``: the deflection ``w`` at the FE nodes (m; a mesh frame every
  ``mesh_every`` steps) and the scalars ``series/T``, ``series/T_cmd``, ``series/T_amb``
  (deg C), ``series/lambda``, ``series/lambda_cr`` (``lambda_cr(T)`` from the table),
  ``series/flutter_margin``, ``series/amplitude`` (largest ``|w|/h``),
  ``series/sensor_<k>`` (``w/h`` at sensor ``k``, its nearest FE node),
  ``series/motion_peak`` (largest sensor ``|w - w_s|/h`` about the static state over the
  step) with ``series/flutter_free_threshold`` (the benchmark's amplitude threshold, in
  ``h``), ``series/action``, ``series/reward``, ``series/heating``; the static state
  ``w_s(T, lambda)`` as the wireframe ``panel/static_shape`` (looked at every
  ``STATIC_SHAPE_EVERY`` steps, logged when it has moved by more than
  ``STATIC_SHAPE_TOLERANCE`` h).

Frames are on the ``time`` (episode time, s), ``step`` (running over episodes) and
``episode`` timelines. The deflection colour scale is fixed for the whole recording
(``color_limit``, default one thickness ``h``), so frames of different episodes compare.
``w`` is the nodal deflection from the initial shape ``w_o`` (``w/h`` of the ROM times
``h``); ``w_o = 4 H x (a - x) / a^2`` (Eq. 4, ``H`` the initial rise).

``finish()`` writes the file and returns the :class:`RecordingSummary`; ``close()``
finishes and closes the environment; ``abort()`` leaves nothing behind. Instead of a path,
``recorder=`` takes a :meth:`PanelRecorder.child` so that several environments (the
controllers of ``smahc benchmark --rrd``) share one recording; ``finish()`` then only
sends the steps, the parent recorder writes the file.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from .recorder import PanelRecorder, RecordingSummary

__all__ = ["SERIES_KEYS", "RerunRecorderWrapper", "RerunVectorRecorderWrapper"]

#: info keys logged as ``series/<key>`` every step (plus ``action``, ``reward``, the
#: sensors and the threshold).
SERIES_KEYS = ("T", "T_cmd", "T_amb", "lambda", "lambda_cr", "flutter_margin", "amplitude",
               "motion_peak", "heating")

#: default flutter-free amplitude threshold (units of h), as agents.evaluate.FlutterCriteria
DEFAULT_THRESHOLD = 0.1

#: the static state ``w_s`` (wireframe ``panel/static_shape``) is looked at every
#: ``lcm(mesh_every, STATIC_SHAPE_EVERY)`` steps (it follows ``T`` and ``lambda``, slow
#: beside the control step) and logged again once it has moved by more than
#: ``STATIC_SHAPE_TOLERANCE`` (units of h) since it was last logged
STATIC_SHAPE_EVERY = 10
STATIC_SHAPE_TOLERANCE = 0.01


class _PanelLog:
    """Topology and per-step logging of panel ``b`` of a :class:`PanelBatch` to a recorder."""

    def __init__(self, recorder: PanelRecorder, core, b: int, *, color_limit, z_per_h,
                 amplitude_threshold):
        rom = core.rom
        self.recorder, self.core, self.b = recorder, core, int(b)
        ny1, nx1, _ = rom.w_nodes.shape
        self.h = float(rom.h)
        x = np.linspace(0.0, float(rom.a), nx1)
        y = np.linspace(0.0, float(rom.b), ny1)
        w0 = np.broadcast_to(4.0 * float(rom.H) * x * (rom.a - x) / rom.a**2, (ny1, nx1))
        recorder.log_panel_topology(
            x, y, w0, rom.a, rom.b, rom.h, z_per_h=z_per_h,
            color_limit=self.h if color_limit is None else color_limit)
        # sensors sit on their nearest FE node (PanelFlutterEnv's convention)
        sxy = np.asarray(core.spec.sensor_xy, dtype=float).reshape(-1, 2)
        self.sensor_nodes = [(int(np.argmin(np.abs(y - sy))), int(np.argmin(np.abs(x - sx))))
                             for sx, sy in sxy]
        self.threshold = (None if amplitude_threshold is None
                          else float(amplitude_threshold))
        self.last_time = -math.inf
        self.logged = False
        self.every = math.lcm(recorder.mesh_every, STATIC_SHAPE_EVERY)
        self.n = 0
        self.last_static: np.ndarray | None = None

    def log(self, info: dict, action: float, reward: float, step: int | None = None) -> None:
        scalars = {}
        for k in SERIES_KEYS:
            v = float(info.get(k, math.nan))
            if math.isfinite(v):
                scalars[k] = v
        if math.isfinite(action):
            scalars["action"] = action
        if math.isfinite(reward):
            scalars["reward"] = reward
        w_h = self.core.deflection(self.b)
        ok = bool(np.all(np.isfinite(w_h)))
        if ok:
            for k, (j, i) in enumerate(self.sensor_nodes):
                scalars[f"sensor_{k}"] = float(w_h[j, i])
        if self.threshold is not None:
            scalars["flutter_free_threshold"] = self.threshold
        t = float(info["time"])
        w_static = None
        if self.n % self.every == 0:  # with a mesh frame: the static state, if it moved
            ws = self.core.rom.deflection_over_h(self.core.X[self.b, 3])
            if np.all(np.isfinite(ws)) and (
                    self.last_static is None
                    or np.max(np.abs(ws - self.last_static)) > STATIC_SHAPE_TOLERANCE):
                w_static = ws * self.h
                self.last_static = ws
        self.recorder.log_step(t, w_h * self.h if ok else None, scalars, step=step,
                               w_static=w_static)
        self.n += 1
        self.last_time = t
        self.logged = True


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
    amplitude_threshold : float or None
        Flutter-free threshold (units of ``h``) drawn with ``motion_peak``; ``None``:
        not logged.
    recorder : PanelRecorder, optional
        Log into this recorder (e.g. a :meth:`PanelRecorder.child`) instead of a new one
        at ``path``; the wrapper then neither sends a blueprint nor writes the file.

    Attributes
    ----------
    recorder : PanelRecorder
    summary : RecordingSummary or None
        After :meth:`finish`.
    """

    def __init__(self, env, path=None, *, spawn: bool = False,
                 application_id: str = "smahc-env", mesh_every: int = 1,
                 color_limit: float | None = None, z_per_h: float | None = None,
                 flush_every: int = 1000, amplitude_threshold: float | None = DEFAULT_THRESHOLD,
                 recorder: PanelRecorder | None = None):
        super().__init__(env)
        base = env.unwrapped
        try:
            base.rom  # noqa: B018 - checks the env kind
            core = base.core
        except AttributeError:
            raise ValueError("env: expected a smahc PanelFlutterEnv (needs .rom and .core)") \
                from None
        self._core = core
        if isinstance(path, PanelRecorder):  # e.g. a child recorder handed over as `rrd`
            path, recorder = None, path
        own = recorder is None
        self.recorder = recorder if not own else PanelRecorder(
            path, spawn=spawn, application_id=application_id, mesh_every=mesh_every,
            flush_every=flush_every)
        try:
            self._panel = _PanelLog(self.recorder, core, 0, color_limit=color_limit,
                                    z_per_h=z_per_h, amplitude_threshold=amplitude_threshold)
            self._h = self._panel.h
            if own:
                self.recorder.send_default_blueprint(kind="episode")
        except BaseException:
            self.recorder.abort()
            raise
        self._episodes = 0
        self.summary: RecordingSummary | None = None

    # ---- logging -----------------------------------------------------------------
    def _log(self, info: dict, action: float, reward: float) -> None:
        self._panel.log(info, action, reward)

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


class RerunVectorRecorderWrapper(gym.vector.VectorWrapper):
    """Record the panels of a :class:`~smahc_env.vector_env.PanelFlutterVectorEnv` batch.

    Panel ``i`` (of the first ``panels``) is logged under ``env_<i>/`` (a
    :meth:`PanelRecorder.child`) with the series of :class:`RerunRecorderWrapper`; the
    blueprint (``batch``) shows the panels side by side and overlays their curves, one
    plot per quantity. The ``step`` timeline counts vector steps; a panel's ``episode``
    timeline advances when its episode time restarts (autoreset).

    Parameters
    ----------
    env : gymnasium.vector.VectorEnv
        Its ``unwrapped`` is a :class:`smahc_env.vector_env.PanelFlutterVectorEnv`.
    path : str or Path
        Output ``.rrd`` (written atomically by :meth:`finish`).
    panels : int, default 4
        Panels recorded (the first ones of the batch).
    mesh_every, color_limit, z_per_h, flush_every, amplitude_threshold, application_id
        As :class:`RerunRecorderWrapper`.
    """

    def __init__(self, env, path, *, panels: int = 4, application_id: str = "smahc-vector",
                 mesh_every: int = 1, color_limit: float | None = None,
                 z_per_h: float | None = None, flush_every: int = 1000,
                 amplitude_threshold: float | None = DEFAULT_THRESHOLD):
        super().__init__(env)
        core = getattr(env.unwrapped, "core", None)
        if core is None or not hasattr(core, "rom"):
            raise ValueError("env: expected a smahc PanelFlutterVectorEnv (needs .core.rom)")
        if isinstance(panels, bool) or not isinstance(panels, int) or panels < 1:
            raise ValueError(f"panels: must be an integer >= 1, got {panels!r}")
        n = min(int(panels), int(env.unwrapped.num_envs))
        self.recorder = PanelRecorder(path, application_id=application_id,
                                      mesh_every=mesh_every, flush_every=flush_every)
        try:
            self._panels = [
                _PanelLog(self.recorder.child(f"env_{i}"), core, i, color_limit=color_limit,
                          z_per_h=z_per_h, amplitude_threshold=amplitude_threshold)
                for i in range(n)]
            self.recorder.send_default_blueprint(kind="batch", timeline="step",
                                                 same_scenario=False)
        except BaseException:
            self.recorder.abort()
            raise
        self._step = 0
        self.summary: RecordingSummary | None = None

    def _log_all(self, actions, rewards, reset: bool = False) -> None:
        for p in self._panels:
            info = p.core.info(p.b)
            if p.logged and (reset or float(info["time"]) < p.last_time):
                p.recorder.start_episode()
            a = math.nan if actions is None else float(np.clip(actions[p.b], -1.0, 1.0))
            r = math.nan if rewards is None else float(rewards[p.b])
            p.log(info, a, r, step=self._step)
        self._step += 1

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        if self.summary is None:
            self._log_all(None, None, reset=True)  # a new episode on every panel
        return obs, info

    def step(self, actions):
        obs, r, term, trunc, info = self.env.step(actions)
        if self.summary is None:
            a = np.asarray(actions, dtype=np.float64).reshape(len(r), -1)[:, 0]
            self._log_all(a, r)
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

    def close(self, **kwargs):
        try:
            self.finish()
        finally:
            super().close(**kwargs)
