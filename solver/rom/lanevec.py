"""Numba intrinsics: vectors of ``LANES`` doubles, one per SIMD lane, as LLVM vector code.

A lane vector is a numba ``UniTuple(float64, LANES)`` value; every operation here is one
LLVM vector instruction on ``<LANES x double>`` (loads and stores of ``LANES`` adjacent
doubles, ``fadd``, ``fmul``, ``fcmp`` + ``select`` ...). Each lane sees exactly the IEEE
operation the scalar code would perform (no fusion into FMA, no reassociation), so results
are those of the scalar code bit for bit.

Why intrinsics, not small ``@njit`` functions on tuples: those give vector code only when
LLVM's SLP vectorizer is on, which numba turns off by default, and LLVM then chooses the
vector width; here the vector instructions are written out, 512 bits wide where the machine
has them (the comparison is in ``docs/performance.md``).

Arrays passed in must be C-contiguous ``float64`` (``int64`` for masks) with a last axis of
``LANES`` (a first axis of ``LANES`` for :func:`vcol`); the index arguments address the
other axes. No bounds checks (as numba's
default indexing).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = [
    "LANES",
    "vabs",
    "vadd",
    "vall_positive_finite",
    "vany_ne",
    "vcol",
    "vfinite2",
    "vgt",
    "vld",
    "vld1",
    "vld3",
    "vldm",
    "vmad",
    "vmaxgt",
    "vmsub",
    "vmul",
    "vneg",
    "vrecip",
    "vsel",
    "vsplat",
    "vst",
    "vst1",
    "vst3",
    "vsti",
    "vsub",
]

#: doubles per lane vector
LANES = 8

_F8 = types.UniTuple(types.float64, LANES)
_B8 = types.UniTuple(types.boolean, LANES)
_I32 = ir.IntType(32)


def _to_vec(builder, tup, elem):
    v = ir.Constant(ir.VectorType(elem, LANES), ir.Undefined)
    for k in range(LANES):
        v = builder.insert_element(v, builder.extract_value(tup, k), _I32(k))
    return v


def _from_vec(context, builder, vec, tupty):
    t = ir.Constant(context.get_value_type(tupty), ir.Undefined)
    for k in range(LANES):
        t = builder.insert_value(t, builder.extract_element(vec, _I32(k)), k)
    return t


def _fvec(builder, tup):
    return _to_vec(builder, tup, ir.DoubleType())


def _is_f8(t):
    return t == _F8


def _is_b8(t):
    return t == _B8


def _lane_array(a, ndim, dtype=types.float64):
    return isinstance(a, types.Array) and a.ndim == ndim and a.layout == "C" and a.dtype == dtype


def _pointer(context, builder, aryty, ary, idx_vals, idx_tys):
    arr = context.make_array(aryty)(context, builder, ary)
    inds = [context.cast(builder, v, t, types.intp) for v, t in zip(idx_vals, idx_tys,
                                                                     strict=True)]
    inds.append(context.get_constant(types.intp, 0))
    return cgutils.get_item_pointer(context, builder, aryty, arr, inds)


def _load(context, builder, aryty, ary, idx_vals, idx_tys):
    vt = ir.VectorType(ir.DoubleType(), LANES)
    ptr = _pointer(context, builder, aryty, ary, idx_vals, idx_tys)
    vp = builder.bitcast(ptr, vt.as_pointer())
    return _from_vec(context, builder, builder.load(vp, align=8, typ=vt), _F8)


def _store(context, builder, aryty, ary, idx_vals, idx_tys, tup):
    vt = ir.VectorType(ir.DoubleType(), LANES)
    ptr = _pointer(context, builder, aryty, ary, idx_vals, idx_tys)
    vp = builder.bitcast(ptr, vt.as_pointer())
    builder.store(_fvec(builder, tup), vp, align=8)


# ------------------------------------------------------------------------------ memory
@intrinsic
def vld1(typingctx, a):
    """``a[:]`` of an (LANES,) array."""
    if not _lane_array(a, 1):
        return None

    def codegen(context, builder, sig, args):
        return _load(context, builder, sig.args[0], args[0], [], [])

    return _F8(a), codegen


@intrinsic
def vld(typingctx, a, i):
    """``a[i, :]`` of an (., LANES) array."""
    if not (_lane_array(a, 2) and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return _load(context, builder, sig.args[0], args[0], [args[1]], [sig.args[1]])

    return _F8(a, i), codegen


@intrinsic
def vld3(typingctx, a, i, j):
    """``a[i, j, :]`` of an (., ., LANES) array."""
    if not (_lane_array(a, 3) and isinstance(i, types.Integer)
            and isinstance(j, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return _load(context, builder, sig.args[0], args[0], list(args[1:3]),
                     list(sig.args[1:3]))

    return _F8(a, i, j), codegen


@intrinsic
def vcol(typingctx, a, j):
    """``a[:, j]`` of an (LANES, .) array (a strided gather: one scalar load per lane)."""
    if not (_lane_array(a, 2) and isinstance(j, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        arr = context.make_array(aryty)(context, builder, args[0])
        jj = context.cast(builder, args[1], sig.args[1], types.intp)
        t = ir.Constant(context.get_value_type(_F8), ir.Undefined)
        for k in range(LANES):
            ptr = cgutils.get_item_pointer(context, builder, aryty, arr,
                                           [context.get_constant(types.intp, k), jj])
            t = builder.insert_value(t, builder.load(ptr, align=8, typ=ir.DoubleType()), k)
        return t

    return _F8(a, j), codegen


@intrinsic
def vst1(typingctx, a, t):
    """``a[:] = t`` for an (LANES,) array."""
    if not (_lane_array(a, 1) and _is_f8(t)):
        return None

    def codegen(context, builder, sig, args):
        _store(context, builder, sig.args[0], args[0], [], [], args[1])
        return context.get_dummy_value()

    return types.none(a, t), codegen


@intrinsic
def vst(typingctx, a, i, t):
    """``a[i, :] = t``."""
    if not (_lane_array(a, 2) and isinstance(i, types.Integer) and _is_f8(t)):
        return None

    def codegen(context, builder, sig, args):
        _store(context, builder, sig.args[0], args[0], [args[1]], [sig.args[1]], args[2])
        return context.get_dummy_value()

    return types.none(a, i, t), codegen


@intrinsic
def vst3(typingctx, a, i, j, t):
    """``a[i, j, :] = t``."""
    if not (_lane_array(a, 3) and isinstance(i, types.Integer)
            and isinstance(j, types.Integer) and _is_f8(t)):
        return None

    def codegen(context, builder, sig, args):
        _store(context, builder, sig.args[0], args[0], list(args[1:3]), list(sig.args[1:3]),
               args[3])
        return context.get_dummy_value()

    return types.none(a, i, j, t), codegen


@intrinsic
def vldm(typingctx, m):
    """An (LANES,) int64 mask array as a tuple of booleans (``m != 0``)."""
    if not _lane_array(m, 1, types.int64):
        return None

    def codegen(context, builder, sig, args):
        vt = ir.VectorType(ir.IntType(64), LANES)
        arr = context.make_array(sig.args[0])(context, builder, args[0])
        vp = builder.bitcast(arr.data, vt.as_pointer())
        v = builder.load(vp, align=8, typ=vt)
        nz = builder.icmp_unsigned("!=", v, ir.Constant(vt, None))
        return _from_vec(context, builder, nz, _B8)

    return _B8(m), codegen


# ------------------------------------------------------------------------------ arithmetic
@intrinsic
def vsplat(typingctx, c):
    """A float in every lane."""
    if not isinstance(c, types.Float):
        return None

    def codegen(context, builder, sig, args):
        x = context.cast(builder, args[0], sig.args[0], types.float64)
        t = ir.Constant(context.get_value_type(_F8), ir.Undefined)
        for k in range(LANES):
            t = builder.insert_value(t, x, k)
        return t

    return _F8(c), codegen


def _binary(op):
    def typer(typingctx, x, y):
        if not (_is_f8(x) and _is_f8(y)):
            return None

        def codegen(context, builder, sig, args):
            r = getattr(builder, op)(_fvec(builder, args[0]), _fvec(builder, args[1]))
            return _from_vec(context, builder, r, _F8)

        return _F8(x, y), codegen

    return typer


vadd = intrinsic(_binary("fadd"))
vsub = intrinsic(_binary("fsub"))
vmul = intrinsic(_binary("fmul"))
vadd.__doc__ = "``x + y`` per lane."
vsub.__doc__ = "``x - y`` per lane."
vmul.__doc__ = "``x * y`` per lane."


def _ternary(op):
    def typer(typingctx, acc, k, x):
        if not (_is_f8(acc) and _is_f8(k) and _is_f8(x)):
            return None

        def codegen(context, builder, sig, args):
            prod = builder.fmul(_fvec(builder, args[1]), _fvec(builder, args[2]))
            r = getattr(builder, op)(_fvec(builder, args[0]), prod)
            return _from_vec(context, builder, r, _F8)

        return _F8(acc, k, x), codegen

    return typer


vmad = intrinsic(_ternary("fadd"))
vmsub = intrinsic(_ternary("fsub"))
vmad.__doc__ = "``acc + k * x`` per lane (two roundings, as the scalar ``acc += k * x``)."
vmsub.__doc__ = "``acc - k * x`` per lane (two roundings)."


def _unary(op):
    def typer(typingctx, x):
        if not _is_f8(x):
            return None

        def codegen(context, builder, sig, args):
            return _from_vec(context, builder, op(builder, _fvec(builder, args[0])), _F8)

        return _F8(x), codegen

    return typer


def _fabs(builder, v):
    fabs = cgutils.get_or_insert_function(builder.module, ir.FunctionType(v.type, [v.type]),
                                          f"llvm.fabs.v{LANES}f64")
    return builder.call(fabs, [v])


vneg = intrinsic(_unary(lambda builder, v: builder.fneg(v)))
vrecip = intrinsic(_unary(lambda builder, v: builder.fdiv(ir.Constant(v.type, [1.0] * LANES),
                                                          v)))
vabs = intrinsic(_unary(_fabs))
vneg.__doc__ = "``-x`` per lane."
vrecip.__doc__ = "``1.0 / x`` per lane."
vabs.__doc__ = "``abs(x)`` per lane (``llvm.fabs``, as numba's scalar ``abs``)."


@intrinsic
def vmaxgt(typingctx, t, cur):
    """``t if t > cur else cur`` per lane (the scalar running maximum: a NaN ``t`` is
    skipped)."""
    if not (_is_f8(t) and _is_f8(cur)):
        return None

    def codegen(context, builder, sig, args):
        a = _fvec(builder, args[0])
        b = _fvec(builder, args[1])
        return _from_vec(context, builder, builder.select(builder.fcmp_ordered(">", a, b),
                                                          a, b), _F8)

    return _F8(t, cur), codegen


@intrinsic
def vgt(typingctx, x, y):
    """``x > y`` per lane (ordered: False where either is NaN), as a tuple of booleans."""
    if not (_is_f8(x) and _is_f8(y)):
        return None

    def codegen(context, builder, sig, args):
        r = builder.fcmp_ordered(">", _fvec(builder, args[0]), _fvec(builder, args[1]))
        return _from_vec(context, builder, r, _B8)

    return _B8(x, y), codegen


@intrinsic
def vany_ne(typingctx, a, i, c):
    """Whether ``a[i, l] != c`` for any lane ``l`` of an (., LANES) int64 array."""
    if not (_lane_array(a, 2, types.int64) and isinstance(i, types.Integer)
            and isinstance(c, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        vt = ir.VectorType(ir.IntType(64), LANES)
        ptr = _pointer(context, builder, sig.args[0], args[0], [args[1]], [sig.args[1]])
        v = builder.load(builder.bitcast(ptr, vt.as_pointer()), align=8, typ=vt)
        cv = context.cast(builder, args[2], sig.args[2], types.int64)
        splat = builder.insert_element(ir.Constant(vt, ir.Undefined), cv, _I32(0))
        splat = builder.shuffle_vector(splat, ir.Constant(vt, ir.Undefined),
                                       ir.Constant(ir.VectorType(_I32, LANES), [0] * LANES))
        ne = builder.icmp_unsigned("!=", v, splat)
        bits = builder.bitcast(ne, ir.IntType(LANES))
        return builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(LANES), 0))

    return types.boolean(a, i, c), codegen


@intrinsic
def vsti(typingctx, a, i, t):
    """``a[i, :] = t`` into an (., LANES) int64 array, ``t`` holding integral values
    (converted exactly, as ``int(x)``)."""
    if not (_lane_array(a, 2, types.int64) and isinstance(i, types.Integer) and _is_f8(t)):
        return None

    def codegen(context, builder, sig, args):
        vt = ir.VectorType(ir.IntType(64), LANES)
        ptr = _pointer(context, builder, sig.args[0], args[0], [args[1]], [sig.args[1]])
        iv = builder.fptosi(_fvec(builder, args[2]), vt)
        builder.store(iv, builder.bitcast(ptr, vt.as_pointer()), align=8)
        return context.get_dummy_value()

    return types.none(a, i, t), codegen


@intrinsic
def vall_positive_finite(typingctx, t):
    """Whether every lane of ``t`` is finite and > 0."""
    if not _is_f8(t):
        return None

    def codegen(context, builder, sig, args):
        v = _fvec(builder, args[0])
        d = builder.fsub(v, v)
        ok = builder.and_(builder.fcmp_ordered("ord", d, d),
                          builder.fcmp_ordered(">", v, ir.Constant(v.type, [0.0] * LANES)))
        bits = builder.bitcast(ok, ir.IntType(LANES))
        return builder.icmp_unsigned("==", bits, ir.Constant(ir.IntType(LANES), (1 << LANES) - 1))

    return types.boolean(t), codegen


@intrinsic
def vsel(typingctx, m, x, y):
    """``x if m else y`` per lane (a blend: exact)."""
    if not (_is_b8(m) and _is_f8(x) and _is_f8(y)):
        return None

    def codegen(context, builder, sig, args):
        mv = _to_vec(builder, args[0], ir.IntType(1))
        r = builder.select(mv, _fvec(builder, args[1]), _fvec(builder, args[2]))
        return _from_vec(context, builder, r, _F8)

    return _F8(m, x, y), codegen


@intrinsic
def vfinite2(typingctx, ok, x, y):
    """``ok and isfinite(x) and isfinite(y)`` per lane (``isfinite`` as numba's
    ``math.isfinite``: ``x - x`` is ordered)."""
    if not (_is_b8(ok) and _is_f8(x) and _is_f8(y)):
        return None

    def codegen(context, builder, sig, args):
        r = _to_vec(builder, args[0], ir.IntType(1))
        for v in (_fvec(builder, args[1]), _fvec(builder, args[2])):
            d = builder.fsub(v, v)
            r = builder.and_(r, builder.fcmp_ordered("ord", d, d))
        return _from_vec(context, builder, r, _B8)

    return _B8(ok, x, y), codegen
