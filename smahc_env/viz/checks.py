"""Checks of the arguments the viz package accepts, each raising one line naming the field.

Contract: :func:`as_float_array`, :func:`positive`, :func:`positive_int` and
:func:`entity_path` return the checked value or raise :class:`ValueError` whose message
starts with the field's name; :func:`rrd_file_arg` / :func:`rrd_dir_arg` are the
``argparse`` types of the commands' ``--rrd`` options (``argparse.ArgumentTypeError``,
exit 2 without a traceback).

Why: the recorder's streams take plain arrays from several callers (the CLI commands, the
Gymnasium wrappers, user code); checking them in one place gives the same messages
everywhere, before anything reaches rerun.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "as_float_array",
    "entity_path",
    "positive",
    "positive_int",
    "rrd_dir_arg",
    "rrd_file_arg",
]

_NAME_PART = re.compile(r"^[A-Za-z0-9_.\-]+$")


def as_float_array(name: str, value: Any, ndim: int, *, finite: bool = True) -> np.ndarray:
    """Convert to a float64 array of the given ndim; raise naming ``name`` otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot be converted to a float array ({exc})") from exc
    if arr.ndim != ndim:
        raise ValueError(f"{name}: must be {ndim}-D, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr


def positive(name: str, value: Any) -> float:
    """``float(value)`` if it is finite and > 0; raise naming ``name`` otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be a number, got {value!r}") from exc
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}: must be finite and > 0, got {value!r}")
    return v


def positive_int(name: str, value: Any) -> int:
    """``int(value)`` if it is an integer >= 1 (not a bool); raise naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
    return int(value)


def entity_path(field: str, prefix: str, name: str) -> str:
    """Build ``prefix/name`` after checking every part is a plain identifier."""
    if not isinstance(name, str) or not name.strip("/"):
        raise ValueError(f"{field}: entity name must be a non-empty string, got {name!r}")
    parts = [p for p in f"{prefix}/{name}".split("/") if p]
    for part in parts:
        if not _NAME_PART.match(part):
            raise ValueError(
                f"{field}: entity name {name!r} has part {part!r}; "
                "use letters, digits, '_', '.', '-'"
            )
    return "/".join(parts)


def rrd_file_arg(text: str) -> str:
    """``argparse`` type of a ``--rrd FILE`` option: the file's directory must exist.

    Raises
    ------
    argparse.ArgumentTypeError
        ``FILE`` is a directory or its directory does not exist (one line, exit 2).
    """
    import argparse

    p = Path(text).expanduser()
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory, expected a .rrd file")
    if not p.resolve().parent.is_dir():
        raise argparse.ArgumentTypeError(f"directory {str(p.parent)!r} does not exist")
    return text


def rrd_dir_arg(text: str) -> str:
    """``argparse`` type of a ``--rrd DIR`` option: not a file, its parent must exist."""
    import argparse

    p = Path(text).expanduser()
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, expected a directory")
    if not p.exists() and not p.resolve().parent.is_dir():
        raise argparse.ArgumentTypeError(f"directory {str(p.parent)!r} does not exist")
    return text
