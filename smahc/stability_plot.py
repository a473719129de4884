"""The figure of the stability map: the ``(dT, lambda)`` plane as a PNG.

Contract: :func:`draw_stability_map` draws the regions of a map (its intervals in their JSON
form) on given axes (the command's figure and the reproduction's Figs. 10-11 share it);
:func:`plot_stability_map` draws a
:class:`solver.flutter.stability_map.StabilityMap` (Dowell-style stability diagram: the
regions of flutter under each criterion, divergence and beyond a fold, and the first
instability under one criterion) and writes it with :func:`smahc.plots.save_figure`.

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


def draw_stability_map(ax, dT, intervals, lam_max: float, *, lambda_cr=None,
                       criterion: str = "damped", missing=None, legend: bool = True,
                       width: float | None = None):
    """Draw the regions of a stability map on ``ax`` (Dowell-style stability diagram).

    Parameters
    ----------
    ax : matplotlib Axes
    dT : array_like, shape (m,)
        Temperatures (C).
    intervals : sequence of sequence of dict, length m
        Per temperature, the intervals in their JSON form
        (:meth:`solver.flutter.intervals.StabilityInterval.to_dict`: ``kind``,
        ``criterion``, ``start``, ``end`` None when open).
    lam_max : float
        Top of the scans (and of the axes).
    lambda_cr : array_like, shape (m,), optional
        First instability under ``criterion`` (NaN / None where none): the black line.
    criterion : str
        Named in the line's legend entry.
    missing : array_like of bool, shape (m,), optional
        Temperatures without a scan (no static state at ``lambda = 0``, or a job that
        failed): cross-hatched grey columns.
    legend : bool
        Draw the legend.
    width : float, optional
        Width of each temperature's column (C); default the smallest spacing of ``dT``
        (10 C for a single temperature).

    Returns
    -------
    list
        Legend handles (regions, fold marker, line).
    """
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    dT = np.asarray(dT, dtype=float)
    order = np.argsort(dT)
    ds = np.diff(dT[order])
    if width is None:
        width = float(np.min(ds[ds > 0])) if np.any(ds > 0) else 10.0
    half = 0.5 * width
    top = float(lam_max)
    miss = np.zeros(len(dT), dtype=bool) if missing is None else np.asarray(missing, bool)
    for t, ivs, gone in zip(dT, intervals, miss, strict=True):
        if gone:
            ax.add_patch(mpatches.Rectangle((t - half, 0), 2 * half, top, color="#dddddd",
                                            hatch="xx", fill=False))
            continue
        for i in ivs:
            if i["kind"] != "fold":
                continue
            open_ = i.get("end") is None
            ax.add_patch(mpatches.Rectangle((t - half, i["start"]), 2 * half,
                                            top - i["start"],
                                            facecolor="#e6e6e6" if open_ else "none",
                                            edgecolor=MAP_COLOURS["fold"], hatch="//", lw=0,
                                            alpha=1.0 if open_ else 0.5))
        for kind, crit in (("flutter", "coalescence"), ("flutter", "damped"),
                           ("divergence", None)):
            for i in ivs:
                if i["kind"] != kind or i.get("criterion") != crit:
                    continue
                end = top if i.get("end") is None else min(i["end"], top)
                colour = MAP_COLOURS["divergence" if kind == "divergence" else crit]
                ax.add_patch(mpatches.Rectangle((t - half, i["start"]), 2 * half,
                                                max(end - i["start"], top * 2e-3), color=colour,
                                                lw=0))
        for i in ivs:
            if i["kind"] == "fold":
                ax.plot([t], [i["start"]], "k_", ms=10, mew=2)
    handles = [mpatches.Patch(color=MAP_COLOURS["coalescence"], label="flutter (coalescence)"),
               mpatches.Patch(color=MAP_COLOURS["damped"], label="flutter (damped)"),
               mpatches.Patch(color=MAP_COLOURS["divergence"], label="divergence"),
               mpatches.Patch(facecolor="#e6e6e6", edgecolor=MAP_COLOURS["fold"], hatch="//",
                              label="beyond a fold"),
               plt.Line2D([], [], color="k", marker="_", ls="", ms=10, mew=2, label="fold")]
    if lambda_cr is not None:
        lc = np.array([np.nan if v is None else v for v in lambda_cr], dtype=float)
        (line,) = ax.plot(dT[order], lc[order], "k-", lw=1.0,
                          label=f"first instability ({criterion})")
        handles.append(line)
    if legend:
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.9)
    ax.set_xlim(dT.min() - half, dT.max() + half)
    ax.set_ylim(0, top)
    return handles


def draw_amplitude_map(ax, dT, lam, amplitude, regime, *, lam_max: float, lambda_cr=None,
                       vmax: float | None = None, bistable=None):
    """Draw the limit-cycle amplitude of a time-domain map on ``ax``.

    Each grid point is a cell coloured by its amplitude ``max |w|/h`` (``viridis``, 0 to
    ``vmax``); cells without a limit cycle are white, a ``chaotic`` point (a settled
    motion that is not periodic: no single amplitude) is an orange star, a ``snap`` a
    blue square, ``diverged`` a black cross. The black line is the eigen map's first
    instability.

    Parameters
    ----------
    ax : matplotlib Axes
    dT : array_like, shape (m,)
        Temperatures (C).
    lam : array_like, shape (k,)
        Dynamic pressures ``lambda``.
    amplitude : array_like, shape (m, k)
        ``max |w|/h`` of the limit cycle; None / NaN where there is none.
    regime : sequence of sequence of str, shape (m, k)
    lam_max : float
        Top of the axes.
    lambda_cr : array_like, shape (m,), optional
    vmax : float, optional
        Top of the colour scale (default the largest amplitude).
    bistable : array_like of bool, shape (m, k), optional
        Points with two regimes (ringed in magenta).

    Returns
    -------
    matplotlib.collections.QuadMesh
    """
    dT = np.asarray(dT, dtype=float)
    lam = np.asarray(lam, dtype=float)
    amp = np.array([[np.nan if v is None else v for v in r] for r in amplitude], dtype=float)
    reg = np.array(regime, dtype=object)

    def edges(x):
        if x.size == 1:
            return np.array([x[0] - 5.0, x[0] + 5.0])
        mid = 0.5 * (x[1:] + x[:-1])
        return np.concatenate([[x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]])

    top = np.nanmax(amp) if np.isfinite(amp).any() else 1.0
    mesh = ax.pcolormesh(edges(dT), edges(lam), np.ma.masked_invalid(amp.T), cmap="viridis",
                         vmin=0.0, vmax=vmax or top, shading="flat")
    ax.figure.colorbar(mesh, ax=ax, label=r"limit-cycle amplitude $\max |w|/h$")
    dd, ll = np.meshgrid(dT, lam, indexing="ij")
    for name, mk, col in (("chaotic", "*", "tab:orange"), ("snap", "s", "tab:blue"),
                          ("diverged", "x", "black")):
        sel = reg == name
        if sel.any():
            ax.scatter(dd[sel], ll[sel], marker=mk, s=26, c=col, zorder=5, linewidths=0.6,
                       edgecolors="k" if mk != "x" else None, label=f"time: {name}")
    if bistable is not None and np.asarray(bistable, bool).any():
        sel = np.asarray(bistable, bool)
        ax.scatter(dd[sel], ll[sel], marker="o", s=110, facecolors="none",
                   edgecolors="magenta", linewidths=1.4, zorder=6, label="bistable")
    if lambda_cr is not None:
        lc = np.array([np.nan if v is None else v for v in lambda_cr], dtype=float)
        o = np.argsort(dT)
        ax.plot(dT[o], lc[o], "k-", lw=1.2, label="first instability (damped, eigen)")
    ax.set_xlim(edges(dT)[0], edges(dT)[-1])
    ax.set_ylim(0, lam_max)
    ax.set_xlabel(r"$\Delta T$ (C)")
    ax.set_ylabel(r"$\lambda$")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3,
              frameon=False)
    return mesh


def plot_stability_map(smap: StabilityMap, path, *, title: str = "",
                       criterion: str = "damped"):
    """PNG of the ``(dT, lambda)`` plane (Dowell-style stability diagram).

    Stable: white; flutter under the coalescence criterion only: light orange; flutter
    under the damped criterion: red; divergence: purple; beyond a fold (the branch from
    ``lambda = 0`` is lost: snap-through): grey hatching from the fold up, the intervals of
    the branch the panel snaps onto drawn over it; a fold: a black marker. The line is the
    first instability under ``criterion`` (:func:`draw_stability_map`).

    Returns
    -------
    pathlib.Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    d = smap.to_dict()
    draw_stability_map(ax, smap.dT, d["intervals"], smap.lam_max,
                       lambda_cr=smap.lambda_cr(criterion), criterion=criterion,
                       missing=[s is None for s in smap.scans])
    ax.set_xlabel(r"$\Delta T$ (C)")
    ax.set_ylabel(r"$\lambda$")
    ax.set_title(title or "stability map")
    out = save_figure(fig, path)
    plt.close(fig)
    return out
