"""A cache-prefetch hint for compiled kernels (``llvm.prefetch``).

The full-MDP simulation (``mothfit.evaluate.simulation``) reads one row of a 2 GB table per agent-step at
an address known a step ahead; a random read from main memory costs far more than the step's
arithmetic. :func:`prefetch` asks the processor to start fetching that row while other
agents are stepped, and changes no result: it is a hint, never a read, and an address past
the end of the array is harmless.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["prefetch"]


def _pointer_type() -> tuple[ir.Type, str]:
    """The pointer type and intrinsic name of this LLVM: opaque ``ptr`` or typed ``i8*``."""
    try:
        return ir.PointerType(), "llvm.prefetch.p0"
    except TypeError:  # llvmlite with typed pointers only
        return ir.IntType(8).as_pointer(), "llvm.prefetch.p0i8"


@intrinsic
def prefetch(typingctx, arr, index):
    """Hint that ``arr.flat[index]`` will be read soon (read access, keep in all cache levels).

    Parameters
    ----------
    arr : C-contiguous array
    index : int
        Flat index into ``arr``.
    """
    sig = types.void(arr, index)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr_type, name = _pointer_type()
        ptr = builder.bitcast(builder.gep(ary.data, [args[1]]), ptr_type)
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [ptr_type, i32, i32, i32]), name)
        builder.call(fn, [ptr, i32(0), i32(3), i32(1)])  # read, high locality, data cache
        return context.get_dummy_value()

    return sig, codegen
