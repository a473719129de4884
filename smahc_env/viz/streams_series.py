"""The recorder's scalar streams: time series and phase portraits.

Contract: :class:`SeriesStream` gives :class:`~smahc_env.viz.PanelRecorder` its
:meth:`~SeriesStream.log_time_series` (scalar series in columns, one ``send_columns`` call
per series, on the ``time`` and optional ``step`` timelines) and
:meth:`~SeriesStream.log_phase_portrait` (a limit cycle as a 2-D line strip and a moving
state point), and the ``_send_scalars`` the other streams log their scalars with (each
series styled once: its name and colour from :func:`smahc_env.viz.blueprints.series_color`).

Why: series and phase portraits are the plots beside the panel; they share the styling and
the row counts of the recording summary, and nothing of the mesh.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from smahc_env.viz.checks import as_float_array, entity_path, positive
from smahc_env.viz.geometry import WIRE_RADIUS_UI
from smahc_env.viz.recorder_state import PHASE_ROOT, RecorderState

__all__ = ["SeriesStream"]


class SeriesStream(RecorderState):
    """Time series and phase portraits of a recorder (see the module docstring)."""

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
