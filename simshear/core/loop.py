"""The step loop: many DEM steps per call, entirely inside numba.

Order of operations in one step (the same in the serial and the parallel loop):

1. rebuild the neighbour and wall-candidate lists if the previous step flagged it (displacement
   criterion), carrying the contact history over; on slot overflow stop before the step
   (`neighbors.rebuild`; a periodic cell first puts its particles back in the cell);
2. per chunk of particles: the particle-wall contacts of its particles (`walls.wall_sweep`), then its
   rows of the particle-particle sweep (`pairs.pair_sweep`), which advances each row (gravity, local
   damping, leapfrog) as soon as its force is complete;
3. (parallel only, `defer_rows`) ghost forces reduced, the rows that received them advanced;
   (`close_step`) wall records and tallies reduced; wall motion: servo, follow, translation and rotation; boundary work; in a periodic cell
   (`simshear.core.periodic`) instead: the images' offset, the servo and the affine map of the cell,
   and their boundary work;
4. time += dt, step += 1; status checks; flag a rebuild if a particle moved more than skin/2 (or a
   particle plus a wall more than skin, or a pair through the periodic boundary) since the last build.

The serial loop is the one-chunk case of the same kernels. The parallel loop splits the particles into
contiguous chunks and runs ONE parallel region per step over the chunks: a chunk takes the wall
candidates of its own particles (the candidate list is sorted by particle; `_wall_chunks`) into its own
wall records, adds forces on particles it owns directly and forces on later particles into its own ghost
window, and advances each of its rows as soon as the row is done, except its first rows that an earlier
chunk reaches (`ghost_windows`): those are advanced serially after the ghost windows are reduced.
Earlier chunks read only those deferred rows, so no chunk reads a particle another chunk has moved. No
thread ids are used; the results do not depend on which thread runs which chunk (checkpoints continue bit
for bit). Chunk 0 continues the energy accumulators, so the serial loop adds every term in the order of a
plain loop over walls then rows.

The loops call their kernels by address (`simshear.core.dispatch`: each kernel is compiled once, not
again inside every caller) with the bundles of `simshear.core.layout` by reference (one pointer,
`dispatch.Ref`): Python hands it to the loops, the loops to the chunk and its sweeps; the rebuild, the
deferred rows and the step's close get its state part (`dispatch.state`) and the numerics in place of
the law, so that they compile once for every contact model.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from simshear.core import GHOST_GROW, NONFINITE
from simshear.core.dispatch import (
    BODIES,
    BOUNDARY,
    CLOCK,
    K_CHUNK,
    K_CLOSE,
    K_DEFER,
    K_PAIR,
    K_REBUILD,
    K_WALL,
    LAW,
    LISTS,
    RECORDS,
    WORK,
    bundle,
    call,
    state,
)
from simshear.core.flags import JIT, JIT_HELPER, JIT_INLINE, JIT_LOOP, JIT_LOOP_PAR, JIT_STEP
from simshear.core.layout import (
    NTALLY,
    T_DAMPING,
    T_DASHPOT,
    T_DEF_DAMPING,
    T_DEF_DISP2,
    T_DEF_GRAVITY,
    T_DISP2,
    T_FRICTION,
    T_GRAVITY,
    T_ROLLING,
)
from simshear.core.pairs import advance_rows
from simshear.core.periodic import move_cell, streaming_line
from simshear.core.walls import move_walls, zero_wall_records


@njit(**JIT)
def ghost_windows(nbr, cnt, bounds, gwin, dfirst):
    """gwin[c]: how far past its end chunk c's rows reach (ghost rows); dfirst[c]: the first row of
    chunk c that no earlier chunk reaches (rows before it are advanced after the ghost reduction).
    Returns the largest window (>= 1)."""
    nch = bounds.shape[0] - 1
    gmax = 1
    reach = 0
    for c in range(nch):
        i0 = bounds[c]
        i1 = bounds[c + 1]
        dfirst[c] = min(max(reach, i0), i1)
        w = 0
        for i in range(i0, i1):
            for s in range(cnt[i]):
                w = max(w, nbr[i, s] - i1 + 1)
        gwin[c] = w
        gmax = max(gmax, w)
        reach = max(reach, i1 + w)
    return gmax


@njit(**JIT_HELPER)
def _wall_chunks(wc_p, nwc, bounds, cb):
    """cb[c]..cb[c+1]-1: the wall candidates of the particles of chunk c (the list is sorted by
    particle)."""
    nch = bounds.shape[0] - 1
    k = 0
    for c in range(nch):
        cb[c] = k
        while k < nwc and wc_p[k] < bounds[c + 1]:
            k += 1
    cb[nch] = nwc


@njit(**JIT_STEP)
def chunk(c, ref):
    """Chunk c of a step (or of the contact evaluation) over the bundles `ref` points to (`dispatch.Ref`):
    its tally started (chunk 0 continues the energy budget, so the serial loop adds in the order of a plain
    loop), its wall contacts, then its rows of the pair sweep; the status into work.flags[c]. A kernel
    (slot K_CHUNK) that both loops call by address: the parallel region passes its threads one pointer,
    not the bundles' arrays, and the sweeps get the same pointer. Returns 0."""
    bnd = bundle(ref, BOUNDARY)
    work = bundle(ref, WORK)
    clk = bundle(ref, CLOCK)
    t = work.tally
    for q in range(NTALLY):
        t[c, q] = 0.0
    if c == 0:
        en = clk.energy[0]
        t[0, T_FRICTION] = en.friction
        t[0, T_DASHPOT] = en.dashpot
        t[0, T_GRAVITY] = en.gravity_work
        t[0, T_DAMPING] = en.damping
        t[0, T_ROLLING] = en.rolling
    st = 0
    if bnd.p0.shape[0] > 0:
        st = call(work.kern[K_WALL], c, ref)
    st2 = call(work.kern[K_PAIR], c, ref)
    work.flags[c] = st2 if st2 != 0 else st
    return np.int64(0)


