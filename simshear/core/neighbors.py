"""Neighbour search: a cell list that builds a HALF Verlet list (partners j > i, int32, a fixed number
of slots per particle) and the particle-wall candidate list, both with a skin.

A pair (i, j) is listed when |x_j - x_i| < r_i + r_j + skin, a particle-wall candidate when the
distance to the segment is < r_i + skin. The lists stay valid while no particle has moved more than
skin/2 and no particle plus wall moved more than skin together since the build; the step loop checks
that and rebuilds. Each slot's (and each candidate's) history row, whatever the contact model keeps in
it, is carried over by matching the partner.

Particles are put in cell order once at setup (`spatial_order`): rows of cells, so that the partners
j > i of i lie within about two rows of cells after i in memory, which keeps the sweep cache-resident
and makes the parallel chunks' overlap (ghost window) small.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from simshear.core import CELL_TOO_SMALL, OUT_OF_BOUNDS, SLOT_OVERFLOW, WALL_OVERFLOW
from simshear.core.dispatch import BODIES, BOUNDARY, CLOCK, K_FINISH, K_ROWS, LISTS, WORK, bundle, call
from simshear.core.flags import JIT_HELPER, JIT_INLINE, JIT_STEP, JIT_STEP_PAR
from simshear.core.periodic import is_periodic, min_image, wrap_for_build
from simshear.core.walls import nearest_point


def spatial_order(pos: np.ndarray, cell: float) -> np.ndarray:
    """Permutation putting particles in row-major cell order (cells of `cell` m); stable inside a cell."""
    x = pos[:, 0] - pos[:, 0].min()
    y = pos[:, 1] - pos[:, 1].min()
    cx = np.floor(x / cell).astype(np.int64)
    cy = np.floor(y / cell).astype(np.int64)
    return np.lexsort((x, cx, cy))


def grid_capacity(n: int) -> int:
    """Length of the int64 buffer `cell_grid` works in for n particles: at most 4 n + 16 cells (the grid
    is coarsened beyond that), each with its start and fill position, and each particle's cell and
    place (`layout.Work.grid`)."""
    cells = 4 * int(n) + 16
    size = 2 * cells + 1 + 2 * int(n)
    return size


@njit(**JIT_HELPER)
def cell_grid(pos, h, n, cell, buf):
    """Counting-sort cell list with cells of at least h m: over the periodic cell (`layout.BOX`, the
    particles wrapped into it), else over the bounding box of the particles; at most 4 n + 16 cells (a
    coarser grid beyond: a single escaped particle, or a dilute periodic cell, must not make it huge).
    Works in `buf` (`grid_capacity(n)` int64; nothing is allocated). Returns (xmin, ymin, hx, hy, nx, ny,
    start (ncell+1,), items (n,)), views of buf; a periodic cell of fewer than 3 x 3 cells gives nx or
    ny < 3 (the caller refuses it) and an empty grid."""
    cap = 4 * n + 16
    if is_periodic(cell):
        bx = cell[0]
        nx = np.int64(bx.lx / h)
        ny = np.int64(bx.ly / h)
        if nx < 3 or ny < 3:
            return bx.x0, bx.y0, h, h, nx, ny, buf[:1], buf[1:1]
        while nx * ny > cap:  # fewer, larger cells (each still >= h), never fewer than 3 a side
            if nx >= ny and nx > 3:
                nx = max(3, (2 * nx) // 3)
            else:
                ny = max(3, (2 * ny) // 3)
        return _fill_grid(pos, n, (bx.x0, bx.y0, bx.lx / nx, bx.ly / ny), nx, ny, buf)
    xmin = pos[0, 0]
    xmax = xmin
    ymin = pos[0, 1]
    ymax = ymin
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
    while True:
        nx = np.int64((xmax - xmin) / h) + 1
        ny = np.int64((ymax - ymin) / h) + 1
        if nx * ny <= cap:
            break
        h *= 1.5
    return _fill_grid(pos, n, (xmin, ymin, h, h), nx, ny, buf)


@njit(**JIT_HELPER)
def _fill_grid(pos, n, frame, nx, ny, buf):
    """The counting sort of `cell_grid` into buf: start (ncell + 1,), the fill positions (ncell,), each
    particle's cell (n,) and the particles in cell order, items (n,)."""
    xmin, ymin, hx, hy = frame
    ncell = nx * ny
    start = buf[: ncell + 1]
    fill = buf[ncell + 1 : 2 * ncell + 1]
    cid = buf[2 * ncell + 1 : 2 * ncell + 1 + n]
    items = buf[2 * ncell + 1 + n : 2 * ncell + 1 + 2 * n]
    for c in range(ncell + 1):
        start[c] = 0
    for i in range(n):
        # min(): a wrapped coordinate may round to the cell's far edge
        c = min(np.int64((pos[i, 0] - xmin) / hx), nx - 1) + nx * min(
            np.int64((pos[i, 1] - ymin) / hy), ny - 1
        )
        cid[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    for c in range(ncell):
        fill[c] = start[c]
    for i in range(n):
        c = cid[i]
        items[fill[c]] = i
        fill[c] += 1
    return xmin, ymin, hx, hy, nx, ny, start, items


@njit(**JIT_STEP)
def build_rows(i0, i1, sref, grid, skin):
    """Half Verlet rows i0..i1-1 of the scratch lists of h (`Lists`) of the state `sref` (`dispatch.state`),
    each partner's history row carried over from the old rows, over the `cell_grid` result `grid` (skin m);
    in a periodic cell the partners are found through the cell's images (the rows of cells across the top
    and bottom shifted by the offset). Returns the largest number of partners any of these rows needed (>
    slots means overflow). A kernel (slot K_ROWS) that the serial and the parallel rebuild call by address."""
    b = bundle(sref, BODIES)
    h = bundle(sref, LISTS)
    cell = bundle(sref, BOUNDARY).cell
    pos, rad = b.pos, b.rad
    xmin, ymin, hx, hy, nx, ny, start, items = grid
    per = is_periodic(cell)
    bx = cell[0]
    lx, ly, off = bx.lx, bx.ly, bx.offset
    ilx = 1.0 / lx if lx > 0.0 else 0.0
    ily = 1.0 / ly if ly > 0.0 else 0.0
    rmax = 0.5 * (min(hx, hy) - skin)  # cells are at least 2 r_max + skin wide
    nbr_old, cnt_old, hist_old, nbr_new, hist_new = h.nbr, h.cnt, h.hist, h.s_nbr, h.s_hist
    cnt_new = h.s_cnt
    slots = h.s_nbr.shape[1]
    need = 0
    for i in range(i0, i1):
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i] + skin
        cx = min(np.int64((xi - xmin) / hx), nx - 1)
        cy = min(np.int64((yi - ymin) / hy), ny - 1)
        c = 0
        if per:
            for dyc in range(-1, 2):
                gy = cy + dyc
                sx = 0.0  # the x shift of the images in that row of cells
                if gy < 0:
                    gy += ny
                    sx = off
                elif gy >= ny:
                    gy -= ny
                    sx = -off
                xa = xi + sx - xmin
                g0 = math.floor((xa - ri - rmax) / hx)
                g1 = min(math.floor((xa + ri + rmax) / hx), g0 + nx - 1)
                for gg in range(g0, g1 + 1):
                    g = gg % nx + nx * gy
                    for q in range(start[g], start[g + 1]):
                        j = items[q]
                        if j <= i:
                            continue
                        dx, dy, _ = min_image(pos[j, 0] - xi, pos[j, 1] - yi, lx, ly, ilx, ily, off)
                        rc = ri + rad[j]
                        if dx * dx + dy * dy < rc * rc:
                            c = _list_partner(i, j, c, nbr_old, cnt_old, hist_old, nbr_new, hist_new)
        else:
            for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
                for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
                    g = gx + nx * gy
                    for q in range(start[g], start[g + 1]):
                        j = items[q]
                        if j <= i:
                            continue
                        dx = pos[j, 0] - xi
                        dy = pos[j, 1] - yi
                        rc = ri + rad[j]
                        if dx * dx + dy * dy < rc * rc:
                            c = _list_partner(i, j, c, nbr_old, cnt_old, hist_old, nbr_new, hist_new)
        need = max(need, c)
        cnt_new[i] = min(c, slots)
    return need


