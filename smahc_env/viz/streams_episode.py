"""The recorder's episode API: one step at a time, buffered and sent in columns.

Contract: :class:`EpisodeStream` gives :class:`~smahc_env.viz.PanelRecorder` its
:meth:`~EpisodeStream.log_step` (the scalars, the mesh frame every ``mesh_every`` steps and
the static shape of one step, buffered), :meth:`~EpisodeStream.start_episode` and the
``_flush_buffers`` that sends the buffered rows in columns on the ``time``, ``step`` and
``episode`` timelines (every ``flush_every`` steps, on ``flush``, ``start_episode`` and
``close``) through the mesh and series streams.

Why: an env wrapper sees one step at a time; buffering keeps its overhead per step to a
list append, and the data sent are those of the batch API.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from smahc_env.viz.checks import as_float_array, entity_path
from smahc_env.viz.recorder_blueprint import BlueprintRequest
from smahc_env.viz.recorder_state import STATIC_SHAPE_PATH
from smahc_env.viz.streams_mesh import MeshStream
from smahc_env.viz.streams_series import SeriesStream

__all__ = ["EpisodeStream"]


class EpisodeStream(MeshStream, SeriesStream, BlueprintRequest):
    """The incremental (per-step) API of a recorder (see the module docstring)."""

    def log_step(
        self,
        t: float,
        w_nodes: Any = None,
        scalars: Mapping[str, float] | None = None,
        *,
        step: int | None = None,
        w_static: Any = None,
    ) -> None:
        """Buffer one step (for an env wrapper); sent in columns every ``flush_every`` steps.

        Parameters
        ----------
        t : float
            Time (s).
        w_nodes : array_like, optional
            ``(ny+1, nx+1)`` deflection from ``w_o`` (m); kept (copied) only on steps with
            ``step % mesh_every == 0``.
        scalars : mapping of str to float, optional
            Scalar values at this step, e.g. ``{"T": 55.0, "reward/total": -0.1}``; logged
            as ``<series_prefix>/<name>``. A series may skip steps.
        step : int, optional
            Step index (``step`` timeline); default one more than the previous step
            (0 first). Rows also carry the ``episode`` timeline.
        w_static : array_like, optional
            ``(ny+1, nx+1)`` static state ``W_s`` from ``w_o`` (m) at this step: the
            ``panel/static_shape`` wireframe (temporal; buffered and sent in columns like
            the mesh frames). Give it only when it changed.
        """
        self._check_open()
        self._used_steps = True
        tf = float(t)
        if not math.isfinite(tf):
            raise ValueError(f"t: must be finite, got {t!r}")
        if step is None:
            k = self._step
        else:
            if isinstance(step, bool) or not isinstance(step, (int, np.integer)):
                raise ValueError(f"step: must be an integer, got {step!r}")
            k = int(step)
        self._step = k + 1
        ep = self._episode
        if scalars:
            for name, value in scalars.items():
                buf = self._sbuf.get(name)
                if buf is None:
                    path = entity_path(f"scalars[{name!r}]", self._prefix, name)
                    buf = self._sbuf[name] = ([], [], [], [], path)
                try:
                    v = float(value)
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"scalars[{name!r}]: must be a number, got {value!r}") from exc
                buf[0].append(tf)
                buf[1].append(k)
                buf[2].append(ep)
                buf[3].append(v)
        if w_nodes is not None and k % self._mesh_every == 0:
            grid = self._require_grid("log_step(w_nodes=...)")
            wa = np.array(w_nodes, dtype=np.float64)  # copy: callers reuse buffers
            if wa.shape != grid.shape:
                raise ValueError(
                    f"w_nodes: must have shape (ny+1, nx+1) = {grid.shape}, got {wa.shape}"
                )
            if not np.all(np.isfinite(wa)):
                raise ValueError("w_nodes: contains NaN or infinite values")
            self._mbuf.append((tf, k, ep, wa))
        if w_static is not None:
            grid = self._require_grid("log_step(w_static=...)")
            ws = as_float_array("w_static", w_static, 2)
            if ws.shape != grid.shape:
                raise ValueError(
                    f"w_static: must have shape (ny+1, nx+1) = {grid.shape}, got {ws.shape}"
                )
            if self._static_shape_mode == "static":
                raise ValueError("w_static: the static shape was first logged as static data")
            self._static_shape_mode = "temporal"
            self._ssbuf.append((tf, k, ep, ws))
        self._pending += 1
        if self._pending >= self._flush_every:
            self._flush_buffers()

    def start_episode(self, episode: int | None = None) -> int:
        """Flush buffered steps and start a new episode on the ``episode`` timeline.

        Parameters
        ----------
        episode : int, optional
            Episode index; default previous + 1. The ``step`` counter keeps running so
            that episodes do not overlap on the ``step`` timeline.

        Returns
        -------
        int
            The new episode index.
        """
        self._check_open()
        self._flush_buffers()
        if episode is None:
            self._episode += 1
        else:
            if (
                isinstance(episode, bool)
                or not isinstance(episode, (int, np.integer))
                or episode < 0
            ):
                raise ValueError(f"episode: must be an integer >= 0, got {episode!r}")
            self._episode = int(episode)
        return self._episode

    def _flush_buffers(self) -> None:
        for buf in self._sbuf.values():
            ts, ks, eps, vs, path = buf
            if not ts:
                continue
            idx = self._indexes(
                np.array(ts), np.array(ks, dtype=np.int64), np.array(eps, dtype=np.int64)
            )
            self._send_scalars(
                path, path[len(self._prefix) + 1 :], idx, np.array(vs, dtype=np.float64)
            )
            for lst in (ts, ks, eps, vs):
                lst.clear()
        if self._ssbuf:
            grid = self._require_grid("static shapes")
            rr = self._rr
            strips = [s for m in self._ssbuf for s in grid.wire_strips(m[3])]
            per = len(strips) // len(self._ssbuf)
            idx = self._indexes(
                np.array([m[0] for m in self._ssbuf]),
                np.array([m[1] for m in self._ssbuf], dtype=np.int64),
                np.array([m[2] for m in self._ssbuf], dtype=np.int64),
            )
            with self._strict():
                self._style_static_shape()
                self._rec.send_columns(
                    self._p(STATIC_SHAPE_PATH), indexes=idx,
                    columns=rr.LineStrips3D.columns(strips=strips).partition(
                        [per] * len(self._ssbuf)),
                )
            self._entities.add(self._p(STATIC_SHAPE_PATH))
            self._ssbuf.clear()
        if self._mbuf:
            ts = np.array([m[0] for m in self._mbuf])
            ks = np.array([m[1] for m in self._mbuf], dtype=np.int64)
            eps = np.array([m[2] for m in self._mbuf], dtype=np.int64)
            ws = np.stack([m[3] for m in self._mbuf])
            self._mbuf.clear()
            self._send_mesh_frames(ts, ws, ks, eps)
        self._pending = 0
        self._resend_blueprint_if_grown()
