"""``rgb_array`` rendering of the deflected panel (numpy only, about 0.1 ms a frame).

The image (``height x width x 3``, uint8) shows ``w/h`` on the panel, bilinearly
interpolated from the FE nodes, in a diverging blue-white-red map over
``[-w_max, w_max]`` (default the structural limit), flow from left to right (``x``
streamwise, ``y`` upwards), and two bars below it:

* temperature: ``(T - T_ref)/(T_max - T_ref)`` filled in orange, the commanded
  temperature as a black tick, the ambient as a grey tick;
* dynamic pressure: ``lambda / (2 lambda_ref)`` filled in grey, ``lambda_cr(T)`` as a red
  tick (the bar is red-tinted while ``lambda > lambda_cr``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PanelRenderer", "diverging_colormap"]


def diverging_colormap(s: np.ndarray) -> np.ndarray:
    """Blue (-1) - white (0) - red (+1) colours of ``s`` clipped to [-1, 1].

    Parameters
    ----------
    s : ndarray, any shape

    Returns
    -------
    ndarray, shape ``s.shape + (3,)``, uint8
    """
    s = np.clip(np.nan_to_num(s, nan=0.0), -1.0, 1.0)
    pos = np.maximum(s, 0.0)
    neg = np.maximum(-s, 0.0)
    r = 1.0 - 0.8 * neg
    g = 1.0 - 0.8 * np.abs(s)
    b = 1.0 - 0.8 * pos
    return (np.stack([r, g, b], axis=-1) * 255.0 + 0.5).astype(np.uint8)


class PanelRenderer:
    """Draws ``w/h`` on a node grid into a fixed-size image (interpolation weights cached).

    Parameters
    ----------
    ny1, nx1 : int
        Nodes spanwise and streamwise (``ny + 1``, ``nx + 1``).
    width : int
        Image width (pixels); the panel's height follows the aspect ratio ``b/a``.
    aspect : float
        ``b / a``.
    """

    BAR = 10
    GAP = 4

    def __init__(self, ny1: int, nx1: int, width: int = 240, aspect: float = 0.8):
        self.ny1, self.nx1 = int(ny1), int(nx1)
        self.width = int(width)
        self.panel_h = max(8, int(round(self.width * float(aspect))))
        self.height = self.panel_h + 2 * (self.BAR + self.GAP) + self.GAP
        # bilinear weights: pixel rows are y from b (top) to 0, columns x from 0 to a
        fx = np.linspace(0.0, self.nx1 - 1, self.width)
        fy = np.linspace(self.ny1 - 1, 0.0, self.panel_h)
        self._i0 = np.minimum(np.floor(fx).astype(int), max(self.nx1 - 2, 0))
        self._j0 = np.minimum(np.floor(fy).astype(int), max(self.ny1 - 2, 0))
        self._tx = (fx - self._i0)[None, :]
        self._ty = (fy - self._j0)[:, None]
        self._i1 = np.minimum(self._i0 + 1, self.nx1 - 1)
        self._j1 = np.minimum(self._j0 + 1, self.ny1 - 1)

    @classmethod
    def for_rom(cls, rom, width: int = 240) -> PanelRenderer:
        ny1, nx1, _ = rom.w_nodes.shape
        return cls(ny1, nx1, width, rom.b / rom.a)

    def field(self, w: np.ndarray) -> np.ndarray:
        """Bilinear image of the nodal field ``w`` (ny1, nx1), shape (panel_h, width)."""
        w = np.asarray(w, dtype=float)
        a = w[self._j0][:, self._i0]
        b = w[self._j0][:, self._i1]
        c = w[self._j1][:, self._i0]
        d = w[self._j1][:, self._i1]
        tx, ty = self._tx, self._ty
        return (1 - ty) * ((1 - tx) * a + tx * b) + ty * ((1 - tx) * c + tx * d)

    def _bar(self, img, row, frac, color, ticks):
        W = self.width
        img[row:row + self.BAR, :] = 235
        n = int(round(np.clip(np.nan_to_num(frac), 0.0, 1.0) * W))
        img[row:row + self.BAR, :n] = color
        for f, c in ticks:
            if np.isfinite(f):
                x = int(np.clip(round(f * (W - 1)), 0, W - 1))
                img[row:row + self.BAR, max(0, x - 1):x + 1] = c

    def draw(self, w_over_h, *, w_max: float = 3.0, T_frac: float = 0.0,
             T_cmd_frac: float = np.nan, T_amb_frac: float = np.nan, lam_frac: float = 0.0,
             lam_cr_frac: float = np.nan) -> np.ndarray:
        """The frame, shape (height, width, 3), uint8.

        Parameters
        ----------
        w_over_h : ndarray, shape (ny1, nx1)
        w_max : float
            Colour scale (``|w|/h`` at full colour).
        T_frac, T_cmd_frac, T_amb_frac : float
            Temperatures as fractions of the bar (``(T - T_ref)/(T_max - T_ref)``).
        lam_frac, lam_cr_frac : float
            ``lambda`` and ``lambda_cr`` as fractions of the bar (``/ (2 lambda_ref)``).
        """
        img = np.full((self.height, self.width, 3), 255, dtype=np.uint8)
        img[:self.panel_h] = diverging_colormap(self.field(w_over_h) / max(w_max, 1e-12))
        r1 = self.panel_h + self.GAP
        self._bar(img, r1, T_frac, (240, 140, 40),
                  [(T_amb_frac, (120, 120, 120)), (T_cmd_frac, (0, 0, 0))])
        r2 = r1 + self.BAR + self.GAP
        flutter = np.isfinite(lam_cr_frac) and lam_frac > lam_cr_frac
        self._bar(img, r2, lam_frac, (200, 90, 90) if flutter else (130, 130, 130),
                  [(lam_cr_frac, (220, 0, 0))])
        return img

    def draw_panel(self, core, b: int) -> np.ndarray:
        """The frame of panel ``b`` of a :class:`smahc_env.batch.PanelBatch`."""
        from .layout import O_LAM, O_LAMCR, O_T, O_TAMB, O_TCMD

        o = core.out[b]
        tr, span = core.T_ref, core.params.T_max - core.T_ref
        lr = 2.0 * core.lambda_ref
        return self.draw(core.deflection(b), w_max=core.params.amplitude_limit,
                         T_frac=(o[O_T] - tr) / span, T_cmd_frac=(o[O_TCMD] - tr) / span,
                         T_amb_frac=(o[O_TAMB] - tr) / span, lam_frac=o[O_LAM] / lr,
                         lam_cr_frac=o[O_LAMCR] / lr)
