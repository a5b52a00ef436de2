"""Compare the results of run files bit for bit: the SHA-256 of every result dataset.

    python scripts/run_digest.py A.h5              # one digest per dataset and "all"
    python scripts/run_digest.py A.h5 B.h5         # the datasets that differ, with the largest
                                                   # relative difference of each (exit 1 if any)

Used to show that a refactoring of the kernels or the scenes kept every series, frame and contact
list identical (issue 11), or by how much they moved where the order of operations changed.
"""

from __future__ import annotations

import sys

import h5py
import numpy as np

from simshear.io.hdf5 import results_digest


def _max_rel(a: np.ndarray, b: np.ndarray) -> float:
    if a.shape != b.shape:
        return float("inf")
    if a.dtype.kind not in "fc":
        return float(np.count_nonzero(a != b))
    scale = np.maximum(np.abs(a), np.abs(b))
    scale = np.where(scale > 0, scale, 1.0)
    return float(np.max(np.abs(a - b) / scale)) if a.size else 0.0


def main(argv: list[str]) -> int:
    if len(argv) == 1:
        for k, v in results_digest(argv[0]).items():
            print(f"{v}  {k}")
        return 0
    if len(argv) != 2:
        print(__doc__)
        return 2
    da, db = results_digest(argv[0]), results_digest(argv[1])
    differ = sorted(k for k in set(da) | set(db) if k != "all" and da.get(k) != db.get(k))
    with h5py.File(argv[0], "r") as fa, h5py.File(argv[1], "r") as fb:
        for k in differ:
            if k in fa and k in fb:
                print(f"{k}: max relative difference {_max_rel(fa[k][()], fb[k][()]):.3g}")
            else:
                print(f"{k}: only in {'A' if k in fa else 'B'}")
    print("identical" if not differ else f"{len(differ)} of {len(da) - 1} datasets differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
