"""numba's typing of calls, remembered (`simshear.core.type_memo`): the same machine code, and a new
overload of a function is seen.

The module's claim is that a remembered resolution changes nothing but compile time. The reference
for "nothing" is numba's own resolution: a kernel with the kinds of calls the core makes (operators on
floats and integers, `math` functions, `min`/`max` of tuples, an `@overload`ed helper, record fields,
a loop over arrays) is compiled in two fresh interpreters, with the memo and with
SIMSHEAR_NUMBA_TYPE_MEMO=0, and its instructions compared one by one (symbol names carry numba's
version counters, which differ when fewer templates are tried; they are normalised away). The core's
own kernels were compared the same way when the memo was written (96 functions of eight variants,
35,553 instructions, all identical: the module docstring); a test of that would compile them twice
(42 s of CPU without the memo and 31 s with it), so the tests here use a kernel of their own and the digest test (tests/test_digest.py)
guards the core's results bit for bit.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap

import numba
import pytest
from conftest import ROOT

KERNEL = textwrap.dedent(
    """
    import json, math, sys
    import numpy as np
    import numba
    from numba.extending import overload
    import simshear.engine  # installs the memo (unless SIMSHEAR_NUMBA_TYPE_MEMO=0)
    from simshear.core import type_memo

    def clamp(x, lo, hi):
        pass

    @overload(clamp)
    def _ol_clamp(x, lo, hi):
        return lambda x, lo, hi: min(max(x, lo), hi)

    REC = np.dtype([("k", np.float64), ("mu", np.float64)])

    @numba.njit(cache=False)
    def kernel(x, v, p, out):
        n = x.shape[0]
        acc = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                dx = x[j, 0] - x[i, 0]
                dy = x[j, 1] - x[i, 1]
                d = math.sqrt(dx * dx + dy * dy)
                ov = clamp(1.0 - d, 0.0, 0.5)
                fn = p[0].k * ov + 0.5 * (v[j] - v[i]) * ov
                ft = min(abs(fn) * p[0].mu, abs(v[j] * v[i]))
                out[i] += fn * dx / max(d, 1e-12) - ft
                out[j] -= fn * dy / max(d, 1e-12) + ft
                acc += max((fn, ft)) + min((i, j)) * 1e-9
        return acc

    x = np.random.default_rng(1).random((40, 2))
    v = np.linspace(-1.0, 1.0, 40)
    p = np.zeros(1, REC); p[0]["k"] = 1e3; p[0]["mu"] = 0.4
    out = np.zeros(40)
    acc = kernel(x, v, p, out)
    (sig,) = kernel.signatures
    asm = kernel.inspect_asm(sig)
    print(json.dumps({"asm": asm, "acc": acc, "out": out.tolist(), "stats": type_memo.stats,
                      "installed": numba.core.types.functions.BaseFunction.get_call_type
                                   is not type_memo.NUMBAS_OWN}))
    """
)


def _compile(memo: bool) -> dict:
    env = dict(os.environ, SIMSHEAR_NUMBA_TYPE_MEMO="1" if memo else "0")
    r = subprocess.run(
        [sys.executable, "-c", KERNEL], capture_output=True, text=True, timeout=300, cwd=ROOT, env=env
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


def _instructions(asm: str) -> list[str]:
    """The instruction lines of an assembly listing (no directives, no labels), with the version
    counters and ABI tags of numba's mangled names and the addresses in generated names removed."""

    def unversioned(sym: str) -> str:
        sym = re.sub(r"B\d+v\d+", "V*", sym)
        while (m := re.search(r"V\*B(\d+)", sym)) is not None:  # an ABI tag: B<length><tag>
            sym = sym[: m.start()] + "V#" + sym[m.end() + int(m.group(1)) :]
        return sym

    asm = re.sub(r"0x[0-9a-f]{8,}", "0xADDR", asm)
    asm = re.sub(r"[\w.$]*_ZN\w+", lambda m: unversioned(m.group(0)), asm)
    return [line for line in asm.splitlines() if line.startswith("\t") and not line.startswith("\t.")]


def test_the_remembered_typing_compiles_the_same_instructions():
    own, memo = _compile(memo=False), _compile(memo=True)
    assert not own["installed"] and own["stats"]["calls"] == 0
    assert memo["installed"]
    # the kernel's repeated operators were answered from memory (measured: 122 of 151)
    assert memo["stats"]["remembered"] > memo["stats"]["calls"] / 2 > 20, memo["stats"]
    a, b = _instructions(own["asm"]), _instructions(memo["asm"])
    assert len(a) > 200  # a real listing (measured: 329)
    assert a == b
    assert memo["acc"] == own["acc"] and memo["out"] == own["out"]  # and so the same numbers, bit for bit


def test_a_later_overload_of_a_function_is_seen():
    """A function type is the function and its templates: once a call is remembered, an overload added
    for other argument types is still found (a new function type, not a stale memory)."""
    from numba.core.errors import TypingError
    from numba.extending import overload

    import simshear.engine  # noqa: F401 (installs the memo)
    from simshear.core import type_memo

    if numba.core.types.functions.BaseFunction.get_call_type is type_memo.NUMBAS_OWN:
        pytest.skip("SIMSHEAR_NUMBA_TYPE_MEMO=0")

    def twice(x):
        pass

    @overload(twice)
    def _ints(x):
        if isinstance(x, numba.types.Integer):
            return lambda x: 2 * x

    @numba.njit
    def use_int(x):
        return twice(x) + twice(x + 1)

    assert use_int(3) == 14
    with pytest.raises(TypingError):
        numba.njit(lambda x: twice(x))(1.5)

    @overload(twice)
    def _floats(x):
        if isinstance(x, numba.types.Float):
            return lambda x: x + x

    assert numba.njit(lambda x: twice(x) - twice(x / 2))(1.5) == pytest.approx(1.5)
    assert numba.njit(lambda x: twice(x))(5) == 10  # the first overload, as before
