"""The step loop: many DEM steps per call, entirely inside numba.

Order of operations in one step (the same in the serial and the parallel loop):

1. rebuild the neighbour and wall-candidate lists if the previous step flagged it (displacement
   criterion), carrying the tangential springs over; on slot overflow stop before the step;
2. per chunk of particles (`_chunk_step`): the particle-wall contacts of its particles
   (`walls.wall_sweep`), then its rows of the particle-particle sweep (`pairs.pair_sweep`), which
   advances each row (gravity, local damping, leapfrog) as soon as its force is complete;
3. (`_close_step`) wall records and ghost forces reduced, the rows that received ghost forces
   advanced; wall motion: servo, follow, translation and rotation; boundary work;
   in a periodic cell (`simshear.core.periodic`) instead: the images' offset, the servo and the
   affine map of the cell, and their boundary work;
4. time += dt, step += 1; status checks; flag a rebuild if a particle moved more than skin/2 (or a
   particle plus a wall more than skin, or a pair through the periodic boundary) since the last build;
   a periodic cell puts its particles back in the cell before a build.

The serial loop is the one-chunk case of the same two functions. The parallel loop splits the
particles into contiguous chunks and runs ONE parallel region per step over `_chunk_step`: a chunk takes
the wall candidates of its own particles (the candidate list is sorted by particle; `_wall_chunks`)
into its own wall records, adds forces on particles it owns directly and forces on later particles
into its own ghost window, and advances each of its rows as soon as the row is done, except its first
rows that an earlier chunk reaches (`_ghost_windows`): those are advanced serially after the ghost
windows are reduced. Earlier chunks read only those deferred rows, so no chunk reads a particle
another chunk has moved. No thread ids are used; the results do not depend on which thread runs which
chunk (checkpoints continue bit for bit). Chunk 0 continues the energy accumulators, so the serial
loop adds every term in the order of a plain loop over walls then rows.

Arguments are bundled (`simshear.core.layout`): `Bodies`, `Lists` (and scratch lists for a rebuild),
`WallSet`, `Records`, and the BOX, PARAMS, COUNTERS and ENERGY structured arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from simshear.core import GHOST_GROW, OUT_OF_BOUNDS
from simshear.core.flags import JIT, JIT_PAR
from simshear.core.layout import Law
from simshear.core.neighbors import rebuild, rebuild_par
from simshear.core.pairs import NVIR, VIR_KFX, VIR_XX, VIR_XY, VIR_YX, VIR_YY, advance_rows, pair_sweep
from simshear.core.periodic import cell_drift, deform_cell, wrap_cell
from simshear.core.walls import move_walls, wall_sweep, zero_wall_records

# columns of a chunk's tally (internal to this module)
_T_FRICTION, _T_DASHPOT, _T_GRAVITY, _T_DAMPING, _T_DISP2, _T_ROLLING = 0, 1, 2, 3, 4, 5
_NTALLY = 6


@njit(**JIT)
def _bbox_ok(pos, prm):
    p = prm[0]
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        if not (x >= p.xmin and x <= p.xmax and y >= p.ymin and y <= p.ymax):
            return False
    return True


@njit(**JIT)
def _wall_max(wdisp):
    m = 0.0
    for k in range(wdisp.shape[0]):
        m = max(m, wdisp[k])
    return m


@njit(**JIT)
def _rebuilt(result, b, prm, ctr):
    """Book a rebuild's (status, slots, wall capacity): 0 if the lists are valid and every particle is
    inside the bounding box, else the status to stop with (the Engine grows the lists on overflow)."""
    st, ns, nc = result
    k = ctr[0]
    if st != 0:
        k.need_slots = ns
        k.need_wall_capacity = nc
        return st
    k.rebuild = 0
    k.n_rebuild += 1
    if not _bbox_ok(b.pos, prm):
        return OUT_OF_BOUNDS
    return 0


@njit(**JIT)
def _rebuild_serial(b, h, s, w, box, prm, energy, ctr, per):
    """The pending list rebuild (a periodic cell's particles wrapped first), booked by `_rebuilt`."""
    if per is not None:
        energy[0].boundary_work += wrap_cell(b, box)
    return _rebuilt(rebuild(b, h, s, w, box, prm[0].skin, per), b, prm, ctr)


@njit(**JIT)
def _ghost_windows(nbr, cnt, bounds, gwin, dfirst):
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


@njit(**JIT)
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


@njit(**JIT)
def _chunk_step(
    c,
    bounds,
    dfirst,
    cb,
    b,
    h,
    w,
    box,
    prm,
    ghost,
    vir,
    wrec_f,
    wrec_m,
    wrec_n,
    tally,
    flags,
    energy,
    rec,
    roll,
    per,
):
    """Chunk c of a step: the wall contacts of its particles into its wall records wrec_*[c], then its
    rows of the pair sweep; its energy terms, largest squared displacement and status into tally[c],
    flags[c]. With a non-empty `rec` (the contact evaluation) nothing in the state changes: the wall
    contacts go to rec rows 0..mw-1, the pair contacts to mw..m-1; roll: None or True (rolling
    resistance, see `pairs.pair_sweep`). Returns (mw, m, elastic energy J)."""
    p = prm[0]
    e_f = 0.0
    e_v = 0.0
    e_g = 0.0
    e_d = 0.0
    e_r = 0.0
    if c == 0:  # chunk 0 continues the budget: the serial loop adds in the order of a plain loop
        en = energy[0]
        e_f = en.friction
        e_v = en.dashpot
        e_g = en.gravity_work
        e_d = en.damping
        e_r = en.rolling
    st = 0
    zero = np.int64(0)  # not the literal 0: every caller then shares one compiled sweep
    if w.p0.shape[0] > 0:
        wf = wrec_f[c]
        wm = wrec_m[c]
        wn = wrec_n[c]
        zero_wall_records(wf, wm, wn)
        law = Law(p.kn_pw, p.ks_pw, p.mu_pw, p.cbn_pw, p.cbt_pw, p.mur_pw, p.krf_pw)
        df, dd, dr, st, mw, e_el = wall_sweep(
            cb[c], cb[c + 1], b, h, w, law, p.dt, p.overlap_limit, wf, wm, wn, rec, zero, 0.0, roll
        )
        e_f += df
        e_v += dd
        e_r += dr
    else:
        mw, e_el = zero, 0.0
    i0, i1 = bounds[c], bounds[c + 1]
    law = Law(p.kn_pp, p.ks_pp, p.mu_pp, p.cbn_pp, p.cbt_pp, p.mur_pp, p.krf_pp)
    e_f, e_v, e_g, e_d, e_r, st2, d2, m, e_el = pair_sweep(
        i0,
        i1,
        dfirst[c],
        b,
        h,
        law,
        prm,
        box,
        ghost,
        vir,
        c,
        rec,
        mw,
        e_f,
        e_v,
        e_g,
        e_d,
        e_r,
        e_el,
        roll,
        per,
    )
    tally[c, _T_FRICTION] = e_f
    tally[c, _T_DASHPOT] = e_v
    tally[c, _T_GRAVITY] = e_g
    tally[c, _T_DAMPING] = e_d
    tally[c, _T_DISP2] = d2
    tally[c, _T_ROLLING] = e_r
    flags[c] = st2 if st2 != 0 else st
    return mw, m, e_el


@njit(**JIT)
def _close_step(
    bounds,
    dfirst,
    gwin,
    b,
    h,
    w,
    box,
    prm,
    ghost,
    vir,
    wrec_f,
    wrec_m,
    wrec_n,
    tally,
    flags,
    energy,
    ctr,
    per,
):
    """After the chunks of a step: add up the wall records, ghost forces and tallies, advance the rows
    that received ghost forces (parallel step only), book the energy terms, move the walls (or the
    periodic cell), advance the clock and flag a rebuild if a particle (or a particle and a wall, or
    a pair through the periodic boundary) moved too far since the last build. Returns the step's
    status."""
    p = prm[0]
    nchunk = bounds.shape[0] - 1
    nw = w.p0.shape[0]
    acc = b.acc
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
        i1 = bounds[c + 1]
        for g in range(gwin[c]):
            for q in range(3):
                acc[i1 + g, q] += ghost[c, g, q]
                ghost[c, g, q] = 0.0
        e_f += tally[c, _T_FRICTION]
        e_v += tally[c, _T_DASHPOT]
        e_g += tally[c, _T_GRAVITY]
        e_d += tally[c, _T_DAMPING]
        e_r += tally[c, _T_ROLLING]
        dmax2 = max(dmax2, tally[c, _T_DISP2])
        if flags[c] != 0:
            status = flags[c]
    for c in range(nchunk):  # the rows that received ghost forces, now complete
        if dfirst[c] > bounds[c]:
            d2, g, d = advance_rows(bounds[c], dfirst[c], b, h, prm)
            dmax2 = max(dmax2, d2)
            e_g += g
            e_d += d
    en = energy[0]
    en.friction = e_f
    en.dashpot = e_v
    en.gravity_work = e_g
    en.damping = e_d
    en.rolling = e_r
    if nw > 0:
        en.boundary_work += move_walls(w, h.wall_disp, p.kn_pw, p.dt)
    drift = 0.0
    if per is not None:
        bx = box[0]
        bx.sxx = bx.sxy = bx.syx = bx.syy = 0.0
        kfx = 0.0
        for c in range(nchunk):
            bx.sxx += vir[c, VIR_XX]
            bx.sxy += vir[c, VIR_XY]
            bx.syx += vir[c, VIR_YX]
            bx.syy += vir[c, VIR_YY]
            kfx += vir[c, VIR_KFX]
        en.boundary_work += deform_cell(b, box, p.kn_pp, p.dt, kfx)
        drift = cell_drift(box)
    k = ctr[0]
    k.time += p.dt
    k.step += 1
    if not (dmax2 < 1e300):
        return 1
    dm = math.sqrt(dmax2)
    if status == 0 and (2.0 * dm + drift >= p.skin or dm + _wall_max(h.wall_disp) >= p.skin):
        k.rebuild = 1
    return status


@njit(**JIT)
def run_serial(nsteps, b, h, s, w, box, prm, energy, ctr, rec, roll, per):
    """Serial step loop, the one-chunk case (b `Bodies`, h lists, s scratch lists, w `WallSet`, BOX,
    PARAMS, ENERGY, COUNTERS, rec `Records`; roll None or True: rolling resistance, per None or True: the
    periodic cell of BOX, each a compiled variant of its own, see `pairs.pair_sweep`). Three uses, one
    compiled kernel (compile only what a run uses):

    - nsteps > 0, rec empty: `nsteps` steps;
    - nsteps = 0, rec empty: only the pending list rebuild, if one is flagged;
    - nsteps = 0, rec non-empty: the pending rebuild, then the contact evaluation (nothing else in the
      state changes): wall contacts in rec rows 0..mw-1, pair contacts in mw..m-1.

    Returns (steps done, mw, m, elastic energy J per m of the evaluated contacts); the status is left in
    ctr[0].status."""
    n = b.pos.shape[0]
    nw = w.p0.shape[0]
    bounds = np.array([0, n], dtype=np.int64)
    dfirst = np.zeros(1, dtype=np.int64)
    gwin = np.zeros(1, dtype=np.int64)
    cb = np.array([0, h.wc_n[0]], dtype=np.int64)
    ghost = np.zeros((1, 1, 3))
    wrec_f = np.zeros((1, nw, 2))
    wrec_m = np.zeros((1, nw))
    wrec_n = np.zeros((1, nw), dtype=w.ncontacts.dtype)
    tally = np.zeros((1, _NTALLY))
    vir = np.zeros((1, NVIR))
    flags = np.zeros(1, dtype=np.int64)
    zero = np.int64(0)
    record = rec.i.shape[0] > 0
    done = 0
    status = 0
    mw, m, e_el = zero, zero, 0.0
    for _ in range(max(nsteps, 1)):
        if ctr[0].rebuild != 0:
            status = _rebuild_serial(b, h, s, w, box, prm, energy, ctr, per)
            if status != 0:
                break
            cb[1] = h.wc_n[0]
        if nsteps == 0 and not record:
            break
        mw, m, e_el = _chunk_step(
            zero, bounds, dfirst, cb, b, h, w, box, prm, ghost, vir, wrec_f, wrec_m, wrec_n, tally, flags, energy,
            rec, roll, per,
        )  # fmt: skip
        if record:
            break
        status = _close_step(
            bounds, dfirst, gwin, b, h, w, box, prm, ghost, vir, wrec_f, wrec_m, wrec_n, tally, flags, energy,
            ctr, per,
        )  # fmt: skip
        done += 1
        if status != 0:
            break
    ctr[0].status = status
    return done, mw, m, e_el


@njit(**JIT_PAR)
def run_parallel(nsteps, b, h, s, w, box, prm, energy, ctr, rec, roll, per, nchunk):
    """Parallel step loop over `nchunk` contiguous particle chunks (arguments as `run_serial`); the same
    results as `run_serial` up to the order of force summation. Returns the number of steps done."""
    n = b.pos.shape[0]
    nw = w.p0.shape[0]
    bounds = np.empty(nchunk + 1, dtype=np.int64)
    for c in range(nchunk + 1):
        bounds[c] = (n * c) // nchunk
    gwin = np.zeros(nchunk, dtype=np.int64)
    dfirst = np.zeros(nchunk, dtype=np.int64)
    gmax = _ghost_windows(h.nbr, h.cnt, bounds, gwin, dfirst)
    ghost = np.zeros((nchunk, gmax, 3))
    cb = np.zeros(nchunk + 1, dtype=np.int64)
    _wall_chunks(h.wc_p, h.wc_n[0], bounds, cb)
    wrec_f = np.zeros((nchunk, nw, 2))
    wrec_m = np.zeros((nchunk, nw))
    wrec_n = np.zeros((nchunk, nw), dtype=w.ncontacts.dtype)
    tally = np.zeros((nchunk, _NTALLY))
    vir = np.zeros((nchunk, NVIR))
    flags = np.zeros(nchunk, dtype=np.int64)
    done = 0
    status = 0
    for _ in range(nsteps):
        if ctr[0].rebuild != 0:
            if per is not None:
                energy[0].boundary_work += wrap_cell(b, box)
            status = _rebuilt(rebuild_par(b, h, s, w, box, prm[0].skin, nchunk, per), b, prm, ctr)
            if status != 0:
                break
            if _ghost_windows(h.nbr, h.cnt, bounds, gwin, dfirst) > ghost.shape[1]:
                # The windows outgrew the buffer: return (the rebuild is done, the step not begun) and
                # let the Engine call again, which sizes the buffer at entry. Never reallocate `ghost`
                # here: numba 0.68's array analysis (parallel=True) gives an array re-bound in the loop
                # around a prange the shape of its first allocation (the class of numba issue #6597),
                # so the "larger" buffer had the old size, the sweep wrote past its end (no bounds
                # checks) and the ghost forces of the step were lost or landed on other rows (issue 10
                # case 18: excessive overlap at step 8027 of configs/tiny.yaml with 3 threads).
                status = GHOST_GROW
                break
            _wall_chunks(h.wc_p, h.wc_n[0], bounds, cb)
        for c in prange(nchunk):
            _chunk_step(
                c, bounds, dfirst, cb, b, h, w, box, prm, ghost, vir, wrec_f, wrec_m, wrec_n, tally, flags,
                energy, rec, roll, per,
            )  # fmt: skip
        status = _close_step(
            bounds, dfirst, gwin, b, h, w, box, prm, ghost, vir, wrec_f, wrec_m, wrec_n, tally, flags, energy,
            ctr, per,
        )  # fmt: skip
        done += 1
        if status != 0:
            break
    ctr[0].status = status
    return done
