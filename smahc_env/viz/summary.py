"""What a recording wrote: :class:`RecordingSummary`, the recorder's frozen result.

Contract: :meth:`PanelRecorder.close <smahc_env.viz.PanelRecorder.close>` and ``abort()``
return a :class:`RecordingSummary`; the Gymnasium wrappers hand it on. It is re-exported by
:mod:`smahc_env.viz.recorder` and :mod:`smahc_env.viz`.

Why: the recorder's streams share their state (:mod:`~smahc_env.viz.recorder_state`), which
holds the summary once written; a module of its own below both lets that state name the
type without importing the recorder (which imports the streams, which import the state).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["RecordingSummary"]


@dataclass(frozen=True)
class RecordingSummary:
    """What a :class:`~smahc_env.viz.PanelRecorder` wrote, returned by ``close()`` / ``abort()``.

    Attributes
    ----------
    path : str or None
        Final ``.rrd`` path (``None`` for a live viewer only).
    status : {"written", "aborted", "live", "shared"}
        ``written``: the file was completed and renamed to ``path``; ``aborted``: nothing
        was left at ``path`` (an exception, or ``abort()``); ``live``: viewer only;
        ``shared``: a :meth:`~smahc_env.viz.PanelRecorder.child`, whose data the parent
        writes at ``path``.
    application_id, recording_id : str
        rerun identifiers of the recording.
    n_mesh_frames : int
        Mesh frames sent on ``panel/deformed`` (a parent: with its children's).
    series_rows : tuple of (str, int)
        Rows sent per scalar entity path, sorted by path.
    entity_paths : tuple of str
        Every entity path logged, sorted.
    size_bytes : int or None
        Size of the written file.
    mesh_mode : {"columns", "rows"}
        How mesh frames were sent.
    """

    path: str | None
    status: Literal["written", "aborted", "live", "shared"]
    application_id: str
    recording_id: str
    n_mesh_frames: int
    series_rows: tuple[tuple[str, int], ...]
    entity_paths: tuple[str, ...]
    size_bytes: int | None
    mesh_mode: str
