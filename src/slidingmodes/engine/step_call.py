"""The step kernel's C function called on three arrays and four addresses (the Python entry of
:func:`.kernels.step_entry`): numba's dispatch unboxes every array argument at every call
(about 45 ns each here), so the program and workspace, which a :class:`~.step.FastStep` owns for
the whole run, are passed as their addresses and sizes, taken once.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir as llvmir
from numba import types
from numba.extending import intrinsic


def _call_step_at(typingctx, addr, t, q, v, F, aiw, niw, afw, nfw):  # pragma: no cover - compiled
    """``int64 f(t, q*, v*, F*, nF, iw*, niw, fw*, nfw)`` at ``addr`` with the arrays q, v, F and
    the program and workspace given by address (int64) and size."""
    ints = (addr, aiw, niw, afw, nfw)
    if not all(isinstance(x, types.Integer) for x in ints):
        return None
    sig = types.int64(addr, t, q, v, F, aiw, niw, afw, nfw)

    def codegen(context, builder, signature, args):
        i64 = llvmir.IntType(64)
        f64p = llvmir.DoubleType().as_pointer()
        fnty = llvmir.FunctionType(i64, [llvmir.DoubleType(), f64p, f64p, f64p, i64,
                                         i64.as_pointer(), i64, f64p, i64])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        call_args = [context.cast(builder, args[1], signature.args[1], types.float64)]
        for k in (2, 3, 4):
            call_args.append(context.make_array(signature.args[k])(context, builder, args[k]).data)
        call_args.append(context.make_array(signature.args[4])(context, builder, args[4]).nitems)
        call_args += [builder.inttoptr(args[5], i64.as_pointer()), args[6],
                      builder.inttoptr(args[7], f64p), args[8]]
        return builder.call(fn, call_args)

    return sig, codegen


#: ``call_step_at(addr, t, q, v, F, aiw, niw, afw, nfw)``: the C step kernel at ``addr`` on the
#: contiguous float64 q, v, F and the program (int64) and workspace (float64) at these addresses
call_step_at: Any = intrinsic(_call_step_at)
