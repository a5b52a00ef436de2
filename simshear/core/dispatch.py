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

The bundles by reference (`Ref`, `by_reference`, `bundle`): a call that passes the bundles by value
passes their ~70 arrays, each a struct of 7 to 9 words, and numba compiles code for each at both ends.
Where that is dear, a call passes one pointer instead: to an int64 array that holds the arrays' structs
as numba lays them out in memory, made once in Python for the same arrays; the kernel loads the bundles
it needs from it (`bundle(ref, WORK)`). Python calls the loops so (their CPython wrapper would otherwise
unbox every array: 0.4 s of compile), the parallel loop's region passes it to its threads (1.4 s of
compile with the bundles, 0.2 s with one pointer), the chunk and the sweeps take it, and the kernels
that do not evaluate contacts take its state part (`state`: the same pointer, typed without the law).
"""

from __future__ import annotations

import gc
import weakref
from contextlib import contextmanager

import numpy as np
from llvmlite import ir
from numba import typeof, types
from numba.core import cgutils
from numba.core.datamodel import models
from numba.core.ir_utils import _add_alias, alias_func_extensions
from numba.extending import NativeValue, intrinsic, register_model, typeof_impl, unbox

#: slots of `work.kern` (the kernel each loop calls; see `simshear.core.loop`): the sweeps, the step's
#: close, the list rebuild, the parallel step's deferred rows, and the rebuild's two heavy parts (its
#: rows and its wall candidates with the copy back), which the serial and the parallel rebuild share
K_WALL, K_PAIR, K_CLOSE, K_REBUILD, K_DEFER, K_ROWS, K_FINISH, K_CHUNK = range(8)
NKERN = 8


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


# --------------------------------------------------------------------------------------------------
# The bundles by reference: one pointer in place of their ~70 arrays


class BundleRef(types.Type):
    """numba's type of a `Ref`: the bundles (a tuple of named tuples of arrays, `bundles` their numba type)
    passed as one pointer to their array structs in memory. What it saves, measured on the 2-core
    machine: a jitted function that Python calls with the six bundles and the records compiles a CPython
    wrapper unboxing each of their 72 arrays (0.4 s of the step loop's compile), and a parallel region
    that uses them passes every array to its threads (1.4 s to compile, against 0.2 s for one pointer)."""

    def __init__(self, bundles: types.BaseTuple):
        self.bundles = bundles
        super().__init__(name=f"BundleRef({bundles})")


@register_model(BundleRef)
class _RefModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, ir.IntType(8).as_pointer())


class Ref:
    """The bundles `bundles` by reference (`by_reference`): `words`, an int64 array holding each of their
    arrays as numba lays an array out in memory (meminfo, parent, size, itemsize, data pointer, shape,
    strides; the first two null, as nothing is reference-counted in the core), bundle after bundle, and
    `address` its data pointer. It keeps the arrays alive while it is held (a call holds it);
    `bundle` reads them back inside a kernel."""

    __slots__ = ("bundles", "words", "address", "numba_type")

    def __init__(self, bundles: tuple, words: np.ndarray | None = None, numba_type: BundleRef | None = None):
        self.bundles = bundles
        self.words = np.concatenate([_words(b) for b in bundles]) if words is None else words
        self.address = self.words.ctypes.data
        if numba_type is None:
            key = tuple(_type_key(x) for x in bundles)
            numba_type = _REF_TYPES.get(key)
            if numba_type is None:  # numba.typeof of the bundles costs ~2 ms; the key ~50x less (`_type_key`)
                numba_type = _REF_TYPES[key] = BundleRef(typeof(bundles))
        self.numba_type = numba_type


class _Seen:
    """What was made for some arrays, found again by their identity while they live: the arrays are held
    weakly (an id is valid only while its array lives; the cache must not keep, say, the contact
    evaluation's records of a large system alive), at most `size` entries, the oldest dropped."""

    def __init__(self, size: int):
        self.size = size
        self._d: dict[tuple, tuple] = {}

    def get(self, arrays: list):
        hit = self._d.get(tuple(map(id, arrays)))
        if hit is None or not all(w() is a for w, a in zip(hit[0], arrays, strict=True)):
            return None
        return hit[1]

    def put(self, arrays: list, value) -> None:
        if len(self._d) >= self.size:
            del self._d[next(iter(self._d))]
        self._d[tuple(map(id, arrays))] = ([weakref.ref(a) for a in arrays], value)


def _words(bundle) -> np.ndarray:
    """One bundle's part of a `Ref`'s words, made once for the same arrays (the contact evaluation's new
    records are then the only part made again: ~15 us)."""
    arrays = list(bundle)
    out = _WORDS.get(arrays)
    if out is not None:
        return out
    words = []
    for a in arrays:
        if not isinstance(a, np.ndarray):
            raise TypeError(f"a bundle by reference holds arrays only, not {type(a).__name__}")
        words += (0, 0, a.size, a.itemsize, a.ctypes.data, *a.shape, *a.strides)
    out = np.array(words, dtype=np.int64)
    _WORDS.put(arrays, out)
    return out


_WORDS = _Seen(64)

#: the numba type of a Ref by the `_type_key`s of its bundles
_REF_TYPES: dict[tuple, BundleRef] = {}


@typeof_impl.register(Ref)
def _typeof_ref(val, c):  # noqa: ARG001
    return val.numba_type


@unbox(BundleRef)
def _unbox_ref(typ, obj, c):  # noqa: ARG001
    addr = c.pyapi.object_getattr_string(obj, "address")
    ptr = c.pyapi.long_as_voidptr(addr)
    c.pyapi.decref(addr)
    return NativeValue(ptr, is_error=c.pyapi.c_api_error())


#: the place of each bundle in a `Ref` (the order the Engine makes them in: b, h, bnd, work, clk, law, rec);
#: the first NSTATE, the state, do not depend on the contact law (`state`)
BODIES, LISTS, BOUNDARY, WORK, CLOCK, LAW, RECORDS = range(7)
NSTATE = 5


@intrinsic
def bundle(typingctx, ref, k):  # noqa: ARG001 (numba's intrinsic signature)
    """bundle(ref, k) -> bundle k (a constant: BODIES ... RECORDS) of the `Ref` ref, each array loaded from
    its place in the words. One bundle per call, one per line in a kernel: numba's dead-code elimination
    keeps a write into an array only if it knows the array may be the caller's (an argument, or reached
    from one by attribute or index), which `_alias` tells it of this call's result; unpacking the result
    of one call into several names (`a, b = ...`) would hide that again (numba issue class: its alias
    analysis does not follow a tuple's unpacking, and the writes of a kernel's last lines were dropped)."""
    if not isinstance(ref, BundleRef) or not isinstance(k, types.IntegerLiteral):
        return None
    at = k.literal_value
    bt = ref.bundles.types[at]

    def codegen(context, builder, signature, args):  # noqa: ARG001
        base = builder.bitcast(args[0], context.get_data_type(ref.bundles).as_pointer())
        arrays = [
            context.data_model_manager[t].load_from_data_pointer(
                builder, cgutils.gep_inbounds(builder, base, 0, at, j)
            )
            for j, t in enumerate(bt.types)
        ]
        return context.make_tuple(builder, bt, arrays)

    return bt(ref, k), codegen


@intrinsic
def state(typingctx, ref):  # noqa: ARG001 (numba's intrinsic signature)
    """state(ref) -> the `Ref` of the first NSTATE bundles of ref (b, h, bnd, work, clk), the same pointer:
    for the kernels that do not evaluate contacts (the rebuild, the step's close), which so compile once
    for every contact law."""
    if not isinstance(ref, BundleRef):
        return None
    out = BundleRef(types.Tuple(ref.bundles.types[:NSTATE]))

    def codegen(context, builder, signature, args):  # noqa: ARG001
        return args[0]

    return out(ref), codegen


def _alias(lhs, args, alias_map, arg_aliases):
    """numba's alias analysis of `bundle(ref, k)`: the bundle is reached from the argument ref."""
    _add_alias(lhs, args[0].name, alias_map, arg_aliases)


alias_func_extensions[("bundle", __name__)] = _alias
alias_func_extensions[("state", __name__)] = _alias


#: the words and type of the last few `Ref`s made, by the identity of their arrays
_REFS = _Seen(8)


def by_reference(bundles: tuple) -> Ref:
    """The `Ref` of these bundles; its words are made once for the same arrays (about 0.1 ms for the step
    loop's 72), then found by their identity (a few microseconds)."""
    arrays = [a for bundle in bundles for a in bundle]
    hit = _REFS.get(arrays)
    if hit is not None:
        return Ref(bundles, *hit)
    r = Ref(bundles)
    _REFS.put(arrays, (r.words, r.numba_type))
    return r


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
        """(NKERN,) int64 addresses for the bundles (b, h, bnd, work, clk, law, rec)."""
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
