"""The tiny run's results pinned bit for bit: every series, frame and contact list of configs/tiny.yaml
(threads 1) has a stored SHA-256 (tests/data/tiny_digest.json). A change of the kernels, the scenes or
the observables that alters any bit fails here. If the change is meant to (a new contact law default, a
reordered sum), regenerate the file with

    python tests/test_digest.py RUN.h5          # RUN.h5 from: simshear run configs/tiny.yaml -o RUN.h5

and say why in the commit message. The digest holds for the numba, llvmlite and numpy versions and the
CPU it was made with (numba compiles for the host CPU, where fused multiply-adds may differ): elsewhere
the test is skipped with the reason, not loosened.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from simshear.io.hdf5 import results_digest

PINNED = Path(__file__).resolve().parent / "data" / "tiny_digest.json"


def _environment() -> dict[str, str]:
    import llvmlite
    import llvmlite.binding
    import numba
    import numpy

    return {
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "numpy": numpy.__version__,
        "cpu": llvmlite.binding.get_host_cpu_name(),
    }


def test_tiny_run_is_bit_identical_to_the_pinned_digest(tiny_run):
    pinned = json.loads(PINNED.read_text())
    env = _environment()
    if env != pinned["environment"]:
        pytest.skip(f"digest pinned on {pinned['environment']}, this machine has {env}")
    got = results_digest(tiny_run)
    differ = sorted(k for k in pinned["datasets"] if k != "all" and got.get(k) != pinned["datasets"][k])
    extra = sorted(set(got) - set(pinned["datasets"]))
    assert not differ and not extra, f"changed: {differ}; new datasets: {extra}"
    assert got["all"] == pinned["datasets"]["all"]


if __name__ == "__main__":
    PINNED.parent.mkdir(exist_ok=True)
    PINNED.write_text(
        json.dumps({"environment": _environment(), "datasets": results_digest(sys.argv[1])}, indent=1) + "\n"
    )
    print(f"wrote {PINNED}")
