"""The step loop: many DEM steps per call, entirely inside numba.

Order of operations in one step (the same in the serial and the parallel variant):

1. rebuild the neighbour and wall-candidate lists if the previous step flagged it (displacement
   criterion), carrying the tangential springs over; on slot overflow stop before the step;
2. particle-wall contacts over the candidate list (forces into the accumulator, wall force record);
3. particle-particle contacts over the half Verlet list, then (fused in the serial variant: as soon
   as the force on particle i is complete, i.e. after its own row) gravity, local damping and the
   leapfrog update of each particle;
4. wall motion: servo, follow, translation and rotation; boundary work;
5. time += dt, step += 1; status checks; flag a rebuild if a particle moved more than skin/2 (or a
   particle plus a wall more than skin) since the last build.

The serial fused sweep is valid because with a half list the force on i is complete once row i is
done: its other contributions come from rows k < i, and no later row reads the position or velocity
of i. The parallel variant splits the particles into contiguous chunks and runs ONE parallel region
per step: a chunk first takes the wall contacts of its own particles (the candidate list is sorted
by particle; `_wall_chunks`) into its own wall records, reduced after the region; then it adds
forces on particles it owns directly and forces on later particles into its own ghost window, and
updates each of its rows as soon as the row is done (fused, as in the serial sweep), except its
first rows that an earlier chunk reaches (`_ghost_windows`): those are updated serially after the
ghost windows are reduced. Earlier chunks read only those deferred rows, so no
chunk reads a particle another chunk has moved. No thread ids are used; the results do not depend on
which thread runs which chunk (checkpoints continue bit for bit).

Scalars are passed in `prm` (float64, indices P_*), counters in `ist` (int64, indices I_*), energy
accumulators in `energy` (float64, indices E_*), time in `clock` (1,).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from simshear.core import GHOST_GROW
from simshear.core.contacts import dashpot_weight, linear_contact
from simshear.core.flags import JIT, JIT_INLINE, JIT_PAR
from simshear.core.integrate import integrate_one
from simshear.core.neighbors import rebuild, rebuild_par
from simshear.core.walls import (
    move_walls,
    nearest_point,
    wall_forces,
    wall_forces_range,
    wall_law,
    zero_wall_records,
)

# prm indices
P_KN_PP, P_KS_PP, P_MU_PP, P_KN_PW, P_KS_PW, P_MU_PW = 0, 1, 2, 3, 4, 5
P_CBN_PP, P_CBT_PP, P_CBN_PW, P_CBT_PW = 6, 7, 8, 9
P_ALPHA, P_GX, P_GY, P_DT, P_SKIN, P_OVFRAC = 10, 11, 12, 13, 14, 15
P_BX0, P_BY0, P_BX1, P_BY1 = 16, 17, 18, 19
NPRM = 20
# ist indices
I_STEP, I_REBUILD, I_NREBUILD, I_STATUS, I_NEED_SLOTS, I_NEED_WC = 0, 1, 2, 3, 4, 5
NIST = 6
# energy indices
E_BOUNDARY, E_GRAVITY, E_FRICTION, E_DAMPING, E_DASHPOT = 0, 1, 2, 3, 4
NENERGY = 5


@njit(**JIT_INLINE)
def pair_law(
    dx,
    dy,
    d2,
    rs,
    ri,
    rj,
    dvx,
    dvy,
    wi,
    wj,
    ft_old,
    kn,
    ks,
    mu,
    cbn,
    cbt,
    dashpot,
    dt,
    adx,
    ady,
    awi,
    awj,
    sinv,
):
    """Geometry and law of one particle pair in contact (d2 < rs^2), scalars only (no array arguments,
    so nothing is reference-counted in the hot loop). With a dashpot, (adx, ady) is the change of the
    relative velocity and awi, awj of the spins over half a step estimated from the last step's forces,
    sinv = 1/m_i + 1/m_j. Returns (Fx, Fy on j N, ft N, arm_i m, arm_j m, spring to store N, overlap m,
    d_friction J, d_dashpot J, sliding)."""
    d = math.sqrt(d2)
    inv = 1.0 / d
    nx = dx * inv
    ny = dy * inv
    ov = rs - d
    ai = ri - 0.5 * ov
    aj = rj - 0.5 * ov
    vn = dvx * nx + dvy * ny
    vt = dvy * nx - dvx * ny - (wi * ai + wj * aj)
    cn = 0.0
    ct = 0.0
    vnd = vn
    vtd = vt
    if dashpot and sinv > 0.0:
        ex = dvx + adx
        ey = dvy + ady
        vnd = ex * nx + ey * ny
        vtd = ey * nx - ex * ny - ((wi + awi) * ai + (wj + awj) * aj)
        sm = dashpot_weight(ov, vnd, dt) / math.sqrt(sinv)
        cn = cbn * sm
        ct = cbt * sm
    fn, ft, fts, sl, df, dd = linear_contact(ov, vn, vt, vnd, vtd, ft_old, kn, ks, mu, cn, ct, dt)
    return fn * nx - ft * ny, fn * ny + ft * nx, ft, ai, aj, fts, ov, df, dd, sl


@njit(**JIT)
def _bbox_ok(pos, prm):
    bx0 = prm[P_BX0]
    by0 = prm[P_BY0]
    bx1 = prm[P_BX1]
    by1 = prm[P_BY1]
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        if not (x >= bx0 and x <= bx1 and y >= by0 and y <= by1):
            return False
    return True


@njit(**JIT)
def _wall_max(wdisp):
    m = 0.0
    for k in range(wdisp.shape[0]):
        m = max(m, wdisp[k])
    return m


@njit(**JIT)
def run_serial(
    nsteps,
    pos,
    vel,
    rot,
    omg,
    rad,
    mass,
    invm,
    invI,
    force,
    moment,
    acc,
    nbr,
    cnt,
    ft,
    xb,
    nbr_s,
    cnt_s,
    ft_s,
    wc_p,
    wc_w,
    wc_ft,
    wc_n,
    wc_p_s,
    wc_w_s,
    wc_ft_s,
    p0,
    p1,
    wvel,
    womg,
    pivot,
    sdir,
    starget,
    sgain,
    svmax,
    frate,
    fyref,
    wforce,
    wmoment,
    wncont,
    wdisp,
    prm,
    energy,
    ist,
    clock,
):
    """Serial step loop (fused pair sweep and update). Returns the number of steps done."""
    n = pos.shape[0]
    nw = p0.shape[0]
    kn = prm[P_KN_PP]
    ks = prm[P_KS_PP]
    mu = prm[P_MU_PP]
    cbn = prm[P_CBN_PP]
    cbt = prm[P_CBT_PP]
    dashpot = cbn > 0.0 or cbt > 0.0
    alpha = prm[P_ALPHA]
    gx = prm[P_GX]
    gy = prm[P_GY]
    gravity = gx != 0.0 or gy != 0.0
    dt = prm[P_DT]
    skin = prm[P_SKIN]
    ovfrac = prm[P_OVFRAC]
    e_b = energy[E_BOUNDARY]
    e_g = energy[E_GRAVITY]
    e_f = energy[E_FRICTION]
    e_d = energy[E_DAMPING]
    e_v = energy[E_DASHPOT]
    t = clock[0]
    done = 0
    status = 0
    for _ in range(nsteps):
        if ist[I_REBUILD] != 0:
            st, ns, nc = rebuild(
                pos,
                rad,
                skin,
                nbr,
                cnt,
                ft,
                nbr_s,
                cnt_s,
                ft_s,
                xb,
                wc_p,
                wc_w,
                wc_ft,
                wc_n,
                wc_p_s,
                wc_w_s,
                wc_ft_s,
                p0,
                p1,
                wdisp,
            )
            if st != 0:
                ist[I_NEED_SLOTS] = ns
                ist[I_NEED_WC] = nc
                status = st
                break
            ist[I_REBUILD] = 0
            ist[I_NREBUILD] += 1
            if not _bbox_ok(pos, prm):
                status = 3
                break
        if nw > 0:
            df, dd, st = wall_forces(
                pos,
                vel,
                omg,
                rad,
                mass,
                invm,
                invI,
                force,
                moment,
                acc,
                wc_p,
                wc_w,
                wc_ft,
                wc_n[0],
                p0,
                p1,
                wvel,
                womg,
                pivot,
                wforce,
                wmoment,
                wncont,
                prm[P_KN_PW],
                prm[P_KS_PW],
                prm[P_MU_PW],
                prm[P_CBN_PW],
                prm[P_CBT_PW],
                dt,
                ovfrac,
                True,
            )
            e_f += df
            e_v += dd
            if st != 0:
                status = st
        dmax2 = 0.0
        for i in range(n):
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
            for s in range(cnt[i]):
                j = np.uint64(nbr[i, s])  # unsigned: no wraparound code per access (see _sweep_chunk)
                dx = pos[j, 0] - xi
                dy = pos[j, 1] - yi
                rj = rad[j]
                rs = ri + rj
                d2 = dx * dx + dy * dy
                if d2 >= rs * rs:
                    ft[i, s] = 0.0
                    continue
                adx = ady = awi = awj = sinv = 0.0
                if dashpot:
                    h = 0.5 * dt
                    adx = h * (force[j, 0] * invm[j] - force[i, 0] * invm[i])
                    ady = h * (force[j, 1] * invm[j] - force[i, 1] * invm[i])
                    awi = h * moment[i] * invI[i]
                    awj = h * moment[j] * invI[j]
                    sinv = invm[i] + invm[j]
                fxj, fyj, ftc, ai, aj, fts, ov, df, dd, sl = pair_law(
                    dx,
                    dy,
                    d2,
                    rs,
                    ri,
                    rj,
                    vel[j, 0] - vxi,
                    vel[j, 1] - vyi,
                    wi,
                    omg[j],
                    ft[i, s],
                    kn,
                    ks,
                    mu,
                    cbn,
                    cbt,
                    dashpot,
                    dt,
                    adx,
                    ady,
                    awi,
                    awj,
                    sinv,
                )
                ft[i, s] = fts
                e_f += df
                e_v += dd
                if ov > ovfrac * min(ri, rj):
                    status = 2
                acc[j, 0] += fxj
                acc[j, 1] += fyj
                acc[j, 2] -= aj * ftc
                fx -= fxj
                fy -= fyj
                mz -= ai * ftc
            fx, fy, vxn, vyn, wn, wg, wd = integrate_one(
                fx,
                fy,
                mz,
                vxi,
                vyi,
                wi,
                mass[i],
                invm[i],
                invI[i],
                alpha,
                gx,
                gy,
                gravity,
                dt,
            )
            force[i, 0] = fx
            force[i, 1] = fy
            moment[i] = mz
            vel[i, 0] = vxn
            vel[i, 1] = vyn
            omg[i] = wn
            xn = pos[i, 0] + vxn * dt
            yn = pos[i, 1] + vyn * dt
            pos[i, 0] = xn
            pos[i, 1] = yn
            rot[i] += wn * dt
            ex = xn - xb[i, 0]
            ey = yn - xb[i, 1]
            d2i = ex * ex + ey * ey
            acc[i, 0] = 0.0
            acc[i, 1] = 0.0
            acc[i, 2] = 0.0
            e_g += wg
            e_d += wd
            if d2i > dmax2:
                dmax2 = d2i
            elif not (d2i < 1e300):
                status = 1
        if nw > 0:
            e_b += move_walls(
                p0,
                p1,
                wvel,
                womg,
                pivot,
                sdir,
                starget,
                sgain,
                svmax,
                frate,
                fyref,
                wforce,
                wmoment,
                wncont,
                wdisp,
                prm[P_KN_PW],
                dt,
            )
        t += dt
        done += 1
        ist[I_STEP] += 1
        if not (dmax2 < 1e300):
            status = 1
        if status != 0:
            break
        dm = math.sqrt(dmax2)
        if 2.0 * dm >= skin or dm + _wall_max(wdisp) >= skin:
            ist[I_REBUILD] = 1
    ist[I_STATUS] = status
    energy[E_BOUNDARY] = e_b
    energy[E_GRAVITY] = e_g
    energy[E_FRICTION] = e_f
    energy[E_DAMPING] = e_d
    energy[E_DASHPOT] = e_v
    clock[0] = t
    return done


@njit(**JIT)
def _sweep_chunk(
    i0, i1, d1, pos, vel, rot, omg, rad, mass, invm, invI, force, moment, acc, xb, nbr, cnt, ft, ghost, c, prm
):
    """Pair forces of rows i0..i1-1: forces on owned particles (< i1) into acc, on later ones into
    ghost[c, j - i1]; rows i >= d1 are then updated at once (fused, as in the serial loop): their force
    is complete, since no earlier chunk reaches them, and no other chunk reads them. Rows i0..d1-1 may
    still receive ghost forces from earlier chunks (and earlier chunks read their positions during
    the sweep); they are left in acc for `_update_chunk` after the ghost reduction.
    Returns (d_friction J, d_dashpot J, status, max squared displacement since the build m^2 (inf on
    a non-finite position), gravity work J, damping dissipation J) of the rows it updated."""
    kn = prm[P_KN_PP]
    ks = prm[P_KS_PP]
    mu = prm[P_MU_PP]
    cbn = prm[P_CBN_PP]
    cbt = prm[P_CBT_PP]
    dashpot = cbn > 0.0 or cbt > 0.0
    dt = prm[P_DT]
    ovfrac = prm[P_OVFRAC]
    alpha = prm[P_ALPHA]
    gx = prm[P_GX]
    gy = prm[P_GY]
    gravity = gx != 0.0 or gy != 0.0
    e_f = 0.0
    e_v = 0.0
    e_g = 0.0
    e_d = 0.0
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
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = omg[i]
        fx = 0.0
        fy = 0.0
        mz = 0.0
        for s in range(cnt[i]):
            j = np.uint64(nbr[i, s])
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            rj = rad[j]
            rs = ri + rj
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                ft[i, s] = 0.0
                continue
            adx = ady = awi = awj = sinv = 0.0
            if dashpot:
                h = 0.5 * dt
                adx = h * (force[j, 0] * invm[j] - force[i, 0] * invm[i])
                ady = h * (force[j, 1] * invm[j] - force[i, 1] * invm[i])
                awi = h * moment[i] * invI[i]
                awj = h * moment[j] * invI[j]
                sinv = invm[i] + invm[j]
            fxj, fyj, ftc, ai, aj, fts, ov, df, dd, sl = pair_law(
                dx,
                dy,
                d2,
                rs,
                ri,
                rj,
                vel[j, 0] - vxi,
                vel[j, 1] - vyi,
                wi,
                omg[j],
                ft[i, s],
                kn,
                ks,
                mu,
                cbn,
                cbt,
                dashpot,
                dt,
                adx,
                ady,
                awi,
                awj,
                sinv,
            )
            ft[i, s] = fts
            e_f += df
            e_v += dd
            if ov > ovfrac * min(ri, rj):
                status = 2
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
        if i < ud1:
            acc[i, 0] += fx
            acc[i, 1] += fy
            acc[i, 2] += mz
            continue
        fx, fy, vxn, vyn, wn, wg, wd = integrate_one(
            acc[i, 0] + fx,
            acc[i, 1] + fy,
            acc[i, 2] + mz,
            vxi,
            vyi,
            wi,
            mass[i],
            invm[i],
            invI[i],
            alpha,
            gx,
            gy,
            gravity,
            dt,
        )
        force[i, 0] = fx
        force[i, 1] = fy
        moment[i] = acc[i, 2] + mz
        vel[i, 0] = vxn
        vel[i, 1] = vyn
        omg[i] = wn
        xn = xi + vxn * dt
        yn = yi + vyn * dt
        pos[i, 0] = xn
        pos[i, 1] = yn
        rot[i] += wn * dt
        ex = xn - xb[i, 0]
        ey = yn - xb[i, 1]
        d2i = ex * ex + ey * ey
        acc[i, 0] = 0.0
        acc[i, 1] = 0.0
        acc[i, 2] = 0.0
        e_g += wg
        e_d += wd
        if d2i > dmax2:
            dmax2 = d2i
        elif not (d2i < 1e300):
            dmax2 = np.inf
    return e_f, e_v, status, dmax2, e_g, e_d


@njit(**JIT)
def _update_chunk(i0, i1, pos, vel, rot, omg, mass, invm, invI, force, moment, acc, xb, prm):
    alpha = prm[P_ALPHA]
    gx = prm[P_GX]
    gy = prm[P_GY]
    gravity = gx != 0.0 or gy != 0.0
    dt = prm[P_DT]
    dmax2 = 0.0
    e_g = 0.0
    e_d = 0.0
    for i in range(np.uint64(i0), np.uint64(i1)):  # unsigned: see _sweep_chunk
        fx_, fy_, vxn, vyn, wn, wg, wd = integrate_one(
            acc[i, 0],
            acc[i, 1],
            acc[i, 2],
            vel[i, 0],
            vel[i, 1],
            omg[i],
            mass[i],
            invm[i],
            invI[i],
            alpha,
            gx,
            gy,
            gravity,
            dt,
        )
        force[i, 0] = fx_
        force[i, 1] = fy_
        moment[i] = acc[i, 2]
        vel[i, 0] = vxn
        vel[i, 1] = vyn
        omg[i] = wn
        xn = pos[i, 0] + vxn * dt
        yn = pos[i, 1] + vyn * dt
        pos[i, 0] = xn
        pos[i, 1] = yn
        rot[i] += wn * dt
        ex = xn - xb[i, 0]
        ey = yn - xb[i, 1]
        d2i = ex * ex + ey * ey
        acc[i, 0] = 0.0
        acc[i, 1] = 0.0
        acc[i, 2] = 0.0
        e_g += wg
        e_d += wd
        if d2i > dmax2:
            dmax2 = d2i
        elif not (d2i < 1e300):
            dmax2 = np.inf
    return dmax2, e_g, e_d


@njit(**JIT)
def _ghost_windows(nbr, cnt, bounds, gwin, dfirst):
    """gwin[c]: how far past its end chunk c's rows reach (ghost rows); dfirst[c]: the first row of
    chunk c that no earlier chunk reaches (rows before it are updated after the ghost reduction).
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


