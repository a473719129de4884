"""Optional visualisation of panel motion with the rerun viewer.

``rerun-sdk`` is an optional dependency (``pip install 'smahc[viz]'``). Importing this
package does **not** import :mod:`rerun`; only creating a :class:`PanelRecorder` does, and
it raises :class:`ImportError` with an installation hint when the SDK is missing.

Public API
----------
PanelRecorder
    Headless ``.rrd`` writer (atomic) or live viewer for panel deflection, time series,
    flutter eigenvalue curves and paths and phase portraits; ``child(name)`` records
    another panel into the same file (controllers or sub-environments side by side).
    The viewer layout is built on close from what was logged
    (:mod:`smahc_env.viz.blueprints`: ``simulation``, ``episode``, ``batch``, ``sweep``).
PanelGrid, RecordingSummary
    Frozen data passed in and out of the recorder.
grid_triangles, diverging_rgba, pack_rgba, default_z_per_h, rerun_available
    Small numpy-only helpers (no rerun needed); ``rrd_file_arg`` / ``rrd_dir_arg``:
    ``argparse`` types of the commands' ``--rrd`` options.

The Gymnasium wrappers are in :mod:`smahc_env.viz.gym_wrapper`
(``RerunRecorderWrapper``, ``RerunVectorRecorderWrapper``); see ``docs/recordings.md``.
"""

from smahc_env.viz._rerun import RERUN_MISSING_MESSAGE, rerun_available
from smahc_env.viz.checks import rrd_dir_arg, rrd_file_arg
from smahc_env.viz.geometry import (
    PanelGrid,
    default_z_per_h,
    diverging_rgba,
    grid_triangles,
    pack_rgba,
)
from smahc_env.viz.recorder import PanelRecorder, RecordingSummary

__all__ = [
    "RERUN_MISSING_MESSAGE",
    "PanelGrid",
    "PanelRecorder",
    "RecordingSummary",
    "default_z_per_h",
    "diverging_rgba",
    "grid_triangles",
    "pack_rgba",
    "rerun_available",
    "rrd_dir_arg",
    "rrd_file_arg",
]
