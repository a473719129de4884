r"""Panel display geometry and colours: the node grid, its triangles and the colour map.

Contract: :class:`PanelGrid` (frozen) holds a panel's node grid and display scaling and
turns deflection fields into vertex positions and wireframes; :func:`grid_triangles`,
:func:`diverging_rgba`, :func:`pack_rgba` and :func:`deflection_colors` make the mesh's
triangles and colours. numpy only (no rerun).

Why: what a recording shows of a panel (its exaggeration, its colour scale) is decided
here once, so every stream, the colour bar and the viewer layout agree on it.

Symbols (paper / ``spec/formulation.md``)
-----------------------------------------
============  =====================================================  ===========
symbol        meaning                                                unit
============  =====================================================  ===========
``a, b, h``   panel length (streamwise ``x``), width (``y``),        m
              thickness
``x, y``      node coordinates on ``[0, a] x [0, b]``                m
``w_o``       initial shape (cylindrical rise, Eq. 4), on the nodes  m
``w``         transverse deflection measured from ``w_o``            m
============  =====================================================  ===========

Display conventions
-------------------
* Geometry: structured grid of ``(nx+1) x (ny+1)`` nodes; node ``(j, i)`` (``y`` index
  ``j``, ``x`` index ``i``) is vertex ``k = j (nx+1) + i``, i.e. arrays of shape
  ``(ny+1, nx+1)`` flattened in C order. Two counter-clockwise triangles per cell.
* Exaggeration: a deflection of one thickness ``h`` is drawn ``z_per_h`` metres high
  (default :func:`default_z_per_h`: 5 % of ``max(a, b)``, so a 1-``h`` limit cycle is
  about 19 mm on the 0.381 m panel). Vertex ``z = (z_per_h / h) * (w_o + w)`` (or
  ``(z_per_h / h) * w`` with ``include_initial_shape=False``); ``x, y`` are true metres.
* Colour: the deflection ``w`` (not ``w_o + w``) through a blue-white-red diverging map
  with symmetric limits ``[-c, +c]`` fixed for the whole recording (``color_limit``
  given, or set once from the first mesh data logged); values beyond are clipped. A colour
  bar of ``w/h`` lies beside the panel (:data:`COLOR_BAR_GAP`, :data:`COLOR_BAR_WIDTH`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from smahc_env.viz.checks import as_float_array, positive

__all__ = [
    "COLOR_BAR_GAP",
    "COLOR_BAR_WIDTH",
    "DEFAULT_DISPLAY_FRACTION",
    "PanelGrid",
    "default_z_per_h",
    "deflection_colors",
    "diverging_rgba",
    "grid_triangles",
    "pack_rgba",
]

DEFAULT_DISPLAY_FRACTION = 0.05
"""Default display height of a 1-``h`` deflection, as a fraction of ``max(a, b)``."""
COLOR_BAR_GAP = 0.08
"""Gap between the panel edge ``y = 0`` and the colour bar, in units of ``b``."""
COLOR_BAR_WIDTH = 0.06
"""Width of the colour bar along ``y``, in units of ``b``."""

# Blue-white-red diverging map: the "cool to warm" map of K. Moreland, "Diverging Color
# Maps for Scientific Visualization" (ISVC 2009), i.e. matplotlib's "coolwarm", as its 33
# evenly spaced samples in 8-bit sRGB; linear interpolation in between.
_CMAP_S = np.linspace(0.0, 1.0, 33)
_CMAP_RGB = np.array(
    [
        [59, 76, 192],
        [68, 90, 204],
        [77, 104, 215],
        [87, 117, 225],
        [98, 130, 234],
        [108, 142, 241],
        [119, 154, 247],
        [130, 165, 251],
        [141, 176, 254],
        [152, 185, 255],
        [163, 194, 255],
        [174, 201, 253],
        [184, 208, 249],
        [194, 213, 244],
        [204, 217, 238],
        [213, 219, 230],
        [221, 221, 221],
        [229, 216, 209],
        [236, 211, 197],
        [241, 204, 185],
        [245, 196, 173],
        [247, 187, 160],
        [247, 177, 148],
        [247, 166, 135],
        [244, 154, 123],
        [241, 141, 111],
        [236, 127, 99],
        [229, 112, 88],
        [222, 96, 77],
        [213, 80, 66],
        [203, 62, 56],
        [192, 40, 47],
        [180, 4, 38],
    ],
    dtype=np.float64,
)
INITIAL_SHAPE_RGBA = np.array([150, 150, 150, 255], dtype=np.uint8)
STATIC_SHAPE_RGBA = np.array([255, 140, 0, 255], dtype=np.uint8)
WIRE_RADIUS_UI = -0.75  # negative radii are UI points in rerun


def default_z_per_h(a: float, b: float) -> float:
    """Default display height of a deflection of one thickness ``h``.

    Parameters
    ----------
    a, b : float
        Panel length and width (m).

    Returns
    -------
    float
        ``DEFAULT_DISPLAY_FRACTION * max(a, b)`` (m of display per ``h`` of deflection):
        0.01905 m for the paper's 0.381 m x 0.305 m panel.
    """
    return DEFAULT_DISPLAY_FRACTION * max(float(a), float(b))


def grid_triangles(nx: int, ny: int) -> np.ndarray:
    """Triangle indices of a structured ``nx`` by ``ny`` cell grid, two per cell.

    Parameters
    ----------
    nx, ny : int
        Number of cells along ``x`` and ``y`` (>= 1).

    Returns
    -------
    numpy.ndarray
        ``(2 nx ny, 3)`` uint32. Vertex of node ``(j, i)`` is ``j (nx+1) + i``. Cell
        ``(j, i)`` gives triangles ``(n00, n10, n11)`` and ``(n00, n11, n01)``, both
        counter-clockwise seen from ``+z``; cells are ordered row-major (``i`` fastest).
    """
    for name, value in (("nx", nx), ("ny", ny)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
    nx, ny = int(nx), int(ny)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))  # (ny, nx), i fastest
    n00 = (j * (nx + 1) + i).ravel()
    n10 = n00 + 1
    n01 = n00 + (nx + 1)
    n11 = n01 + 1
    tri = np.empty((2 * nx * ny, 3), dtype=np.uint32)
    tri[0::2] = np.stack([n00, n10, n11], axis=1)
    tri[1::2] = np.stack([n00, n11, n01], axis=1)
    return tri


def diverging_rgba(values: np.ndarray, limit: float) -> np.ndarray:
    """Map values to colours of a blue-white-red diverging map with symmetric limits.

    Parameters
    ----------
    values : array_like
        Any shape ``S`` (any unit, the same as ``limit``).
    limit : float
        Symmetric colour limit ``c > 0``: ``-c`` is blue (59, 76, 192), ``0`` is grey-white
        (221, 221, 221), ``+c`` is red (180, 4, 38); values beyond are clipped.

    Returns
    -------
    numpy.ndarray
        ``S + (4,)`` uint8 RGBA, alpha 255. Non-finite values are black.
    """
    limit = float(limit)
    if not (math.isfinite(limit) and limit > 0.0):
        raise ValueError(f"limit: must be a finite positive number, got {limit!r}")
    v = np.asarray(values, dtype=np.float64)
    s = np.clip(0.5 + 0.5 * v / limit, 0.0, 1.0)
    finite = np.isfinite(s)
    s_flat = np.where(finite, s, 0.5).ravel()
    out = np.empty(s_flat.shape + (4,), dtype=np.uint8)
    for ch in range(3):
        out[:, ch] = np.rint(np.interp(s_flat, _CMAP_S, _CMAP_RGB[:, ch])).astype(np.uint8)
    out[:, 3] = 255
    out = out.reshape(v.shape + (4,))
    if not finite.all():
        out[~finite, :3] = 0
    return out


def pack_rgba(rgba: np.ndarray) -> np.ndarray:
    """Pack 8-bit RGBA into rerun's ``0xRRGGBBAA`` uint32 colours.

    Parameters
    ----------
    rgba : array_like
        ``S + (4,)`` integers in ``[0, 255]``.

    Returns
    -------
    numpy.ndarray
        ``S`` uint32.
    """
    c = np.asarray(rgba)
    if c.shape[-1:] != (4,):
        raise ValueError(f"rgba: last axis must have length 4, got shape {c.shape}")
    c = c.astype(np.uint32)
    return (c[..., 0] << 24) | (c[..., 1] << 16) | (c[..., 2] << 8) | c[..., 3]


_LUT_SIZE = 4097  # odd: w = 0 maps exactly onto the centre entry


def _packed_lut() -> np.ndarray:
    """``(_LUT_SIZE,)`` packed colours of :func:`diverging_rgba` on ``[-1, 1]`` (cached)."""
    global _PACKED_LUT
    if _PACKED_LUT is None:
        _PACKED_LUT = pack_rgba(diverging_rgba(np.linspace(-1.0, 1.0, _LUT_SIZE), 1.0))
        _PACKED_LUT.flags.writeable = False
    return _PACKED_LUT


_PACKED_LUT: np.ndarray | None = None


def deflection_colors(w: np.ndarray, limit: float) -> np.ndarray:
    """Packed colours of finite ``w`` with limit ``c``: a table look-up of :func:`diverging_rgba`.

    The table has 4097 entries (ends and centre exact); it differs from the direct map by at
    most one 8-bit level and costs one pass over ``w`` instead of three interpolations.
    """
    s = np.clip(w * (0.5 * (_LUT_SIZE - 1) / limit) + 0.5 * (_LUT_SIZE - 1), 0.0, _LUT_SIZE - 1)
    return _packed_lut()[np.rint(s).astype(np.intp)]


@dataclass(frozen=True, eq=False)
class PanelGrid:
    """Panel node grid and display scaling, fixed for a recording.

    Attributes
    ----------
    x_nodes : numpy.ndarray
        ``(nx+1,)`` node ``x`` coordinates (m), strictly increasing from 0 to ``a``.
    y_nodes : numpy.ndarray
        ``(ny+1,)`` node ``y`` coordinates (m), strictly increasing from 0 to ``b``.
    w0 : numpy.ndarray
        ``(ny+1, nx+1)`` initial shape ``w_o`` on the nodes (m).
    a, b, h : float
        Panel length, width and thickness (m).
    z_per_h : float
        Display height (m) of a deflection of one ``h``.
    include_initial_shape : bool
        Whether vertex ``z`` includes ``w_o`` (``z = g (w_o + w)``) or not (``z = g w``).
    triangles : numpy.ndarray
        ``(2 nx ny, 3)`` uint32, see :func:`grid_triangles`.

    All arrays are read-only copies.
    """

    x_nodes: np.ndarray
    y_nodes: np.ndarray
    w0: np.ndarray
    a: float
    b: float
    h: float
    z_per_h: float
    include_initial_shape: bool
    triangles: np.ndarray

    @classmethod
    def from_nodes(
        cls,
        x_nodes: Any,
        y_nodes: Any,
        w0: Any,
        a: float,
        b: float,
        h: float,
        *,
        z_per_h: float | None = None,
        include_initial_shape: bool = True,
    ) -> PanelGrid:
        """Validate node arrays and build the grid (see the class attributes)."""
        a, b, h = positive("a", a), positive("b", b), positive("h", h)
        x = as_float_array("x_nodes", x_nodes, 1)
        y = as_float_array("y_nodes", y_nodes, 1)
        for name, arr, length in (("x_nodes", x, a), ("y_nodes", y, b)):
            if arr.size < 2:
                raise ValueError(f"{name}: needs at least 2 nodes, got {arr.size}")
            if np.any(np.diff(arr) <= 0.0):
                raise ValueError(f"{name}: must be strictly increasing")
            tol = 1e-9 * length
            if abs(arr[0]) > tol or abs(arr[-1] - length) > tol:
                raise ValueError(
                    f"{name}: must span [0, {length:g}] m, got [{arr[0]:g}, {arr[-1]:g}]"
                )
        w0a = as_float_array("w0", w0, 2)
        if w0a.shape != (y.size, x.size):
            raise ValueError(
                f"w0: must have shape (ny+1, nx+1) = {(y.size, x.size)}, got {w0a.shape}"
            )
        zph = default_z_per_h(a, b) if z_per_h is None else positive("z_per_h", z_per_h)
        tri = grid_triangles(x.size - 1, y.size - 1)
        arrays = [x.copy(), y.copy(), w0a.copy(), tri]
        for arr in arrays:
            arr.flags.writeable = False
        return cls(arrays[0], arrays[1], arrays[2], a, b, h, zph, bool(include_initial_shape), tri)

    @property
    def nx(self) -> int:
        """Number of cells along ``x``."""
        return self.x_nodes.size - 1

    @property
    def ny(self) -> int:
        """Number of cells along ``y``."""
        return self.y_nodes.size - 1

    @property
    def shape(self) -> tuple[int, int]:
        """Node-array shape ``(ny+1, nx+1)``."""
        return (self.y_nodes.size, self.x_nodes.size)

    @property
    def n_nodes(self) -> int:
        """Number of nodes ``(nx+1)(ny+1)``."""
        return self.x_nodes.size * self.y_nodes.size

    @property
    def gain(self) -> float:
        """Display exaggeration ``g = z_per_h / h`` (display m per m of deflection)."""
        return self.z_per_h / self.h

    def positions(self, w: np.ndarray) -> np.ndarray:
        """Display vertex positions of deflection fields.

        Parameters
        ----------
        w : numpy.ndarray
            ``(..., ny+1, nx+1)`` deflection from ``w_o`` (m).

        Returns
        -------
        numpy.ndarray
            ``(..., n_nodes, 3)`` float32: true ``x, y`` (m) and
            ``z = gain * (w_o + w)`` (or ``gain * w``), computed in float64 then rounded.
        """
        w = np.asarray(w, dtype=np.float64)
        lead = w.shape[:-2]
        out = np.empty(lead + (self.n_nodes, 3), dtype=np.float32)
        xx, yy = np.meshgrid(self.x_nodes, self.y_nodes)  # (ny+1, nx+1)
        out[..., 0] = xx.ravel()
        out[..., 1] = yy.ravel()
        z = w + self.w0 if self.include_initial_shape else w
        out[..., 2] = (self.gain * z).reshape(lead + (self.n_nodes,))
        return out

    def wire_strips(self, w: np.ndarray) -> list[np.ndarray]:
        """Grid lines (``ny+1`` along ``x``, ``nx+1`` along ``y``) of the shape ``w_o + w``.

        Parameters
        ----------
        w : numpy.ndarray
            ``(ny+1, nx+1)`` deflection from ``w_o`` (m).

        Returns
        -------
        list of numpy.ndarray
            Line strips of shape ``(nx+1, 3)`` and ``(ny+1, 3)``, display coordinates.
        """
        p = self.positions(w).reshape(self.shape + (3,))
        return [p[j] for j in range(p.shape[0])] + [p[:, i] for i in range(p.shape[1])]
