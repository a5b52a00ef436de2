"""numba's typing of a call, remembered for the argument types it has seen.

While numba types a kernel, every call of a built-in function or operator (`a * b`, `math.sqrt(x)`,
`min(i, j)`, an `@overload`ed helper of the core) is resolved by `BaseFunction.get_call_type`, which
tries the function's templates one after the other until one gives a signature, formatting a message
for each that fails. numba keeps no record of the answer, so `float64 * float64` is resolved again at
each of the thousands of call sites of the core: the serial kernel variant resolves 6,064 calls while
it compiles, 5,722 of them a (function, argument types) pair resolved before; all eight variants the
test suite compiles, 24,323 and 23,644. `install` makes `get_call_type` remember each successful
resolution and answer a repeated one from memory.

Why the answer can be reused: a function type is numba's interned object for the function *and its
templates* (a new `@overload` of the same function makes another one), argument types are interned
values (literal values are part of literal types), and the typing context and target are part of the
key, so a pair resolved once resolves to the same signature every time; the first resolution has
already stored, in the function type, the implementation that lowering looks up for that signature.
Failures are not remembered (each raises as before). Measured (Dec 2026, numba 0.68.1): the machine
code of all 96 functions of the eight variants is the same instruction for instruction with and
without the memo (only the version counters numba puts in symbol names differ), and a cold compile of
the serial variant takes 38.4 G instructions instead of 49.2 G (callgrind, the import subtracted: -22%).

`SIMSHEAR_NUMBA_TYPE_MEMO=0` leaves numba's own resolution in place (for comparison or in doubt).
"""

from __future__ import annotations

import os

from numba.core.types import functions as _functions

try:  # numba internals (0.68.1, measured here, has both); without them numba types as it always did
    from numba.core.target_extension import get_local_target
except ImportError:  # pragma: no cover - another numba
    get_local_target = None

#: numba's own resolution, kept for the misses and for `uninstall`
NUMBAS_OWN = getattr(_functions.BaseFunction, "get_call_type", None)

#: (function type, typing context, target, argument types, keyword types) -> signature
_memo: dict[tuple, object] = {}
#: calls resolved through the memo and, of those, answered from it (the tests read them)
stats = {"calls": 0, "remembered": 0}


def _get_call_type(self, context, args, kws):
    try:
        key = (self, context, get_local_target(context), tuple(args), tuple(sorted(kws.items())))
        sig = _memo.get(key)
    except TypeError:  # an argument type that cannot be hashed: numba's own way, unremembered
        return NUMBAS_OWN(self, context, args, kws)
    stats["calls"] += 1
    if sig is not None:
        stats["remembered"] += 1
        return sig
    sig = NUMBAS_OWN(self, context, args, kws)
    if sig is not None:
        _memo[key] = sig
    return sig


def install() -> bool:
    """Remember numba's resolutions of calls from now on (unless SIMSHEAR_NUMBA_TYPE_MEMO=0, or a numba
    without the internals it wraps); idempotent. Returns whether the memo is in place."""
    if (
        os.environ.get("SIMSHEAR_NUMBA_TYPE_MEMO", "1") == "0"
        or NUMBAS_OWN is None
        or get_local_target is None
    ):
        return False
    _functions.BaseFunction.get_call_type = _get_call_type
    return True


def uninstall() -> None:
    """numba's own resolution again, the memo emptied."""
    _functions.BaseFunction.get_call_type = NUMBAS_OWN
    _memo.clear()