@njit(**JIT_INLINE)
def _list_partner(i, j, c, nbr_old, cnt_old, hist_old, nbr_new, hist_new):
    """Put j in slot c of row i of the new lists (if there is one) with its history row from the old
    lists (zeros for a new partner); returns c + 1. (Arrays as plain arguments: see flags.JIT_INLINE.)"""
    if c < nbr_new.shape[1]:
        nbr_new[i, c] = j
        width = hist_new.shape[2]
        for q in range(width):
            hist_new[i, c, q] = 0.0
        for s in range(cnt_old[i]):
            if nbr_old[i, s] == j:
                for q in range(width):
                    hist_new[i, c, q] = hist_old[i, s, q]
                break
    return c + 1


@njit(**JIT_HELPER)
def build_wall_candidates(b, h, walls, skin):
    """Particle-wall candidates of the particles b against the walls, sorted by (particle, wall), into the
    scratch lists of h, each candidate's history row carried over by a merge with the old (equally sorted)
    list of h. Returns the number of candidates found (> capacity means overflow)."""
    pos, rad = b.pos, b.rad
    p0, p1 = walls.p0, walls.p1
    old_p, old_w, old_h, n_old = h.wc_p, h.wc_w, h.wc_hist, h.wc_n[0]
    new_p, new_w, new_h = h.s_wc_p, h.s_wc_w, h.s_wc_hist
    cap = new_p.shape[0]
    width = new_h.shape[1]
    nw = p0.shape[0]
    c = 0
    k = 0
    for i in range(pos.shape[0]):
        xi = pos[i, 0]
        yi = pos[i, 1]
        rc = rad[i] + skin
        for w in range(nw):
            qx, qy = nearest_point(xi, yi, p0[w, 0], p0[w, 1], p1[w, 0], p1[w, 1])
            if (qx - xi) ** 2 + (qy - yi) ** 2 < rc * rc:
                if c < cap:
                    while k < n_old and (old_p[k] < i or (old_p[k] == i and old_w[k] < w)):
                        k += 1
                    same = k < n_old and old_p[k] == i and old_w[k] == w
                    new_p[c] = i
                    new_w[c] = w
                    for q in range(width):
                        new_h[c, q] = old_h[k, q] if same else 0.0
                c += 1
    return c


