r"""Viewer layouts (rerun blueprints) of smahc's recordings, one per recording kind.

What a user sees when a recording opens in the rerun viewer is set here, from what the
recording holds: a view is made only for entities that were logged ("no view without
data"). The pure part of this module (:func:`series_groups`, :func:`panel_eye`) needs
numpy only; :func:`build_blueprint` imports ``rerun.blueprint``.

Recording kinds
---------------
``simulation`` (``smahc simulate --rrd``)
    The panel, the sensor deflection, the phase portrait.
``episode`` (``smahc evaluate --rrd``, :class:`~smahc_env.viz.gym_wrapper.RerunRecorderWrapper`)
    The panel and one plot per quantity scale (:data:`SERIES_GROUPS`).
``batch`` (several panels: ``smahc benchmark --rrd``, a vector-env batch)
    One panel view per panel side by side, and the same plots with every panel's curve
    overlaid (series labelled ``<panel>: <name>``).
``sweep`` (``smahc flutter --rrd``)
    The V-g and V-f diagrams (damping and frequency of the tracked modes against
    ``lambda``, on the ``lambda`` timeline) and the eigenvalue paths in the complex plane.
``time_map`` (``smahc time-map --rrd``)
    The ``(dT, lambda)`` map (:mod:`smahc_env.viz.streams_map`) on the left, on a white
    background; on the right the panels whose motion was recorded (children
    ``motion/<name>``) and their sensor deflection ``w/h`` in one plot.

Camera
------
The panel views open on a fixed oblique eye (:func:`panel_eye`): looking at the panel
centre from the ``-y`` side, 15 degrees towards the leading edge, elevated 40 degrees, far enough
that the whole ``a x b`` panel and its colour bar fill about two thirds of the view.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "BLUEPRINT_KINDS",
    "SERIES_GROUPS",
    "SeriesGroup",
    "build_blueprint",
    "panel_eye",
    "series_groups",
]

BLUEPRINT_KINDS = ("simulation", "episode", "batch", "sweep", "time_map")
"""Recording kinds :func:`build_blueprint` lays out."""


@dataclass(frozen=True)
class SeriesGroup:
    """Series drawn in one time-series view (one quantity scale).

    Attributes
    ----------
    key : str
        Short identifier.
    title : str
        View title (quantity and unit).
    pattern : str
        Regular expression matched (``fullmatch``) against series names
        (``series/<name>`` without the prefix).
    shared : str
        In a recording of several panels, names (regular expression) drawn once, from
        the first panel that has them (the same for every panel: ``lambda``, ``T_amb``,
        the threshold); the others are drawn for every panel.
    """

    key: str
    title: str
    pattern: str
    shared: str = ""


SERIES_GROUPS: tuple[SeriesGroup, ...] = (
    SeriesGroup("lambda", "lambda and lambda_cr(T)", r"lambda|lambda_cr"),
    SeriesGroup("temperature", "Temperature T, T_cmd, T_amb (C)", r"T|T_cmd|T_amb"),
    SeriesGroup("sensors", "Sensor deflections w/h", r"sensor_\d+|w_\d+|amplitude"),
    SeriesGroup(
        "motion",
        "Amplitude about the static state |w - w_s|/h, flutter-free threshold",
        r"motion_peak|flutter_free_threshold",
    ),
    SeriesGroup("reward", "Heating and reward", r"heating|reward(/.*)?"),
    SeriesGroup("action", "Action a", r"action"),
    SeriesGroup("margin", "Flutter margin lambda_cr/lambda", r"flutter_margin"),
)
"""Plot per quantity scale, in display order. Names matching none get a view each."""

BATCH_GROUPS: tuple[SeriesGroup, ...] = (
    SeriesGroup("lambda", "lambda_cr(T) of each panel; lambda", r"lambda|lambda_cr",
                shared=r"lambda"),
    SeriesGroup("temperature", "Temperature T of each panel; T_amb (C)", r"T|T_amb",
                shared=r"T_amb"),
    SeriesGroup("sensors", "Largest deflection |w|/h", r"amplitude|w_\d+"),
    SeriesGroup(
        "motion", "Amplitude about the static state |w - w_s|/h; threshold",
        r"motion_peak|flutter_free_threshold", shared=r"flutter_free_threshold",
    ),
    SeriesGroup("heating", "Heating (T - T_amb)/(T_max - T_amb)", r"heating"),
    SeriesGroup("reward", "Reward", r"reward"),
    SeriesGroup("action", "Action a", r"action"),
    SeriesGroup("margin", "Flutter margin lambda_cr/lambda", r"flutter_margin"),
)
"""Plots of a recording of several panels on the same scenario (a benchmark: one seed):
one curve per panel and quantity (colour by panel), the scenario's ``lambda`` and
``T_amb`` once; series matching no group are not drawn."""

BATCH_GROUPS_OWN_SCENARIO: tuple[SeriesGroup, ...] = (
    SeriesGroup("lambda", "lambda of each panel", r"lambda"),
    SeriesGroup("lambda_cr", "lambda_cr(T) of each panel", r"lambda_cr"),
    SeriesGroup("temperature", "Temperature T of each panel (C)", r"T"),
    SeriesGroup("ambient", "Ambient temperature T_amb of each panel (C)", r"T_amb"),
    *BATCH_GROUPS[2:],
)
"""As :data:`BATCH_GROUPS` for panels on their own scenarios (a vector-env batch: seed
``seed + i``): ``lambda`` and ``T_amb`` differ per panel, so each gets its own plot."""

SHARED_COLORS: dict[str, tuple[int, int, int]] = {
    "lambda": (235, 235, 235),
    "T_amb": (150, 150, 150),
    "flutter_free_threshold": (235, 235, 235),
}
"""Colour of the series drawn once in a recording of several panels."""


SERIES_COLORS: dict[str, tuple[int, int, int]] = {
    "lambda": (235, 235, 235),
    "lambda_cr": (255, 85, 85),
    "T": (255, 150, 40),
    "T_cmd": (190, 110, 255),
    "T_amb": (90, 170, 255),
    "sensor_0": (90, 210, 120),
    "sensor_1": (70, 150, 255),
    "sensor_2": (255, 205, 60),
    "amplitude": (200, 200, 200),
    "w_075": (90, 200, 255),
    "motion_peak": (90, 200, 255),
    "flutter_free_threshold": (255, 85, 85),
    "heating": (255, 150, 40),
    "reward": (120, 220, 120),
    "action": (220, 220, 90),
    "flutter_margin": (190, 150, 255),
}
"""Line colour of the series of one panel (distinct within each plot)."""

PANEL_COLORS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)
"""Line colour per panel when several panels share a plot (matplotlib's tab10)."""


def series_color(
    name: str, panel: int | None = None, *, shared: bool = True
) -> tuple[int, int, int] | None:
    """Colour of series ``name``: per quantity for one panel, per panel for several.

    Parameters
    ----------
    name : str
        Series name (without the ``series/`` prefix).
    panel : int, optional
        Index of the panel among several in one recording.
    shared : bool
        With ``panel``: the panels fly one scenario, whose series drawn once
        (:data:`SHARED_COLORS`) keep a neutral colour.

    Returns
    -------
    tuple of int or None
        8-bit RGB, or ``None`` (rerun's automatic colour) for a name of no known group.
    """
    if panel is not None:
        own = PANEL_COLORS[panel % len(PANEL_COLORS)]
        if name == "flutter_free_threshold":  # the same for every panel, always
            return SHARED_COLORS[name]
        return SHARED_COLORS.get(name, own) if shared else own
    return SERIES_COLORS.get(name)


def series_groups(
    names: Iterable[str], groups: Sequence[SeriesGroup] = SERIES_GROUPS
) -> list[tuple[str, list[str]]]:
    """Sort series names into views, one per quantity scale; empty groups are dropped.

    Parameters
    ----------
    names : iterable of str
        Series names (without the ``series/`` prefix).
    groups : sequence of SeriesGroup
        Grouping rules, in display order; a name goes to the first group it matches.

    Returns
    -------
    list of (str, list of str)
        ``(title, names)`` per view that has data, in ``groups`` order, then one view per
        name no group matched (sorted).
    """
    out: dict[str, list[str]] = {g.title: [] for g in groups}
    rest = []
    for name in sorted(set(names)):
        for g in groups:
            if re.fullmatch(g.pattern, name):
                out[g.title].append(name)
                break
        else:
            rest.append(name)
    return [(t, n) for t, n in out.items() if n] + [(n, [n]) for n in rest]


def panel_eye(
    a: float, b: float, *, elevation_deg: float = 40.0, azimuth_deg: float = -75.0,
    distance: float = 1.25, bar_offset: float = 0.0,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Fixed oblique eye of a panel view: ``(position, look_target)`` in display metres.

    Parameters
    ----------
    a, b : float
        Panel length and width (m); the panel spans ``[0, a] x [0, b]``.
    elevation_deg : float
        Angle of the line of sight above the panel plane.
    azimuth_deg : float
        Direction of the eye seen from the target, from ``+x`` towards ``+y``
        (-75: mostly from the ``-y`` side, the leading edge ``x = 0`` on the left).
    distance : float
        Eye distance in units of the panel diagonal ``sqrt(a^2 + b^2)``.
    bar_offset : float
        Extra ``-y`` extent below the panel (m) held by the colour bar, centred in view.

    Returns
    -------
    (tuple, tuple)
        Eye position and look target ``(x, y, z)``.
    """
    diag = math.hypot(a, b)
    target = (0.5 * a, 0.5 * (b - bar_offset), 0.0)
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    r = distance * diag
    pos = (
        target[0] + r * math.cos(el) * math.cos(az),
        target[1] + r * math.cos(el) * math.sin(az),
        target[2] + r * math.sin(el),
    )
    return pos, target


@dataclass(frozen=True)
class PanelLayout:
    """What a blueprint needs to know about one recorded panel.

    Attributes
    ----------
    root : str
        Entity root of the panel's recorder (``""`` for a single panel).
    a, b : float
        Panel size (m).
    bar_offset : float
        ``-y`` extent of the colour bar (m).
    color_limit_over_h : float or None
        Colour limit in units of ``h`` (for the view title).
    """

    root: str
    a: float
    b: float
    bar_offset: float
    color_limit_over_h: float | None


def _join(root: str, rel: str) -> str:
    return f"{root}/{rel}" if root else rel


def _panel_view(rrb: Any, p: PanelLayout, title: str) -> Any:
    pos, target = panel_eye(p.a, p.b, bar_offset=p.bar_offset)
    scale = f" (colour w/h, +-{p.color_limit_over_h:.3g})" if p.color_limit_over_h else ""
    return rrb.Spatial3DView(
        origin=_join(p.root, "panel"),
        name=f"{title}{scale}",
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, position=pos, look_target=target, eye_up=(0, 0, 1)
        ),
        line_grid=rrb.LineGrid3D(visible=False),
    )


def _series_views(
    rrb: Any, entities: set[str], roots: Sequence[str], prefix: str, batch: bool,
    same_scenario: bool = True,
) -> list[Any]:
    names = set()
    for path in entities:
        for root in roots:
            head = _join(root, prefix) + "/"
            if path.startswith(head):
                names.add(path[len(head):])
    groups = (SERIES_GROUPS if not batch else BATCH_GROUPS if same_scenario
              else BATCH_GROUPS_OWN_SCENARIO)
    by_title = {g.title: g for g in groups}
    views = []
    for title, members in series_groups(names, groups):
        group = by_title.get(title)
        if batch and group is None:
            continue  # ungrouped series of several panels: not drawn
        contents, shared_done = [], set()
        for root in roots:
            for n in members:
                path = _join(root, f"{prefix}/{n}")
                if path not in entities:
                    continue
                if batch and group.shared and re.fullmatch(group.shared, n):
                    if n in shared_done:
                        continue
                    shared_done.add(n)
                contents.append(path)
        legend = rrb.PlotLegend(corner="LeftTop", visible=not batch or not views)
        views.append(rrb.TimeSeriesView(origin="/", contents=contents, name=title,
                                        plot_legend=legend))
    return views


def _bounds_of(bounds: Mapping, origin: str, rrb: Any) -> Any:
    """The visual bounds of the 2-D data under ``origin`` (None when there are none)."""
    inside = [v for k, v in bounds.items() if k == origin or k.startswith(origin + "/")]
    if not inside:
        return None
    xr = (min(b[0][0] for b in inside), max(b[0][1] for b in inside))
    yr = (min(b[1][0] for b in inside), max(b[1][1] for b in inside))
    return rrb.VisualBounds2D(x_range=xr, y_range=yr)


def _grid(rrb: Any, views: list[Any], columns: int) -> Any:
    if len(views) == 1:
        return views[0]
    return rrb.Grid(*views, grid_columns=min(columns, len(views)))


def build_blueprint(
    kind: str,
    entities: Iterable[str],
    panels: Sequence[PanelLayout],
    *,
    series_prefix: str = "series",
    timeline: str = "time",
    bounds2d: Mapping[str, tuple[tuple[float, float], tuple[float, float]]] | None = None,
    same_scenario: bool = True,
) -> Any:
    """Blueprint of a recording kind, with views only for the entities logged.

    Parameters
    ----------
    kind : {"simulation", "episode", "batch", "sweep", "time_map"}
        See the module docstring.
    entities : iterable of str
        Entity paths the recording holds.
    panels : sequence of PanelLayout
        Recorded panels (empty for a flutter sweep).
    series_prefix : str
        Prefix of scalar series under each panel root.
    timeline : str
        Timeline the time panel opens on.
    bounds2d : mapping, optional
        ``entity path -> ((x_min, x_max), (y_min, y_max))`` of 2-D data in view
        coordinates; a 2-D view opens on the union of those under its origin.
    same_scenario : bool
        ``batch``: the panels fly the same scenario (:data:`BATCH_GROUPS`, a benchmark)
        or each their own (:data:`BATCH_GROUPS_OWN_SCENARIO`, a vector-env batch).

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    import rerun.blueprint as rrb

    if kind not in BLUEPRINT_KINDS:
        raise ValueError(f"kind: must be one of {BLUEPRINT_KINDS}, got {kind!r}")
    ents = set(entities)
    bounds = dict(bounds2d or {})

    def view2d(origin: str, name: str) -> Any:
        inside = [v for k, v in bounds.items() if k == origin or k.startswith(origin + "/")]
        vb = None
        if inside:
            xr = (min(b[0][0] for b in inside), max(b[0][1] for b in inside))
            yr = (min(b[1][0] for b in inside), max(b[1][1] for b in inside))
            vb = rrb.VisualBounds2D(x_range=xr, y_range=yr)
        return rrb.Spatial2DView(origin=origin, name=name, visual_bounds=vb)

    roots = [p.root for p in panels] or [""]
    panel_views = [
        _panel_view(rrb, p, p.root.rsplit("/", 1)[-1] if p.root else "Panel")
        for p in panels
        if _join(p.root, "panel/deformed") in ents
    ]
    plots = _series_views(rrb, ents, roots, series_prefix, kind == "batch", same_scenario)
    phase = [
        view2d(_join(r, "phase"), "Phase portrait: w/h against wdot/(h omega_ref)")
        for r in roots
        if any(e.startswith(_join(r, "phase") + "/") for e in ents)
    ]
    flutter = []
    for root in roots:
        fl = _join(root, "flutter")
        if any(e.startswith(f"{fl}/damping/") for e in ents):
            flutter.append(rrb.TimeSeriesView(
                origin=f"{fl}/damping", name="V-g: damping Re(Omega)/omega_0 against lambda",
                plot_legend=rrb.PlotLegend(corner="LeftBottom")))
        if any(e.startswith(f"{fl}/frequency/") for e in ents):
            flutter.append(rrb.TimeSeriesView(
                origin=f"{fl}/frequency", name="V-f: frequency Im(Omega)/omega_0 against lambda",
                plot_legend=rrb.PlotLegend(corner="LeftTop")))
        if any(e.startswith(f"{fl}/eigenvalues/") for e in ents):
            flutter.append(view2d(f"{fl}/eigenvalues",
                                  "Eigenvalue paths: kbar in the complex plane (Re, Im)"))

    if kind == "time_map":
        # origin "/": the transform logged at ``map`` (y up, lambda scaled) applies
        inside_map = rrb.Spatial2DView(
            origin="/", contents="map/**",
            name="Time-domain regimes over the eigen map (dT, lambda)",
            visual_bounds=_bounds_of(bounds, "map", rrb),
            background=rrb.Background(color=(255, 255, 255)))
        sensors = [_join(r, f"{series_prefix}/w_075") for r in roots
                   if r and _join(r, f"{series_prefix}/w_075") in ents]
        right = []
        if panel_views:
            right.append(_grid(rrb, panel_views, 2))
        if sensors:
            right.append(rrb.TimeSeriesView(origin="/", contents=sensors,
                                            name="Sensor deflection w/h at (0.75 a, 0.5 b)",
                                            plot_legend=rrb.PlotLegend(corner="RightTop")))
        side = (rrb.Vertical(*right, row_shares=[3, 2]) if len(right) == 2
                else right[0] if right else None)
        body = (rrb.Horizontal(inside_map, side, column_shares=[1, 1]) if side is not None
                else inside_map)
    elif kind == "sweep":
        curves = [v for v in flutter if isinstance(v, rrb.TimeSeriesView)] + plots
        paths = [v for v in flutter if not isinstance(v, rrb.TimeSeriesView)]
        parts = ([rrb.Horizontal(*curves)] if len(curves) > 1 else curves) + paths
        body = rrb.Vertical(*parts) if len(parts) > 1 else (parts[0] if parts else rrb.Grid())
        timeline = "lambda"
    elif kind == "batch":
        top = _grid(rrb, panel_views, 4) if panel_views else None
        side = plots + phase + flutter
        bottom = _grid(rrb, side, 4) if side else None
        parts = [v for v in (top, bottom) if v is not None]
        body = rrb.Vertical(*parts, row_shares=[2, 3]) if len(parts) == 2 else parts[0]
    else:
        side = plots + phase + flutter
        left = panel_views[0] if panel_views else None
        right = _grid(rrb, side, 2) if side else None
        parts = [v for v in (left, right) if v is not None]
        body = (rrb.Horizontal(*parts, column_shares=[1, 1]) if len(parts) == 2
                else parts[0])
    return rrb.Blueprint(
        body,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=timeline, state="collapsed", play_state="following"),
        auto_views=False,
    )

