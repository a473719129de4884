"""Numba's on-disk cache, for kernels that call numba functions of other modules.

numba keys a cached function on the source of its own file only: when a module it calls
changes, the stale machine code is loaded. :func:`flush_if_stale` compares the sha256 of
those modules' sources with a stamp kept next to the cache and, when it differs, flushes the
kernels' cache index, so they are compiled once more.

A module split into several files (:mod:`solver.rom.newmark`, whose kernels' codes and
callees live in other modules of the package) declares its parts once
(:func:`declare_parts`); a caller that lists the module's file as a dependency then depends
on the parts as well, so that its list keeps naming the one module it calls.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

__all__ = ["declare_parts", "flush_if_stale"]

#: resolved source path -> the source files of its parts (:func:`declare_parts`)
_PARTS: dict[str, tuple[Path, ...]] = {}


def declare_parts(module_file, parts: Iterable) -> None:
    """Declare that the numba code reached through ``module_file`` also lives in ``parts``.

    Parameters
    ----------
    module_file : str or Path
        Source file of the module (``__file__``).
    parts : iterable of str or Path
        Source files of the modules it imports numba functions or kernel constants from.
    """
    _PARTS[str(Path(module_file).resolve())] = tuple(Path(p) for p in parts)


def flush_if_stale(kernels: Iterable, dependencies: Iterable[Path], stamp_name: str) -> bool:
    """Flush the cache of ``kernels`` if a source in ``dependencies`` changed.

    Parameters
    ----------
    kernels : iterable of numba dispatchers
        ``cache=True`` kernels; the first one's cache directory holds the stamp.
    dependencies : iterable of Path
        Source files of the modules the kernels call (each with its declared parts,
        :func:`declare_parts`).
    stamp_name : str
        File name of the stamp (one per calling module).

    Returns
    -------
    flushed : bool
        True when the stamp was missing or differed (the caches were flushed). False when
        it matched, or when there is no cache or it cannot be written (numba then compiles
        in memory anyway).
    """
    kernels = list(kernels)
    try:
        h = hashlib.sha256()
        for p in dependencies:
            h.update(Path(p).read_bytes())
            for part in _PARTS.get(str(Path(p).resolve()), ()):
                h.update(part.read_bytes())
        digest = h.hexdigest()
        cache = getattr(kernels[0], "_cache", None) if kernels else None
        path = getattr(cache, "cache_path", None)
        if path is None:
            return False
        stamp = Path(path) / stamp_name
        if stamp.exists() and stamp.read_text().strip() == digest:
            return False
        for k in kernels:
            c = getattr(k, "_cache", None)
            if c is not None:
                c.flush()
        Path(path).mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
        return True
    except OSError:
        return False
