"""The figure of the stability map: the ``(dT, lambda)`` plane as a PNG.

Contract: :func:`plot_stability_map` draws a
:class:`solver.flutter.stability_map.StabilityMap` (Dowell-style stability diagram: the
regions of flutter under each criterion, divergence and beyond a fold, and the first
instability under one criterion) and writes it with :func:`smahc_env.plots.save_figure`.

Why a module: figure code belongs to the applications, not to the library (issue 23);
the ``smahc stability-map`` command uses it.
"""

from __future__ import annotations

import numpy as np

from solver.flutter.stability_map import StabilityMap

from .plots import save_figure

#: colours of the map's regions
MAP_COLOURS = {"coalescence": "#f6c177", "damped": "#d1495b", "divergence": "#6a4c93",
               "fold": "#7f7f7f"}


def plot_stability_map(smap: StabilityMap, path, *, title: str = "",
                       criterion: str = "damped"):
    """PNG of the ``(dT, lambda)`` plane (Dowell-style stability diagram).

    Stable: white; flutter under the coalescence criterion only: light orange; flutter
    under the damped criterion: red; divergence: purple; beyond a fold (the branch from
    ``lambda = 0`` is lost: snap-through): grey hatching from the fold up, the intervals of
    the branch the panel snaps onto drawn over it; a fold: a black marker. The line is the
    first instability under ``criterion``.

    Returns
    -------
    pathlib.Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt


    dT = np.asarray(smap.dT, dtype=float)
    order = np.argsort(dT)
    ds = np.diff(dT[order])
    half = 0.5 * (np.min(ds[ds > 0]) if np.any(ds > 0) else 5.0)
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    top = smap.lam_max
    for t, s in zip(dT, smap.scans, strict=True):
        if s is None:
            ax.add_patch(mpatches.Rectangle((t - half, 0), 2 * half, top, color="#dddddd",
                                            hatch="xx", fill=False))
            continue
        for i in s.intervals:
            end = top if i.end is None else min(i.end, top)
            if i.kind == "fold":
                if i.end is None:
                    ax.add_patch(mpatches.Rectangle((t - half, i.start), 2 * half,
                                                    top - i.start, facecolor="#e6e6e6",
                                                    edgecolor=MAP_COLOURS["fold"], hatch="//",
                                                    lw=0))
                else:
                    ax.add_patch(mpatches.Rectangle((t - half, i.start), 2 * half,
                                                    top - i.start, facecolor="none",
                                                    edgecolor=MAP_COLOURS["fold"], hatch="//",
                                                    lw=0, alpha=0.5))
                continue
        for kind, crit in (("flutter", "coalescence"), ("flutter", "damped"),
                           ("divergence", None)):
            for i in s.intervals:
                if i.kind != kind or i.criterion != crit:
                    continue
                end = top if i.end is None else min(i.end, top)
                colour = MAP_COLOURS["divergence" if kind == "divergence" else crit]
                ax.add_patch(mpatches.Rectangle((t - half, i.start), 2 * half,
                                                max(end - i.start, top * 2e-3), color=colour,
                                                lw=0))
        for i in s.intervals:
            if i.kind == "fold":
                ax.plot([t], [i.start], "k_", ms=10, mew=2)
    lam_cr = smap.lambda_cr(criterion)
    ax.plot(dT[order], lam_cr[order], "k-", lw=1.0, label=f"first instability ({criterion})")
    handles = [mpatches.Patch(color=MAP_COLOURS["coalescence"], label="flutter (coalescence)"),
               mpatches.Patch(color=MAP_COLOURS["damped"], label="flutter (damped)"),
               mpatches.Patch(color=MAP_COLOURS["divergence"], label="divergence"),
               mpatches.Patch(facecolor="#e6e6e6", edgecolor=MAP_COLOURS["fold"], hatch="//",
                              label="beyond a fold"),
               plt.Line2D([], [], color="k", marker="_", ls="", ms=10, mew=2, label="fold")]
    handles.append(ax.get_lines()[-1])
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.9)
    ax.set_xlim(dT.min() - half, dT.max() + half)
    ax.set_ylim(0, top)
    ax.set_xlabel(r"$\Delta T$ (C)")
    ax.set_ylabel(r"$\lambda$")
    ax.set_title(title or "stability map")
    out = save_figure(fig, path)
    plt.close(fig)
    return out
