"""THE particle-particle sweep: one pass over the rows of a chunk of the half Verlet list, applying the
contact model (`contacts.pair_contact`) to every listed pair in contact. Every caller uses it: the serial
step (one chunk, all rows), the parallel step (one call per chunk) and the contact evaluation (record
mode).

Step mode (empty `rec`). With a half list the force on particle i is complete once row i is done:
its other contributions come from rows k < i (already added to acc[i]), and no later row reads the
position or velocity of i. So a row is advanced (`integrate.advance_one`) as soon as it is done, while
it is in cache, except the rows i < dfirst[c] that an earlier chunk of a parallel step still reaches:
those keep their force in acc for the update after the ghost reduction. Forces on partners j past the
chunk go to the chunk's ghost window ghost[c, j - i1]. Rows start from acc[i], which holds the wall
forces and the forces of earlier rows of the chunk, so a one-chunk sweep adds the forces in the same
order as a plain serial loop.

Record mode (non-empty `rec`: the contact evaluation): nothing in the state is written; each
contact goes to the next row of the records, with its elastic energy.

In a periodic cell (`simshear.core.periodic`) a pair's separation is its minimum image, and the
partner's velocity that of the image (the Lees-Edwards jump); the sweep then also adds up the contact
virial and the x force through the top and bottom into work.vir[c] (`layout.VIR_*` columns).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from simshear.core import OVERLAP
from simshear.core.contacts import elastic_energy, has_dashpot, law_row, pair_contact
from simshear.core.dispatch import BODIES, BOUNDARY, LAW, LISTS, RECORDS, WORK, bundle
from simshear.core.flags import JIT_HELPER, JIT_INLINE, JIT_STEP
from simshear.core.integrate import advance_one
from simshear.core.layout import (
    T_DAMPING,
    T_DASHPOT,
    T_DEF_DAMPING,
    T_DEF_DISP2,
    T_DEF_GRAVITY,
    T_DISP2,
    T_ELASTIC,
    T_FRICTION,
    T_GRAVITY,
    T_ROLLING,
    VIR_KFX,
    VIR_XX,
    VIR_XY,
    VIR_YX,
    VIR_YY,
)
from simshear.core.model import empty_history, load_history, rolling_active, store_history
from simshear.core.periodic import is_periodic, min_image, streaming_line


@njit(**JIT_STEP)
def pair_sweep(c, ref):
    """Rows bounds[c]..bounds[c+1]-1 (`work`) of the lists h (`layout.Lists`) over the particles b
    (`Bodies`), with the pairs' row of the contact model and the numerics of `law` and the periodic cell
    of `bnd` (if it has one: the cell's dtype is a compile-time variant, `periodic.is_periodic`). The
    chunk's energy terms continue from work.tally[c] (the wall sweep's), its largest squared displacement
    since the build (inf on a non-finite position) goes there too; in record mode the contacts go to
    rec rows count[0].. (after the wall contacts), their number to count[1] and their elastic
    energy to the tally. Returns the status (0, or OVERLAP)."""
    b = bundle(ref, BODIES)
    h = bundle(ref, LISTS)
    bnd = bundle(ref, BOUNDARY)
    law = bundle(ref, LAW)
    work = bundle(ref, WORK)
    rec = bundle(ref, RECORDS)
    record = rec.i.shape[0] > 0
    tally = work.tally
    ghost = work.ghost
    p = law.prm[0]
    dt = p.dt
    ovfrac = p.overlap_limit
    alpha = p.alpha
    gx = p.gx
    gy = p.gy
    gravity = gx != 0.0 or gy != 0.0
    lw = law_row(law, 0)
    dashpot = has_dashpot(lw)
    rolling = rolling_active(lw.rolling)
    per = is_periodic(bnd.cell)
    sxx = sxy = syx = syy = kfx = 0.0
    lx = ly = off = ilx = ily = ujump = x0 = y0 = margin = 0.0
    if per:
        bx = bnd.cell[0]
        lx, ly, off, x0, y0, margin = bx.lx, bx.ly, bx.offset, bx.x0, bx.y0, bx.margin
        ilx = 1.0 / lx
        ily = 1.0 / ly
        ujump = bx.shear_rate * ly
    e_f = tally[c, T_FRICTION]
    e_v = tally[c, T_DASHPOT]
    e_g = tally[c, T_GRAVITY]
    e_d = tally[c, T_DAMPING]
    e_r = tally[c, T_ROLLING]
    e_el = tally[c, T_ELASTIC]
    m = work.count[0]
    # every array taken out of its bundle once, here: a bundle's field read inside the loops would cost
    # a reference count per read
    pos, vel, rot, omg, rad, mass = b.pos, b.vel, b.rot, b.omg, b.rad, b.mass
    invm, invI, force, moment, acc = b.invm, b.invI, b.force, b.moment, b.acc
    nbr, cnt, xb = h.nbr, h.cnt, h.x_build
    slots = nbr.shape[1]
    width = h.hist.shape[2]
    hist = h.hist.reshape((nbr.shape[0] * slots, width))
    r_i, r_j, r_point, r_normal, r_fn, r_ft, r_sliding, r_overlap, r_moment = rec
    out = (pos, vel, rot, omg, force, moment, acc)
    ig = (alpha, gx, gy, gravity, dt)
    flow = streaming_line(bnd.cell)
    dmax2 = 0.0
    status = 0
    # unsigned row and neighbour indices: numba then emits no negative-index wraparound on each array
    # access (with signed ones it must, as i0 and the stored j are not known to be >= 0): ~10% here
    u0 = np.uint64(work.bounds[c])
    u1 = np.uint64(work.bounds[c + 1])
    ud1 = np.uint64(work.dfirst[c])
    us = np.uint64(slots)
    for i in range(u0, u1):
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        # loaded once: the stores into acc[j] below could alias them as far as LLVM knows
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = omg[i]
        fx = acc[i, 0]
        fy = acc[i, 1]
        mz = acc[i, 2]
        edge = False
        if per:
            # only a row that was within `margin` of a side at the list build can have a partner through
            # the boundary: the others take the plain difference, which is then their minimum image
            xr = xb[i, 0] - x0
            yr = xb[i, 1] - y0
            edge = not (xr > margin and xr < lx - margin and yr > margin and yr < ly - margin)
        for s in range(cnt[i]):
            j = np.uint64(nbr[i, s])
            row = i * us + np.uint64(s)
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            k = 0
            if per:
                if edge:
                    dx, dy, k = min_image(dx, dy, lx, ly, ilx, ily, off)
            rj = rad[j]
            rs = ri + rj
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                if not record:
                    store_history(hist, row, empty_history(lw))
                continue
            dvx = vel[j, 0] - vxi
            if per:
                dvx -= k * ujump
            adx = ady = awi = awj = sinv = 0.0
            if dashpot:
                hh = 0.5 * dt
                adx = hh * (force[j, 0] * invm[j] - force[i, 0] * invm[i])
                ady = hh * (force[j, 1] * invm[j] - force[i, 1] * invm[i])
                awi = hh * moment[i] * invI[i]
                awj = hh * moment[j] * invI[j]
                sinv = invm[i] + invm[j]
            fxj, fyj, fn, ftc, ai, aj, ov, nx, ny, sl, df, dd, mrs, dr, hn, st = pair_contact(
                lw, (dx, dy, d2, rs, ri, rj), (dvx, vel[j, 1] - vyi, wi, omg[j]), (adx, ady, awi, awj, sinv),
                load_history(lw, hist, row), dt,
            )  # fmt: skip
            if record:
                r_i[m] = i
                r_j[m] = j
                r_point[m, 0] = xi + ai * nx
                r_point[m, 1] = yi + ai * ny
                r_normal[m, 0] = nx
                r_normal[m, 1] = ny
                r_fn[m] = fn
                r_ft[m] = ftc
                r_sliding[m] = sl
                r_overlap[m] = ov
                r_moment[m] = mrs
                ee, er = elastic_energy(lw, st[0], st[1], st[2], st[3], mrs)
                e_el += ee
                if rolling:
                    e_el += er
                m += 1
                continue
            store_history(hist, row, hn)
            e_f += df
            e_v += dd
            if ov > ovfrac * min(ri, rj):
                status = OVERLAP
            if per:
                sxx += fxj * dx
                sxy += fxj * dy
                syx += fyj * dx
                syy += fyj * dy
                kfx += k * fxj
            if j < u1:
                acc[j, 0] += fxj
                acc[j, 1] += fyj
                acc[j, 2] -= aj * ftc
            else:
                g = j - u1
                ghost[c, g, 0] += fxj
                ghost[c, g, 1] += fyj
                ghost[c, g, 2] -= aj * ftc
            fx -= fxj
            fy -= fyj
            mz -= ai * ftc
            if rolling:  # the rolling moment pair: +M_r on i, -M_r on j
                e_r += dr
                mz += mrs
                if j < u1:
                    acc[j, 2] -= mrs
                else:
                    ghost[c, j - u1, 2] -= mrs
        if record:
            continue
        if i < ud1:  # an earlier chunk still adds to this row: updated after the ghost reduction
            acc[i, 0] = fx
            acc[i, 1] = fy
            acc[i, 2] = mz
            continue
        fx, fy, vxn, vyn, wn, xn, yn, wg, wd, d2i = advance_one(
            (fx, fy, mz), (vxi, vyi, wi), (xi, yi, xb[i, 0], xb[i, 1]), (mass[i], invm[i], invI[i]), ig, flow
        )
        store_row(i, (fx, fy, mz, vxn, vyn, wn, xn, yn), dt, out)
        e_g += wg
        e_d += wd
        if d2i > dmax2:
            dmax2 = d2i
        elif not (d2i < 1e300):
            dmax2 = np.inf
    tally[c, T_FRICTION] = e_f
    tally[c, T_DASHPOT] = e_v
    tally[c, T_GRAVITY] = e_g
    tally[c, T_DAMPING] = e_d
    tally[c, T_ROLLING] = e_r
    tally[c, T_DISP2] = dmax2
    tally[c, T_ELASTIC] = e_el
    if record:
        work.count[1] = m
    if per:
        if not record:
            vir = work.vir
            vir[c, VIR_XX] = sxx
            vir[c, VIR_XY] = sxy
            vir[c, VIR_YX] = syx
            vir[c, VIR_YY] = syy
            vir[c, VIR_KFX] = kfx
    return status


@njit(**JIT_HELPER)
def store_row(i, new, dt, out):
    """Write particle i's advanced state new = (fx, fy, mz, vx, vy, omega, x, y) into the arrays out =
    (pos, vel, rot, omg, force, moment, acc) (taken out of `Bodies` once, before the loop); its force
    (with gravity) and moment are kept for the next step's dashpot estimate, its accumulator cleared."""
    fx, fy, mz, vxn, vyn, wn, xn, yn = new
    pos, vel, rot, omg, force, moment, acc = out
    force[i, 0] = fx
    force[i, 1] = fy
    moment[i] = mz
    vel[i, 0] = vxn
    vel[i, 1] = vyn
    omg[i] = wn
    pos[i, 0] = xn
    pos[i, 1] = yn
    rot[i] += wn * dt
    acc[i, 0] = 0.0
    acc[i, 1] = 0.0
    acc[i, 2] = 0.0


