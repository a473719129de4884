"""Figures (matplotlib, Agg backend, imported lazily) written atomically.

Each function takes plain arrays, draws one figure and writes it with
:func:`save_figure` (temporary file + rename: nothing half-written on disk).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path) -> Path:
    """Render ``fig`` to PNG in memory and write it atomically to ``path``."""
    from solver.io import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    _plt().close(fig)
    return write_atomic(path, buf.getvalue())


def plot_static_path(path, dT, series: dict[str, np.ndarray], title: str = "") -> Path:
    """Deflection over ``h`` against the temperature rise (paper Figs. 4-6)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, y in series.items():
        ax.plot(dT, y, marker="o", ms=3, label=label)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_xlabel(r"$\Delta T$ (C)")
    ax.set_ylabel(r"$w / h$")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_lines(path, x, series: dict[str, np.ndarray], *, xlabel: str, ylabel: str,
               title: str = "", markers: dict[str, tuple[float, float]] | None = None,
               ylim=None) -> Path:
    """Generic line plot of several series against one abscissa."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, y in series.items():
        ax.plot(x, y, label=label)
    for label, (mx, my) in (markers or {}).items():
        ax.plot([mx], [my], "kx", ms=9, mew=2)
        ax.annotate(label, (mx, my), textcoords="offset points", xytext=(6, 6))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if series:
        ax.legend(fontsize=8)
    return save_figure(fig, path)
