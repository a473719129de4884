r"""Rerun (rerun-sdk 0.41) logging of SMAHC panel motion, time series and flutter curves.

The recorder works on plain numpy arrays, so the simulation CLI (``smahc simulate --rrd``),
the evaluation CLI (``smahc evaluate --rrd``) and a Gymnasium wrapper can all feed it.
``rerun`` is imported lazily, only when a :class:`PanelRecorder` is created; importing this
module needs numpy only.

Symbols (paper / ``spec/formulation.md``)
-----------------------------------------
============  =====================================================  ===========
symbol        meaning                                                unit
============  =====================================================  ===========
``a, b, h``   panel length (streamwise ``x``), width (``y``),        m
              thickness
``x, y``      node coordinates on ``[0, a] x [0, b]``                m
``w_o``       initial shape (cylindrical rise, Eq. 4), on the nodes  m
``w``         transverse deflection measured from ``w_o``            m
``w_s``       static aerothermal deflection ``W_s(T, lambda)``       m
``lambda``    nondimensional dynamic pressure                        --
``T``         temperature                                            degC
``omega_0``   reference frequency ``sqrt(D110 / (rho h a^4))``       rad/s
============  =====================================================  ===========

Display conventions
-------------------
* Geometry: structured grid of ``(nx+1) x (ny+1)`` nodes; node ``(j, i)`` (``y`` index
  ``j``, ``x`` index ``i``) is vertex ``k = j (nx+1) + i``, i.e. arrays of shape
  ``(ny+1, nx+1)`` flattened in C order. Two counter-clockwise triangles per cell.
* Exaggeration: a deflection of one thickness ``h`` is drawn ``z_per_h`` metres high
  (default :func:`default_z_per_h`: 5 % of ``max(a, b)``, so a 1-``h`` limit cycle is
  about 19 mm on the 0.381 m panel). Vertex ``z = (z_per_h / h) * (w_o + w)`` (or
  ``(z_per_h / h) * w`` with ``include_initial_shape=False``); ``x, y`` are true metres.
* Colour: the deflection ``w`` (not ``w_o + w``) through a blue-white-red diverging map
  with symmetric limits ``[-c, +c]`` fixed for the whole recording (``color_limit``
  given, or set once from the first mesh data logged); values beyond are clipped.

Entity paths and timelines
--------------------------
``panel/deformed`` (Mesh3D: static ``triangle_indices``, temporal ``vertex_positions`` and
``vertex_colors``), ``panel/initial_shape`` and ``panel/static_shape`` (wireframes),
``panel/colour_scale`` (the ``w/h`` colour bar beside the panel, with labels),
``series/<name>`` (Scalars), ``flutter/frequency/mode_<k>``, ``flutter/damping/mode_<k>``,
``flutter/frequency/coalescence``, ``flutter/lambda`` (Scalars on the ``lambda`` timeline),
``flutter/eigenvalues/mode_<k>`` (LineStrips2D) and ``flutter/eigenvalues/current``,
``phase/<name>`` (LineStrips2D) and ``phase/<name>/state`` (Points2D). A
:meth:`PanelRecorder.child` puts all of these under its own root (``<root>/panel/...``).
Timelines: ``time`` (duration, seconds), ``step`` and ``episode`` (sequences, incremental
API), ``lambda`` (sequence, ``round(lambda / lambda_resolution)``).

How mesh frames are sent
------------------------
In 0.41 ``Mesh3D.columns(...)`` with ``ComponentColumnList.partition`` works with
``send_columns``: all frames of a call (split in ~1 MiB chunks) go in one columnar call
with a ``time`` column, and ``triangle_indices`` is logged once as static data on the same
entity, so the topology is never re-sent. This is the default (``mesh_mode="columns"``);
``mesh_mode="rows"`` (one ``Mesh3D.from_fields`` partial update per frame) is kept for
comparison (see ``scripts/bench_rerun_logging.py``).

Reading back
------------
rerun 0.41 no longer ships ``rerun.dataframe`` (``load_recording`` was deprecated in 0.32
and removed); use ``rerun.chunk.RrdReader(path).store()`` / ``.stream()`` and
``Chunk.to_record_batch()`` (pyarrow). ``ChunkStore.reader`` additionally needs the
``datafusion`` package.
"""

from __future__ import annotations

import math
import os
import tempfile
import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from smahc_env.viz._rerun import import_rerun
from smahc_env.viz.checks import as_float_array, entity_path, positive, positive_int
from smahc_env.viz.geometry import (
    COLOR_BAR_GAP,
    COLOR_BAR_WIDTH,
    INITIAL_SHAPE_RGBA,
    STATIC_SHAPE_RGBA,
    WIRE_RADIUS_UI,
    PanelGrid,
    deflection_colors,
    diverging_rgba,
)

__all__ = [
    "PanelRecorder",
    "RecordingSummary",
]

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

_CHUNK_BYTES = 1 << 20  # target payload of one mesh send_columns call (bytes)
_BYTES_PER_VERTEX = 16  # 3 float32 positions + 1 packed uint32 colour
_TIMELINES = (TIME_TIMELINE, STEP_TIMELINE, EPISODE_TIMELINE, LAMBDA_TIMELINE)