@njit(**JIT_STEP)
def defer_rows(sref, prm):
    """The parallel step between its chunks and `close_step`, over the state `sref` (`dispatch.state`):
    the ghost forces added to the rows they act on, then the rows that received them (each chunk's first
    rows that an earlier chunk reaches) advanced, their energy terms and displacement in the chunk's
    T_DEF_* tally columns. Returns 0."""
    b = bundle(sref, BODIES)
    h = bundle(sref, LISTS)
    bnd = bundle(sref, BOUNDARY)
    work = bundle(sref, WORK)
    bounds, dfirst, gwin, ghost, tally = work.bounds, work.dfirst, work.gwin, work.ghost, work.tally
    acc = b.acc
    nchunk = bounds.shape[0] - 1
    for c in range(nchunk):
        i1 = bounds[c + 1]
        for g in range(gwin[c]):
            for q in range(3):
                acc[i1 + g, q] += ghost[c, g, q]
                ghost[c, g, q] = 0.0
    flow = streaming_line(bnd.cell)
    for c in range(nchunk):
        if dfirst[c] > bounds[c]:
            t = tally[c]
            t[T_DEF_DISP2] = 0.0
            t[T_DEF_GRAVITY] = 0.0
            t[T_DEF_DAMPING] = 0.0
            advance_rows(bounds[c], dfirst[c], b, h, prm, t, flow)
    return np.int64(0)


@njit(**JIT_STEP)
def close_step(sref, prm):
    """After the chunks of a step (and, in the parallel step, `defer_rows`), over the state `sref`
    (`dispatch.state`): add up the wall records and the tallies, book the energy terms, move the walls
    (or the periodic cell), advance the clock and flag a rebuild if a particle (or a particle and a wall,
    or a pair through the periodic boundary) moved too far since the last build; prm: the numerics (as
    `neighbors.rebuild`). Returns the step's status."""
    b = bundle(sref, BODIES)
    h = bundle(sref, LISTS)
    bnd = bundle(sref, BOUNDARY)
    work = bundle(sref, WORK)
    clk = bundle(sref, CLOCK)
    p = prm[0]
    w = bnd
    bounds, dfirst, tally, flags = work.bounds, work.dfirst, work.tally, work.flags
    wrec_f, wrec_m, wrec_n = work.wrec_f, work.wrec_m, work.wrec_n
    nchunk = bounds.shape[0] - 1
    nw = w.p0.shape[0]
    status = 0
    if nw > 0:
        zero_wall_records(w.force, w.moment, w.ncontacts)
        for c in range(nchunk):
            for k in range(nw):
                w.force[k, 0] += wrec_f[c, k, 0]
                w.force[k, 1] += wrec_f[c, k, 1]
                w.moment[k] += wrec_m[c, k]
                w.ncontacts[k] += wrec_n[c, k]
    e_f = 0.0
    e_v = 0.0
    e_g = 0.0
    e_d = 0.0
    e_r = 0.0
    dmax2 = 0.0
    for c in range(nchunk):
        e_f += tally[c, T_FRICTION]
        e_v += tally[c, T_DASHPOT]
        e_g += tally[c, T_GRAVITY]
        e_d += tally[c, T_DAMPING]
        e_r += tally[c, T_ROLLING]
        dmax2 = max(dmax2, tally[c, T_DISP2])
        if flags[c] != 0:
            status = flags[c]
    for c in range(nchunk):  # the deferred rows (`defer_rows`), after all chunks as before
        if dfirst[c] > bounds[c]:
            dmax2 = max(dmax2, tally[c, T_DEF_DISP2])
            e_g += tally[c, T_DEF_GRAVITY]
            e_d += tally[c, T_DEF_DAMPING]
    en = clk.energy[0]
    en.friction = e_f
    en.dashpot = e_v
    en.gravity_work = e_g
    en.damping = e_d
    en.rolling = e_r
    if nw > 0:
        en.boundary_work += move_walls(w, h.wall_disp, p.kservo_w, p.dt)
    drift = move_cell(bnd.cell, b, p.kservo_c, p.dt, work.vir, clk.energy)
    k = clk.ctr[0]
    k.time += p.dt
    k.step += 1
    if not (dmax2 < 1e300):
        return NONFINITE
    dm = math.sqrt(dmax2)
    if status == 0 and (2.0 * dm + drift >= p.skin or dm + _wall_max(h.wall_disp) >= p.skin):
        k.rebuild = 1
    return status


