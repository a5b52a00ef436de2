"""The tiny run's results pinned bit for bit on any x86-64 machine: every series, frame and contact list
of configs/tiny.yaml (threads 1) has a stored SHA-256 (tests/data/tiny_digest.json), made by a run in a
subprocess that computes the same on every x86-64 CPU (`portable_environment`):

- numba compiles for the generic x86-64 CPU (NUMBA_CPU_NAME=generic: SSE2, no fused multiply-add, the
  same vector width everywhere), into a cache of its own (compiled code for the host is never mixed in);
- numpy's ufuncs take their baseline loops (NPY_DISABLE_CPU_FEATURES: every dispatched target this CPU
  has, AVX2 and AVX-512 among them), OpenBLAS its Prescott kernels on one thread (OPENBLAS_CORETYPE,
  OPENBLAS_NUM_THREADS) and glibc's libm its SSE2 variants of sin, cos, exp (GLIBC_TUNABLES hwcaps).

Each of the four moves some bits of the tiny run on this machine (an Intel Xeon "rocketlake", AVX-512):
the host-compiled run differs from the generic one in 131 of its 134 datasets; numpy's AVX-512 loops,
OpenBLAS's kernels and libm's FMA variants each change a few observables at round-off (the fabric, stress
and strain-rate series, 3e-16 to 1e-14 relative) while leaving the trajectory alone. With all four
pinned, the code that runs is chosen by none of the CPU's features above x86-64-v2 (numpy's own
baseline), so the digest holds on any machine CI runs on with the same numba, llvmlite and numpy; with
other versions the test is skipped with the reason, not loosened (a new LLVM may schedule the same sums
differently).

It fails when one operation of a law changes: rounding the linear law's Coulomb limit one unit in the
last place higher (`flim = p.mu * (fn_el * (1.0 + 2.0**-52))` in simshear/core/laws/linear.py) made 131
of the 134 datasets differ (tried once on the core branch, Dec 2026, then reverted). Reassociating the
tangential increment `(kt * k.dt) * k.vt` into `kt * (k.dt * k.vt)` moved no bit: with fastmath's
`reassoc` LLVM is free to evaluate both alike, and does (the comment in linear.py says so).

Cost: about 4 s (the run) with the generic kernels in the cache, about 9 s in all when it compiles them
(the cache empty: a fresh clone, CI; 12 to 23 s before numba's typing was remembered); the cache is
kept in pytest's cache folder (.pytest_cache/d/numba-generic), numba keys its entries by CPU name and
features, and `simshear.core.cache` empties it when the core's sources change.

A change meant to move a bit (a new default, a reordered sum) re-pins the file with

    python tests/test_digest.py

and says why in the commit message.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from simshear.io.hdf5 import results_digest

ROOT = Path(__file__).resolve().parents[1]
PINNED = ROOT / "tests" / "data" / "tiny_digest.json"
CONFIG = ROOT / "configs" / "tiny.yaml"

#: glibc's names (2.26 to 2.32: *_Usable; 2.33 on: the bare name) of the features its libm variants are
#: chosen by; unknown names are ignored
_GLIBC_HWCAPS = ",".join(
    f"-{f}{s}" for f in ("AVX512F", "AVX2", "FMA", "FMA4", "AVX") for s in ("", "_Usable")
)


def _versions() -> dict[str, str]:
    import llvmlite
    import numba
    import numpy

    return {
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "numpy": numpy.__version__,
        "machine": platform.machine(),
    }


def portable_environment(cache_dir: Path) -> dict[str, str]:
    """The environment of a run that computes the same bits on every x86-64 CPU (module docstring),
    with numba's cache in `cache_dir`."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    env = dict(os.environ)
    env.update(
        NUMBA_CPU_NAME="generic",
        NUMBA_CPU_FEATURES="",
        NUMBA_CACHE_DIR=str(cache_dir),
        # only targets this CPU has: numpy warns about the others
        NPY_DISABLE_CPU_FEATURES=" ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f)),
        OPENBLAS_CORETYPE="Prescott",
        OPENBLAS_NUM_THREADS="1",
        GLIBC_TUNABLES=f"glibc.cpu.hwcaps={_GLIBC_HWCAPS}",
    )
    return env


def run_portable(out: Path, cache_dir: Path) -> dict[str, str]:
    """Run configs/tiny.yaml to `out` in the portable environment; its results' digest."""
    r = subprocess.run(
        [sys.executable, "-m", "simshear", "run", str(CONFIG), "-o", str(out), "--quiet", "--overwrite"],
        env=portable_environment(cache_dir),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return results_digest(out)


@pytest.fixture
def generic_cache(request, tmp_path) -> Path:
    cache = getattr(request.config, "cache", None)
    return Path(cache.mkdir("numba-generic")) if cache is not None else tmp_path / "numba"


def test_tiny_run_is_bit_identical_to_the_pinned_digest_on_any_x86_64(generic_cache, tmp_path):
    pinned = json.loads(PINNED.read_text())
    env = _versions()
    if env["machine"] not in ("x86_64", "AMD64"):
        pytest.skip(f"the digest is pinned for x86-64; this machine is {env['machine']}")
    if env != pinned["environment"]:
        pytest.skip(f"digest pinned with {pinned['environment']}, this environment has {env}")
    got = run_portable(tmp_path / "tiny.h5", generic_cache)
    differ = sorted(k for k in pinned["datasets"] if k != "all" and got.get(k) != pinned["datasets"][k])
    extra = sorted(set(got) - set(pinned["datasets"]))
    assert not differ and not extra, f"changed: {differ}; new datasets: {extra}"
    assert got["all"] == pinned["datasets"]["all"]


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        digest = run_portable(Path(tmp) / "tiny.h5", ROOT / ".pytest_cache" / "d" / "numba-generic")
    PINNED.parent.mkdir(exist_ok=True)
    PINNED.write_text(json.dumps({"environment": _versions(), "datasets": digest}, indent=1) + "\n")
    print(f"wrote {PINNED}")