@njit(**JIT_PAR)
def run_parallel(
    nsteps,
    pos,
    vel,
    rot,
    omg,
    rad,
    mass,
    invm,
    invI,
    force,
    moment,
    acc,
    nbr,
    cnt,
    ft,
    xb,
    nbr_s,
    cnt_s,
    ft_s,
    wc_p,
    wc_w,
    wc_ft,
    wc_n,
    wc_p_s,
    wc_w_s,
    wc_ft_s,
    p0,
    p1,
    wvel,
    womg,
    pivot,
    sdir,
    starget,
    sgain,
    svmax,
    frate,
    fyref,
    wforce,
    wmoment,
    wncont,
    wdisp,
    prm,
    energy,
    ist,
    clock,
    nchunk,
):
    """Parallel step loop over `nchunk` contiguous particle chunks; same results as `run_serial` up to
    the order of force summation. Returns the number of steps done."""
    n = pos.shape[0]
    nw = p0.shape[0]
    dt = prm[P_DT]
    skin = prm[P_SKIN]
    ovfrac = prm[P_OVFRAC]
    e_b = energy[E_BOUNDARY]
    e_g = energy[E_GRAVITY]
    e_f = energy[E_FRICTION]
    e_d = energy[E_DAMPING]
    e_v = energy[E_DASHPOT]
    t = clock[0]
    bounds = np.empty(nchunk + 1, dtype=np.int64)
    for c in range(nchunk + 1):
        bounds[c] = (n * c) // nchunk
    gwin = np.zeros(nchunk, dtype=np.int64)
    dfirst = np.zeros(nchunk, dtype=np.int64)
    gmax = _ghost_windows(nbr, cnt, bounds, gwin, dfirst)
    ghost = np.zeros((nchunk, gmax, 3))
    c_f = np.zeros(nchunk)
    c_v = np.zeros(nchunk)
    c_s = np.zeros(nchunk, dtype=np.int64)
    c_d2 = np.zeros(nchunk)
    c_g = np.zeros(nchunk)
    c_d = np.zeros(nchunk)
    # wall contacts inside the parallel region: chunk c takes the candidates of its own particles
    # (candidates are sorted by particle), into its own wall records, reduced after the region
    cb = np.zeros(nchunk + 1, dtype=np.int64)
    _wall_chunks(wc_p, wc_n[0], bounds, cb)
    wf_c = np.zeros((nchunk, nw, 2))
    wm_c = np.zeros((nchunk, nw))
    wn_c = np.zeros((nchunk, nw), dtype=wncont.dtype)
    c_wf = np.zeros(nchunk)
    c_wd = np.zeros(nchunk)
    c_ws = np.zeros(nchunk, dtype=np.int64)
    done = 0
    status = 0
    for _ in range(nsteps):
        if ist[I_REBUILD] != 0:
            st, ns, nc = rebuild_par(
                pos,
                rad,
                skin,
                nbr,
                cnt,
                ft,
                nbr_s,
                cnt_s,
                ft_s,
                xb,
                wc_p,
                wc_w,
                wc_ft,
                wc_n,
                wc_p_s,
                wc_w_s,
                wc_ft_s,
                p0,
                p1,
                wdisp,
                nchunk,
            )
            if st != 0:
                ist[I_NEED_SLOTS] = ns
                ist[I_NEED_WC] = nc
                status = st
                break
            ist[I_REBUILD] = 0
            ist[I_NREBUILD] += 1
            if not _bbox_ok(pos, prm):
                status = 3
                break
            g2 = _ghost_windows(nbr, cnt, bounds, gwin, dfirst)
            if g2 > ghost.shape[1]:
                # The windows outgrew the buffer: return (the rebuild is done, the step not begun) and
                # let the Engine call again, which sizes the buffer at entry. Never reallocate `ghost`
                # here: numba 0.68's array analysis (parallel=True) gives an array re-bound in the loop
                # around a prange the shape of its first allocation (the class of numba issue #6597),
                # so the "larger" buffer had the old size, the sweep wrote past its end (no bounds
                # checks) and the ghost forces of the step were lost or landed on other rows (issue 10
                # case 18: excessive overlap at step 8027 of configs/tiny.yaml with 3 threads).
                status = GHOST_GROW
                break
            _wall_chunks(wc_p, wc_n[0], bounds, cb)
        # one parallel region per step: pair sweep fused with the update of the rows no other chunk
        # touches; then (serially) ghost forces and the update of the few rows that received them
        for c in prange(nchunk):
            if nw > 0:
                wf = wf_c[c]
                wm = wm_c[c]
                wn = wn_c[c]
                zero_wall_records(wf, wm, wn)
                wdf, wdd, wst = wall_forces_range(
                    cb[c],
                    cb[c + 1],
                    pos,
                    vel,
                    omg,
                    rad,
                    mass,
                    invm,
                    invI,
                    force,
                    moment,
                    acc,
                    wc_p,
                    wc_w,
                    wc_ft,
                    p0,
                    p1,
                    wvel,
                    womg,
                    pivot,
                    wf,
                    wm,
                    wn,
                    prm[P_KN_PW],
                    prm[P_KS_PW],
                    prm[P_MU_PW],
                    prm[P_CBN_PW],
                    prm[P_CBT_PW],
                    dt,
                    ovfrac,
                    True,
                )
                c_wf[c] = wdf
                c_wd[c] = wdd
                c_ws[c] = wst
            a, b, s, d2c, g, d = _sweep_chunk(
                bounds[c],
                bounds[c + 1],
                dfirst[c],
                pos,
                vel,
                rot,
                omg,
                rad,
                mass,
                invm,
                invI,
                force,
                moment,
                acc,
                xb,
                nbr,
                cnt,
                ft,
                ghost,
                c,
                prm,
            )
            c_f[c] = a
            c_v[c] = b
            c_s[c] = s
            c_d2[c] = d2c
            c_g[c] = g
            c_d[c] = d
        if nw > 0:
            zero_wall_records(wforce, wmoment, wncont)
            for c in range(nchunk):
                for k in range(nw):
                    wforce[k, 0] += wf_c[c, k, 0]
                    wforce[k, 1] += wf_c[c, k, 1]
                    wmoment[k] += wm_c[c, k]
                    wncont[k] += wn_c[c, k]
                e_f += c_wf[c]
                e_v += c_wd[c]
                if c_ws[c] != 0:
                    status = c_ws[c]
        dmax2 = 0.0
        for c in range(nchunk):
            i1 = bounds[c + 1]
            for g in range(gwin[c]):
                acc[i1 + g, 0] += ghost[c, g, 0]
                acc[i1 + g, 1] += ghost[c, g, 1]
                acc[i1 + g, 2] += ghost[c, g, 2]
                ghost[c, g, 0] = 0.0
                ghost[c, g, 1] = 0.0
                ghost[c, g, 2] = 0.0
            e_f += c_f[c]
            e_v += c_v[c]
            if c_s[c] != 0:
                status = c_s[c]
            dmax2 = max(dmax2, c_d2[c])
            e_g += c_g[c]
            e_d += c_d[c]
        for c in range(nchunk):
            a, b, d = _update_chunk(
                bounds[c], dfirst[c], pos, vel, rot, omg, mass, invm, invI, force, moment, acc, xb, prm
            )
            dmax2 = max(dmax2, a)
            e_g += b
            e_d += d
        if nw > 0:
            e_b += move_walls(
                p0,
                p1,
                wvel,
                womg,
                pivot,
                sdir,
                starget,
                sgain,
                svmax,
                frate,
                fyref,
                wforce,
                wmoment,
                wncont,
                wdisp,
                prm[P_KN_PW],
                dt,
            )
        t += dt
        done += 1
        ist[I_STEP] += 1
        if not (dmax2 < 1e300):
            status = 1
        if status != 0:
            break
        dm = math.sqrt(dmax2)
        if 2.0 * dm >= skin or dm + _wall_max(wdisp) >= skin:
            ist[I_REBUILD] = 1
    ist[I_STATUS] = status
    energy[E_BOUNDARY] = e_b
    energy[E_GRAVITY] = e_g
    energy[E_FRICTION] = e_f
    energy[E_DAMPING] = e_d
    energy[E_DASHPOT] = e_v
    clock[0] = t
    return done


