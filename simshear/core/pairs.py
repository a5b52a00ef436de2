"""THE particle-particle sweep: one pass over rows i0..i1-1 of the half Verlet list, applying the contact
law (`contacts.pair_contact`) to every listed pair in contact. Every caller uses it: the serial step (one
chunk, all rows), the parallel step (one call per chunk) and the contact evaluation (record mode).

Step mode (empty `Records`). With a half list the force on particle i is complete once row i is done:
its other contributions come from rows k < i (already added to acc[i]), and no later row reads the
position or velocity of i. So a row is advanced (`integrate.advance_one`) as soon as it is done, while
it is in cache, except the rows i < d1 that an earlier chunk of a parallel step still reaches: those
keep their force in acc for the update after the ghost reduction. Forces on partners j >= i1 (outside
the chunk) go to the chunk's ghost window ghost[c, j - i1]. Rows start from acc[i], which holds the
wall forces and the forces of earlier rows of the chunk, so a one-chunk sweep adds the forces in the
same order as a plain serial loop.

Record mode (non-empty `Records`: the contact evaluation): nothing in the state is written; each contact goes
to the next row of the `Records`, with its elastic energy.

In a periodic cell (`layout.BOX` with lx > 0; `simshear.core.periodic`) a pair's separation is its minimum
image, and the partner's velocity that of the image (the Lees-Edwards jump); the sweep then also adds up
the contact virial and the x force through the top and bottom into vir[c] (`VIR_*` columns).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from simshear.core.contacts import pair_contact, rolling_contact
from simshear.core.flags import JIT, JIT_INLINE
from simshear.core.integrate import advance_one
from simshear.core.periodic import min_image

#: columns of a chunk's periodic-cell sums `vir`: the contact virial sum F_on_j (x) l (N m per m) and the
#: sum of k F_on_j,x over the contacts through the top or bottom (N)
VIR_XX, VIR_XY, VIR_YX, VIR_YY, VIR_KFX = 0, 1, 2, 3, 4
NVIR = 5


@njit(**JIT)
def pair_sweep(
    i0, i1, d1, b, h, law, prm, box, ghost, vir, c, rec, m, e_f, e_v, e_g, e_d, e_r, e_el, roll, per
):
    """Rows i0..i1-1 of the lists h (`Lists`) over the particles b (`Bodies`) with the law `law`
    (`Law`), the PARAMS prm and the periodic cell box (`layout.BOX`); ghost (chunks, window, 3) the
    parallel step's ghost forces, vir (chunks, NVIR) the periodic cell's sums (set for chunk c), c the chunk.
    Accumulators e_f (friction), e_v (dashpot), e_g (gravity work), e_d (local damping), e_r (rolling),
    J per m, and e_el (elastic energy, record mode) are continued from the values given. roll: None (no
    rolling resistance) or True (the rolling springs h.mr with law.mur, law.krf); per: None (no periodic
    cell) or True (minimum images in `box`). Numba compiles a variant per type and removes the `is not
    None` branches from the variant without them, whose loop is then the plain one (a runtime flag cost
    the sweep 6-8% for rolling, 10-18% for the periodic cell).
    Returns (e_f, e_v, e_g, e_d, e_r, status, max squared displacement since the build m^2 (inf on a
    non-finite position), m contacts recorded, e_el)."""
    record = rec.i.shape[0] > 0
    p = prm[0]
    dt = p.dt
    ovfrac = p.overlap_limit
    alpha = p.alpha
    gx = p.gx
    gy = p.gy
    gravity = gx != 0.0 or gy != 0.0
    dashpot = law.cbn > 0.0 or law.cbt > 0.0
    sxx = sxy = syx = syy = kfx = 0.0
    lx = ly = off = ilx = ily = ujump = x0 = y0 = margin = 0.0
    if per is not None:
        bx = box[0]
        lx, ly, off, x0, y0, margin = bx.lx, bx.ly, bx.offset, bx.x0, bx.y0, bx.margin
        ilx = 1.0 / lx
        ily = 1.0 / ly
        ujump = bx.shear_rate * ly
    # every array taken out of its bundle once, here: a bundle's field read inside the loops would cost
    # a reference count per read
    pos, vel, rot, omg, rad, mass = b.pos, b.vel, b.rot, b.omg, b.rad, b.mass
    invm, invI, force, moment, acc = b.invm, b.invI, b.force, b.moment, b.acc
    nbr, cnt, ft, mr, xb = h.nbr, h.cnt, h.ft, h.mr, h.x_build
    r_i, r_j, r_point, r_normal, r_fn, r_ft, r_sliding, r_overlap, r_moment = rec
    dmax2 = 0.0
    status = 0
    # unsigned row and neighbour indices: numba then emits no negative-index wraparound on each array
    # access (with signed ones it must, as i0 and the stored j are not known to be >= 0): ~10% here
    u0 = np.uint64(i0)
    u1 = np.uint64(i1)
    ud1 = np.uint64(d1)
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
        if per is not None:
            # only a row that was within `margin` of a side at the list build can have a partner through
            # the boundary: the others take the plain difference, which is then their minimum image
            xr = xb[i, 0] - x0
            yr = xb[i, 1] - y0
            edge = not (xr > margin and xr < lx - margin and yr > margin and yr < ly - margin)
        for s in range(cnt[i]):
            j = np.uint64(nbr[i, s])
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            k = 0
            if per is not None:
                if edge:
                    dx, dy, k = min_image(dx, dy, lx, ly, ilx, ily, off)
            rj = rad[j]
            rs = ri + rj
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                if not record:
                    ft[i, s] = 0.0
                    if roll is not None:
                        mr[i, s] = 0.0
                continue
            dvx = vel[j, 0] - vxi
            if per is not None:
                dvx -= k * ujump
            adx = ady = awi = awj = sinv = 0.0
            if dashpot:
                hh = 0.5 * dt
                adx = hh * (force[j, 0] * invm[j] - force[i, 0] * invm[i])
                ady = hh * (force[j, 1] * invm[j] - force[i, 1] * invm[i])
                awi = hh * moment[i] * invI[i]
                awj = hh * moment[j] * invI[j]
                sinv = invm[i] + invm[j]
            fxj, fyj, fn, ftc, ai, aj, fts, ov, df, dd, sl, nx, ny = pair_contact(
                dx, dy, d2, rs, ri, rj, dvx, vel[j, 1] - vyi, wi, omg[j], ft[i, s], law,
                dashpot, dt, adx, ady, awi, awj, sinv,
            )  # fmt: skip
            mrs = dr = 0.0
            kr = 1.0
            if roll is not None:
                reff = ri * rj / rs
                kr = law.krf * reff * reff
                mrs, dr = rolling_contact(mr[i, s], wi - omg[j], kr, law.mur * reff * law.kn * ov, dt)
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
                e_el += 0.5 * law.kn * ov * ov + (0.5 * fts * fts / law.ks if law.ks > 0.0 else 0.0)
                if roll is not None:
                    e_el += 0.5 * mrs * mrs / kr
                m += 1
                continue
            ft[i, s] = fts
            e_f += df
            e_v += dd
            if ov > ovfrac * min(ri, rj):
                status = 2
            if per is not None:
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
            if roll is not None:  # the rolling moment pair: +M_r on i, -M_r on j
                mr[i, s] = mrs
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
            fx, fy, mz, vxi, vyi, wi, xi, yi, xb[i, 0], xb[i, 1], mass[i], invm[i], invI[i], alpha, gx, gy,
            gravity, dt,
        )  # fmt: skip
        _store_row(i, fx, fy, mz, vxn, vyn, wn, xn, yn, dt, pos, vel, rot, omg, force, moment, acc)
        e_g += wg
        e_d += wd
        if d2i > dmax2:
            dmax2 = d2i
        elif not (d2i < 1e300):
            dmax2 = np.inf
    if per is not None:
        if not record:
            vir[c, VIR_XX] = sxx
            vir[c, VIR_XY] = sxy
            vir[c, VIR_YX] = syx
            vir[c, VIR_YY] = syy
            vir[c, VIR_KFX] = kfx
    return e_f, e_v, e_g, e_d, e_r, status, dmax2, m, e_el


@njit(**JIT_INLINE)
def _store_row(i, fx, fy, mz, vxn, vyn, wn, xn, yn, dt, pos, vel, rot, omg, force, moment, acc):
    """Write particle i's advanced state; its force (with gravity) and moment are kept for the next
    step's dashpot estimate, its accumulator is cleared."""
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


