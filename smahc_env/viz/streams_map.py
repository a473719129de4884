r"""The recorder's map stream: the ``(dT, lambda)`` plane of a time-domain map.

Contract: :class:`MapStream` gives :class:`~smahc_env.viz.PanelRecorder` its
:meth:`~MapStream.log_regime_map`: the frequency-domain stability map (its intervals under
the damped criterion as a raster image of coloured regions, the folds and the first
instability ``lambda_cr(dT)``) and, over it, the time-domain regime of every grid point
as a coloured point (one entity per regime), the points that disagree with the eigen map
off the band and the bistable points (two regimes from a small and a large perturbation)
as rings, the points whose motion is recorded as labelled rings, axes with ticks and a
legend. Everything is static (no timeline). :func:`map_raster` is the numpy-only
rasterisation of the intervals.

Why: ``smahc time-map --rrd`` shows the map in the viewer beside the panel motion at a few
points. rerun's native viewer sends no selection events back to a script (its callbacks
exist only in the web viewer, notebooks and Rust: rerun.io/docs/viewer/extend/callbacks),
so a click on the map cannot drive what is shown: the motion of chosen points is recorded
as children ``motion/<name>`` (:meth:`PanelRecorder.child`), each a panel view.

Entity paths
------------
``map`` (the transform: ``x = dT`` in C, ``y = -s lambda``, ``s`` chosen so the plane is
about 0.65 as high as wide; the data below are logged in ``(dT, lambda)``),
``map/eigen/regions`` (Image), ``map/eigen/folds`` (Points2D), ``map/eigen/lambda_cr``
(LineStrips2D), ``map/time/<regime>`` (Points2D, one point per grid point of that regime),
``map/disagree`` and ``map/bistable`` (Points2D rings), ``map/selected`` (Points2D rings
labelled with the first part of the motion's name, e.g. ``A`` for
``motion/A_stable_...``), ``map/axes`` (LineStrips2D) and ``map/axes/labels``,
``map/legend`` (Points2D with labels).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from smahc_env.viz.checks import as_float_array
from smahc_env.viz.recorder_state import RecorderState

__all__ = ["MAP_ROOT", "REGIME_COLORS", "REGION_COLORS", "MapStream", "map_raster",
           "map_y_scale"]

MAP_ROOT = "map"

#: regime -> RGBA of its points (the colours of ``smahc time-map --plot``)
REGIME_COLORS: dict[str, tuple[int, int, int, int]] = {
    "stable": (44, 160, 44, 255), "flutter": (255, 200, 0, 255),
    "chaotic": (255, 127, 14, 255), "snap": (31, 119, 180, 255),
    "diverged": (0, 0, 0, 255)}

#: eigen-map region -> RGBA of the raster (:data:`smahc.stability_plot.MAP_COLOURS`)
REGION_COLORS: dict[str, tuple[int, int, int, int]] = {
    "none": (255, 255, 255, 255), "damped": (209, 73, 91, 255),
    "divergence": (106, 76, 147, 255), "fold": (215, 215, 215, 255),
    "missing": (180, 180, 180, 255)}

_REGION_CODES = ("none", "fold", "damped", "divergence", "missing")
_RING = (20, 20, 20, 255)
_BISTABLE = (214, 39, 200, 255)
_SELECTED = (0, 120, 255, 255)
_AXIS = (60, 60, 60, 255)


def map_y_scale(x_span: float, lam_max: float, aspect: float = 0.65) -> float:
    """``s`` of the map's transform: the plane ``x_span`` wide is ``aspect`` times as high."""
    return aspect * float(x_span) / max(float(lam_max), 1e-12)


def _columns(dT: np.ndarray) -> tuple[np.ndarray, float]:
    """Column half-width of each temperature (half the smallest spacing; 5 C alone)."""
    ds = np.diff(np.sort(dT))
    width = float(np.min(ds[ds > 0])) if np.any(ds > 0) else 10.0
    return dT, 0.5 * width