@njit(**JIT)
def evaluate_contacts(
    pos,
    vel,
    omg,
    rad,
    mass,
    invm,
    invI,
    force,
    moment,
    nbr,
    cnt,
    ft,
    wc_p,
    wc_w,
    wc_ft,
    nwc,
    p0,
    p1,
    wvel,
    womg,
    pivot,
    prm,
    ci,
    cj,
    point,
    normal,
    fn_out,
    ft_out,
    slide,
    overlap,
):
    """Contacts at the current configuration, exactly as the next step will see them (the spring
    increment and the slider are applied to a copy; nothing is written to the state).
    Fills the output arrays (capacity >= N*S + C) and returns (M, elastic energy J): the elastic
    energy is sum (kn overlap)^2 / (2 kn) + ft_spring^2 / (2 ks) over the contacts."""
    kn = prm[P_KN_PP]
    ks = prm[P_KS_PP]
    mu = prm[P_MU_PP]
    cbn = prm[P_CBN_PP]
    cbt = prm[P_CBT_PP]
    dt = prm[P_DT]
    m = 0
    e_el = 0.0
    for i in range(pos.shape[0]):
        for s in range(cnt[i]):
            j = nbr[i, s]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            rs = rad[i] + rad[j]
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                continue
            d = math.sqrt(d2)
            nx = dx / d
            ny = dy / d
            ov = rs - d
            ai = rad[i] - 0.5 * ov
            aj = rad[j] - 0.5 * ov
            dvx = vel[j, 0] - vel[i, 0]
            dvy = vel[j, 1] - vel[i, 1]
            vn = dvx * nx + dvy * ny
            vt = dvy * nx - dvx * ny - (omg[i] * ai + omg[j] * aj)
            adx = ady = awi = awj = sinv = 0.0
            if cbn > 0.0 or cbt > 0.0:
                h = 0.5 * dt
                adx = h * (force[j, 0] * invm[j] - force[i, 0] * invm[i])
                ady = h * (force[j, 1] * invm[j] - force[i, 1] * invm[i])
                awi = h * moment[i] * invI[i]
                awj = h * moment[j] * invI[j]
                sinv = invm[i] + invm[j]
            fxj, fyj, ftc, ai, aj, fts, ov, df, dd, sl = pair_law(
                dx,
                dy,
                d2,
                rs,
                rad[i],
                rad[j],
                dvx,
                dvy,
                omg[i],
                omg[j],
                ft[i, s],
                kn,
                ks,
                mu,
                cbn,
                cbt,
                cbn > 0.0 or cbt > 0.0,
                dt,
                adx,
                ady,
                awi,
                awj,
                sinv,
            )
            fn = fxj * nx + fyj * ny
            ci[m] = i
            cj[m] = j
            point[m, 0] = pos[i, 0] + ai * nx
            point[m, 1] = pos[i, 1] + ai * ny
            normal[m, 0] = nx
            normal[m, 1] = ny
            fn_out[m] = fn
            ft_out[m] = ftc
            slide[m] = sl
            overlap[m] = ov
            e_el += 0.5 * kn * ov * ov + (0.5 * fts * fts / ks if ks > 0.0 else 0.0)
            m += 1
    kn = prm[P_KN_PW]
    ks = prm[P_KS_PW]
    mu = prm[P_MU_PW]
    cbn = prm[P_CBN_PW]
    cbt = prm[P_CBT_PW]
    for c in range(nwc):
        i = wc_p[c]
        k = wc_w[c]
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        qx, qy = nearest_point(xi, yi, p0[k, 0], p0[k, 1], p1[k, 0], p1[k, 1])
        dx = qx - xi
        dy = qy - yi
        d2 = dx * dx + dy * dy
        if d2 >= ri * ri or d2 == 0.0:
            continue
        d = math.sqrt(d2)
        nx = dx / d
        ny = dy / d
        ov = ri - d
        ai = ri - 0.5 * ov
        cx = xi + ai * nx
        cy = yi + ai * ny
        rx = cx - pivot[k, 0]
        ry = cy - pivot[k, 1]
        wz = womg[k]
        dvx = wvel[k, 0] - wz * ry - (vel[i, 0] - omg[i] * ai * ny)
        dvy = wvel[k, 1] + wz * rx - (vel[i, 1] + omg[i] * ai * nx)
        vn = dvx * nx + dvy * ny
        vt = -dvx * ny + dvy * nx
        fn, ftc, fts, sl, df, dd = wall_law(
            i,
            ov,
            vn,
            vt,
            nx,
            ny,
            ai,
            mass,
            invm,
            invI,
            force,
            moment,
            wc_ft[c],
            kn,
            ks,
            mu,
            cbn,
            cbt,
            cbn > 0.0 or cbt > 0.0,
            dt,
        )
        ci[m] = i
        cj[m] = -(k + 1)
        point[m, 0] = cx
        point[m, 1] = cy
        normal[m, 0] = nx
        normal[m, 1] = ny
        fn_out[m] = fn
        ft_out[m] = ftc
        slide[m] = sl
        overlap[m] = ov
        e_el += 0.5 * kn * ov * ov + (0.5 * fts * fts / ks if ks > 0.0 else 0.0)
        m += 1
    return m, e_el
