"""NumPy's own inner loop of a float64 ufunc of one argument, called from a kernel.

A kernel's ``np.tanh`` is the C library's ``tanh``, a few ulps off NumPy's own loop (SIMD code of
its own), and a table with friction would move by it. So the plant torques' kernels called
NumPy's ``tanh`` back in Python (numba's ``objmode``): about 3 us a call, 9 calls a control
period. :func:`call_loop` calls the loop NumPy itself runs instead, by its address in the
ufunc's table of loops (``PyUFuncObject.functions``, a field of NumPy's C API since 1.0), and no
Python runs inside the kernel (the test family's period of 16 arms: 102 -> 63 us, docs/speed.md).

:func:`loop_of` checks the address before a kernel gets it: the ufunc's struct reads as a ufunc
of one argument with the ``ntypes`` loops Python sees, the loop's extra data is NULL (the loops
this module calls take none), and the loop gives the ufunc's own bits on a probe of arguments
(signed zeros, infinities, NaN, tiny to huge values, every length from 1 to 70 and two longer
ones). Otherwise it gives 0, and the kernels fall back to ``objmode``: the same bits, slower.
"""

from __future__ import annotations

import ctypes
import functools
import sys

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from crobot_gym.model._jit import kernel

#: Byte offsets in CPython's ``PyUFuncObject`` on a 64-bit release build: ``PyObject_HEAD`` (16 bytes),
#: then ``int nin, nout, nargs, identity``, ``functions`` and ``data`` (pointers), ``int ntypes``.
_NIN, _NOUT, _FUNCTIONS, _DATA, _NTYPES = 16, 20, 32, 40, 48


@functools.cache
def loop_of(ufunc: np.ufunc, signature: str = "d->d") -> int:
    """The address of ``ufunc``'s inner loop for ``signature`` (float64 to float64), checked to
    give ``ufunc``'s bits on a probe, or 0 where it cannot be had or checked (the caller then
    calls ``ufunc`` itself)."""
    if sys.maxsize != 2**63 - 1 or sys.implementation.name != "cpython" or signature not in ufunc.types:
        return 0
    if hasattr(sys, "gettotalrefcount"):  # a debug build of CPython: a longer PyObject_HEAD, other offsets
        return 0
    base = id(ufunc)

    def read_int(offset: int) -> int:
        return ctypes.c_int.from_address(base + offset).value

    def read_ptr(address: int) -> int:
        return ctypes.c_void_p.from_address(address).value or 0

    if (read_int(_NIN), read_int(_NOUT), read_int(_NTYPES)) != (ufunc.nin, ufunc.nout, ufunc.ntypes) or ufunc.nin != 1:
        return 0
    i = ufunc.types.index(signature)
    functions, data = read_ptr(base + _FUNCTIONS), read_ptr(base + _DATA)
    if not functions or (data and read_ptr(data + 8 * i)):
        return 0
    address = read_ptr(functions + 8 * i)
    return address if address and _gives_the_ufuncs_bits(ufunc, address) else 0


def _gives_the_ufuncs_bits(ufunc: np.ufunc, address: int) -> bool:
    rng = np.random.default_rng(0)
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, 1e-300, 1e300, -1e300, 19.0, -19.0, 0.5])
    for n in [*range(1, 71), 257, 4099]:
        x = np.concatenate([special, *(rng.normal(0.0, s, n) for s in (1e-8, 0.3, 3.0, 40.0))])[-4 * n:]
        out = np.empty_like(x)
        _probe(address, x, out)
        if out.tobytes() != ufunc(x).tobytes():
            return False
    return True


@intrinsic
def call_loop(typingctx, address, x, out):
    """``out[...] = f(x)`` elementwise by the inner loop at ``address`` (:func:`loop_of`): ``x`` and
    ``out`` C-contiguous float64 arrays of one size, the loop called once on all of them as NumPy
    calls it on a contiguous array (its argument pointers, the length and the strides on the
    stack: nothing is allocated)."""
    if not all(isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C" for a in (x, out)):
        return None

    def codegen(context, builder, signature, args):
        xa = context.make_array(signature.args[1])(context, builder, args[1])
        oa = context.make_array(signature.args[2])(context, builder, args[2])
        i8p, i64 = ir.IntType(8).as_pointer(), ir.IntType(64)
        argv = cgutils.alloca_once(builder, i8p, size=2)
        builder.store(builder.bitcast(xa.data, i8p), argv)
        builder.store(builder.bitcast(oa.data, i8p), builder.gep(argv, [ir.Constant(i64, 1)]))
        dims = cgutils.alloca_once(builder, i64, size=1)
        builder.store(xa.nitems, dims)
        steps = cgutils.alloca_once(builder, i64, size=2)
        for j in range(2):
            builder.store(ir.Constant(i64, 8), builder.gep(steps, [ir.Constant(i64, j)]))
        fnty = ir.FunctionType(ir.VoidType(), [i8p.as_pointer(), i64.as_pointer(), i64.as_pointer(), i8p])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [argv, dims, steps, ir.Constant(i8p, None)])
        return context.get_dummy_value()

    return types.void(types.uint64, x, out), codegen


@kernel
def _probe_kernel(address, x, out):
    call_loop(address, x, out)


def _probe(address: int, x: np.ndarray, out: np.ndarray) -> None:
    _probe_kernel(np.uint64(address), x, out)
