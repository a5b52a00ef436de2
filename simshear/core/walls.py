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

from simshear.core.contacts import dashpot_weight, linear_contact, rolling_contact
from simshear.core.flags import JIT, JIT_INLINE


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
def wall_law(ov, vn, vt, nx, ny, ai, m, im, iI, fx, fy, mz, ft_old, law, dashpot, dt):
    """Contact law of a particle on a wall (infinite mass, no acceleration), scalars only: the dashpots
    use the particle velocity at t estimated from its last step's force fx, fy N and moment mz N m
    (see contacts.py); m kg, im = 1/m, iI = 1/I. Returns what `linear_contact` returns."""
    cn = 0.0
    ct = 0.0
    vnd = vn
    vtd = vt
    if dashpot and im > 0.0:
        h = 0.5 * dt
        ax = h * fx * im
        ay = h * fy * im
        vnd = vn - (ax * nx + ay * ny)
        vtd = vt - (ay * nx - ax * ny) - h * mz * iI * ai
        sm = dashpot_weight(ov, vnd, dt) * math.sqrt(m)
        cn = law.cbn * sm
        ct = law.cbt * sm
    return linear_contact(ov, vn, vt, vnd, vtd, ft_old, law.kn, law.ks, law.mu, cn, ct, dt)


@njit(**JIT)
def zero_wall_records(wforce, wmoment, wncont):
    """Reset the per-wall force (W, 2), moment (W,) and contact count (W,) records."""
    for k in range(wforce.shape[0]):
        wforce[k, 0] = 0.0
        wforce[k, 1] = 0.0
        wmoment[k] = 0.0
        wncont[k] = 0


@njit(**JIT)
def wall_sweep(c0, c1, b, h, w, law, dt, ovfrac, wforce, wmoment, wncont, rec, m, e_el, roll):
    """THE particle-wall sweep: candidates c0..c1-1 of the list h (`Lists`) against the walls w
    (`WallSet`), particles b (`Bodies`), contact law `law`.

    Step (`rec` empty): forces into b.acc, springs into h.wc_ft, ADDING to the wall records wforce
    (W, 2) N, wmoment (W,) N m, wncont (W,) (not zeroed here: the parallel step gives each chunk of
    particles its own records; candidates are sorted by particle). Evaluation (`rec` a non-empty `Records`): nothing in
    the state is written; each contact goes to row m, m + 1, ... of `rec` (`Records`) and its elastic
    energy is added to e_el. With rolling resistance (roll not None, as in `pairs.pair_sweep`) the disk gets the rolling moment
    M_r of its spring in h.wc_mr (R_eff = r_i, the relative spin omega_i - omega_wall) and the wall
    records -M_r. Returns (d_friction J, d_dashpot J, d_rolling J, status, m, e_el)."""
    record = rec.i.shape[0] > 0
    dfric = 0.0
    ddash = 0.0
    droll = 0.0
    status = 0
    dashpot = law.cbn > 0.0 or law.cbt > 0.0
    # arrays out of their bundles once (a field read inside the loop costs a reference count per read)
    pos, vel, omg, rad, acc = b.pos, b.vel, b.omg, b.rad, b.acc
    mass, invm, invI, force, moment = b.mass, b.invm, b.invI, b.force, b.moment
    wc_p, wc_w, wc_ft, wc_mr = h.wc_p, h.wc_w, h.wc_ft, h.wc_mr
    p0, p1, wvel, womg, pivot = w.p0, w.p1, w.vel, w.omega, w.pivot
    r_i, r_j, r_point, r_normal, r_fn, r_ft, r_sliding, r_overlap, r_moment = rec
    for c in range(c0, c1):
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
            if not record:
                wc_ft[c] = 0.0
                if roll is not None:
                    wc_mr[c] = 0.0
            continue
        d = math.sqrt(d2)
        nx = dx / d
        ny = dy / d
        ov = ri - d
        if ov > ovfrac * ri:
            status = 2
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
        fn, ft, fts, sl, df, dd = wall_law(
            ov, vn, vt, nx, ny, ai, mass[i], invm[i], invI[i], force[i, 0], force[i, 1], moment[i], wc_ft[c],
            law, dashpot, dt,
        )  # fmt: skip
        mrs = dr = 0.0
        kr = 1.0
        if roll is not None:
            kr = law.krf * ri * ri
            mrs, dr = rolling_contact(wc_mr[c], omg[i] - wz, kr, law.mur * ri * law.kn * ov, dt)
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
            e_el += 0.5 * law.kn * ov * ov + (0.5 * fts * fts / law.ks if law.ks > 0.0 else 0.0)
            if roll is not None:
                e_el += 0.5 * mrs * mrs / kr
            m += 1
            continue
        wc_ft[c] = fts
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
        if roll is not None:  # +M_r on the disk, -M_r (a couple) recorded by the wall
            wc_mr[c] = mrs
            droll += dr
            acc[i, 2] += mrs
            wmoment[k] -= mrs
    return dfric, ddash, droll, status, m, e_el


@njit(**JIT)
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
