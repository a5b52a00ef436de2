"""Walls: rigid segments with rounded ends, their contacts with disks, and their motion.

A disk touches the nearest point q of the segment (end caps included); the normal points from the disk
centre to q, so the wall plays the role of "j" in the contact convention of `contacts.py` and the force
on the wall is F = fn n + ft t. The wall's velocity at a point x is v + omega x (x - pivot).

Motion per step, after the particle update (all modes are plain arrays, combined per wall):
1. prescribed `vel`, `omega` are kept;
2. servo (servo_gain > 0): the velocity component along servo_dir is set to
   v = G (F . dir - F_target), G = g / (max(n_contacts, 1) kn_pw dt), clamped to |v| <= vmax;
3. follow (follow_rate != 0): vel_x = follow_rate (pivot_y - follow_yref);
4. translate end points and pivot by vel dt, then rotate the end points by omega dt about the pivot.

The boundary work (work done BY the walls ON the particles) is accumulated as
-(F . v_mid + M omega_mid) dt with the force and moment received by the wall and the mid-step velocity
(mean of the velocities before and after the update), which is the leapfrog-consistent power.
"""

from __future__ import annotations

import math

from numba import njit

from simshear.core import OVERLAP
from simshear.core.contacts import Kin, contact_force, dashpot_weight, elastic_energy, has_dashpot, law_row
from simshear.core.dispatch import BODIES, BOUNDARY, LAW, LISTS, RECORDS, WORK, bundle
from simshear.core.flags import JIT_HELPER, JIT_INLINE, JIT_STEP
from simshear.core.layout import T_DASHPOT, T_ELASTIC, T_FRICTION, T_ROLLING
from simshear.core.model import empty_history, load_history, rolling_active, store_history


@njit(**JIT_INLINE)
def nearest_point(px, py, ax, ay, bx, by):
    """Nearest point of segment [a, b] to p (m)."""
    ex = bx - ax
    ey = by - ay
    s = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    return ax + s * ex, ay + s * ey


@njit(**JIT_INLINE)
def wall_contact(lw, geo, vel, est, h, dt):
    """The contact model on a disk touching a wall (infinite mass, no acceleration), scalars only:
    geo = (overlap m, arm ai m, nx, ny, r_i m), vel = (vn, vt m/s, omega_i - omega_wall rad/s),
    est = (fx, fy N, mz N m, 1/m, 1/I, sqrt(m)): the particle's last force and moment for the dashpots'
    velocity estimate at t (sqrt(m) 0: no dashpot); lw the walls' `LawRow`, h the contact's history row
    (a tuple), dt s. Returns (fn N, ft N, sliding, d_friction J, d_dashpot J, M_r N m on the disk,
    d_rolling J, the new history row, (k, fn_el, ft_spring, k_t) for `contacts.elastic_energy`)."""
    ov, ai, nx, ny, ri = geo
    vn, vt, wrel = vel
    fx, fy, mz, im, iI, sqm = est
    vnd = vn
    vtd = vt
    sm = 0.0
    if sqm > 0.0:
        half = 0.5 * dt
        ax = half * fx * im
        ay = half * fy * im
        vnd = vn - (ax * nx + ay * ny)
        vtd = vt - (ay * nx - ax * ny) - half * mz * iI * ai
        sm = dashpot_weight(ov, vnd, dt) * sqm
    k = Kin(ov, ri, vn, vt, vnd, vtd, wrel, dt)
    fn, ft, fts, fn_el, kt, sl, df, dd, mr, dr, h = contact_force(lw, k, h, sm)
    return fn, ft, sl, df, dd, mr, dr, h, (k, fn_el, fts, kt)


@njit(**JIT_HELPER)
def zero_wall_records(wforce, wmoment, wncont):
    """Reset the per-wall force (W, 2), moment (W,) and contact count (W,) records."""
    for k in range(wforce.shape[0]):
        wforce[k, 0] = 0.0
        wforce[k, 1] = 0.0
        wmoment[k] = 0.0
        wncont[k] = 0


