"""The bundles by reference (`simshear.core.dispatch.Ref`, `bundle`): what a kernel reads through one pointer
is the Python side's arrays, its writes land in them (numba's dead-code elimination is told that a bundle
is the caller's), and the same arrays give the same Ref."""

from __future__ import annotations

import weakref
from collections import namedtuple

import numpy as np
import pytest
from numba import njit

from simshear.core.dispatch import BODIES, LAW, LISTS, RECORDS, Ref, bundle, by_reference
from simshear.core.layout import ENERGY, NO_CELL, Bodies, Clock, records
from simshear.engine import Engine
from simshear.state import Particles, Walls

_Work = namedtuple("_Work", "tally count")


def _bundles(n=5, seed=0):
    """Bundles of every kind of array a kernel gets: float 1D and 2D, int, bool, structured, empty, and a
    non-contiguous view (strides that are not the C ones)."""
    rng = np.random.default_rng(seed)
    wide = rng.random((n, 4))
    b = Bodies(
        *(rng.random((n, 2)) if k in (0, 1, 8) else rng.random(n) for k in range(10)), np.zeros((n, 3))
    )
    h = (rng.integers(0, 9, (n, 3)).astype(np.int32), wide[:, ::2], np.zeros(0))
    bnd = (np.zeros((1, 2)), np.zeros(1, dtype=NO_CELL))
    law = (np.zeros(2, dtype=[("kn", "f8"), ("is_normal_linear", "u1")]),)
    work = _Work(np.zeros((1, 10)), np.zeros(1, dtype=np.int64))
    clk = Clock(np.zeros(1, dtype=[("step", "i8"), ("time", "f8")]), np.zeros(1, dtype=ENERGY))
    return (b, h, bnd, work, clk, law, records(3))  # the Engine's order (dispatch.BODIES ...)


@njit
def _read(ref):
    b = bundle(ref, BODIES)
    h = bundle(ref, LISTS)
    law = bundle(ref, LAW)
    rec = bundle(ref, RECORDS)
    nbr, view = h[0], h[1]
    return (
        b.pos[3, 1], b.rad[4], b.acc.shape[1], nbr[2, 1], nbr.strides[0], view[4, 1], view.strides[1],
        h[2].shape[0], law[0].shape[0], rec.sliding.shape[0], rec.point.shape[1],
    )  # fmt: skip


def test_a_kernel_reads_the_arrays_through_the_reference():
    bs = _bundles()
    b, h = bs[BODIES], bs[LISTS]
    got = _read(Ref(bs))
    want = (
        b.pos[3, 1], b.rad[4], 3, h[0][2, 1], h[0].strides[0], h[1][4, 1], h[1].strides[1], 0, 2, 3, 2,
    )  # fmt: skip
    assert got == want


def test_the_kernels_writes_through_the_reference_land():
    """One free disk falling from rest for 100 steps: the gravity work the sweep adds up in its tally (with
    the mid-step velocities), which the step books into the energy budget, is the kinetic energy the disk
    gained, m v^2 / 2 from its velocity array (energy conservation of the leapfrog in a uniform field,
    exact up to the round-off of 100 sums: 1e-9 relative is far above it, 1.9e-15 measured, and far below
    any lost or doubled step). Without numba told that a bundle is the caller's (`dispatch._alias`), its
    dead-code elimination dropped the tally's writes at the sweep's end and the budget read 0."""
    p = Particles.from_disks(np.array([[0.0, 0.0]]), np.array([1e-3]), 2700.0)
    w = Walls.from_segments([[-0.01, -0.05]], [[0.01, -0.05]])
    e = Engine(p, w, kn_pp=1e6, ks_pp=5e5, mu_pp=0.5, alpha=0.0, gravity=(0.0, -9.81))
    e.run(100)
    m = e.particles.mass[0]
    v = e.particles.vel[0]
    assert v[1] < 0
    assert e.energy()["gravity_work"] == pytest.approx(0.5 * m * (v @ v), rel=1e-9)
    assert e.step == 100


def test_the_same_arrays_give_the_same_words_and_the_cache_keeps_no_array_alive():
    bs = _bundles()
    r = by_reference(bs)
    again = tuple(type(x)(*x) if hasattr(x, "_fields") else tuple(x) for x in bs)  # new tuples, same arrays
    assert by_reference(again).words is r.words
    b = bs[0]._replace(acc=np.zeros((5, 3)))  # an array replaced: other words, with the new array
    r2 = by_reference((b, *bs[1:]))
    assert r2.words is not r.words and np.count_nonzero(r2.words == b.acc.ctypes.data) == 1
    # records of a contact evaluation, made for one call: freed when the call's Ref is
    rec = records(1000)
    probe = weakref.ref(rec.fn)
    r3 = by_reference((*bs[:RECORDS], rec))
    del r3, rec
    assert probe() is None


def test_a_reference_holds_arrays_only():
    bs = _bundles()
    bad = (bs[0], (1.0,), *bs[2:])
    try:
        Ref(bad)
    except TypeError as e:
        assert "arrays only" in str(e)
    else:
        raise AssertionError("a float in a bundle was accepted")
