"""Worker processes that leave Ctrl-C to their parent.

A terminal's Ctrl-C sends SIGINT to the whole foreground process group: to the command
and to every worker of its process pool or dask cluster. A worker interrupted in the
middle of its imports or of a job prints a traceback, and a ``ProcessPoolExecutor``
worker even goes on with the next job. The parallel commands (``smahc reproduce``,
``smahc sweep``) therefore spawn their workers inside :func:`children_ignore_sigint`,
so that the workers ignore SIGINT, and stop them themselves when the parent is
interrupted (SIGTERM, then SIGKILL).

Why it works: a signal ignored (``SIG_IGN``) at ``exec`` stays ignored in the new
program, and CPython then installs no ``KeyboardInterrupt`` handler for it; a handler
does not survive ``exec``. The price: a Ctrl-C that arrives inside the block is lost, so
the block holds only the calls that start the processes (milliseconds to a fraction of a
second), not the waits for them to be ready. (Blocking SIGINT instead would not do: the
kernel then hands it to another thread, a BLAS or tqdm thread, and the main thread sees
it only when its wait times out, seconds later.)
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["children_ignore_sigint"]


@contextlib.contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """Processes spawned inside the block ignore SIGINT (this process too, meanwhile:
    keep the block short).

    Only in the main thread (where Python handles signals); elsewhere a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old_handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old_handler)