@njit(**JIT_INLINE)
def _max_radius(rad):
    m = 0.0
    for i in range(rad.shape[0]):
        m = max(m, rad[i])
    return m


@njit(**JIT_INLINE)
def _set_margin(rad, skin, cell):
    """The neighbour cell 2 r_max + skin [m]; a periodic cell keeps that plus a skin as its `margin`: a
    particle that far from every side at the build has no partner through the boundary (pairs.py)."""
    size = 2.0 * _max_radius(rad) + skin
    if is_periodic(cell):
        cell[0].margin = size + skin
    return size


@njit(**JIT_HELPER)
def _start(b, bnd, prm, clk, buf):
    """A rebuild's first part: a periodic cell's particles wrapped back into it (the velocity jumps
    booked as boundary work), then the cell grid in buf (`layout.Work.grid`). Returns the grid
    (None-free: nx or ny < 3 for a periodic cell too small, see `cell_grid`)."""
    cell = bnd.cell
    wrap_for_build(cell, b, clk.energy)
    skin = prm[0].skin
    return cell_grid(b.pos, _set_margin(b.rad, skin, cell), b.pos.shape[0], cell, buf)


#: the grid's type for compiling `build_rows` (`cell_grid` returns one of these)
GRID_PROTO = (0.0, 0.0, 1.0, 1.0, 1, 1, np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64))


@njit(**JIT_STEP)
def rebuild(sref, prm):
    """The pending list rebuild (serial): both lists of h rebuilt into its scratch lists and copied
    back if nothing overflowed (the old lists are untouched on overflow, or in a periodic cell too small
    for its neighbour cells), then booked in clk (`finish_rebuild`); prm: the numerics (`layout.Law`'s
    prm, not the law: the rebuild compiles once for every contact model). Returns the status."""
    b = bundle(sref, BODIES)
    bnd = bundle(sref, BOUNDARY)
    work = bundle(sref, WORK)
    clk = bundle(sref, CLOCK)
    grid = _start(b, bnd, prm, clk, work.grid)
    if is_periodic(bnd.cell) and (grid[4] < 3 or grid[5] < 3):
        return CELL_TOO_SMALL
    kern = work.kern
    need = call(kern[K_ROWS], 0, b.pos.shape[0], sref, grid, prm[0].skin)
    return call(kern[K_FINISH], sref, prm, need)


