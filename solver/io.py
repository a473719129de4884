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
``write_target(path)`` / ``write_through(path, data)``
    Where a write to `path` lands and how (the rule below, a :class:`WriteTarget`); the
    direct write of the third case. Writers that produce their file by other means (netCDF, rerun
    recordings) follow the same rule through :func:`write_target` and
    :func:`install_file`.

The rule for writes
-------------------
Only a regular file is ever replaced. For a destination `path`:

1. ``path`` is a symbolic link: it is followed (to its final target, relative links
   resolved against the link's directory) and the *target* is written atomically, with
   the temporary file in the target's directory; the link itself is kept.
2. ``path`` (after following links) is a regular file, or does not exist yet: a
   temporary file in its directory, fsync, :func:`os.replace` (atomic).
3. ``path`` is anything else (a character device such as ``/dev/null`` or ``/dev/full``,
   a FIFO, a socket, a terminal): it is opened and written through (never created,
   truncated or renamed over), so a device node or a pipe another process reads is left
   in place. ``/dev/stdout``, ``/dev/stderr``, ``/dev/fd/N`` and ``/proc/self/fd/N`` name
   an open descriptor of this process: the bytes go to that descriptor (at its offset, so
   ``smahc ... --csv /dev/stdout > out.txt`` appends to what is already there).

A failed write (``ENOSPC`` on ``/dev/full``, a reader that closed its FIFO, a full disk)
raises :class:`WriteError`: a :class:`~solver.errors.SmahcInputError` naming the path
(the CLI prints one line, exit status 2) that is also an :class:`OSError` (callers that
tolerate a failed cache write keep doing so). No temporary file is left behind.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["to_jsonable", "dumps_json", "dumps_toml", "write_atomic", "write_target",
           "write_through", "install_file", "WriteError", "WriteTarget"]



class WriteError(SmahcInputError, OSError):
    """A write that failed (``ENOSPC``, ``EPIPE``, ``EACCES``, ...), naming the path.

    Parameters
    ----------
    path : str or PathLike
        The destination as given.
    exc : OSError
        The operating system's error.

    Attributes
    ----------
    errno : int or None
        ``exc.errno``.
    """

    def __init__(self, path: str | os.PathLike, exc: OSError) -> None:
        reason = exc.strerror or str(exc) or type(exc).__name__
        SmahcInputError.__init__(self, os.fspath(path), f"cannot write: {reason}")
        self.errno = exc.errno
        self.filename = os.fspath(path)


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


_STD_STREAMS = {"/dev/stdin": 0, "/dev/stdout": 1, "/dev/stderr": 2}


def _own_descriptor(raw: str) -> int | None:
    """The descriptor number a path names in this process (``/dev/stdout``, ``/dev/fd/3``,
    ``/proc/self/fd/3``), else None."""
    a = os.path.abspath(raw)
    if a in _STD_STREAMS:
        return _STD_STREAMS[a]
    d, base = os.path.split(a)
    if base.isdigit() and os.path.realpath(d) in ("/proc/self/fd", f"/proc/{os.getpid()}/fd"):
        return int(base)
    return None


@dataclasses.dataclass(frozen=True, slots=True)
class WriteTarget:
    """Where and how a write to a path lands (the module's rule).

    Attributes
    ----------
    path : Path
        The file to write: a symlink's final target for an atomic write, the path as
        given for a write-through.
    atomic : bool
        True: a temporary file in ``path.parent``, renamed over ``path``. False: written
        through (``fd`` when set, else ``open(path)``).
    fd : int or None
        This process's open descriptor the path names (``/dev/stdout`` -> 1).
    """

    path: Path
    atomic: bool
    fd: int | None = None


def write_target(path: str | os.PathLike) -> WriteTarget:
    """Classify a destination by the module's rule (nothing is written).

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    WriteTarget
    """
    raw = os.fspath(path)
    fd = _own_descriptor(raw)
    if fd is not None:
        return WriteTarget(Path(raw), False, fd)
    try:
        st = os.stat(raw)  # follows links
    except OSError:
        st = None  # nothing there yet (or a dangling link: its target is created)
    if st is not None and not stat.S_ISREG(st.st_mode):
        return WriteTarget(Path(raw), False)
    if os.path.islink(raw):
        real = os.path.realpath(raw)
        if real.startswith("/proc/"):  # a link into a process's descriptors
            return WriteTarget(Path(raw), False)
        return WriteTarget(Path(real), True)
    return WriteTarget(Path(raw), True)


def write_through(path: str | os.PathLike, payload: bytes) -> Path:
    """Write `payload` into an existing non-regular file (device, FIFO, descriptor).

    ``/dev/stdout``, ``/dev/fd/N`` and ``/proc/self/fd/N`` are written to the open
    descriptor itself (its offset and append mode kept); anything else is opened for
    writing, never created or truncated. A FIFO blocks until a reader opens it.

    Raises
    ------
    WriteError
        On any failure (``ENOSPC`` of ``/dev/full``, ``EPIPE`` of a closed FIFO).
    """
    fd = _own_descriptor(os.fspath(path))
    try:
        own = fd is None
        if own:
            fd = os.open(os.fspath(path), os.O_WRONLY | getattr(os, "O_NOCTTY", 0))
        try:
            view = memoryview(payload)
            while view:
                n = os.write(fd, view)
                view = view[n:]
        finally:
            if own:
                os.close(fd)
    except OSError as exc:
        raise WriteError(path, exc) from None
    return Path(path)


def install_file(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Put the finished temporary file `tmp` at `path` by the module's rule.

    `tmp` must be in ``write_target(path).path.parent`` when the write is atomic (create it
    there). Atomic: fsync, mode ``0644`` (or the existing file's), :func:`os.replace`.
    Write-through: its bytes are copied into `path`. `tmp` is gone afterwards, whatever
    happens.

    Raises
    ------
    WriteError
        On any failure.
    """
    wt = write_target(path)
    target = wt.path
    try:
        if wt.atomic:
            try:
                with open(tmp, "rb") as fh:
                    os.fsync(fh.fileno())
                mode = target.stat().st_mode & 0o777 if target.exists() else 0o644
                os.chmod(tmp, mode)
                os.replace(tmp, target)
            except OSError as exc:
                if isinstance(exc, WriteError):
                    raise
                raise WriteError(path, exc) from None
            return target
        with open(tmp, "rb") as fh:
            data = fh.read()
        return write_through(path, data)
    finally:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write `data` to `path` by the module's rule: atomically (temporary file + fsync +
    :func:`os.replace`) for a regular file or a new one, through a symlink to its target,
    directly into a device, FIFO or descriptor.

    Parameters
    ----------
    path : str or PathLike
        Destination; its directory (its target's, for a symlink) must exist.
    data : bytes or str
        Content; ``str`` is encoded as UTF-8.

    Returns
    -------
    Path
        The path written: the symlink's target for a symlink, else `path`.

    Raises
    ------
    WriteError
        The write failed (no space, no permission, missing directory, closed reader);
        no temporary file is left.
    """
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    wt = write_target(path)
    if not wt.atomic:
        return write_through(path, payload)
    dest = wt.path
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp",
                                   dir=dest.parent or ".")
    except OSError as exc:
        raise WriteError(path, exc) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        mode = dest.stat().st_mode & 0o777 if dest.exists() else 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, dest)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise WriteError(path, exc) from None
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