@njit(**JIT_STEP)
def wall_sweep(c, ref):
    """THE particle-wall sweep: the wall candidates cb[c]..cb[c+1]-1 (`work`) of the lists h (`Lists`),
    the candidates of chunk c's particles, against the walls of bnd, particles b (`Bodies`), with the
    walls' row of the contact model of `law`.

    Step (`rec` empty): forces into b.acc, history into h.wc_hist, the chunk's wall records
    work.wrec_*[c] reset and filled (the parallel step gives each chunk of particles its own records;
    candidates are sorted by particle), its energy terms added to work.tally[c]. Evaluation (`rec`, `layout.Records`,
    non-empty): nothing in the state is written; the contacts go to rows 0, 1, ... of the records, their
    number to work.count[0] and their elastic energy to the tally. With rolling resistance the disk gets
    the rolling moment M_r of its spring (R* = r_i, the relative spin omega_i - omega_wall) and the wall
    records -M_r. Returns the status (0, or OVERLAP)."""
    b = bundle(ref, BODIES)
    h = bundle(ref, LISTS)
    bnd = bundle(ref, BOUNDARY)
    law = bundle(ref, LAW)
    work = bundle(ref, WORK)
    rec = bundle(ref, RECORDS)
    record = rec.i.shape[0] > 0
    w = bnd
    wforce, wmoment, wncont = work.wrec_f[c], work.wrec_m[c], work.wrec_n[c]
    zero_wall_records(wforce, wmoment, wncont)
    p = law.prm[0]
    dt = p.dt
    ovfrac = p.overlap_limit
    lw = law_row(law, 1)
    dashpot = has_dashpot(lw)
    rolling = rolling_active(lw.rolling)
    dfric = 0.0
    ddash = 0.0
    droll = 0.0
    e_el = work.tally[c, T_ELASTIC]
    m = 0
    status = 0
    # arrays out of their bundles once (a field read inside the loop costs a reference count per read)
    pos, vel, omg, rad, acc = b.pos, b.vel, b.omg, b.rad, b.acc
    mass, invm, invI, force, moment = b.mass, b.invm, b.invI, b.force, b.moment
    wc_p, wc_w, hist = h.wc_p, h.wc_w, h.wc_hist
    p0, p1, wvel, womg, pivot = w.p0, w.p1, w.vel, w.omega, w.pivot
    r_i, r_j, r_point, r_normal, r_fn, r_ft, r_sliding, r_overlap, r_moment = rec
    for q in range(work.cb[c], work.cb[c + 1]):
        i = wc_p[q]
        k = wc_w[q]
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        qx, qy = nearest_point(xi, yi, p0[k, 0], p0[k, 1], p1[k, 0], p1[k, 1])
        dx = qx - xi
        dy = qy - yi
        d2 = dx * dx + dy * dy
        if d2 >= ri * ri or d2 == 0.0:
            if not record:
                store_history(hist, q, empty_history(lw))
            continue
        d = math.sqrt(d2)
        nx = dx / d
        ny = dy / d
        ov = ri - d
        if ov > ovfrac * ri:
            status = OVERLAP
        ai = ri - 0.5 * ov
        cx = xi + ai * nx
        cy = yi + ai * ny
        rx = cx - pivot[k, 0]
        ry = cy - pivot[k, 1]
        # wall point velocity minus particle point velocity (t = (-ny, nx), omega x (a n) = omega a t)
        wz = womg[k]
        dvx = wvel[k, 0] - wz * ry - (vel[i, 0] - omg[i] * ai * ny)
        dvy = wvel[k, 1] + wz * rx - (vel[i, 1] + omg[i] * ai * nx)
        vn = dvx * nx + dvy * ny
        vt = -dvx * ny + dvy * nx
        sqm = 0.0
        if dashpot and invm[i] > 0.0:
            sqm = math.sqrt(mass[i])
        fn, ft, sl, df, dd, mrs, dr, hn, st = wall_contact(
            lw, (ov, ai, nx, ny, ri), (vn, vt, omg[i] - wz),
            (force[i, 0], force[i, 1], moment[i], invm[i], invI[i], sqm), load_history(lw, hist, q), dt,
        )  # fmt: skip
        if record:
            r_i[m] = i
            r_j[m] = -(k + 1)
            r_point[m, 0] = cx
            r_point[m, 1] = cy
            r_normal[m, 0] = nx
            r_normal[m, 1] = ny
            r_fn[m] = fn
            r_ft[m] = ft
            r_sliding[m] = sl
            r_overlap[m] = ov
            r_moment[m] = mrs
            ee, er = elastic_energy(lw, st[0], st[1], st[2], st[3], mrs)
            e_el += ee
            if rolling:
                e_el += er
            m += 1
            continue
        store_history(hist, q, hn)
        dfric += df
        ddash += dd
        fx = fn * nx - ft * ny
        fy = fn * ny + ft * nx
        acc[i, 0] -= fx
        acc[i, 1] -= fy
        acc[i, 2] -= ai * ft
        wforce[k, 0] += fx
        wforce[k, 1] += fy
        wmoment[k] += rx * fy - ry * fx
        wncont[k] += 1
        if rolling:  # +M_r on the disk, -M_r (a couple) recorded by the wall
            droll += dr
            acc[i, 2] += mrs
            wmoment[k] -= mrs
    t = work.tally
    t[c, T_FRICTION] += dfric
    t[c, T_DASHPOT] += ddash
    t[c, T_ROLLING] += droll
    t[c, T_ELASTIC] = e_el
    if record:
        work.count[0] = m
    return status