@njit(**JIT_STEP_PAR)
def rebuild_par(sref, prm):
    """As `rebuild`, the rows built in parallel chunks (each chunk writes only its own rows)."""
    b = bundle(sref, BODIES)
    bnd = bundle(sref, BOUNDARY)
    work = bundle(sref, WORK)
    clk = bundle(sref, CLOCK)
    grid = _start(b, bnd, prm, clk, work.grid)
    if is_periodic(bnd.cell) and (grid[4] < 3 or grid[5] < 3):
        return CELL_TOO_SMALL
    n = b.pos.shape[0]
    skin = prm[0].skin
    needs = work.needs
    kern = work.kern
    nchunk = needs.shape[0]
    for c in prange(nchunk):
        needs[c] = call(kern[K_ROWS], (n * c) // nchunk, (n * (c + 1)) // nchunk, sref, grid, skin)
    need = 0
    for c in range(nchunk):
        need = max(need, needs[c])
    return call(kern[K_FINISH], sref, prm, need)


@njit(**JIT_STEP)
def finish_rebuild(sref, prm, need):
    """A rebuild's end (slot K_FINISH), given the rows' largest need of slots: the wall candidates, the
    scratch lists copied into h unless something overflowed, and the rebuild booked in clk. Returns the
    status: 0 if the lists are valid and every particle is inside the bounding box, else the status to
    stop with (on overflow the Engine grows the lists from clk's need_slots and need_wall_capacity).
    One function rather than a chain of helpers: numba compiles, optimizes and emits each jitted
    function on its own and again inside its caller."""
    b = bundle(sref, BODIES)
    h = bundle(sref, LISTS)
    bnd = bundle(sref, BOUNDARY)
    clk = bundle(sref, CLOCK)
    k = clk.ctr[0]
    if need > h.nbr.shape[1]:
        k.need_slots = need
        k.need_wall_capacity = 0
        return SLOT_OVERFLOW
    nc = build_wall_candidates(b, h, bnd, prm[0].skin)
    if nc > h.wc_p.shape[0]:
        k.need_slots = need
        k.need_wall_capacity = nc
        return WALL_OVERFLOW
    pos = b.pos
    nbr, cnt, hist, xb = h.nbr, h.cnt, h.hist, h.x_build
    s_nbr, s_cnt, s_hist = h.s_nbr, h.s_cnt, h.s_hist
    width = hist.shape[2]
    for i in range(pos.shape[0]):
        m = s_cnt[i]
        cnt[i] = m
        for q in range(m):
            nbr[i, q] = s_nbr[i, q]
            for u in range(width):
                hist[i, q, u] = s_hist[i, q, u]
        xb[i, 0] = pos[i, 0]
        xb[i, 1] = pos[i, 1]
    wc_p, wc_w, wc_hist = h.wc_p, h.wc_w, h.wc_hist
    s_wc_p, s_wc_w, s_wc_hist = h.s_wc_p, h.s_wc_w, h.s_wc_hist
    for c in range(nc):
        wc_p[c] = s_wc_p[c]
        wc_w[c] = s_wc_w[c]
        for u in range(width):
            wc_hist[c, u] = s_wc_hist[c, u]
    h.wc_n[0] = nc
    wdisp = h.wall_disp
    for w in range(wdisp.shape[0]):
        wdisp[w] = 0.0
    k.rebuild = 0
    k.n_rebuild += 1
    if not _bbox_ok(pos, prm):
        return OUT_OF_BOUNDS
    return 0


@njit(**JIT_INLINE)
def _bbox_ok(pos, prm):
    p = prm[0]
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        if not (x >= p.xmin and x <= p.xmax and y >= p.ymin and y <= p.ymax):
            return False
    return True
