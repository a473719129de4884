"""Figures of ``smahc reproduce``: the paper's Figs. 4-11 drawn from computed series.

Every function takes the JSON-able series of :func:`smahc.reproduce.run_reproduction`
(``ReproduceResult.data`` entries: lists, ``None`` for NaN), draws one figure with
matplotlib (Agg, imported lazily) and writes it atomically with
:func:`smahc.plots.save_figure`. :func:`write_figures` draws every figure whose data
is present.

Boundary plots (Figs. 10-11) show each point's status: a line through the points with a
flutter boundary (filled markers; hollow where the boundary lies on the flat branch after
the aerostatic postbuckled branch ended), ``v`` at the end of the aerostatic branch
(``lambda_static_limit``) where no stable static state exists beyond it, ``x`` on the axis
where the static state at ``lambda = 0`` did not converge, ``s`` at a divergence boundary.
Points without a boundary are never drawn as numbers.

When the stability maps of Figs. 10-11 are present (``map_<series>_<mesh>``:
:mod:`smahc.reproduce.maps`), ``fig10.png`` and ``fig11.png`` are drawn from them
(:func:`map_figure`): one row per series, one column per mesh (the paper's preset mesh and
the converged 12 x 12 bicubic one side by side), the regions of each map in the style of
Dowell's stability diagrams (:func:`smahc.stability_plot.draw_stability_map`), the first
instability under the paper's coalescence criterion as a line, the preset mesh's
``flutter_boundary`` points (the rows' series, on their finer temperature grid) and the
values the paper's text gives (:data:`smahc.reproduce.maps.PAPER_MARKS`) overlaid; the
boundary plots above are then ``fig10-boundaries.png`` and ``fig11-boundaries.png``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from smahc.plots import save_figure

__all__ = ["fig04", "fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig11",
           "map_figure", "write_figures"]

FIG10_SERIES = ("fig10_plate", "fig10_smahc3", "fig10_smahc5")
FIG11_SERIES = ("fig11_shell1", "fig11_shell3", "fig11_smahc_shell1", "fig11_smahc_shell3")
#: column order of the map figures (other meshes follow, sorted)
MESH_ORDER = ("preset", "converged")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _a(v) -> np.ndarray:
    """A float array from JSON data (None -> NaN)."""
    return np.asarray([np.nan if x is None else x for x in np.ravel(np.asarray(v, dtype=object))],
                      dtype=float).reshape(np.shape(v))


def _axes(title: str, xlabel: str, ylabel: str, figsize=(6.4, 4.2)):
    plt = _plt()
    fig, ax = plt.subplots(figsize=figsize)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return fig, ax


def fig04(path, series: Mapping) -> Path:
    """Fig. 4: max ``w/h`` vs ``dT`` of the SS shell ``R_x/a = 40``."""
    fig, ax = _axes("Fig. 4: simply supported shell, R_x/a = 40 (0.356 x 0.254 x 0.001 m)",
                    r"$\Delta T$ (C)", r"$w_{max}/h$")
    ax.plot(_a(series["dT"]), _a(series["wmax_over_h"]), "o-", ms=3, label="present, 8 x 8")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def fig05(path, plate: Mapping, shell1: Mapping, shell3: Mapping) -> Path:
    """Fig. 5: clamped composite panels, H/h = 0, 1, 3."""
    fig, ax = _axes("Fig. 5: clamped composite panels", r"$\Delta T$ (C)", r"$w_{max}/h$")
    for s, lab in ((plate, "H/h = 0"), (shell1, "H/h = 1"), (shell3, "H/h = 3")):
        ax.plot(_a(s["dT"]), _a(s["wmax_over_h"]), "o-", ms=3, label=lab)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def fig06(path, fig6: Mapping) -> Path:
    """Fig. 6: clamped SMAHC panels (V_s = 0.1, 3 %), H/h = 0, 1, 3; crossovers marked."""
    fig, ax = _axes(r"Fig. 6: clamped SMAHC panels, $V_s$ = 0.1, 3 % prestrain",
                    r"$\Delta T$ (C)", r"$w_{centre}/h$")
    for key, lab in (("plate", "H/h = 0"), ("shell1", "H/h = 1"), ("shell3", "H/h = 3")):
        s = fig6[key]
        ax.plot(_a(s["dT"]), _a(s["w_center_over_h"]), "o-", ms=3, label=lab)
        x = s.get("crossover_dT")
        if x is not None and np.isfinite(x):
            ax.plot([x], [0.0], "k|", ms=14, mew=2)
            ax.annotate(f"{x:.1f} C", (x, 0.0), textcoords="offset points", xytext=(4, -14),
                        fontsize=8)
    ax.axhline(0, color="0.5", lw=0.8)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def fig07(path, fig7: Mapping) -> Path:
    """Fig. 7: centreline aerothermal deflection ``w(x, b/2)/h`` of paper-shell-1 at 20 C."""
    fig, ax = _axes(r"Fig. 7: clamped shell H/h = 1, $\Delta T$ = 20 C, centreline",
                    "x / a", r"$w/h$")
    x = _a(fig7["x_over_a"])
    for lam, w, ok in zip(fig7["lam"], fig7["w_over_h"], fig7["converged"], strict=True):
        if ok:
            ax.plot(x, _a(w), label=rf"$\lambda$ = {lam:.0f}")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def fig08(path, fig7: Mapping) -> Path:
    """Fig. 8: panel geometry ``(w_o + w)/h`` along the centreline, peaks marked."""
    fig, ax = _axes(r"Fig. 8: geometry $(w_o + w)/h$, H/h = 1, $\Delta T$ = 20 C",
                    "x / a", r"$(w_o + w)/h$")
    x = _a(fig7["x_over_a"])
    ax.plot(x, _a(fig7["w0_over_h"]), "k--", lw=1, label=r"$w_o$ (initial)")
    for lam, g, ok, pk in zip(fig7["lam"], fig7["geometry_over_h"], fig7["converged"],
                              fig7["peak_x_over_a"], strict=True):
        if ok:
            (line,) = ax.plot(x, _a(g), label=rf"$\lambda$ = {lam:.0f}")
            if pk is not None:
                ax.axvline(pk, color=line.get_color(), lw=0.6, ls=":")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def fig09(path, fig9: Mapping) -> Path:
    """Fig. 9: coalescence curve of paper-shell-1 at ``dT = 0``, ``lambda_cr`` marked."""
    ylab = r"$\mathrm{sign}(\mathrm{Re}\,\bar k)\sqrt{|\mathrm{Re}\,\bar k|}$"
    fig, ax = _axes("Fig. 9: coalescence curve, clamped shell H/h = 1, dT = 0 C",
                    r"$\lambda$", ylab)
    lam = _a(fig9["lam"])
    freq = _a(fig9["freq"])
    for j in range(freq.shape[1]):
        ax.plot(lam, freq[:, j], label=f"aerostatic mode {j + 1}")
    lc, om = fig9.get("lambda_cr"), fig9.get("omega_cr")
    if lc is not None and om is not None:
        ax.plot([lc], [om], "kx", ms=10, mew=2)
        ax.annotate(rf"$\lambda_{{cr}}$ = {lc:.1f}", (lc, om), textcoords="offset points",
                    xytext=(6, 6))
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def _boundaries(path, title: str, series: Mapping[str, Mapping]) -> Path:
    fig, ax = _axes(title, r"$\Delta T$ (C)", r"$\lambda_{cr}$")
    seen = set()

    def once(lab):
        if lab in seen:
            return None
        seen.add(lab)
        return lab

    for label, s in series.items():
        dT = _a(s["dT"])
        lam = _a(s["lambda_cr"])
        st = list(s["status"])
        sw = np.asarray(s.get("branch_switch", [False] * len(dT)), dtype=bool)
        lim = _a(s.get("lambda_static_limit", [None] * len(dT)))
        div = _a(s.get("lambda_div", [None] * len(dT)))
        ok = np.isfinite(lam)
        (line,) = ax.plot(dT, lam, "-", lw=1.2, label=label)  # NaN gaps break the line
        c = line.get_color()
        ax.plot(dT[ok & ~sw], lam[ok & ~sw], "o", color=c, ms=4)
        if np.any(ok & sw):
            ax.plot(dT[ok & sw], lam[ok & sw], "o", mfc="none", color=c, ms=6,
                    label=once("boundary on the flat branch"))
        snc = np.array([x == "static_not_converged" for x in st])
        at_lim = snc & np.isfinite(lim)
        if np.any(at_lim):
            ax.plot(dT[at_lim], lim[at_lim], "v", color=c, ms=6,
                    label=once("aerostatic branch ends (no stable state)"))
        none = snc & ~np.isfinite(lim)
        if np.any(none):
            ax.plot(dT[none], np.zeros(np.count_nonzero(none)), "x", color=c, ms=7, mew=2,
                    clip_on=False, label=once("static state not converged"))
        dv = np.array([x == "divergence" for x in st]) & np.isfinite(div)
        if np.any(dv):
            ax.plot(dT[dv], div[dv], "s", color=c, ms=5, label=once("divergence"))
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def fig10(path, series: Mapping[str, Mapping]) -> Path:
    """Fig. 10: boundaries of the clamped composite and SMAHC plates (3 %, 5 %)."""
    return _boundaries(path, "Fig. 10: clamped composite and SMAHC plates (coalescence)", series)


def fig11(path, series: Mapping[str, Mapping]) -> Path:
    """Fig. 11: boundaries of composite and SMAHC shells, H/h = 1, 3."""
    return _boundaries(path, "Fig. 11: clamped composite and SMAHC shells (coalescence)", series)


def _meshes(data: Mapping, series) -> list[str]:
    found = {v["mesh"] for k, v in data.items() if k.startswith("map_") and isinstance(v, Mapping)
             and v.get("series") in series}
    return [m for m in MESH_ORDER if m in found] + sorted(found - set(MESH_ORDER))


def _map_panel(ax, m: Mapping | None, boundary: Mapping | None, marks, title: str,
               lam_max: float, xlim: tuple[float, float]) -> list:
    from smahc.stability_plot import draw_stability_map

    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.2)
    handles: list = []
    if m is None or not m["dT"]:
        ax.text(0.5, 0.5, "not computed at this level\n(smahc reproduce without --quick)",
                ha="center", va="center", transform=ax.transAxes, fontsize=8, color="0.4")
    else:
        missing = [st in ("static_not_converged", "error") and not ivs
                   for st, ivs in zip(m["status"], m["intervals"], strict=True)]
        handles = draw_stability_map(ax, _a(m["dT"]), m["intervals"], lam_max,
                                     lambda_cr=m["lambda_cr_coalescence"],
                                     criterion="coalescence", missing=missing, legend=False,
                                     width=_width(m["dT"]))
    if boundary is not None:
        (h,) = ax.plot(_a(boundary["dT"]), _a(boundary["lambda_cr"]), ".", color="k", ms=3,
                       label="lambda_cr of flutter_boundary (the rows' series, preset mesh)")
        handles.append(h)
    for kind, t, lam, text in marks:
        if kind == "dT":
            h = ax.axvline(t, color="#1f77b4", ls=":", lw=1.2, label=text)
        else:
            (h,) = ax.plot([t], [lam], "*", color="#1f77b4", ms=11, mec="k", label=text,
                           clip_on=False, zorder=5)
        handles.append(h)
    ax.set_xlim(*xlim)
    ax.set_ylim(0, lam_max)
    return handles


def _width(dT) -> float:
    d = np.diff(np.sort(_a(dT)))
    return float(np.min(d[d > 0])) if np.any(d > 0) else 10.0


def map_figure(path, title: str, data: Mapping[str, Mapping], series) -> Path:
    """Figs. 10-11 from the stability maps: rows = series, columns = meshes.

    Parameters
    ----------
    path : str or Path
    title : str
    data : Mapping
        The run's data: the maps ``map_<series>_<mesh>``
        (:func:`smahc.reproduce.maps.merge_maps` layout) and the boundary series
        ``<series>`` (overlaid on the preset mesh's panel).
    series : sequence of str
        Series names (e.g. :data:`FIG10_SERIES`); one row each where a map exists.

    Returns
    -------
    pathlib.Path
    """
    from smahc.reproduce.maps import PAPER_MARKS, map_key

    plt = _plt()
    meshes = _meshes(data, series) or ["preset"]
    rows = [k for k in series if any(map_key(k, mk) in data for mk in meshes)]
    tops = [data[map_key(k, mk)]["lam_max"] for k in rows for mk in meshes
            if map_key(k, mk) in data and data[map_key(k, mk)]["lam_max"] is not None]
    lam_max = float(max(tops)) if tops else 1200.0
    fig, axes = plt.subplots(len(rows), len(meshes),
                             figsize=(5.2 * len(meshes), 2.7 * len(rows) + 1.1),
                             squeeze=False, sharey=True)
    handles: dict[str, Any] = {}
    for r, k in enumerate(rows):
        present = [data[map_key(k, mk)] for mk in meshes if map_key(k, mk) in data]
        label = present[0]["label"]
        marks = PAPER_MARKS.get(k, ())
        xs = [x for m in present for x in _a(m["dT"])] + [t for _, t, _, _ in marks]
        if k in data:
            xs += list(_a(data[k]["dT"]))
        xs = [x for x in xs if np.isfinite(x)] or [0.0]
        half = 0.5 * min(_width(m["dT"]) for m in present)
        xlim = (min(xs) - half, max(xs) + half)
        for c, mk in enumerate(meshes):
            m = data.get(map_key(k, mk))
            n = len(m["dT"]) if m is not None else 0
            ttl = (f"{label}: {m['title'] if m is not None else mk}"
                   + (f", {n} temperature{'s' if n != 1 else ''}" if n else ""))
            bnd = data.get(k) if mk == "preset" else None
            for h in _map_panel(axes[r, c], m, bnd, marks, ttl, lam_max, xlim):
                handles.setdefault(h.get_label(), h)
            axes[r, c].set_xlabel(r"$\Delta T$ (C)" if r == len(rows) - 1 else "")
            if c == 0:
                axes[r, c].set_ylabel(r"$\lambda$")
    fig.suptitle(title, fontsize=10)
    fig.legend(handles=list(handles.values()), loc="lower center", ncol=3, fontsize=7,
               frameon=False)
    fig.tight_layout(rect=(0, 0.75 / (2.7 * len(rows) + 1.1), 1, 1))
    return save_figure(fig, path)


def write_figures(outdir, data: Mapping[str, Mapping]) -> list[Path]:
    """Draw every figure whose series are in ``data``; returns the paths written."""
    out = Path(outdir)
    paths: list[Path] = []
    if "fig4" in data:
        paths.append(fig04(out / "fig04.png", data["fig4"]))
    if all(k in data for k in ("fig5_plate", "fig5_shell1", "fig5_shell3")):
        paths.append(fig05(out / "fig05.png", data["fig5_plate"], data["fig5_shell1"],
                           data["fig5_shell3"]))
    if "fig6" in data:
        paths.append(fig06(out / "fig06.png", data["fig6"]))
    if "fig7" in data:
        paths.append(fig07(out / "fig07.png", data["fig7"]))
        paths.append(fig08(out / "fig08.png", data["fig7"]))
    if "fig9" in data and data["fig9"].get("lam"):
        paths.append(fig09(out / "fig09.png", data["fig9"]))
    for num, keys, draw in ((10, FIG10_SERIES, fig10), (11, FIG11_SERIES, fig11)):
        lines = {data[k]["label"]: data[k] for k in keys if k in data}
        maps = _meshes(data, keys)
        name = f"fig{num}.png"
        if maps:
            what = ("clamped composite and SMAHC plates" if num == 10
                    else "clamped composite and SMAHC shells")
            paths.append(map_figure(out / name, f"Fig. {num}: stability maps of the {what} "
                                    "(every interval along lambda; line: first instability, "
                                    "coalescence)", data, keys))
            name = f"fig{num}-boundaries.png"
        if lines:
            paths.append(draw(out / name, lines))
    return paths