@njit(**JIT_HELPER)
def move_walls(w, wdisp, kn_pw, dt):
    """Servo/follow velocity update, then translation and rotation of every wall of w (`WallSet`) by
    one step; wdisp (W,) m grows by each wall's displacement bound. Returns the boundary work of this
    step (J per m)."""
    p0, p1, wvel, womg, pivot = w.p0, w.p1, w.vel, w.omega, w.pivot
    sdir, starget, sgain, svmax = w.servo_dir, w.servo_target, w.servo_gain, w.servo_vmax
    frate, fyref, wforce, wmoment, wncont = w.follow_rate, w.follow_yref, w.force, w.moment, w.ncontacts
    work = 0.0
    for k in range(p0.shape[0]):
        vx0 = wvel[k, 0]
        vy0 = wvel[k, 1]
        vx = vx0
        vy = vy0
        if sgain[k] > 0.0:
            dx = sdir[k, 0]
            dy = sdir[k, 1]
            nc = wncont[k] if wncont[k] > 0 else 1
            g = sgain[k] / (nc * kn_pw * dt)
            v = g * (wforce[k, 0] * dx + wforce[k, 1] * dy - starget[k])
            vm = svmax[k]
            if v > vm:
                v = vm
            elif v < -vm:
                v = -vm
            along = vx * dx + vy * dy
            vx += (v - along) * dx
            vy += (v - along) * dy
        if frate[k] != 0.0:
            vx = frate[k] * (pivot[k, 1] - fyref[k])
        wvel[k, 0] = vx
        wvel[k, 1] = vy
        wz = womg[k]
        work -= (wforce[k, 0] * 0.5 * (vx0 + vx) + wforce[k, 1] * 0.5 * (vy0 + vy) + wmoment[k] * wz) * dt
        tx = vx * dt
        ty = vy * dt
        pivot[k, 0] += tx
        pivot[k, 1] += ty
        px = pivot[k, 0]
        py = pivot[k, 1]
        ra = 0.0
        if wz != 0.0:
            c = math.cos(wz * dt)
            s = math.sin(wz * dt)
            for p in (p0, p1):
                ux = p[k, 0] + tx - px
                uy = p[k, 1] + ty - py
                ra = max(ra, math.sqrt(ux * ux + uy * uy))
                p[k, 0] = px + c * ux - s * uy
                p[k, 1] = py + s * ux + c * uy
        else:
            p0[k, 0] += tx
            p0[k, 1] += ty
            p1[k, 0] += tx
            p1[k, 1] += ty
        wdisp[k] += math.sqrt(tx * tx + ty * ty) + abs(wz * dt) * ra
    return work
