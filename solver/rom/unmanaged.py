"""Numba helper: array views that take part in no reference counting.

numba counts references to the memory behind every array it handles (NRT). Each view taken
(``row = A[k]``), each array handed to an inlined function, adds an increment and a
decrement of that count: an atomic, locked instruction, which also drains the store
buffer. The reference-count pruning pass removes many of the pairs, not those that cross
the loops and branches of a long kernel, where they cost measurable time (the count and the
gain are in ``docs/performance.md``).

A view made by :func:`borrowed` has a null meminfo: numba's increments and decrements of it,
and of all views taken from it, are no-ops, and LLVM drops them. It must not outlive the
array it was taken from; the kernels use it only for their own arguments, which the caller
holds for the whole call.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["borrowed"]


@intrinsic
def borrowed(typingctx, arr):
    """A view of ``arr`` (same type, data, shape and strides) holding no reference.

    Parameters
    ----------
    arr : numba array
        Any array the caller keeps alive while the view is used (a kernel argument).

    Returns
    -------
    view : numba array
        The same type as ``arr``; its meminfo and parent are null.
    """
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        src = context.make_array(arr)(context, builder, args[0])
        dst = context.make_array(arr)(context, builder)
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        dst.nitems = src.nitems
        dst.itemsize = src.itemsize
        dst.data = src.data
        dst.shape = src.shape
        dst.strides = src.strides
        return dst._getvalue()

    return arr(arr), codegen
