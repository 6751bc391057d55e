"""Memory access for the compiled step: Pinocchio's buffers in place, and unchecked indexing.

* :data:`peek` -- the float64 at an address (Pinocchio's Eigen buffers, read in place; the
  addresses come from :mod:`.step`, which checks them once per run);
* :data:`ld`, :data:`st` -- ``a[i]`` and ``a[i] = x`` on a contiguous 1-D array for an index the
  caller knows to be in range: compiled numpy indexing adds a negative-index wrap-around (a
  compare and a select) to every access, which costs about a third of a small matrix product;
* :func:`borrowed_f64`, :func:`borrowed_i64` -- the same memory without a reference-counted
  owner: compiled code takes and releases a reference (an atomic operation) each time an owned
  array crosses a function boundary, so the step kernel hands borrowed views to its helpers.
"""

from __future__ import annotations

from typing import Any

from numba import carray, njit, types
from numba.extending import intrinsic

from . import layout  # noqa: F401  (drops stale cached kernels before these compile)


def _peek(typingctx, addr, index):  # pragma: no cover - compiled
    """The float64 at ``addr + 8 * index`` (memory owned by Pinocchio's Data, read in place)."""
    if not isinstance(addr, types.Integer) or not isinstance(index, types.Integer):
        return None
    sig = types.float64(addr, index)

    def codegen(context, builder, signature, args):
        ptr_t = context.get_value_type(types.CPointer(types.float64))
        base = builder.inttoptr(args[0], ptr_t)
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        return builder.load(builder.gep(base, [idx]))

    return sig, codegen


peek: Any = intrinsic(_peek)


def _ld(typingctx, arr, index):  # pragma: no cover - compiled
    if not isinstance(arr, types.Array) or not isinstance(index, types.Integer):
        return None
    sig = arr.dtype(arr, index)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        return builder.load(builder.gep(ary.data, [idx]))

    return sig, codegen


def _st(typingctx, arr, index, value):  # pragma: no cover - compiled
    if not isinstance(arr, types.Array) or not isinstance(index, types.Integer):
        return None
    sig = types.void(arr, index, arr.dtype)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        val = context.cast(builder, args[2], signature.args[2], signature.args[0].dtype)
        builder.store(val, builder.gep(ary.data, [idx]))
        return context.get_dummy_value()

    return sig, codegen


#: ``ld(a, i)`` is ``a[i]`` and ``st(a, i, x)`` is ``a[i] = x`` for a contiguous 1-D array and an
#: index known to be in range: no negative-index wrap-around (a compare and a select per access
#: in compiled code), which the innermost loops of the step avoid this way
ld: Any = intrinsic(_ld)
st: Any = intrinsic(_st)


def _f64_ptr(typingctx, addr):  # pragma: no cover - compiled
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


def _i64_ptr(typingctx, addr):  # pragma: no cover - compiled
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.int64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


_f64_pointer: Any = intrinsic(_f64_ptr)
_i64_pointer: Any = intrinsic(_i64_ptr)


@njit(cache=True, error_model="numpy")
def borrowed_f64(x):  # pragma: no cover - compiled
    """The same float64 memory as ``x`` without a reference-counted owner.

    Compiled code takes and releases a reference (an atomic operation) each time an owned
    array crosses a function boundary; the step kernel hands these borrowed views (valid while
    the caller holds ``x``) to its helpers instead.
    """
    return carray(_f64_pointer(x.ctypes.data), x.size)


@njit(cache=True, error_model="numpy")
def borrowed_i64(x):  # pragma: no cover - compiled
    """:func:`borrowed_f64` for int64 arrays."""
    return carray(_i64_pointer(x.ctypes.data), x.size)