@njit(**JIT_INLINE)
def advance_rows(i0, i1, b, h, prm, tally, flow):
    """Advance rows i0..i1-1 from the complete forces in b.acc (the parallel step's deferred rows), flow as
    `integrate.advance_one`; adds the gravity work and damping to the chunk's tally row (T_DEF_GRAVITY,
    T_DEF_DAMPING) and raises its T_DEF_DISP2; prm: the numerics. Returns 0."""
    p = prm[0]
    dt = p.dt
    ig = (p.alpha, p.gx, p.gy, p.gx != 0.0 or p.gy != 0.0, dt)
    pos, vel, rot, omg, mass = b.pos, b.vel, b.rot, b.omg, b.mass
    invm, invI, force, moment, acc, xb = b.invm, b.invI, b.force, b.moment, b.acc, h.x_build
    out = (pos, vel, rot, omg, force, moment, acc)
    dmax2 = tally[T_DEF_DISP2]
    e_g = tally[T_DEF_GRAVITY]
    e_d = tally[T_DEF_DAMPING]
    for i in range(np.uint64(i0), np.uint64(i1)):  # unsigned: see pair_sweep
        mz = acc[i, 2]
        vx, vy, w = vel[i, 0], vel[i, 1], omg[i]
        fx, fy, vxn, vyn, wn, xn, yn, wg, wd, d2i = advance_one(
            (acc[i, 0], acc[i, 1], mz), (vx, vy, w), (pos[i, 0], pos[i, 1], xb[i, 0], xb[i, 1]),
            (mass[i], invm[i], invI[i]), ig, flow,
        )  # fmt: skip
        store_row(i, (fx, fy, mz, vxn, vyn, wn, xn, yn), dt, out)
        e_g += wg
        e_d += wd
        if d2i > dmax2:
            dmax2 = d2i
        elif not (d2i < 1e300):
            dmax2 = np.inf
    tally[T_DEF_DISP2] = dmax2
    tally[T_DEF_GRAVITY] = e_g
    tally[T_DEF_DAMPING] = e_d
    return 0
