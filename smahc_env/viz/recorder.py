r"""The panel recorder: opening, children, closing (atomically) and the summary of a recording.

Contract: :class:`PanelRecorder` writes a rerun-sdk 0.41 recording of SMAHC panel motion,
time series and flutter curves to an ``.rrd`` file (a hidden temporary file renamed onto
the path by :meth:`~PanelRecorder.close`, deleted by :meth:`~PanelRecorder.abort` or an
exception in its ``with`` block) and/or a live viewer; :meth:`~PanelRecorder.child` records
another panel into the same file. It works on plain numpy arrays, so the simulation CLI
(``smahc simulate --rrd``), the evaluation CLI (``smahc evaluate --rrd``) and the Gymnasium
wrappers can all feed it. :class:`RecordingSummary` (frozen, :mod:`~smahc_env.viz.summary`)
is what it wrote. ``rerun`` is imported when a recorder is created
(:mod:`smahc_env.viz._rerun`); importing this module needs numpy only.

Why: the recorder's lifecycle is here; what it logs is in its stream classes, one concept
each: :mod:`~smahc_env.viz.streams_mesh` (the panel), :mod:`~smahc_env.viz.streams_series`
(time series, phase portraits), :mod:`~smahc_env.viz.streams_flutter` (flutter curves),
:mod:`~smahc_env.viz.streams_map` (the ``(dT, lambda)`` map of ``smahc time-map``),
:mod:`~smahc_env.viz.streams_episode` (the per-step API) and
:mod:`~smahc_env.viz.recorder_blueprint` (the viewer layout), on the state of
:mod:`~smahc_env.viz.recorder_state` (which lists the entity paths and timelines).

Reading back
------------
rerun 0.41 no longer ships ``rerun.dataframe`` (``load_recording`` was deprecated in 0.32
and removed); use ``rerun.chunk.RrdReader(path).store()`` / ``.stream()`` and
``Chunk.to_record_batch()`` (pyarrow). ``ChunkStore.reader`` additionally needs the
``datafusion`` package.
"""

from __future__ import annotations

import os
import tempfile
import weakref
from pathlib import Path
from typing import Any, Literal

from smahc_env.viz._rerun import import_rerun
from smahc_env.viz.checks import entity_path, positive_int
from smahc_env.viz.geometry import PanelGrid
from smahc_env.viz.recorder_blueprint import BlueprintRequest
from smahc_env.viz.streams_episode import EpisodeStream
from smahc_env.viz.streams_flutter import FlutterStream
from smahc_env.viz.streams_map import MapStream
from smahc_env.viz.streams_mesh import MeshStream
from smahc_env.viz.streams_series import SeriesStream
from smahc_env.viz.summary import RecordingSummary

__all__ = ["PanelRecorder", "RecordingSummary"]


def _remove_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


class PanelRecorder(EpisodeStream, FlutterStream, MapStream, MeshStream, SeriesStream,
                    BlueprintRequest):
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
            from solver.io import write_target

            target = write_target(final)  # links followed, devices written through
            fd, tmp = tempfile.mkstemp(
                prefix=f".{target.path.name}.", suffix=".partial",
                dir=target.path.parent if target.atomic else None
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
            from solver.io import install_file

            # the mode write_atomic gives files (the existing file's, else 0644)
            install_file(self._tmp, self._path)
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
