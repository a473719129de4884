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

:func:`limit_blas_threads` caps the threads of every loaded BLAS (OpenBLAS and MKL) for the
rest of the process, without restoring them: the worker initialiser of a process pool and
the serial runs of ``smahc reproduce`` and ``smahc sweep`` use it.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading

__all__ = ["blas_threads", "limit_blas_threads", "openblas_libraries"]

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


_BLAS_SYMBOLS = (
    "scipy_openblas_set_num_threads64_",  # numpy's ILP64 scipy-openblas
    "scipy_openblas_set_num_threads",  # scipy's LP64 scipy-openblas
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
    "MKL_Set_Num_Threads",
)


def limit_blas_threads(n: int = 1) -> list[str]:
    """Cap the threads of every BLAS library loaded in this process at ``n``.

    The FE matrices are a few hundred to a few thousand wide: OpenBLAS's thread pool makes
    their factorisations and eigen-solves 10-30x slower when the cores are shared (measured
    on the project's 2-core machine: ``eigvals`` of a 196 x 196 matrix 0.37 s with the
    default pool, 0.038 s with one thread). Environment variables
    (``OPENBLAS_NUM_THREADS``) only act before numpy is imported; this acts at run time,
    like ``threadpoolctl`` (which is not a dependency), through the libraries'
    ``*_set_num_threads`` entry points found in ``/proc/self/maps``.

    Parameters
    ----------
    n : int
        Threads per library (>= 1).

    Returns
    -------
    list of str
        Paths of the libraries that were capped (empty where ``/proc`` is unavailable).
    """
    import numpy  # noqa: F401  (load the BLAS libraries first)
    import scipy.linalg  # noqa: F401

    n = max(1, int(n))
    done: list[str] = []
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh}
        paths = {p for p in paths if os.path.basename(p).startswith(("libscipy_openblas",
                                                                      "libopenblas", "libmkl_rt"))}
    except OSError:
        return done
    for path in sorted(paths):
        if not os.path.isfile(path):
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in _BLAS_SYMBOLS:
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done.append(path)
                break
    return done