def map_raster(dT: Any, intervals: Sequence[Sequence[Mapping]], lam_max: float, *,
               missing: Sequence[bool] | None = None, width_px: int = 400,
               height_px: int = 300) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The eigen map's regions under the damped criterion as an index raster.

    Parameters
    ----------
    dT : array_like, shape (m,)
        Temperatures (C).
    intervals : sequence of sequence of dict, length m
        Per temperature, the intervals in their JSON form (``kind``, ``criterion``,
        ``start``, ``end`` None when open).
    lam_max : float
        Top of the raster.
    missing : sequence of bool, optional
        Temperatures without a scan (drawn ``missing``).
    width_px, height_px : int
        Raster size.

    Returns
    -------
    codes : ndarray of uint8, shape (height_px, width_px)
        Index into ``("none", "fold", "damped", "divergence", "missing")``; row ``r``
        covers ``lambda`` in ``[r, r + 1) * lam_max / height_px`` (row 0 at
        ``lambda = 0``), column ``c`` the temperature column containing
        ``x0 + (c + 0.5) dx``.
    extent : (x0, dx, 0, dlam)
        Origin and pixel size in ``(dT, lambda)``.
    """
    dT = as_float_array("dT", dT, 1)
    if len(intervals) != dT.size:
        raise ValueError(f"intervals: need one list per temperature ({dT.size}), "
                         f"got {len(intervals)}")
    _, half = _columns(dT)
    x0 = float(dT.min()) - half
    dx = (float(dT.max()) + half - x0) / width_px
    dlam = float(lam_max) / height_px
    codes = np.zeros((height_px, width_px), dtype=np.uint8)
    xc = x0 + (np.arange(width_px) + 0.5) * dx
    lc = (np.arange(height_px) + 0.5) * dlam
    miss = np.zeros(dT.size, bool) if missing is None else np.asarray(missing, bool)
    code = {k: i for i, k in enumerate(_REGION_CODES)}
    for t, ivs, gone in zip(dT, intervals, miss, strict=True):
        cols = np.abs(xc - t) <= half + 1e-9
        if gone:
            codes[:, cols] = code["missing"]
            continue
        # folds first, then the damped flutter and divergence drawn over them
        for kinds in (("fold",), ("flutter", "divergence")):
            for i in ivs:
                if i["kind"] not in kinds:
                    continue
                if i["kind"] == "flutter" and i.get("criterion") != "damped":
                    continue
                end = np.inf if i.get("end") is None else float(i["end"])
                rows = (lc >= float(i["start"])) & (lc <= end)
                name = {"flutter": "damped"}.get(i["kind"], i["kind"])
                codes[np.ix_(rows, cols)] = code[name]
    return codes, (x0, dx, 0.0, dlam)


def _nice_ticks(lo: float, hi: float, n: int = 6) -> np.ndarray:
    span = max(hi - lo, 1e-12)
    raw = span / n
    mag = 10.0 ** np.floor(np.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    return np.arange(np.ceil(lo / step) * step, hi + 1e-9 * span, step)


class MapStream(RecorderState):
    """The ``(dT, lambda)`` map of a recorder (see the module docstring)."""

    def log_regime_map(
        self,
        dT: Any,
        lam: Any,
        regime: Sequence[Sequence[str]],
        *,
        intervals: Sequence[Sequence[Mapping]],
        lam_max: float,
        lambda_cr: Any = None,
        in_band: Any = None,
        agree: Any = None,
        bistable: Any = None,
        lco_amplitude: Any = None,
        missing: Sequence[bool] | None = None,
        selected: Sequence[tuple[float, float, str]] = (),
        title: str = "",
    ) -> dict:
        """Log the eigen map and the time-domain regimes over it (static).

        Parameters
        ----------
        dT : array_like, shape (m,)
            Temperatures (C).
        lam : array_like, shape (k,)
            Dynamic pressures ``lambda``.
        regime : sequence of sequence of str, shape (m, k)
            Time-domain regime per point (:data:`REGIME_COLORS` keys).
        intervals : sequence of sequence of dict, length m
            The eigen map's intervals (JSON form, :func:`map_raster`).
        lam_max : float
            Top of the map (``lambda``).
        lambda_cr : array_like, shape (m,), optional
            First instability (damped) per temperature, NaN where none: a line.
        in_band, agree, bistable : array_like of bool, shape (m, k), optional
            In the band (drawn half transparent); agrees with the eigen map (the others off
            the band get a black ring); bistable (a magenta ring).
        lco_amplitude : array_like, shape (m, k), optional
            Limit-cycle amplitude ``w/h`` (NaN: none), in the points' labels.
        missing : sequence of bool, optional
            Temperatures without an eigen scan.
        selected : sequence of (dT, lambda, name)
            Points whose motion is recorded under the entity root ``name``: a blue ring
            labelled with the part of its last component before the first ``_`` (``A``
            for ``motion/A_stable_dT10_lam250``).
        title : str
            Shown above the map.

        Returns
        -------
        dict
            ``{"points": {regime: count}, "y_scale": s, "disagree": n, "bistable": n}``.
        """
        self._check_open()
        rr, rec = self._rr, self._rec
        d = as_float_array("dT", dT, 1)
        lm = as_float_array("lam", lam, 1)
        m, k = d.size, lm.size
        reg = np.array(regime, dtype=object)
        if reg.shape != (m, k):
            raise ValueError(f"regime: must have shape ({m}, {k}), got {reg.shape}")
        bad = set(reg.ravel()) - set(REGIME_COLORS)
        if bad:
            raise ValueError(f"regime: unknown regimes {sorted(bad)}")

        def flags(name, v):
            if v is None:
                return np.zeros((m, k), bool)
            a = np.asarray(v, dtype=bool)
            if a.shape != (m, k):
                raise ValueError(f"{name}: must have shape ({m}, {k}), got {a.shape}")
            return a

        band = flags("in_band", in_band)
        ok = ~np.zeros((m, k), bool) if agree is None else flags("agree", agree)
        bist = flags("bistable", bistable)
        amp = (np.full((m, k), np.nan) if lco_amplitude is None else
               np.array([[np.nan if v is None else v for v in r] for r in lco_amplitude],
                        dtype=float))
        top = float(lam_max)
        codes, (x0, dx, _, dlam) = map_raster(d, intervals, top, missing=missing)
        x1 = x0 + dx * codes.shape[1]
        s = map_y_scale(x1 - x0, top)
        root = self._p(MAP_ROOT)
        palette = np.array([REGION_COLORS[c] for c in _REGION_CODES], dtype=np.uint8)
        counts: dict[str, int] = {}
        dd, ll = np.meshgrid(d, lm, indexing="ij")
        with self._strict():
            rec.log(root, rr.Transform3D(scale=[1.0, -s, 1.0]), static=True)
            # the raster's own transform: pixel (c, r) -> (x0 + c dx, r dlam)
            rec.log(f"{root}/eigen/regions", rr.Transform3D(translation=[x0, 0.0, 0.0],
                                                            scale=[dx, dlam, 1.0]),
                    static=True)
            rec.log(f"{root}/eigen/regions", rr.Image(palette[codes], draw_order=-10.0,
                                                      magnification_filter="Nearest"),
                    static=True)
            self._entities.add(f"{root}/eigen/regions")
            folds = [(float(t), float(i["start"])) for t, ivs in zip(d, intervals, strict=True)
                     for i in ivs if i["kind"] == "fold"]
            if folds:
                rec.log(f"{root}/eigen/folds", rr.Points2D(
                    folds, radii=-5.0, colors=(0, 0, 0, 255),
                    labels=[f"fold: dT {t:g}, lambda {f:.1f}" for t, f in folds],
                    show_labels=False, draw_order=5.0), static=True)
                self._entities.add(f"{root}/eigen/folds")
            if lambda_cr is not None:
                lc = np.array([np.nan if v is None else v for v in lambda_cr], dtype=float)
                o = np.argsort(d)
                xy = np.stack([d[o], lc[o]], axis=1)
                fin = np.isfinite(xy[:, 1])
                runs = [xy[r] for r in np.split(np.arange(fin.size), np.flatnonzero(
                    np.diff(fin.astype(np.int8))) + 1) if fin[r[0]] and len(r) > 1]
                if runs:
                    rec.log(f"{root}/eigen/lambda_cr", rr.LineStrips2D(
                        runs, radii=-1.5, colors=(0, 0, 0, 255),
                        labels="first instability (damped)", show_labels=False,
                        draw_order=4.0), static=True)
                    self._entities.add(f"{root}/eigen/lambda_cr")
            for name, col in REGIME_COLORS.items():
                sel = reg == name
                if not sel.any():
                    continue
                n = int(sel.sum())
                counts[name] = n
                cols = np.tile(np.array(col, np.uint8), (n, 1))
                cols[band[sel], 3] = 110  # in the band: half transparent
                labels = [f"dT {a:g}, lambda {b:g}: {name}"
                          + (f", LCO {c:.3g} h" if np.isfinite(c) else "")
                          + (" (in the band)" if ib else "")
                          for a, b, c, ib in zip(dd[sel], ll[sel], amp[sel], band[sel],
                                                 strict=True)]
                rec.log(f"{root}/time/{name}", rr.Points2D(
                    np.stack([dd[sel], ll[sel]], axis=1), radii=-4.0, colors=cols,
                    labels=labels, show_labels=False, draw_order=20.0), static=True)
                self._entities.add(f"{root}/time/{name}")
            rings = {"disagree": (~ok & ~band, _RING, -7.0, "disagrees with the eigen map"),
                     "bistable": (bist, _BISTABLE, -9.0, "bistable")}
            n_ring = {}
            for key, (sel, col, rad, text) in rings.items():
                n_ring[key] = int(sel.sum())
                if not sel.any():
                    continue
                rec.log(f"{root}/{key}", rr.Points2D(
                    np.stack([dd[sel], ll[sel]], axis=1), radii=rad, colors=col,
                    labels=[f"dT {a:g}, lambda {b:g}: {text}" for a, b in
                            zip(dd[sel], ll[sel], strict=True)],
                    show_labels=False, draw_order=15.0 if key == "disagree" else 14.0),
                    static=True)
                self._entities.add(f"{root}/{key}")
            if selected:
                pts = np.array([(float(a), float(b)) for a, b, _ in selected])
                rec.log(f"{root}/selected", rr.Points2D(
                    pts, radii=-8.0, colors=_SELECTED,
                    labels=[str(n).rsplit("/", 1)[-1].split("_", 1)[0] for _, _, n in selected],
                    show_labels=True, draw_order=16.0), static=True)
                self._entities.add(f"{root}/selected")
            self._log_axes(root, x0, x1, top, s, d, title)
        return {"points": counts, "y_scale": s, **n_ring}

    def _log_axes(self, root: str, x0: float, x1: float, top: float, s: float,
                  d: np.ndarray, title: str) -> None:
        rr, rec = self._rr, self._rec
        tick = 0.015 * (x1 - x0)
        lam_tick = tick / s
        xt = d if d.size <= 8 else _nice_ticks(x0, x1)
        yt = _nice_ticks(0.0, top)
        strips = [[(x0, 0.0), (x1, 0.0), (x1, top), (x0, top), (x0, 0.0)]]
        strips += [[(x, 0.0), (x, -lam_tick)] for x in xt]
        strips += [[(x0, y), (x0 - tick, y)] for y in yt]
        rec.log(f"{root}/axes", rr.LineStrips2D(strips, radii=-0.75, colors=_AXIS,
                                                draw_order=30.0), static=True)
        pos = [(x, -3.5 * lam_tick) for x in xt] + [(x0 - 4.5 * tick, y) for y in yt]
        pos += [(0.5 * (x0 + x1), -8.0 * lam_tick), (x0 - 10.0 * tick, 0.5 * top)]
        text = [f"{x + 0.0:g}" for x in xt] + [f"{y + 0.0:g}" for y in yt]  # no "-0"
        text += ["dT (C)", "lambda"]
        if title:
            pos.append((0.5 * (x0 + x1), top + 5.0 * lam_tick))
            text.append(title)
        rec.log(f"{root}/axes/labels", rr.Points2D(
            pos, radii=0.0, colors=_AXIS, labels=text, show_labels=True), static=True)
        self._entities.update({f"{root}/axes", f"{root}/axes/labels"})
        items = [(f"time: {k}", c) for k, c in REGIME_COLORS.items()]
        items += [("disagrees (off the band)", _RING), ("bistable", _BISTABLE),
                  ("motion recorded", _SELECTED), ("eigen: flutter (damped)",
                                                   REGION_COLORS["damped"]),
                  ("eigen: divergence", REGION_COLORS["divergence"]),
                  ("eigen: beyond a fold", REGION_COLORS["fold"])]
        lx = x1 + 0.2 * (x1 - x0)
        step = top / (len(items) + 2)
        pos = [(lx, top - (i + 1) * step) for i in range(len(items))]
        labels = [t for t, _ in items]
        rec.log(f"{root}/legend", rr.Points2D(
            pos, radii=-5.0, colors=[c for _, c in items], labels=labels, show_labels=True),
            static=True)
        self._entities.add(f"{root}/legend")
        self._bounds2d[root] = ((x0 - 0.22 * (x1 - x0), x1 + 0.42 * (x1 - x0)),
                                (-s * top * 1.15, s * top * 0.25))
