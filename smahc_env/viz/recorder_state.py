"""The state a :class:`~smahc_env.viz.PanelRecorder` shares between its streams.

Contract: :class:`RecorderState` is the base of the recorder's stream classes
(:mod:`~smahc_env.viz.streams_mesh`, :mod:`~smahc_env.viz.streams_series`,
:mod:`~smahc_env.viz.streams_flutter`, :mod:`~smahc_env.viz.streams_episode`,
:mod:`~smahc_env.viz.recorder_blueprint`): the open ``rerun.RecordingStream``, the entity
root, the grid and colour limit, what was logged, the step buffers, and the helpers every
stream uses (entity paths under the root, the strict-logging context, time columns). It
also names the recording's timelines and entity paths. It is not used on its own.

Why: each stream of a recording (mesh frames, time series, flutter curves, the episode API)
is a few hundred lines on the same state; one base class keeps that state and its
conventions in one place, and each stream in its own module.

Entity paths and timelines
--------------------------
``panel/deformed`` (Mesh3D: static ``triangle_indices``, temporal ``vertex_positions`` and
``vertex_colors``), ``panel/initial_shape`` and ``panel/static_shape`` (wireframes),
``panel/colour_scale`` (the ``w/h`` colour bar beside the panel, with labels),
``series/<name>`` (Scalars), ``flutter/frequency/mode_<k>``, ``flutter/damping/mode_<k>``,
``flutter/frequency/coalescence``, ``flutter/lambda`` (Scalars on the ``lambda`` timeline),
``flutter/eigenvalues/mode_<k>`` (LineStrips2D) and ``flutter/eigenvalues/current``,
``phase/<name>`` (LineStrips2D) and ``phase/<name>/state`` (Points2D). A
:meth:`PanelRecorder.child <smahc_env.viz.PanelRecorder.child>` puts all of these under
its own root (``<root>/panel/...``). Timelines: ``time`` (duration, seconds), ``step`` and
``episode`` (sequences, incremental API), ``lambda`` (sequence,
``round(lambda / lambda_resolution)``).
"""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import Any

import numpy as np

from smahc_env.viz.geometry import PanelGrid
from smahc_env.viz.summary import RecordingSummary

__all__ = ["TIMELINES", "RecorderState", "to_ns"]

TIME_TIMELINE = "time"
STEP_TIMELINE = "step"
EPISODE_TIMELINE = "episode"
LAMBDA_TIMELINE = "lambda"

PANEL_ROOT = "panel"
DEFORMED_PATH = "panel/deformed"
INITIAL_SHAPE_PATH = "panel/initial_shape"
STATIC_SHAPE_PATH = "panel/static_shape"
LEGEND_PATH = "panel/legend"
COLOR_BAR_PATH = "panel/colour_scale"
FLUTTER_ROOT = "flutter"
PHASE_ROOT = "phase"

TIMELINES = (TIME_TIMELINE, STEP_TIMELINE, EPISODE_TIMELINE, LAMBDA_TIMELINE)


def to_ns(t: np.ndarray) -> np.ndarray:
    """Seconds to ``timedelta64[ns]`` (rounded, not truncated)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64).astype("timedelta64[ns]")


class RecorderState:
    """State and shared helpers of a recorder (see the module docstring).

    The attributes below are set by :class:`~smahc_env.viz.PanelRecorder` (its
    ``__init__`` and ``child``); :meth:`_init_state` sets what changes while recording.
    """

    _rr: Any  # the rerun module
    _rec: Any  # rerun.RecordingStream, shared by a parent and its children
    _root: str  # entity root ("" for a top-level recorder)
    _series_name: str
    _prefix: str  # entity prefix of the series, under the root
    _mesh_every: int
    _flush_every: int
    _mesh_mode: str
    _parent: RecorderState | None  # the parent PanelRecorder of a child
    _children: list[RecorderState]  # its child PanelRecorders
    _application_id: str
    _recording_id: str
    _path: Path | None
    _tmp: str | None
    _finalizer: weakref.finalize | None
    _spawned: bool

    def _init_state(self) -> None:
        self._closed = False
        self._summary: RecordingSummary | None = None
        self._grid: PanelGrid | None = None
        self._color_limit: float | None = None
        self._n_mesh_frames = 0
        self._series_rows: dict[str, int] = {}
        self._entities: set[str] = set()
        self._styled: set[str] = set()
        self._static_shape_mode: str | None = None
        self._used_steps = False
        self._bounds2d: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {}
        self._blueprint_request: tuple[str | None, str | None] | None = None
        self._same_scenario = True
        self._sent_entities = 0
        # incremental buffers
        self._step = 0
        self._episode = 0
        self._pending = 0
        self._sbuf: dict[str, tuple[list[float], list[int], list[int], list[float], str]] = {}
        self._mbuf: list[tuple[float, int, int, np.ndarray]] = []
        self._ssbuf: list[tuple[float, int, int, np.ndarray]] = []

    def _p(self, rel: str) -> str:
        """Entity path ``rel`` under this recorder's root."""
        return f"{self._root}/{rel}" if self._root else rel

    def _label(self, name: str) -> str:
        return f"{self._root}: {name}" if self._root else name

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("PanelRecorder: already closed")

    def _strict(self) -> Any:
        """Context in which rerun raises instead of warning on bad data."""
        from rerun.error_utils import catch_and_log_exceptions

        return catch_and_log_exceptions(context="smahc PanelRecorder", strict=True)

    def _require_grid(self, what: str) -> PanelGrid:
        if self._grid is None:
            raise RuntimeError(f"{what}: call log_panel_topology() first")
        return self._grid

    def _indexes(
        self,
        t: np.ndarray | None,
        steps: np.ndarray | None = None,
        episodes: np.ndarray | None = None,
    ) -> list[Any]:
        rr = self._rr
        idx = []
        if t is not None:
            idx.append(rr.TimeColumn(TIME_TIMELINE, duration=to_ns(t)))
        if steps is not None:
            idx.append(rr.TimeColumn(STEP_TIMELINE, sequence=np.asarray(steps, dtype=np.int64)))
        if episodes is not None:
            idx.append(
                rr.TimeColumn(EPISODE_TIMELINE, sequence=np.asarray(episodes, dtype=np.int64))
            )
        return idx

    def _all(self) -> list[RecorderState]:
        return [self, *self._children]
