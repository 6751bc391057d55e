"""Memory access for the compiled step: Pinocchio's buffers in place, and unchecked indexing.

* :data:`peek` -- the float64 at an address (Pinocchio's Eigen buffers, read in place; the
  addresses come from :mod:`.step`, which checks them once per run);
* :data:`ld`, :data:`st` -- ``a[i]`` and ``a[i] = x`` on a contiguous 1-D array for an index the
  caller knows to be in range: compiled numpy indexing adds a negative-index wrap-around (a
  compare and a select) to every access, which costs about a third of a small matrix product;
* :func:`borrowed_f64`, :func:`borrowed_i64` -- the same memory without a reference-counted
  owner: compiled code takes and releases a reference (an atomic operation) each time an owned
  array crosses a function boundary, so the step kernel hands borrowed views to its helpers;
* :data:`kept` -- a float64 unchanged, in a branch the compiler must keep (not if-converted).
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir as llvmir
from numba import carray, farray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from . import layout  # noqa: F401  (drops stale cached kernels before these compile)

#: the notation of a kernel's argument types in its module's ``SIGNATURES`` (the types its
#: callers pass from Python, which the first run's helper compiles ahead:
#: :func:`.precompile.signature`): numba's scalar type names, and arrays as int64 / float64 of
#: one or two C-contiguous axes, or Pinocchio's column-major matrix (``FF``)
I1, F1, I2, F2, FF = ("int64[::1]", "float64[::1]", "int64[:, ::1]", "float64[:, ::1]",
                      "float64[::1, :]")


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


#: the access types of :data:`ld` / :data:`st` told to LLVM (type-based alias analysis): the
#: program ``iw`` (int64) and the workspace ``fw`` (float64) are separate memory, so a store into
#: one never makes LLVM load the other's entries again. Only these two dtypes are tagged; every
#: other access (numba's own indexing included) stays untagged, so it may alias anything.
_TBAA_TYPES = {types.int64: "int64", types.float64: "float64"}


def _tbaa(builder: Any, dtype: Any, instr: Any) -> Any:
    """``instr`` (a load or store of ``dtype``) with its TBAA access tag, when it has one: LLVM
    then knows that an int64 and a float64 access never touch the same memory (every int64 /
    float64 array the step's code reads with ``ld`` and writes with ``st`` is one or the other,
    never both). The root and type nodes are named, so the tags of two modules linked together
    are the same."""
    name = _TBAA_TYPES.get(dtype)
    if name is not None:
        mod = builder.module
        root = mod.add_metadata(["slidingmodes.engine tbaa"])
        node = mod.add_metadata([name, root,
                                 llvmir.Constant(llvmir.IntType(64), 0)])
        instr.set_metadata("tbaa", mod.add_metadata([node, node,
                                                     llvmir.Constant(llvmir.IntType(64), 0)]))
    return instr


def _ld(typingctx, arr, index):  # pragma: no cover - compiled
    if not isinstance(arr, types.Array) or not isinstance(index, types.Integer):
        return None
    sig = arr.dtype(arr, index)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        return _tbaa(builder, signature.args[0].dtype, builder.load(builder.gep(ary.data, [idx])))

    return sig, codegen


def _st(typingctx, arr, index, value):  # pragma: no cover - compiled
    if not isinstance(arr, types.Array) or not isinstance(index, types.Integer):
        return None
    sig = types.void(arr, index, arr.dtype)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        val = context.cast(builder, args[2], signature.args[2], signature.args[0].dtype)
        _tbaa(builder, signature.args[0].dtype, builder.store(val, builder.gep(ary.data, [idx])))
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


@njit(cache=True, error_model="numpy")
def f64_at(addr, n):  # pragma: no cover - compiled
    """The ``n`` float64 at the address ``addr`` as a contiguous 1-D array without an owner
    (valid while the memory's owner lives): a kernel's arrays given by address, as
    :data:`call_step_at` gives the step's (numba's dispatch unboxes every array argument at
    every call, about 45 ns each; an int64 costs a few)."""
    return carray(_f64_pointer(addr), n)


@njit(cache=True, error_model="numpy")
def f64_at_c(addr, n, m):  # pragma: no cover - compiled
    """:func:`f64_at` as a row-major n x m array."""
    return carray(_f64_pointer(addr), (n, m))


@njit(cache=True, error_model="numpy")
def f64_at_f(addr, n, m):  # pragma: no cover - compiled
    """:func:`f64_at` as a column-major n x m array (an Eigen matrix's buffer)."""
    return farray(_f64_pointer(addr), (n, m))


@njit(cache=True, error_model="numpy")
def i64_at(addr, n):  # pragma: no cover - compiled
    """:func:`f64_at` for int64 memory."""
    return carray(_i64_pointer(addr), n)


def _borrow(typingctx, arr):  # pragma: no cover - compiled
    """``arr`` (any array type) without its reference-counted owner, as an intrinsic: no
    function of its own to compile, and no atomic reference count at the calls it is passed to."""
    if not isinstance(arr, types.Array):
        return None
    sig = arr(arr)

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

    return sig, codegen


#: ``borrow(a)`` is the memory of ``a`` (any dtype and rank) without a reference-counted owner,
#: valid while the caller holds ``a``: the compiled loops hand these to their helpers
borrow: Any = intrinsic(_borrow)


def _kept(typingctx, x):  # pragma: no cover - compiled
    """``x`` (float64) itself, through an empty assembler statement marked as having side
    effects: the same bits, but the optimizer may not compute it, or anything that depends on
    it, before the branch that holds it (no if-conversion into a select)."""
    if not isinstance(x, types.Float) or x.bitwidth != 64:
        return None
    sig = types.float64(x)

    def codegen(context, builder, signature, args):
        i64 = llvmir.IntType(64)
        bits = builder.bitcast(args[0], i64)
        fnty = llvmir.FunctionType(i64, [i64])
        out = builder.asm(fnty, "", "=r,0", [bits], side_effect=True)
        return builder.bitcast(out, llvmir.DoubleType())

    return sig, codegen


#: ``kept(x)`` is ``x``, and the branch that holds it stays a branch: a cheap conditional step
#: (a sensor's quantization) is otherwise computed for every sample and selected, and its
#: latency then lies on the loop's dependency chain even when the condition is false
kept: Any = intrinsic(_kept)


def _step_call_prefix(context, builder, signature, args):  # pragma: no cover - compiled
    """The C step kernel ``int64 f(t, q*, v*, F*, nF, iw*, niw, fw*, nfw)`` at the address
    ``args[0]`` and its first five arguments (t, q, v, F and F's size) from ``args[1:5]``."""
    i64 = llvmir.IntType(64)
    f64p = llvmir.DoubleType().as_pointer()
    fnty = llvmir.FunctionType(i64, [llvmir.DoubleType(), f64p, f64p, f64p, i64,
                                     i64.as_pointer(), i64, f64p, i64])
    fn = builder.inttoptr(args[0], fnty.as_pointer())
    call_args = [context.cast(builder, args[1], signature.args[1], types.float64)]
    for k in (2, 3, 4):
        call_args.append(context.make_array(signature.args[k])(context, builder, args[k]).data)
    call_args.append(context.make_array(signature.args[4])(context, builder, args[4]).nitems)
    return fn, call_args


def _call_step(typingctx, addr, t, q, v, F, iw, fw):  # pragma: no cover - compiled
    """``int64 f(t, q*, v*, F*, nF, iw*, niw, fw*, nfw)`` at the address ``addr``: the step kernel
    compiled once as a C function (:func:`.kernels.step_address`), called from the loops without
    linking (and optimizing, and generating machine code for) its code again in each of them."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.int64(addr, t, q, v, F, iw, fw)

    def codegen(context, builder, signature, args):
        fn, call_args = _step_call_prefix(context, builder, signature, args)
        for k in (5, 6):
            a = context.make_array(signature.args[k])(context, builder, args[k])
            call_args += [a.data, a.nitems]
        return builder.call(fn, call_args)

    return sig, codegen


def _call_step_at(typingctx, addr, t, q, v, F, aiw, niw, afw, nfw):  # pragma: no cover - compiled
    """:data:`call_step` with the program and workspace given by address (int64) and size: the
    Python entry of :func:`.kernels.step_entry` (numba's dispatch unboxes every array argument
    at every call, about 45 ns each here; a :class:`~.step.FastStep` owns them for the run)."""
    ints = (addr, aiw, niw, afw, nfw)
    if not all(isinstance(x, types.Integer) for x in ints):
        return None
    sig = types.int64(addr, t, q, v, F, aiw, niw, afw, nfw)

    def codegen(context, builder, signature, args):
        i64 = llvmir.IntType(64)
        fn, call_args = _step_call_prefix(context, builder, signature, args)
        call_args += [builder.inttoptr(args[5], i64.as_pointer()), args[6],
                      builder.inttoptr(args[7], llvmir.DoubleType().as_pointer()), args[8]]
        return builder.call(fn, call_args)

    return sig, codegen


call_step: Any = intrinsic(_call_step)
#: ``call_step_at(addr, t, q, v, F, aiw, niw, afw, nfw)``: the C step kernel at ``addr`` on the
#: contiguous float64 q, v, F and the program (int64) and workspace (float64) at these addresses
call_step_at: Any = intrinsic(_call_step_at)


def _call_part(typingctx, addr, iw, fw, q, v, F, t, a, b, c, d):  # pragma: no cover - compiled
    """``int64 f(iw*, niw, fw*, nfw, q*, v*, F*, nF, t, a, b, c, d)`` at the address ``addr``: a
    block of the step kernel compiled on its own as a C function (:mod:`.parts`), called
    without linking its code into the caller."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.int64(addr, iw, fw, q, v, F, t, a, b, c, d)

    def codegen(context, builder, signature, args):
        i64 = llvmir.IntType(64)
        f64 = llvmir.DoubleType()
        f64p = f64.as_pointer()
        fnty = llvmir.FunctionType(i64, [i64.as_pointer(), i64, f64p, i64, f64p, f64p, f64p, i64,
                                         f64, i64, i64, i64, i64])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        call_args = []
        for k in (1, 2):
            arr = context.make_array(signature.args[k])(context, builder, args[k])
            call_args += [arr.data, arr.nitems]
        for k in (3, 4, 5):
            call_args.append(context.make_array(signature.args[k])(context, builder, args[k]).data)
        call_args.append(context.make_array(signature.args[5])(context, builder, args[5]).nitems)
        call_args.append(context.cast(builder, args[6], signature.args[6], types.float64))
        for k in (7, 8, 9, 10):
            call_args.append(context.cast(builder, args[k], signature.args[k], types.int64))
        return builder.call(fn, call_args)

    return sig, codegen


#: ``call_part(addr, iw, fw, q, v, F, t, a, b, c, d)``: the C block at ``addr`` (:mod:`.parts`)
#: on these arrays (contiguous int64 iw, float64 fw, q, v, F) and four integer arguments
call_part: Any = intrinsic(_call_part)
