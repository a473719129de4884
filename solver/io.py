"""JSON conversion and atomic file writes.

``to_jsonable(obj)``
    Converts results to plain JSON types: numpy scalars and arrays to Python numbers and
    (nested) lists, NaN and +/-inf to ``None``, dataclasses and mappings to dicts (string
    keys), tuples / sets to lists, paths to strings, complex numbers to
    ``{"real": x, "imag": y}``.
``dumps_json(obj)``
    ``json.dumps(to_jsonable(obj))`` with ``allow_nan=False`` (strict JSON).
``dumps_toml(mapping)``
    TOML text of a nested mapping (configurations).
``write_atomic(path, data)``
    Writes bytes or text to a temporary file in the same directory, fsyncs it and renames it
    over `path` (:func:`os.replace`), so readers never see a partial file.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["to_jsonable", "dumps_json", "dumps_toml", "write_atomic"]


def _float(x: float) -> float | None:
    return x if math.isfinite(x) else None


def to_jsonable(obj: Any) -> Any:
    """Recursively convert `obj` to JSON-serialisable Python objects.

    Parameters
    ----------
    obj : Any
        Dicts, lists, tuples, dataclass instances, numpy arrays and scalars, numbers,
        strings, ``None``, paths, enums.

    Returns
    -------
    Any
        Only ``dict`` (str keys), ``list``, ``str``, ``int``, ``float`` (finite), ``bool``
        and ``None``.

    Raises
    ------
    TypeError
        For an object with no JSON form.
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return _float(float(obj))
    if isinstance(obj, complex | np.complexfloating):
        return {"real": _float(float(obj.real)), "imag": _float(float(obj.imag))}
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            return [to_jsonable(x) for x in obj.tolist()]
        return to_jsonable(obj.tolist())
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(x) for x in obj]
    if isinstance(obj, set | frozenset):
        return sorted((to_jsonable(x) for x in obj), key=repr)
    raise TypeError(f"object of type {type(obj).__name__} has no JSON form")


def dumps_json(obj: Any, *, indent: int | None = None) -> str:
    """Strict JSON text of ``to_jsonable(obj)`` (no NaN / inf tokens)."""
    return json.dumps(to_jsonable(obj), allow_nan=False, indent=indent)


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write `data` to `path` atomically (temporary file + :func:`os.replace`).

    Parameters
    ----------
    path : str or PathLike
        Destination; its directory must exist.
    data : bytes or str
        Content; ``str`` is encoded as UTF-8.

    Returns
    -------
    Path
        The destination path.
    """
    dest = Path(path)
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        mode = dest.stat().st_mode & 0o777 if dest.exists() else 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return dest


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"value of type {type(v).__name__} has no TOML form")


def dumps_toml(d: Mapping[str, Any]) -> str:
    """TOML text of a mapping of scalars, lists and nested tables (e.g. ``cfg.to_dict()``).

    Scalars first, then ``[table]`` sections, then ``[table.sub]`` sections; ``None``
    values are skipped (TOML has no null). ``tomllib.loads(dumps_toml(d)) == d`` for
    mappings of str / int / float / bool / lists of those / nested mappings.
    """
    d = to_jsonable(d)
    lines: list[str] = []

    def emit(table: Mapping[str, Any], prefix: str) -> None:
        scalars = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and v is not None]
        subs = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
        if prefix and (scalars or not subs):
            if lines:
                lines.append("")
            lines.append(f"[{prefix}]")
        for k, v in scalars:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in subs:
            emit(v, f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k))

    emit(d, "")
    return "\n".join(lines) + "\n"


def _toml_key(k: str) -> str:
    bare = k and all(c.isascii() and (c.isalnum() or c in "-_") for c in k)
    return k if bare else json.dumps(k)
