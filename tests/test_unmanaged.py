"""Tests of ``solver.rom.unmanaged.borrowed``: views that take part in no reference counting.

Expected values: the parent array itself (a view must read and write the same memory, with
the same shape and strides), and the count of NRT reference-count calls in the optimised
LLVM IR of a small kernel with the pattern that left them unpruned in the Newmark kernel
(views of one work array handed to an inlined function inside a loop with a break).
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from numba import njit

from solver.rom.unmanaged import borrowed


@njit(cache=False)
def _write_through(a, i, j, value):
    b = borrowed(a)
    b[i, j] = value
    return b.shape[0], b.shape[1], b.strides[0], b.strides[1], b[i, j]


@njit(cache=False)
def _sum_1d(a):
    b = borrowed(a)
    s = 0.0
    for x in b:
        s += x
    return s


@pytest.mark.parametrize("layout", ["C", "F", "strided"])
def test_borrowed_view_reads_and_writes_the_parent(layout):
    """The view has the parent's shape and strides, and a write through it is a write to the
    parent (C, Fortran and non-contiguous ``A``-layout parents)."""
    base = np.arange(60.0).reshape(6, 10)
    a = {"C": base.copy(), "F": np.asfortranarray(base), "strided": base[::2, 1::3]}[layout]
    shape0, shape1, st0, st1, got = _write_through(a, 1, 2, -7.5)
    assert (shape0, shape1) == a.shape
    assert (st0, st1) == a.strides
    assert got == -7.5
    assert a[1, 2] == -7.5


def test_borrowed_view_of_a_readonly_array():
    """A read-only parent gives a read-only view that reads the same values."""
    a = np.linspace(0.0, 1.0, 11)
    a.setflags(write=False)
    assert _sum_1d(a) == pytest.approx(a.sum(), rel=1e-15)


def test_borrowed_rejects_a_non_array():
    """Anything but an array is a typing error, not a silent copy."""

    @njit(cache=False)
    def f(x):
        return borrowed(x)

    with pytest.raises(numba.core.errors.TypingError):
        f(1.0)


def _loop_kernel(use_borrowed):
    @njit(inline="always")
    def axpy(x, y, z, f):
        for i in range(x.shape[0]):
            z[i] = y[i] + f * x[i]

    def kernel(W, n_iter):
        if use_borrowed:
            W = borrowed(W)
        x = W[0]
        y = W[1]
        z = W[2]
        k = 0
        while k < n_iter:
            axpy(x, y, z, 0.5)
            if z[0] > 10.0:
                break
            axpy(z, x, y, 0.25)
            k += 1
        return k

    return njit(cache=False)(kernel)


def _nrt_calls(fn):
    ir = fn.inspect_llvm(fn.signatures[0])
    body = ir[ir.index("define"):]
    body = body[:body.index("\n}\n")]  # the kernel itself (the first definition)
    return body.count("@NRT_incref") + body.count("@NRT_decref")


def test_borrowed_views_take_no_references():
    """Views of a borrowed array cost no reference counting: the optimised kernel calls no
    NRT_incref / NRT_decref, where the same kernel on the plain argument still does (the
    control: without it this test could not fail). Both give the same result."""
    W = np.random.default_rng(0).random((3, 4))
    plain, light = _loop_kernel(False), _loop_kernel(True)
    W1, W2 = W.copy(), W.copy()
    assert plain(W1, 5) == light(W2, 5)
    np.testing.assert_array_equal(W1, W2)
    assert _nrt_calls(plain) > 0
    assert _nrt_calls(light) == 0
