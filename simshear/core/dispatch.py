"""How the step loop calls its kernels: by address, so that each kernel is compiled once.

numba compiles a jitted function that calls another by linking the callee's code into the caller's,
then optimizing and generating machine code for the whole again; with the step loop's levels (loop ->
chunk -> sweeps, loop -> rebuild -> rows) every sweep was compiled two to four times (measured on the
serial variant: 3.7 of its 5.8 s in LLVM went to callees linked into their callers). Here the loops get
their kernels' entry addresses in `work.kern` and call them with `call(addr, args)`, an intrinsic that
emits an indirect call in numba's own calling convention: each kernel is compiled once, for exactly the
argument types of the call, and a loop is a few lines.

The types must match: `Kernels.addresses` compiles each kernel for the `numba.typeof` of the very
bundles the loop is called with and returns their addresses; the loop casts literal arguments to their
plain types before the call, as numba would. A kernel returns an int64 (a status, 0 for none); it never
raises (error_model "numpy", no exceptions in the core), and an error status would be propagated.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager

import numpy as np
from numba import typeof, types
from numba.core import cgutils
from numba.extending import intrinsic

#: slots of `work.kern` (the kernel each loop calls; see `simshear.core.loop`): the sweeps, the step's
#: close, the list rebuild, the parallel step's deferred rows, and the rebuild's two heavy parts (its
#: rows and its wall candidates with the copy back), which the serial and the parallel rebuild share
K_WALL, K_PAIR, K_CLOSE, K_REBUILD, K_DEFER, K_ROWS, K_FINISH = range(7)
NKERN = 7


@intrinsic
def call(typingctx, addr, *args):  # noqa: ARG001 (numba's intrinsic signature)
    """call(addr, a, b, ...) -> int64: the numba-compiled function at native address `addr` (int64),
    compiled for the plain types of (a, b, ...)."""
    if not isinstance(addr, types.Integer):
        return None
    given = tuple(args)
    plain = tuple(types.unliteral(t) for t in given)

    def codegen(context, builder, signature, llargs):  # noqa: ARG001
        a, star = llargs
        rest = [builder.extract_value(star, k) for k in range(len(given))]
        vals = [context.cast(builder, v, t, p) for v, t, p in zip(rest, given, plain, strict=True)]
        fnty = context.call_conv.get_function_type(types.int64, plain).as_pointer()
        fptr = builder.inttoptr(a, fnty)
        status, res = context.call_conv.call_function(builder, fptr, types.int64, plain, vals)
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return res

    return types.int64(addr, types.StarArgTuple(given)), codegen


def address(kernel, args: tuple) -> int:
    """The native entry address of the jitted `kernel` compiled (or loaded from numba's cache) for the
    types of `args`, the tuple the loop will pass."""
    sig = tuple(types.int64 if isinstance(a, (int, np.integer)) else typeof(a) for a in args)
    kernel.compile(sig)
    cres = kernel.overloads[sig]
    if cres.signature.return_type != types.int64:
        raise TypeError(
            f"{kernel.py_func.__name__}: a kernel returns int64, this one {cres.signature.return_type}"
        )
    return int(cres.library.get_pointer_to_function(cres.fndesc.mangled_name))


@contextmanager
def gc_paused():
    """Python's cyclic garbage collector off while numba compiles: a compile makes about a million
    Python objects (IR, types, llvmlite values), most of them alive until it ends, and the collector
    walks all of them again at every collection of the older generations. Measured on the serial
    variant from an empty cache: 15% of the compile's CPU time (median of four interleaved rounds, 10.0
    s with the collector, 8.5 s without). What the compile leaves as garbage is collected afterwards."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class Kernels:
    """The addresses of a loop's kernels by the types of the bundles they are called with (compiled once
    per process and type; numba's cache keeps them across processes)."""

    def __init__(self, table):
        #: slot -> (kernel, function of the bundles giving its argument tuple)
        self._table = table
        self._seen: dict[tuple, np.ndarray] = {}

    def addresses(self, bundles: tuple) -> np.ndarray:
        """(NKERN,) int64 addresses for the bundles (b, h, bnd, law, work, clk)."""
        key = tuple(_type_key(x) for x in bundles)
        out = self._seen.get(key)
        if out is None:
            out = np.zeros(NKERN, dtype=np.int64)
            with gc_paused():
                for slot, (kernel, args) in self._table.items():
                    out[slot] = address(kernel, args(*bundles))
            self._seen[key] = out
        return out


def _array_key(a) -> tuple:
    """What numba's type of an array depends on: dtype, dimensions, layout, read-only, aligned."""
    if not isinstance(a, np.ndarray):
        return (typeof(a),)
    f = a.flags
    return (a.dtype, a.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)


def _type_key(x) -> tuple:
    """A key that is equal for two bundles exactly when their numba types are: `numba.typeof` of a
    bundle of tens of arrays costs about 0.6 ms, which a run that evaluates its contacts at every
    record paid several times per call (5 ms a call for the six bundles); this costs about 50x less."""
    if isinstance(x, tuple):
        return (type(x), *(_array_key(a) for a in x))
    return (type(x), _array_key(x))
