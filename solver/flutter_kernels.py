"""Low-level helpers of the flutter solver: BLAS thread control.

The flutter solver's work is dense LAPACK on matrices of a few hundred rows (the
condensed tangent, ``n_b ~ 200`` at 8 x 8) plus many small sparse products. At these
sizes a multi-threaded OpenBLAS gains little even on an idle machine, and on a loaded
one (several processes sharing 2 cores) its spinning worker threads are descheduled
and a 196 x 196 ``eigvals`` takes over a second instead of ~25 ms (measured, see
``scripts/bench_flutter.py``). :func:`blas_threads` therefore runs the solver with one
BLAS thread and restores the previous setting afterwards.

The thread count is set through the OpenBLAS libraries already loaded in the process
(numpy's and scipy's wheels each bundle one), found in ``/proc/self/maps``; elsewhere
``threadpoolctl`` is used when installed, otherwise nothing is changed. The
environment variable ``SMAHC_BLAS_THREADS`` overrides the count (``0`` or ``keep``:
leave BLAS alone).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading

__all__ = ["blas_threads", "openblas_libraries"]

_SET_NAMES = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
              "openblas_set_num_threads64_", "openblas_set_num_threads")
_GET_NAMES = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
              "openblas_get_num_threads64_", "openblas_get_num_threads")
_LOCK = threading.RLock()
_DEPTH = [0]
_HANDLES: list | None = None


def _symbol(lib, names):
    for name in names:
        try:
            return getattr(lib, name)
        except AttributeError:
            continue
    return None


def openblas_libraries() -> list[tuple[str, object, object]]:
    """OpenBLAS libraries loaded in this process: ``(path, set_fn, get_fn)`` each.

    Empty when none is found (not Linux, another BLAS, or the symbols are absent).
    """
    global _HANDLES
    if _HANDLES is not None:
        return _HANDLES
    found = []
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower()
                            and ".so" in ln})
    except OSError:
        paths = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        set_fn, get_fn = _symbol(lib, _SET_NAMES), _symbol(lib, _GET_NAMES)
        if set_fn is None or get_fn is None:
            continue
        set_fn.argtypes, set_fn.restype = [ctypes.c_int], None
        get_fn.argtypes, get_fn.restype = [], ctypes.c_int
        found.append((path, set_fn, get_fn))
    _HANDLES = found
    return found


def _requested(n: int | None) -> int | None:
    env = os.environ.get("SMAHC_BLAS_THREADS", "").strip().lower()
    if env in ("0", "keep"):
        return None
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    return n


@contextlib.contextmanager
def blas_threads(n: int | None = 1):
    """Run a block with ``n`` BLAS threads (None: unchanged), restoring them after.

    Re-entrant: nested uses keep the outermost setting. Not meant to be entered from
    several Python threads at once with different counts (the setting is per process).
    """
    n = _requested(n)
    if n is None:
        yield
        return
    with _LOCK:
        _DEPTH[0] += 1
        outer = _DEPTH[0] == 1
        saved = []
        tpc = None
        if outer:
            libs = openblas_libraries()
            if libs:
                for _, set_fn, get_fn in libs:
                    saved.append((set_fn, int(get_fn())))
                    set_fn(int(n))
            else:
                try:  # pragma: no cover - only without /proc or OpenBLAS
                    from threadpoolctl import threadpool_limits

                    tpc = threadpool_limits(limits=int(n), user_api="blas")
                except Exception:
                    tpc = None
    try:
        yield
    finally:
        with _LOCK:
            _DEPTH[0] -= 1
            for set_fn, old in saved:
                set_fn(old)
            if tpc is not None:  # pragma: no cover
                tpc.restore_original_limits()
