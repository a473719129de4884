"""The recorder's flutter stream: mode frequency and damping against ``lambda``, eigenvalue paths.

Contract: :class:`FlutterStream` gives :class:`~smahc_env.viz.PanelRecorder` its
:meth:`~FlutterStream.log_flutter_eigenvalues` (the V-f and V-g curves of the tracked
modes and the coalescence marker, on the ``lambda`` timeline) and
:meth:`~FlutterStream.log_eigenvalue_paths` (the eigenvalues' paths in the complex plane
and where they are at the selected ``lambda``). Mode ``j`` has the same colour in every
plot (:func:`mode_color`).

Why: a flutter sweep (``smahc flutter --rrd``) has no panel motion, only curves against
``lambda``; they have their own timeline and layout (``sweep``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from smahc_env.viz.checks import as_float_array, entity_path, positive, positive_int
from smahc_env.viz.geometry import WIRE_RADIUS_UI
from smahc_env.viz.recorder_state import FLUTTER_ROOT, LAMBDA_TIMELINE
from smahc_env.viz.streams_series import SeriesStream

__all__ = ["FlutterStream", "mode_color"]


def mode_color(j: int) -> Any:
    """Colour of tracked mode ``j``, the same in every flutter plot."""
    from smahc_env.viz.blueprints import PANEL_COLORS

    return PANEL_COLORS[j % len(PANEL_COLORS)]


class FlutterStream(SeriesStream):
    """Flutter curves and eigenvalue paths of a recorder (see the module docstring)."""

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
                        color=mode_color(j),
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
                    rr.LineStrips2D(strips, radii=WIRE_RADIUS_UI, colors=mode_color(j),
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
