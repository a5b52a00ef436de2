"""The one place where numba compile options are set.

Every kernel in simshear.core is compiled with these options so that a change (say, turning fastmath
off to chase a numerical difference) is made once. `fastmath` is given as an explicit flag set WITHOUT
`nnan` and `ninf`: with those two LLVM may assume that no value is NaN or infinite and delete the
blow-up checks the step loop relies on. `afn` (approximate sqrt/div) is left out as well so that the
fast kernel agrees with the naive reference to round-off.
"""

from __future__ import annotations

import os

import numba

#: numba's threading layer, preferred in this order unless the user chose one (NUMBA_THREADING_LAYER or
#: NUMBA_THREADING_LAYER_PRIORITY): the step loop opens one parallel region per step, and on the 2-core
#: machines we measure on, a region costs ~2 us with OpenMP but 25-350 us with TBB (numba's default
#: first choice; it grows with the number of regions) and ~200 us with workqueue. With TBB the
#: 2-thread loop was 35x slower than the serial one at N = 467 and 1.2x faster at N = 50,000; with
#: OpenMP 1.65x faster at N = 50,000 (scripts/bench_core.py).
THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
if "NUMBA_THREADING_LAYER" not in os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = list(THREADING_LAYER_PRIORITY)

FASTMATH = frozenset({"nsz", "arcp", "contract", "reassoc"})

#: options for serial kernels; no C-callable wrapper (simshear never takes a kernel's C address: the
#: loops call kernels by their native address, `simshear.core.dispatch`), which numba would build and
#: compile for every function
JIT = {
    "cache": True,
    "nogil": True,
    "fastmath": set(FASTMATH),
    "error_model": "numpy",
    "boundscheck": False,
    "no_cfunc_wrapper": True,
}

#: options for small helpers called per particle or per contact: inlined at the numba IR level so that
#: no call (with its array structs) is left in the hot loops. Only for helpers that compute scalars (or
#: write arrays they take as plain arguments): numba's dead-code elimination, which runs in a function
#: after it inlines an overload, does not see that an array taken out of a tuple or a named tuple inside
#: an inlined helper aliases the caller's, and drops the helper's writes to it (measured: a particle
#: update written through such a tuple was lost). Helpers that write into bundles are plain JIT functions
#: (LLVM inlines them where it pays).
JIT_INLINE = dict(JIT, inline="always")

#: options for the parallel=True variants (selected by the Engine's `threads`)
JIT_PAR = dict(JIT, parallel=True)

#: options for the helpers the kernels call (plain calls, which LLVM inlines where it pays): never called
#: from Python, so no wrapper is built to unbox their arguments
JIT_HELPER = dict(JIT, no_cpython_wrapper=True)

#: options for the kernels the loops call by address (`simshear.core.dispatch`): never called from
#: Python, so numba builds no wrapper to unbox their bundles (which cost as much to compile as a sweep)
JIT_KERNEL = dict(JIT, no_cpython_wrapper=True)
JIT_KERNEL_PAR = dict(JIT_PAR, no_cpython_wrapper=True)

#: options for the kernels of every step (the sweeps, the step's close, the parallel step's deferred
#: rows, the list rebuild) and the serial loop: compiled without numba's reference counting (NRT). They
#: allocate nothing (the rebuild's cell grid is a buffer of `layout.Work`), so the only reference counts
#: they would make are an atomic increment and decrement of every array they take out of a bundle, at
#: each call: about 370 a step, 15% of a step of the 467-disk device (the measure is in
#: docs/explanation/performance.md). A kernel that allocated would not compile with these options.
JIT_STEP = dict(JIT_KERNEL, _nrt=False)
JIT_STEP_PAR = dict(JIT_KERNEL_PAR, _nrt=False)
JIT_LOOP = dict(JIT, _nrt=False)
#: the parallel loop likewise (its parallel region passes the bundles to the threads; nothing allocates)
JIT_LOOP_PAR = dict(JIT_PAR, _nrt=False)

#: options of the overloads' implementations (the sub-models' functions, the periodic cell's parts): the
#: kernels' own, so that a sub-model's arithmetic is compiled exactly as if written in the sweep
JIT_OVERLOAD = {k: v for k, v in JIT.items() if k != "cache"}
