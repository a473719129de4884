"""The recorder's request for a viewer layout, built from what the recording holds.

Contract: :class:`BlueprintRequest` gives :class:`~smahc_env.viz.PanelRecorder` its
:meth:`~BlueprintRequest.send_default_blueprint` (ask for a layout; it is built and sent
when the file is closed, and at once and on growth with a live viewer),
:meth:`~BlueprintRequest.blueprint_kind` and :meth:`~BlueprintRequest.build_blueprint`.
The layouts themselves are :mod:`smahc_env.viz.blueprints`; this module gathers their
inputs (the recording kind, the timeline, the panels and every entity logged, with the
children's).

Why: the layout must show only what was logged, so it is made last, from the recorder's
state; the layouts stay pure functions of those inputs.
"""

from __future__ import annotations

from typing import Any

from smahc_env.viz.geometry import COLOR_BAR_GAP, COLOR_BAR_WIDTH
from smahc_env.viz.recorder_state import (
    FLUTTER_ROOT,
    LAMBDA_TIMELINE,
    STEP_TIMELINE,
    TIME_TIMELINE,
    TIMELINES,
    RecorderState,
)

__all__ = ["BlueprintRequest"]


class BlueprintRequest(RecorderState):
    """The viewer layout of a recorder (see the module docstring)."""

    def send_default_blueprint(
        self, *, timeline: str | None = None, kind: str | None = None,
        same_scenario: bool = True,
    ) -> None:
        """Ask for the viewer layout of this recording kind (sent when the file is closed).

        The blueprint (:func:`smahc_env.viz.blueprints.build_blueprint`) is built from the
        entities logged by then, so that a view appears only for data the recording
        holds; with a live viewer (``spawn=True``) a first one is sent at once, and again
        at each flush of buffered steps that brought new entities.

        Parameters
        ----------
        timeline : {"time", "step", "episode", "lambda"}, optional
            Timeline the time panel opens on; default ``"step"`` if :meth:`log_step` was
            used, ``"lambda"`` for a flutter sweep, else ``"time"``.
        kind : {"simulation", "episode", "batch", "sweep", "time_map"}, optional
            Default: ``time_map`` with a ``(dT, lambda)`` map, ``batch`` with
            :meth:`child` recorders, ``sweep`` without a panel but with flutter curves,
            ``episode`` after :meth:`log_step`, else ``simulation``.
        same_scenario : bool, default True
            ``batch``: whether the panels fly the same scenario (a benchmark: ``lambda``
            and ``T_amb`` drawn once) or each their own (a vector-env batch).
        """
        self._check_open()
        if self._parent is not None:
            raise RuntimeError("send_default_blueprint: call it on the parent recorder")
        if timeline is not None and timeline not in TIMELINES:
            raise ValueError(f"timeline: must be one of {TIMELINES}, got {timeline!r}")
        from smahc_env.viz.blueprints import BLUEPRINT_KINDS

        if kind is not None and kind not in BLUEPRINT_KINDS:
            raise ValueError(f"kind: must be one of {BLUEPRINT_KINDS}, got {kind!r}")
        self._blueprint_request = (kind, timeline)
        self._same_scenario = bool(same_scenario)
        if self._spawned:
            self._send_blueprint()

    def blueprint_kind(self) -> str:
        """The recording kind :meth:`send_default_blueprint` lays out by default."""
        if any(e.startswith(self._p("map") + "/") for e in self._entities):
            return "time_map"
        if self._children:
            return "batch"
        if self._grid is None and any(e.startswith(self._p(FLUTTER_ROOT)) for e in self._entities):
            return "sweep"
        return "episode" if self._used_steps else "simulation"

    def build_blueprint(self) -> Any:
        """The ``rerun.blueprint.Blueprint`` of what this recording holds so far."""
        from smahc_env.viz.blueprints import PanelLayout, build_blueprint

        kind, timeline = getattr(self, "_blueprint_request", None) or (None, None)
        kind = kind or self.blueprint_kind()
        if timeline is None:
            timeline = (LAMBDA_TIMELINE if kind == "sweep" else
                        STEP_TIMELINE if any(r._used_steps for r in self._all())
                        else TIME_TIMELINE)
        panels = [
            PanelLayout(
                root=r._root, a=r._grid.a, b=r._grid.b,
                bar_offset=(COLOR_BAR_GAP + COLOR_BAR_WIDTH) * r._grid.b,
                color_limit_over_h=None if r._color_limit is None
                else r._color_limit / r._grid.h,
            )
            for r in self._all()
            if r._grid is not None
        ]
        entities = set().union(*(r._entities for r in self._all()))
        bounds = {k: v for r in self._all() for k, v in r._bounds2d.items()}
        return build_blueprint(kind, entities, panels, series_prefix=self._series_name,
                               timeline=timeline, bounds2d=bounds,
                               same_scenario=self._same_scenario)

    def _send_blueprint(self) -> None:
        blueprint = self.build_blueprint()
        with self._strict():
            self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
        self._sent_entities = sum(len(r._entities) for r in self._all())

    def _resend_blueprint_if_grown(self) -> None:
        """Live viewer: send the layout again once new entities were logged (at flushes)."""
        root = self._parent or self
        if root._spawned and root._blueprint_request is not None and not root._closed:
            if sum(len(r._entities) for r in root._all()) != root._sent_entities:
                root._send_blueprint()
