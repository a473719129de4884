"""The recorder's panel stream: mesh topology, deflection frames, static shape, colour bar.

Contract: :class:`MeshStream` gives :class:`~smahc_env.viz.PanelRecorder` its
:meth:`~MeshStream.log_panel_topology` (static: view coordinates, triangles, the grey
wireframe of ``w_o``, the legend and the ``w/h`` colour bar),
:meth:`~MeshStream.log_deflection_frames` (temporal vertex positions and colours) and
:meth:`~MeshStream.log_static_shape` (the orange wireframe of ``w_s``), with the display
conventions of :mod:`smahc_env.viz.geometry`. The colour limit is fixed once per recording.

How mesh frames are sent
------------------------
In 0.41 ``Mesh3D.columns(...)`` with ``ComponentColumnList.partition`` works with
``send_columns``: all frames of a call (split in ~1 MiB chunks) go in one columnar call
with a ``time`` column, and ``triangle_indices`` is logged once as static data on the same
entity, so the topology is never re-sent. This is the default (``mesh_mode="columns"``);
``mesh_mode="rows"`` (one ``Mesh3D.from_fields`` partial update per frame) is kept for
comparison (see ``scripts/bench_rerun_logging.py``).

Why: the mesh is the heaviest data of a recording (``(nx+1)(ny+1)`` vertices per frame);
how it is sent decides the logging overhead, and is kept apart from the scalar streams.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from smahc_env.viz.checks import as_float_array, positive, positive_int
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
from smahc_env.viz.recorder_state import (
    COLOR_BAR_PATH,
    DEFORMED_PATH,
    EPISODE_TIMELINE,
    INITIAL_SHAPE_PATH,
    LEGEND_PATH,
    PANEL_ROOT,
    STATIC_SHAPE_PATH,
    STEP_TIMELINE,
    TIME_TIMELINE,
    RecorderState,
    to_ns,
)

__all__ = ["MeshStream"]

_CHUNK_BYTES = 1 << 20  # target payload of one mesh send_columns call (bytes)
_BYTES_PER_VERTEX = 16  # 3 float32 positions + 1 packed uint32 colour


class MeshStream(RecorderState):
    """The panel's mesh, wireframes, legend and colour bar (see the module docstring)."""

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
                        rec.set_time(TIME_TIMELINE, duration=to_ns(t[k : k + 1])[0])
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
