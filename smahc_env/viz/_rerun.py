"""The lazy import of ``rerun`` (rerun-sdk >= 0.41), the one place that imports it.

Contract: :func:`rerun_available` says whether the SDK is installed without importing it;
:func:`import_rerun` imports it and checks its version, raising :class:`ImportError` with
:data:`RERUN_MISSING_MESSAGE` (an installation hint) when it is missing or too old.

Why: ``rerun-sdk`` is an optional extra (``smahc[viz]``); importing :mod:`smahc_env.viz`
or any of its modules needs numpy only, and the SDK is loaded when a
:class:`~smahc_env.viz.PanelRecorder` is created (``rerun.blueprint`` when a layout is
built).
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - typing only, never imports rerun at run time
    from types import ModuleType

__all__ = ["MIN_RERUN_VERSION", "RERUN_MISSING_MESSAGE", "import_rerun", "rerun_available"]

RERUN_MISSING_MESSAGE = "rerun-sdk is not installed: pip install 'smahc[viz]'"
"""Message of the :class:`ImportError` raised when ``rerun`` cannot be imported."""

MIN_RERUN_VERSION = (0, 41)
"""Oldest rerun-sdk (major, minor) whose API the viz package is written against."""


def rerun_available() -> bool:
    """Whether ``rerun-sdk`` can be imported, checked without importing it.

    Returns
    -------
    bool
        ``True`` if a ``rerun`` package is on the import path.
    """
    return importlib.util.find_spec("rerun") is not None


def import_rerun() -> ModuleType:
    """Import ``rerun`` (lazily) and check its version.

    Raises
    ------
    ImportError
        With :data:`RERUN_MISSING_MESSAGE` when the SDK is absent, or when it is older than
        :data:`MIN_RERUN_VERSION`.
    """
    try:
        import rerun as rr
    except ImportError as exc:
        raise ImportError(RERUN_MISSING_MESSAGE) from exc
    version = tuple(getattr(rr, "__version_info__", (0, 0))[:2])
    if version < MIN_RERUN_VERSION:
        raise ImportError(
            f"rerun-sdk {getattr(rr, '__version__', '?')} is too old: smahc's logger needs "
            f">= {MIN_RERUN_VERSION[0]}.{MIN_RERUN_VERSION[1]} (pip install 'smahc[viz]')"
        )
    return rr