@njit(**JIT)
def advance_rows(i0, i1, b, h, prm):
    """Advance rows i0..i1-1 from the complete forces in b.acc (the parallel step's deferred rows).
    Returns (max squared displacement since the build m^2, gravity work J, damping J)."""
    p = prm[0]
    dt = p.dt
    gravity = p.gx != 0.0 or p.gy != 0.0
    pos, vel, rot, omg, mass = b.pos, b.vel, b.rot, b.omg, b.mass
    invm, invI, force, moment, acc, xb = b.invm, b.invI, b.force, b.moment, b.acc, h.x_build
    dmax2 = 0.0
    e_g = 0.0
    e_d = 0.0
    for i in range(np.uint64(i0), np.uint64(i1)):  # unsigned: see pair_sweep
        mz = acc[i, 2]
        fx, fy, vxn, vyn, wn, xn, yn, wg, wd, d2i = advance_one(
            acc[i, 0], acc[i, 1], mz, vel[i, 0], vel[i, 1], omg[i], pos[i, 0], pos[i, 1], xb[i, 0], xb[i, 1],
            mass[i], invm[i], invI[i], p.alpha, p.gx, p.gy, gravity, dt,
        )  # fmt: skip
        _store_row(i, fx, fy, mz, vxn, vyn, wn, xn, yn, dt, pos, vel, rot, omg, force, moment, acc)
        e_g += wg
        e_d += wd
        if d2i > dmax2:
            dmax2 = d2i
        elif not (d2i < 1e300):
            dmax2 = np.inf
    return dmax2, e_g, e_d
