"""Scratch arrays on the stack for the per-tick kernels (numba): ``scratch(n)`` is an
uninitialised float64 array of ``n`` entries, as ``np.empty(n)`` but without the heap.

A kernel's small temporaries (a 3 x 3 rotation, a 6 x 7 Jacobian) cost a ``malloc`` and a
``free`` each as ``np.empty``, and those calls, about fifty a control tick, slow the
plant's own step beside them (docs/performance.md). Views of one scratch vector passed in
by the caller avoid the heap but are slower still: the compiler can no longer tell the
temporaries from each other or from the outputs. A stack array is both: no allocator, and
an object of its own to the compiler.

A scratch array lives until the function that made it returns: it must never be returned
or stored (a kernel's outputs are caller-owned arrays, as everywhere in the kernels). Its
size is known only at run time, so each call site is a dynamic ``alloca``, released when the
function returns, not at the end of a loop pass: keep ``scratch`` out of long compiled loops
(a kernel called from Python once a tick, with loops over the two arms at most, is fine).
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array


@intrinsic
def scratch(typingctx, n):
    """``scratch(n)``: n float64 entries on the calling function's stack (1-D, C order)."""
    if not isinstance(n, types.Integer):
        return None
    array_type = types.Array(types.float64, 1, "C")

    def codegen(context, builder, signature, args):
        size = context.cast(builder, args[0], signature.args[0], types.intp)
        data = builder.alloca(context.get_value_type(types.float64), size=size)
        array = make_array(array_type)(context, builder)
        itemsize = context.get_constant(types.intp, 8)
        populate_array(array, data=data, shape=cgutils.pack_array(builder, [size]),
                       strides=cgutils.pack_array(builder, [itemsize]), itemsize=itemsize,
                       meminfo=None)
        return array._getvalue()

    return array_type(n), codegen