@njit(**JIT_INLINE)
def _wall_max(wdisp):
    m = 0.0
    for k in range(wdisp.shape[0]):
        m = max(m, wdisp[k])
    return m


@njit(**JIT_LOOP)
def run_serial(nsteps, ref):
    """Serial step loop, the one-chunk case (work sized for one chunk), over the bundles (b, h, bnd, work,
    clk, law, rec) that `ref` points to (`dispatch.by_reference`: Python passes one pointer, not the
    bundles' 72 arrays). Three uses, one compiled loop:

    - nsteps > 0, rec empty: `nsteps` steps;
    - nsteps = 0, rec empty: only the pending list rebuild, if one is flagged;
    - nsteps = 0, rec (`layout.Records`) non-empty: the pending rebuild, then the contact evaluation (nothing else in
      the state changes): wall contacts in rec rows 0..count[0]-1, pair contacts up to count[1]-1, their
      elastic energy in work.tally[0, T_ELASTIC].

    Returns the number of steps done; the status is left in clk.ctr[0].status."""
    h = bundle(ref, LISTS)
    law = bundle(ref, LAW)
    work = bundle(ref, WORK)
    clk = bundle(ref, CLOCK)
    rec = bundle(ref, RECORDS)
    record = rec.i.shape[0] > 0
    kern = work.kern
    done = 0
    status = 0
    for _ in range(max(nsteps, 1)):
        if clk.ctr[0].rebuild != 0:
            status = call(kern[K_REBUILD], state(ref), law.prm)
            if status != 0:
                break
            work.cb[1] = h.wc_n[0]
        if nsteps == 0 and not record:
            break
        call(kern[K_CHUNK], np.int64(0), ref)
        if record:
            break
        status = call(kern[K_CLOSE], state(ref), law.prm)
        done += 1
        if status != 0:
            break
    clk.ctr[0].status = status
    return done


@njit(**JIT_LOOP_PAR)
def run_parallel(nsteps, ref):
    """Parallel step loop over the chunks of `work` (the bundles of `ref` as in `run_serial`, rec empty);
    the same results as `run_serial` up to the order of force summation. Returns the number of steps
    done; the status is left in clk.ctr[0].status (GHOST_GROW: the lists were rebuilt and the ghost
    windows outgrew work.ghost; the Engine sizes the buffer again and calls again)."""
    h = bundle(ref, LISTS)
    law = bundle(ref, LAW)
    work = bundle(ref, WORK)
    clk = bundle(ref, CLOCK)
    kern = work.kern
    bounds, gwin, dfirst, cb = work.bounds, work.gwin, work.dfirst, work.cb
    nchunk = bounds.shape[0] - 1
    done = 0
    status = 0
    if ghost_windows(h.nbr, h.cnt, bounds, gwin, dfirst) > work.ghost.shape[1]:
        clk.ctr[0].status = GHOST_GROW
        return 0
    _wall_chunks(h.wc_p, h.wc_n[0], bounds, cb)
    for _ in range(nsteps):
        if clk.ctr[0].rebuild != 0:
            status = call(kern[K_REBUILD], state(ref), law.prm)
            if status != 0:
                break
            if ghost_windows(h.nbr, h.cnt, bounds, gwin, dfirst) > work.ghost.shape[1]:
                # The windows outgrew the buffer: return (the rebuild is done, the step not begun) and
                # let the Engine call again with a larger one. Never reallocate a buffer here: numba
                # 0.68's array analysis (parallel=True) gives an array re-bound in the loop around a
                # prange the shape of its first allocation (the class of numba issue #6597), so the
                # "larger" buffer had the old size and the sweep wrote past its end.
                status = GHOST_GROW
                break
            _wall_chunks(h.wc_p, h.wc_n[0], bounds, cb)
        for c in prange(nchunk):
            # the bundles by reference (one pointer to the threads, not 72 arrays), c as int64 as in the
            # serial loop, so that both loops share one compiled chunk (with the literal 0 and prange's
            # index, typed int64 before the parfor pass and uint64 in it, numba compiled three)
            call(kern[K_CHUNK], np.int64(c), ref)
        call(kern[K_DEFER], state(ref), law.prm)
        status = call(kern[K_CLOSE], state(ref), law.prm)
        done += 1
        if status != 0:
            break
    clk.ctr[0].status = status
    return done