def _ns(t: np.ndarray) -> np.ndarray:
    """Seconds to ``timedelta64[ns]`` (rounded, not truncated)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64).astype("timedelta64[ns]")


@dataclass(frozen=True)
class RecordingSummary:
    """What a :class:`PanelRecorder` wrote, returned by ``close()`` / ``abort()``.

    Attributes
    ----------
    path : str or None
        Final ``.rrd`` path (``None`` for a live viewer only).
    status : {"written", "aborted", "live", "shared"}
        ``written``: the file was completed and renamed to ``path``; ``aborted``: nothing
        was left at ``path`` (an exception, or ``abort()``); ``live``: viewer only;
        ``shared``: a :meth:`PanelRecorder.child`, whose data the parent writes at ``path``.
    application_id, recording_id : str
        rerun identifiers of the recording.
    n_mesh_frames : int
        Mesh frames sent on ``panel/deformed`` (a parent: with its children's).
    series_rows : tuple of (str, int)
        Rows sent per scalar entity path, sorted by path.
    entity_paths : tuple of str
        Every entity path logged, sorted.
    size_bytes : int or None
        Size of the written file.
    mesh_mode : {"columns", "rows"}
        How mesh frames were sent.
    """

    path: str | None
    status: Literal["written", "aborted", "live", "shared"]
    application_id: str
    recording_id: str
    n_mesh_frames: int
    series_rows: tuple[tuple[str, int], ...]
    entity_paths: tuple[str, ...]
    size_bytes: int | None
    mesh_mode: str


def _mode_color(j: int) -> Any:
    """Colour of tracked mode ``j``, the same in every flutter plot."""
    from smahc_env.viz.blueprints import PANEL_COLORS

    return PANEL_COLORS[j % len(PANEL_COLORS)]


def _remove_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


# ----------------------------------------------------------------------------------------
# recorder
# ----------------------------------------------------------------------------------------
class PanelRecorder:
    """Record panel motion and diagnostics to an ``.rrd`` file or a live rerun viewer.

    Parameters
    ----------
    path : str or os.PathLike, optional
        Output ``.rrd``. Data go to a hidden temporary file in the same directory, renamed
        atomically onto ``path`` by :meth:`close`; an exception inside the ``with`` block
        (or :meth:`abort`) deletes it and leaves ``path`` untouched.
    spawn : bool, default False
        Open a live viewer (``rerun`` binary) and stream to it; with ``path`` too, both.
    application_id : str, default "smahc"
        rerun application id (blueprints are per application).
    recording_id : str, optional
        rerun recording id; a fresh UUID4 when ``None``.
    mesh_every : int, default 1
        Incremental API (:meth:`log_step`): a mesh frame every ``mesh_every`` steps
        (steps with ``step % mesh_every == 0``).
    flush_every : int, default 1000
        Incremental API: buffered steps are sent in columns every ``flush_every`` steps,
        on :meth:`flush`, :meth:`start_episode` and :meth:`close`.
    series_prefix : str, default "series"
        Entity prefix of scalar series.
    mesh_mode : {"columns", "rows"}, default "columns"
        ``columns``: mesh frames via ``send_columns`` (cheapest); ``rows``: one
        ``Mesh3D.from_fields`` partial update per frame (for comparison).

    Raises
    ------
    ImportError
        rerun-sdk missing (:data:`RERUN_MISSING_MESSAGE`) or too old.
    ValueError
        Bad argument (the message names it).
    RuntimeError
        rerun logging disabled by the environment (``RERUN=off``).

    Examples
    --------
    >>> with PanelRecorder("run.rrd") as rec:                       # doctest: +SKIP
    ...     rec.log_panel_topology(x, y, w0, a, b, h)
    ...     rec.log_deflection_frames(t, w, every=10)
    ...     rec.log_time_series(t, {"T": T, "lambda": lam})
    ...     rec.send_default_blueprint()
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        spawn: bool = False,
        application_id: str = "smahc",
        recording_id: str | None = None,
        mesh_every: int = 1,
        flush_every: int = 1000,
        series_prefix: str = "series",
        mesh_mode: Literal["columns", "rows"] = "columns",
        entity_root: str = "",
    ) -> None:
        if path is None and not spawn:
            raise ValueError("path: give an output .rrd path, or spawn=True for a live viewer")
        if not isinstance(application_id, str) or not application_id:
            raise ValueError(f"application_id: must be a non-empty string, got {application_id!r}")
        if recording_id is not None and (not isinstance(recording_id, str) or not recording_id):
            raise ValueError(
                f"recording_id: must be a non-empty string or None, got {recording_id!r}"
            )
        if mesh_mode not in ("columns", "rows"):
            raise ValueError(f"mesh_mode: must be 'columns' or 'rows', got {mesh_mode!r}")
        self._mesh_every = positive_int("mesh_every", mesh_every)
        self._flush_every = positive_int("flush_every", flush_every)
        self._root = entity_path("entity_root", "", entity_root) if entity_root else ""
        self._series_name = entity_path("series_prefix", "", series_prefix)
        self._prefix = self._p(self._series_name)
        self._mesh_mode = mesh_mode
        self._parent: PanelRecorder | None = None
        self._children: list[PanelRecorder] = []

        final: Path | None = None
        if path is not None:
            final = Path(os.fspath(path)).expanduser().resolve()
            if final.is_dir():
                raise ValueError(f"path: {final} is a directory, expected a file name")
            if not final.parent.is_dir():
                raise ValueError(f"path: directory {final.parent} does not exist")

        rr = import_rerun()
        self._rr = rr
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        if not self._rec.is_enabled():
            raise RuntimeError(
                "rerun logging is disabled in this environment (RERUN=off?): unset it to record"
            )
        self._application_id = application_id
        self._recording_id = self._rec.get_recording_id()
        self._path = final
        self._tmp: str | None = None
        self._finalizer: weakref.finalize | None = None
        if final is not None:
            fd, tmp = tempfile.mkstemp(
                prefix=f".{final.name}.", suffix=".partial", dir=final.parent
            )
            os.close(fd)
            self._tmp = tmp
            # A recorder dropped without close() must not leave a partial file behind.
            self._finalizer = weakref.finalize(self, _remove_quietly, tmp)
        try:
            self._spawned = bool(spawn)
            if spawn and final is not None:
                self._rec.spawn(connect=False)
                self._rec.set_sinks(rr.GrpcSink(), rr.FileSink(self._tmp))
            elif spawn:
                self._rec.spawn()
            else:
                self._rec.save(self._tmp)
        except Exception:
            if self._tmp is not None:
                _remove_quietly(self._tmp)
            raise

        self._init_state()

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

    def child(self, entity_root: str, *, mesh_every: int | None = None) -> PanelRecorder:
        """A recorder of another panel in the same recording, under ``entity_root/``.

        The child shares this recorder's stream and file: its entities are
        ``<entity_root>/panel/...``, ``<entity_root>/series/...`` and so on, its series are
        labelled ``"<entity_root>: <name>"``, and its :meth:`close` only sends its buffered
        steps (``status="shared"``); the file is written when this (parent) recorder
        closes. Several panels (controllers of a benchmark, panels of a vector-env batch)
        are thus side by side in one viewer; :meth:`send_default_blueprint` of the parent
        lays them out.

        Parameters
        ----------
        entity_root : str
            Entity root of the child (letters, digits, ``_ . -``), unique per parent.
        mesh_every : int, optional
            The child's mesh decimation (default the parent's).

        Returns
        -------
        PanelRecorder
        """
        self._check_open()
        if self._parent is not None:
            raise RuntimeError("child: a child recorder cannot have children")
        root = entity_path("entity_root", self._root, entity_root)
        if any(c._root == root for c in self._children) or root == self._root:
            raise ValueError(f"entity_root: {entity_root!r} is already used in this recording")
        c = object.__new__(PanelRecorder)
        c._mesh_every = self._mesh_every if mesh_every is None else positive_int(
            "mesh_every", mesh_every)
        c._flush_every = self._flush_every
        c._root = root
        c._series_name = self._series_name
        c._prefix = c._p(c._series_name)
        c._mesh_mode = self._mesh_mode
        c._parent, c._children = self, []
        c._rr, c._rec = self._rr, self._rec
        c._application_id, c._recording_id = self._application_id, self._recording_id
        c._path, c._tmp, c._finalizer = self._path, None, None
        c._spawned = False
        c._init_state()
        self._children.append(c)
        return c

    def _p(self, rel: str) -> str:
        """Entity path ``rel`` under this recorder's root."""
        return f"{self._root}/{rel}" if self._root else rel

    def _label(self, name: str) -> str:
        return f"{self._root}: {name}" if self._root else name

    # ------------------------------------------------------------------ properties
    @property
    def grid(self) -> PanelGrid | None:
        """The panel grid logged by :meth:`log_panel_topology` (``None`` before)."""
        return self._grid

    @property
    def color_limit(self) -> float | None:
        """Symmetric colour limit of the deflection (m), ``None`` until fixed."""
        return self._color_limit

    @property
    def path(self) -> Path | None:
        """Final ``.rrd`` path (``None`` for a live viewer only)."""
        return self._path

    @property
    def recording(self) -> Any:
        """The underlying ``rerun.RecordingStream`` (for extra, custom logging)."""
        return self._rec

    @property
    def mesh_every(self) -> int:
        """Mesh decimation of the incremental API (a frame every ``mesh_every`` steps)."""
        return self._mesh_every

    @property
    def last_step(self) -> int:
        """Step index of the last :meth:`log_step` (-1 before the first)."""
        return self._step - 1

    @property
    def episode(self) -> int:
        """Current episode index (``episode`` timeline)."""
        return self._episode

    @property
    def entity_paths(self) -> tuple[str, ...]:
        """Entity paths logged so far by this recorder (not its children), sorted."""
        return tuple(sorted(self._entities))

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` or :meth:`abort` has run."""
        return self._closed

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
            idx.append(rr.TimeColumn(TIME_TIMELINE, duration=_ns(t)))
        if steps is not None:
            idx.append(rr.TimeColumn(STEP_TIMELINE, sequence=np.asarray(steps, dtype=np.int64)))
        if episodes is not None:
            idx.append(
                rr.TimeColumn(EPISODE_TIMELINE, sequence=np.asarray(episodes, dtype=np.int64))
            )
        return idx

    def _style_series(self, path: str, label: str, color: Any = None) -> None:
        if path not in self._styled:
            from smahc_env.viz.blueprints import series_color

            panel = shared = None
            if self._parent is not None:
                panel = self._parent._children.index(self)
                shared = self._parent._same_scenario
            if color is None:
                color = series_color(label, panel, shared=bool(shared))
            self._rec.log(
                path,
                self._rr.SeriesLines(names=self._label(label), colors=color),
                static=True,
            )
            self._styled.add(path)

    def _send_scalars(
        self, path: str, label: str, indexes: list[Any], values: np.ndarray, color: Any = None
    ) -> None:
        with self._strict():
            self._style_series(path, label, color)
            self._rec.send_columns(
                path, indexes=indexes, columns=self._rr.Scalars.columns(scalars=values)
            )
        self._series_rows[path] = self._series_rows.get(path, 0) + int(values.size)
        self._entities.add(path)

    def _fix_color_limit(self, w: np.ndarray) -> float:
        if self._color_limit is None:
            grid = self._require_grid("color limit")
            peak = float(np.max(np.abs(w))) if w.size else 0.0
            self._color_limit = peak if peak > 0.0 else grid.h
            self._log_legend()
        return self._color_limit

    def _log_legend(self) -> None:
        grid = self._grid
        if grid is None or self._color_limit is None:
            return
        c = self._color_limit
        text = (
            "### Panel display\n"
            f"- grid: {grid.nx} x {grid.ny} cells on [0, {grid.a:g}] x [0, {grid.b:g}] m, "
            f"h = {grid.h:g} m\n"
            f"- z = {grid.gain:.6g} x ({'w_o + w' if grid.include_initial_shape else 'w'}): "
            f"1 h of deflection drawn {grid.z_per_h:g} m high\n"
            f"- colour: w in [-{c:.6g}, +{c:.6g}] m = [-{c / grid.h:.4g}, +{c / grid.h:.4g}] h, "
            "blue - white - red (coolwarm), clipped beyond\n"
            "- grey wireframe: initial shape w_o; orange wireframe: static state w_s\n"
        )
        with self._strict():
            self._rec.log(
                self._p(LEGEND_PATH),
                self._rr.TextDocument(text, media_type="text/markdown"),
                static=True,
            )
        self._entities.add(self._p(LEGEND_PATH))
        self._log_color_bar()

    def _log_color_bar(self) -> None:
        """Colour bar of ``w/h`` beside the panel (``panel/colour_scale``), static.

        A flat strip at ``y`` in ``[-(COLOR_BAR_GAP + COLOR_BAR_WIDTH) b, -COLOR_BAR_GAP b]``
        along the whole length ``[0, a]`` (``z = 0``), coloured from ``-c`` (``x = 0``) to
        ``+c`` (``x = a``), with labels ``-c/h``, ``0`` and ``+c/h`` below it.
        """
        grid, c = self._grid, self._color_limit
        if grid is None or c is None:
            return
        rr, rec = self._rr, self._rec
        n = 33
        xs = np.linspace(0.0, grid.a, n)
        y0, y1 = -(COLOR_BAR_GAP + COLOR_BAR_WIDTH) * grid.b, -COLOR_BAR_GAP * grid.b
        pos = np.zeros((2 * n, 3), dtype=np.float32)
        pos[:n, 0] = pos[n:, 0] = xs
        pos[:n, 1], pos[n:, 1] = y0, y1
        i = np.arange(n - 1, dtype=np.uint32)
        tri = np.concatenate(
            [np.stack([i, i + 1, i + n + 1], 1), np.stack([i, i + n + 1, i + n], 1)]
        )
        col = diverging_rgba(np.tile(np.linspace(-1.0, 1.0, n), 2), 1.0)
        ch = c / grid.h
        labels = [f"w/h = {-ch:+.3g}", "w/h = 0", f"w/h = {ch:+.3g}"]
        lab_pos = np.array(
            [[0.0, y0, 0.0], [0.5 * grid.a, y0, 0.0], [grid.a, y0, 0.0]], dtype=np.float32
        )
        path = self._p(COLOR_BAR_PATH)
        with self._strict():
            rec.log(
                path,
                rr.Mesh3D(vertex_positions=pos, triangle_indices=tri, vertex_colors=col),
                static=True,
            )
            rec.log(
                f"{path}/labels",
                rr.Points3D(lab_pos, labels=labels, radii=-1.0, colors=[230, 230, 230],
                            show_labels=True),
                static=True,
            )
        self._entities.update((path, f"{path}/labels"))

    def _send_mesh_frames(
        self,
        t: np.ndarray,
        w: np.ndarray,
        steps: np.ndarray | None = None,
        episodes: np.ndarray | None = None,
    ) -> int:
        """Send ``(nf, ny+1, nx+1)`` deflection frames; return the number sent."""
        grid = self._require_grid("mesh frames")
        nf = w.shape[0]
        if nf == 0:
            return 0
        limit = self._fix_color_limit(w)
        rr, rec, n_nodes = self._rr, self._rec, grid.n_nodes
        block = max(1, _CHUNK_BYTES // (n_nodes * _BYTES_PER_VERTEX))
        with self._strict():
            for lo in range(0, nf, block):
                hi = min(nf, lo + block)
                pos = grid.positions(w[lo:hi])  # (nb, N, 3) float32
                col = deflection_colors(w[lo:hi], limit).reshape(hi - lo, n_nodes)
                sl = slice(lo, hi)
                if self._mesh_mode == "columns":
                    cols = rr.Mesh3D.columns(
                        vertex_positions=pos.reshape(-1, 3), vertex_colors=col.reshape(-1)
                    ).partition(np.full(hi - lo, n_nodes, dtype=np.int64))
                    idx = self._indexes(
                        t[sl],
                        None if steps is None else steps[sl],
                        None if episodes is None else episodes[sl],
                    )
                    rec.send_columns(self._p(DEFORMED_PATH), indexes=idx, columns=cols)
                else:
                    for k in range(lo, hi):
                        rec.set_time(TIME_TIMELINE, duration=_ns(t[k : k + 1])[0])
                        if steps is not None:
                            rec.set_time(STEP_TIMELINE, sequence=int(steps[k]))
                        if episodes is not None:
                            rec.set_time(EPISODE_TIMELINE, sequence=int(episodes[k]))
                        rec.log(
                            self._p(DEFORMED_PATH),
                            rr.Mesh3D.from_fields(
                                vertex_positions=pos[k - lo], vertex_colors=col[k - lo]
                            ),
                        )
                    rec.reset_time()
        self._n_mesh_frames += nf
        self._entities.add(self._p(DEFORMED_PATH))
        return nf

    # ------------------------------------------------------------------ panel
    def log_panel_topology(
        self,
        x_nodes: Any,
        y_nodes: Any,
        w0: Any,
        a: float,
        b: float,
        h: float,
        *,
        z_per_h: float | None = None,
        color_limit: float | None = None,
        include_initial_shape: bool = True,
    ) -> PanelGrid:
        """Log the mesh topology and the initial shape once, as static data.

        Parameters
        ----------
        x_nodes : array_like
            ``(nx+1,)`` node ``x`` (m), strictly increasing over ``[0, a]``.
        y_nodes : array_like
            ``(ny+1,)`` node ``y`` (m), strictly increasing over ``[0, b]``.
        w0 : array_like
            ``(ny+1, nx+1)`` initial shape ``w_o`` on the nodes (m).
        a, b, h : float
            Panel length, width, thickness (m).
        z_per_h : float, optional
            Display height (m) of a 1-``h`` deflection; default :func:`default_z_per_h`.
        color_limit : float, optional
            Symmetric colour limit of ``w`` (m); default: ``max |w|`` of the first mesh
            data logged (``h`` if that is zero), then fixed.
        include_initial_shape : bool, default True
            Draw ``w_o + w`` (True) or ``w`` alone.

        Returns
        -------
        PanelGrid
            The validated grid.

        Notes
        -----
        Static entities: ``panel`` (z-up view coordinates), ``panel/deformed``
        (``triangle_indices`` only; vertex data are temporal), ``panel/initial_shape``
        (grey wireframe of ``w_o``) and ``panel/legend`` (scaling and colour limits).
        """
        self._check_open()
        if self._grid is not None:
            raise RuntimeError("log_panel_topology: topology already logged for this recording")
        grid = PanelGrid.from_nodes(
            x_nodes,
            y_nodes,
            w0,
            a,
            b,
            h,
            z_per_h=z_per_h,
            include_initial_shape=include_initial_shape,
        )
        if color_limit is not None:
            self._color_limit = positive("color_limit", color_limit)
        rr, rec = self._rr, self._rec
        with self._strict():
            rec.log(self._p(PANEL_ROOT), rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            rec.log(
                self._p(DEFORMED_PATH),
                rr.Mesh3D.from_fields(triangle_indices=grid.triangles),
                static=True,
            )
            zero = np.zeros(grid.shape)
            rec.log(
                self._p(INITIAL_SHAPE_PATH),
                rr.LineStrips3D(
                    grid.wire_strips(zero), colors=INITIAL_SHAPE_RGBA, radii=WIRE_RADIUS_UI
                ),
                static=True,
            )
        self._grid = grid
        self._entities.update(
            self._p(q) for q in (PANEL_ROOT, DEFORMED_PATH, INITIAL_SHAPE_PATH)
        )
        self._log_legend()
        return grid

    def log_deflection_frames(
        self,
        t: Any,
        w: Any,
        *,
        every: int = 1,
        steps: Any = None,
    ) -> int:
        """Log deflection frames as temporal mesh vertex positions and colours.

        Parameters
        ----------
        t : array_like
            ``(n,)`` simulation time (s), on the ``time`` timeline.
        w : array_like
            ``(n, ny+1, nx+1)`` deflection from ``w_o`` (m).
        every : int, default 1
            Decimation: frames ``0, every, 2 every, ...`` are sent
            (``ceil(n / every)`` frames).
        steps : array_like of int, optional
            ``(n,)`` values of the ``step`` timeline for these frames.

        Returns
        -------
        int
            Number of frames sent.
        """
        self._check_open()
        grid = self._require_grid("log_deflection_frames")
        every = positive_int("every", every)
        ta = as_float_array("t", t, 1)
        wa = as_float_array("w", w, 3)
        if wa.shape != (ta.size,) + grid.shape:
            raise ValueError(
                f"w: must have shape (n, ny+1, nx+1) = {(ta.size,) + grid.shape}, got {wa.shape}"
            )
        sa = None
        if steps is not None:
            sa = np.asarray(steps)
            if sa.shape != ta.shape or not np.issubdtype(sa.dtype, np.integer):
                raise ValueError(f"steps: must be {ta.shape} integers, got {sa.shape} {sa.dtype}")
            sa = sa[::every]
        if self._color_limit is None and wa.size:
            self._fix_color_limit(wa)  # limit from all frames, not only the decimated ones
        return self._send_mesh_frames(ta[::every], wa[::every], sa)

    def log_static_shape(
        self, w_s: Any, *, t: float | None = None, step: int | None = None,
        episode: int | None = None,
    ) -> None:
        """Log the static aerothermal state as an orange wireframe.

        Parameters
        ----------
        w_s : array_like
            ``(ny+1, nx+1)`` static deflection ``W_s`` from ``w_o`` (m), same display
            scaling as the mesh.
        t : float, optional
            If given, log it at this time (s) on the ``time`` timeline (the static state
            changes with ``T`` and ``lambda``); otherwise as static data. Keep one mode per
            recording (rerun's static data would hide the temporal ones).
        step, episode : int, optional
            With ``t``: also on the ``step`` and ``episode`` timelines (as the incremental
            API's rows).
        """
        self._check_open()
        grid = self._require_grid("log_static_shape")
        ws = as_float_array("w_s", w_s, 2)
        if ws.shape != grid.shape:
            raise ValueError(f"w_s: must have shape (ny+1, nx+1) = {grid.shape}, got {ws.shape}")
        mode = "static" if t is None else "temporal"
        if self._static_shape_mode not in (None, mode):
            raise ValueError(
                f"t: the static shape was first logged as {self._static_shape_mode} data; rerun's "
                "static data shadow temporal data of an entity, so keep one mode per recording"
            )
        self._static_shape_mode = mode
        strips = grid.wire_strips(ws)
        rr, rec = self._rr, self._rec
        with self._strict():
            if t is None:
                rec.log(
                    self._p(STATIC_SHAPE_PATH),
                    rr.LineStrips3D(strips, colors=STATIC_SHAPE_RGBA, radii=WIRE_RADIUS_UI),
                    static=True,
                )
            else:
                tt = as_float_array("t", [t], 1)
                self._style_static_shape()
                rec.send_columns(
                    self._p(STATIC_SHAPE_PATH),
                    indexes=self._indexes(
                        tt,
                        None if step is None else [int(step)],
                        None if episode is None else [int(episode)],
                    ),
                    columns=rr.LineStrips3D.columns(strips=strips).partition([len(strips)]),
                )
        self._entities.add(self._p(STATIC_SHAPE_PATH))

    def _style_static_shape(self) -> None:
        path = self._p(STATIC_SHAPE_PATH)
        if path not in self._styled:
            self._rec.log(
                path,
                self._rr.LineStrips3D.from_fields(colors=STATIC_SHAPE_RGBA, radii=WIRE_RADIUS_UI),
                static=True,
            )
            self._styled.add(path)

    # ------------------------------------------------------------------ series
    def log_time_series(
        self,
        t: Any,
        series: Mapping[str, Any],
        *,
        prefix: str | None = None,
        steps: Any = None,
    ) -> None:
        """Log long scalar series in columns, one ``send_columns`` call per series.

        Parameters
        ----------
        t : array_like
            ``(n,)`` time (s), the ``time`` timeline.
        series : mapping of str to array_like
            ``name -> (n,)`` values (any unit; float32 values are stored exactly as
            float64). Names may hold ``/`` (``"reward/tracking"``); each part uses
            letters, digits, ``_ . -``. NaN is allowed (a gap).
        prefix : str, optional
            Entity prefix; default the recorder's ``series_prefix`` (``"series"``), giving
            e.g. ``series/T``, ``series/lambda_cr``, ``series/reward/total``.
        steps : array_like of int, optional
            ``(n,)`` values of the ``step`` timeline.
        """
        self._check_open()
        if not isinstance(series, Mapping):
            raise ValueError(
                f"series: must be a mapping name -> (n,) array, got {type(series).__name__}"
            )
        pre = self._prefix if prefix is None else entity_path("prefix", self._root, prefix)
        ta = as_float_array("t", t, 1)
        sa = None
        if steps is not None:
            sa = np.asarray(steps)
            if sa.shape != ta.shape or not np.issubdtype(sa.dtype, np.integer):
                raise ValueError(f"steps: must be {ta.shape} integers, got {sa.shape} {sa.dtype}")
        prepared = []
        for name, values in series.items():
            path = entity_path(f"series[{name!r}]", pre, name)
            v = as_float_array(f"series[{name!r}]", values, 1, finite=False)
            if v.shape != ta.shape:
                raise ValueError(
                    f"series[{name!r}]: must have shape {ta.shape} like t, got {v.shape}"
                )
            prepared.append((path, name, v))
        if not prepared or ta.size == 0:
            return
        idx = self._indexes(ta, sa)
        for path, name, v in prepared:
            self._send_scalars(path, name, idx, v)

    # ------------------------------------------------------------------ flutter
    def log_flutter_eigenvalues(
        self,
        lams: Any,
        freq: Any,
        damping: Any = None,
        *,
        coalescence: tuple[float, float] | None = None,
        lambda_resolution: float = 1.0,
        prefix: str = FLUTTER_ROOT,
    ) -> None:
        """Log tracked-mode frequency (and damping) against ``lambda``.

        Each mode is a series on the ``lambda`` sequence timeline, whose value is
        ``round(lambda / lambda_resolution)`` (select the ``lambda`` timeline in the viewer
        to see these plots). The exact ``lambda`` values go to ``<prefix>/lambda``.

        Parameters
        ----------
        lams : array_like
            ``(m,)`` nondimensional dynamic pressures ``lambda``; distinct after
            quantisation by ``lambda_resolution``.
        freq : array_like
            ``(m, k)`` frequency of each tracked mode (e.g. ``omega / omega_0`` or Hz, as
            the caller chooses); NaN where a mode is not tracked (skipped).
        damping : array_like, optional
            ``(m, k)`` damping of each mode (e.g. ``Re(s) / omega_0`` or a damping ratio).
        coalescence : (float, float), optional
            ``(lambda_cr, freq_cr)``: a diamond marker at the coalescence point.
        lambda_resolution : float, default 1.0
            ``lambda`` per tick of the ``lambda`` timeline.
        prefix : str, default "flutter"
            Entity prefix: ``<prefix>/frequency/mode_<j>``, ``<prefix>/damping/mode_<j>``,
            ``<prefix>/frequency/coalescence``.
        """
        self._check_open()
        pre = entity_path("prefix", self._root, prefix)
        res = positive("lambda_resolution", lambda_resolution)
        lam = as_float_array("lams", lams, 1)
        fr = as_float_array("freq", freq, 2, finite=False)
        if fr.shape[0] != lam.size:
            raise ValueError(f"freq: must have shape (m, k) with m = {lam.size}, got {fr.shape}")
        dm = None
        if damping is not None:
            dm = as_float_array("damping", damping, 2, finite=False)
            if dm.shape != fr.shape:
                raise ValueError(f"damping: must have the shape of freq {fr.shape}, got {dm.shape}")
        ticks = np.rint(lam / res).astype(np.int64)
        if np.unique(ticks).size != ticks.size:
            raise ValueError(
                f"lams: two values share a 'lambda' timeline tick at lambda_resolution={res:g}; "
                "pass distinct values or a smaller lambda_resolution"
            )
        order = np.argsort(ticks, kind="stable")
        ticks, lam, fr = ticks[order], lam[order], fr[order]
        dm = None if dm is None else dm[order]
        rr = self._rr

        def lam_index(sel: np.ndarray) -> list[Any]:
            return [rr.TimeColumn(LAMBDA_TIMELINE, sequence=ticks[sel])]

        self._send_scalars(f"{pre}/lambda", "lambda", lam_index(np.ones(lam.size, bool)), lam)
        for name, arr in (("frequency", fr), ("damping", dm)):
            if arr is None:
                continue
            for j in range(arr.shape[1]):
                ok = np.isfinite(arr[:, j])
                if ok.any():
                    self._send_scalars(
                        f"{pre}/{name}/mode_{j}", f"{name} mode {j}", lam_index(ok), arr[ok, j],
                        color=_mode_color(j),
                    )
        if coalescence is not None:
            try:
                lam_cr, f_cr = (float(v) for v in coalescence)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"coalescence: must be (lambda_cr, freq_cr), got {coalescence!r}"
                ) from exc
            if not (math.isfinite(lam_cr) and math.isfinite(f_cr)):
                raise ValueError(f"coalescence: must be finite, got {coalescence!r}")
            path = f"{pre}/frequency/coalescence"
            with self._strict():
                if path not in self._styled:
                    self._rec.log(
                        path,
                        rr.SeriesPoints(markers="diamond", marker_sizes=8.0, names="coalescence"),
                        static=True,
                    )
                    self._styled.add(path)
                self._rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn(LAMBDA_TIMELINE, sequence=[int(round(lam_cr / res))])],
                    columns=rr.Scalars.columns(scalars=np.array([f_cr])),
                )
            self._series_rows[path] = self._series_rows.get(path, 0) + 1
            self._entities.add(path)

    def log_eigenvalue_paths(
        self,
        lams: Any,
        eigenvalues: Any,
        *,
        lambda_resolution: float = 1.0,
        prefix: str = FLUTTER_ROOT,
        label: str = "kbar",
        focus_modes: int | None = None,
    ) -> None:
        """Log the paths of tracked eigenvalues in the complex plane as ``lambda`` grows.

        Each mode ``j`` is a static 2-D line strip ``<prefix>/eigenvalues/mode_<j>``
        through ``(Re, Im)`` of its eigenvalue at every ``lambda`` (NaN points split the
        strip), and ``<prefix>/eigenvalues/current`` a point per mode on the ``lambda``
        timeline (where the eigenvalues are at the selected ``lambda``). The view is
        flipped so that ``Im > 0`` is up. Coalescence flutter shows as two paths meeting
        on the real axis and leaving it as a complex-conjugate pair.

        Parameters
        ----------
        lams : array_like
            ``(m,)`` distinct ``lambda`` values.
        eigenvalues : array_like of complex
            ``(m, k)`` tracked eigenvalues (e.g. ``kbar = kappa / omega_0^2``).
        lambda_resolution : float, default 1.0
            ``lambda`` per tick of the ``lambda`` timeline.
        prefix : str, default "flutter"
        label : str, default "kbar"
            Name of the eigenvalue in the labels.
        focus_modes : int, optional
            The view opens on the paths of the first ``focus_modes`` modes (default all;
            e.g. the coalescing pair and the next mode, the higher ones being far away).
        """
        self._check_open()
        pre = entity_path("prefix", self._root, prefix) + "/eigenvalues"
        res = positive("lambda_resolution", lambda_resolution)
        lam = as_float_array("lams", lams, 1)
        ev = np.asarray(eigenvalues, dtype=np.complex128)
        if ev.ndim != 2 or ev.shape[0] != lam.size:
            raise ValueError(
                f"eigenvalues: must have shape (m, k) with m = {lam.size}, got {ev.shape}"
            )
        ticks = np.rint(lam / res).astype(np.int64)
        if np.unique(ticks).size != ticks.size:
            raise ValueError(
                f"lams: two values share a 'lambda' timeline tick at lambda_resolution={res:g}"
            )
        order = np.argsort(ticks, kind="stable")
        ticks, ev = ticks[order], ev[order]
        xy = np.stack([ev.real, ev.imag], axis=-1)  # (m, k, 2)
        rr, rec = self._rr, self._rec
        with self._strict():
            rec.log(pre, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
            for j in range(ev.shape[1]):
                pts = xy[:, j]
                ok = np.all(np.isfinite(pts), axis=1)
                if not ok.any():
                    continue
                strips = [pts[run] for run in np.split(np.arange(ok.size), np.flatnonzero(
                    np.diff(ok.astype(np.int8))) + 1) if ok[run[0]]]
                rec.log(
                    f"{pre}/mode_{j}",
                    rr.LineStrips2D(strips, radii=WIRE_RADIUS_UI, colors=_mode_color(j),
                                    labels=f"{label} mode {j}"),
                    static=True,
                )
                self._entities.add(f"{pre}/mode_{j}")
            flat = xy.reshape(-1, 2)
            ok = np.all(np.isfinite(xy), axis=2)  # (m, k)
            nf = ev.shape[1] if focus_modes is None else positive_int("focus_modes",
                                                                        focus_modes)
            if ok[:, :nf].any():
                fin = xy[:, :nf][ok[:, :nf]]
                lo, hi = fin.min(axis=0), fin.max(axis=0)
                pad = 0.08 * np.maximum(hi - lo, 1e-12)
                self._bounds2d[pre] = ((lo[0] - pad[0], hi[0] + pad[0]),
                                       (-hi[1] - pad[1], -lo[1] + pad[1]))
            counts = ok.sum(axis=1)
            keep = counts > 0
            if keep.any():
                rec.send_columns(
                    f"{pre}/current",
                    indexes=[rr.TimeColumn(LAMBDA_TIMELINE, sequence=ticks[keep])],
                    columns=rr.Points2D.columns(
                        positions=flat[ok.reshape(-1)],
                        radii=np.full(int(counts.sum()), -4.0, np.float32),
                    ).partition(counts[keep]),
                )
                self._entities.add(f"{pre}/current")

    # ------------------------------------------------------------------ phase
    def log_phase_portrait(
        self,
        w: Any,
        wdot: Any,
        *,
        t: Any = None,
        name: str = "w",
        h: float | None = None,
        omega_ref: float | None = None,
        y_up: bool = True,
    ) -> float:
        """Log a phase portrait (limit cycle) as a 2-D line strip.

        Coordinates are ``x = w / h`` and ``y = wdot / (h omega_ref)`` (dimensionless).

        Parameters
        ----------
        w : array_like
            ``(n,)`` deflection at a point (m).
        wdot : array_like
            ``(n,)`` its velocity (m/s).
        t : array_like, optional
            ``(n,)`` time (s): also logs the current state as a moving point
            ``phase/<name>/state`` on the ``time`` timeline.
        name : str, default "w"
            Entity name under ``phase/``.
        h : float, optional
            Length scale (m); default the grid's ``h`` (required if no topology).
        omega_ref : float, optional
            Velocity scale (rad/s); default ``std(wdot) / std(w)`` (a round cycle), or 1
            if either is zero.
        y_up : bool, default True
            rerun's 2-D view draws ``y`` downward; a static ``Transform3D`` with scale
            ``(1, -1, 1)`` on ``phase/<name>`` flips it so ``wdot > 0`` is up. The logged
            coordinates themselves are not flipped.

        Returns
        -------
        float
            The ``omega_ref`` used (rad/s).
        """
        self._check_open()
        path = entity_path("name", self._p(PHASE_ROOT), name)
        wa = as_float_array("w", w, 1)
        va = as_float_array("wdot", wdot, 1)
        if va.shape != wa.shape:
            raise ValueError(f"wdot: must have the shape of w {wa.shape}, got {va.shape}")
        if h is None:
            if self._grid is None:
                raise ValueError("h: unknown; call log_panel_topology() first or pass h")
            hh = self._grid.h
        else:
            hh = positive("h", h)
        if omega_ref is None:
            sw, sv = float(np.std(wa)), float(np.std(va))
            om = sv / sw if sw > 0.0 and sv > 0.0 else 1.0
        else:
            om = positive("omega_ref", omega_ref)
        xy = np.stack([wa / hh, va / (hh * om)], axis=1)
        ta = None
        if t is not None:
            ta = as_float_array("t", t, 1)
            if ta.shape != wa.shape:
                raise ValueError(f"t: must have the shape of w {wa.shape}, got {ta.shape}")
        rr, rec = self._rr, self._rec
        label = f"{name}: x = w/h, y = wdot/(h omega_ref), omega_ref = {om:.6g} rad/s"
        with self._strict():
            if y_up:
                rec.log(path, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
            rec.log(path, rr.LineStrips2D([xy], radii=WIRE_RADIUS_UI), static=True)
            rec.log(f"{path}/about", rr.TextDocument(label), static=True)
            if ta is not None and ta.size:
                rec.send_columns(
                    f"{path}/state",
                    indexes=self._indexes(ta),
                    columns=rr.Points2D.columns(
                        positions=xy, radii=np.full(ta.size, -4.0, np.float32)
                    ),
                )
        self._entities.add(path)
        if xy.size:
            lo, hi = xy.min(axis=0), xy.max(axis=0)
            pad = 0.05 * np.maximum(hi - lo, 1e-12)
            y_lo, y_hi = (-hi[1] - pad[1], -lo[1] + pad[1]) if y_up else (lo[1] - pad[1],
                                                                          hi[1] + pad[1])
            self._bounds2d[path] = ((lo[0] - pad[0], hi[0] + pad[0]), (y_lo, y_hi))
        if ta is not None:
            self._entities.add(f"{path}/state")
        return om

    # ------------------------------------------------------------------ blueprint
    def send_default_blueprint(
        self, *, timeline: str | None = None, kind: str | None = None,
        same_scenario: bool = True,
    ) -> None:
        """Ask for the viewer layout of this recording kind (sent when the file is closed).

        The blueprint (:func:`smahc_env.viz.blueprints.build_blueprint`) is built from the
        entities logged by then, so that a view appears only for data the recording
        holds; with a live viewer (``spawn=True``) a first one is sent at once, and again
        at each flush of buffered steps that brought new entities.

        Parameters
        ----------
        timeline : {"time", "step", "episode", "lambda"}, optional
            Timeline the time panel opens on; default ``"step"`` if :meth:`log_step` was
            used, ``"lambda"`` for a flutter sweep, else ``"time"``.
        kind : {"simulation", "episode", "batch", "sweep"}, optional
            Default: ``batch`` with :meth:`child` recorders, ``sweep`` without a panel but
            with flutter curves, ``episode`` after :meth:`log_step`, else ``simulation``.
        same_scenario : bool, default True
            ``batch``: whether the panels fly the same scenario (a benchmark: ``lambda``
            and ``T_amb`` drawn once) or each their own (a vector-env batch).
        """
        self._check_open()
        if self._parent is not None:
            raise RuntimeError("send_default_blueprint: call it on the parent recorder")
        if timeline is not None and timeline not in _TIMELINES:
            raise ValueError(f"timeline: must be one of {_TIMELINES}, got {timeline!r}")
        from smahc_env.viz.blueprints import BLUEPRINT_KINDS

        if kind is not None and kind not in BLUEPRINT_KINDS:
            raise ValueError(f"kind: must be one of {BLUEPRINT_KINDS}, got {kind!r}")
        self._blueprint_request = (kind, timeline)
        self._same_scenario = bool(same_scenario)
        if self._spawned:
            self._send_blueprint()

    def _all(self) -> list[PanelRecorder]:
        return [self, *self._children]

    def blueprint_kind(self) -> str:
        """The recording kind :meth:`send_default_blueprint` lays out by default."""
        if self._children:
            return "batch"
        if self._grid is None and any(e.startswith(self._p(FLUTTER_ROOT)) for e in self._entities):
            return "sweep"
        return "episode" if self._used_steps else "simulation"

    def build_blueprint(self) -> Any:
        """The ``rerun.blueprint.Blueprint`` of what this recording holds so far."""
        from smahc_env.viz.blueprints import PanelLayout, build_blueprint

        kind, timeline = getattr(self, "_blueprint_request", None) or (None, None)
        kind = kind or self.blueprint_kind()
        if timeline is None:
            timeline = (LAMBDA_TIMELINE if kind == "sweep" else
                        STEP_TIMELINE if any(r._used_steps for r in self._all())
                        else TIME_TIMELINE)
        panels = [
            PanelLayout(
                root=r._root, a=r._grid.a, b=r._grid.b,
                bar_offset=(COLOR_BAR_GAP + COLOR_BAR_WIDTH) * r._grid.b,
                color_limit_over_h=None if r._color_limit is None
                else r._color_limit / r._grid.h,
            )
            for r in self._all()
            if r._grid is not None
        ]
        entities = set().union(*(r._entities for r in self._all()))
        bounds = {k: v for r in self._all() for k, v in r._bounds2d.items()}
        return build_blueprint(kind, entities, panels, series_prefix=self._series_name,
                               timeline=timeline, bounds2d=bounds,
                               same_scenario=self._same_scenario)

    def _send_blueprint(self) -> None:
        blueprint = self.build_blueprint()
        with self._strict():
            self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
        self._sent_entities = sum(len(r._entities) for r in self._all())

    def _resend_blueprint_if_grown(self) -> None:
        """Live viewer: send the layout again once new entities were logged (at flushes)."""
        root = self._parent or self
        if root._spawned and root._blueprint_request is not None and not root._closed:
            if sum(len(r._entities) for r in root._all()) != root._sent_entities:
                root._send_blueprint()

    # ------------------------------------------------------------------ incremental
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

    def flush(self) -> None:
        """Send buffered steps and wait until rerun has written everything so far."""
        self._check_open()
        self._flush_buffers()
        self._rec.flush()

    # ------------------------------------------------------------------ lifecycle
    def _make_summary(
        self, status: Literal["written", "aborted", "live", "shared"]
    ) -> RecordingSummary:
        size = None
        if status == "written" and self._path is not None:
            size = self._path.stat().st_size
        parts = self._all()  # a parent's summary covers its children
        rows = {k: v for r in parts for k, v in r._series_rows.items()}
        return RecordingSummary(
            path=None if self._path is None else str(self._path),
            status=status,
            application_id=self._application_id,
            recording_id=self._recording_id,
            n_mesh_frames=sum(r._n_mesh_frames for r in parts),
            series_rows=tuple(sorted(rows.items())),
            entity_paths=tuple(sorted(set().union(*(r._entities for r in parts)))),
            size_bytes=size,
            mesh_mode=self._mesh_mode,
        )

    def close(self) -> RecordingSummary:
        """Flush, finalise the file (footer) and rename it atomically onto ``path``.

        Returns
        -------
        RecordingSummary
            ``status="written"`` (or ``"live"`` without a path). Calling again returns
            the same summary.
        """
        if self._closed:
            assert self._summary is not None
            return self._summary
        if self._parent is not None:  # a child: send its steps, the parent writes the file
            self._flush_buffers()
            self._closed = True
            self._summary = self._make_summary("shared")
            return self._summary
        try:
            for c in self._children:
                c.close()
            self._flush_buffers()
            if self._blueprint_request is not None:
                self._send_blueprint()
            self._rec.flush()
        except BaseException:
            self.abort()
            raise
        self._rec.disconnect()  # closes the file sink and writes the footer
        self._closed = True
        if self._tmp is not None and self._path is not None:
            if not os.path.exists(self._tmp) or os.path.getsize(self._tmp) == 0:
                _remove_quietly(self._tmp)
                self._summary = self._make_summary("aborted")
                raise RuntimeError(
                    f"path: rerun wrote nothing to {self._tmp}; {self._path} not created"
                )
            # mkstemp creates 0600; give the recording the mode write_atomic gives files
            # (the existing file's, else 0644)
            mode = (self._path.stat().st_mode & 0o777) if self._path.exists() else 0o644
            os.chmod(self._tmp, mode)
            os.replace(self._tmp, self._path)
            if self._finalizer is not None:
                self._finalizer.detach()
            self._summary = self._make_summary("written")
        else:
            self._summary = self._make_summary("live")
        return self._summary

    def abort(self) -> RecordingSummary:
        """Drop buffered data, close the stream and delete the temporary file.

        Nothing is written at ``path`` (an existing file there is left as it was).

        Returns
        -------
        RecordingSummary
            ``status="aborted"``.
        """
        if self._closed:
            assert self._summary is not None
            return self._summary
        self._closed = True
        self._sbuf.clear()
        self._mbuf.clear()
        self._ssbuf.clear()
        if self._parent is not None:  # a child drops its buffers; the parent keeps the file
            self._summary = self._make_summary("aborted")
            return self._summary
        for c in self._children:
            c.abort()
        try:
            self._rec.disconnect()
        finally:
            if self._tmp is not None:
                _remove_quietly(self._tmp)
                if self._finalizer is not None:
                    self._finalizer.detach()
            self._summary = self._make_summary("aborted")
        return self._summary

    def __enter__(self) -> PanelRecorder:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"PanelRecorder(path={None if self._path is None else str(self._path)!r}, {state})"
