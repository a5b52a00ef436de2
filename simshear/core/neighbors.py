"""Neighbour search: a cell list that builds a HALF Verlet list (partners j > i, int32, a fixed number
of slots per particle) and the particle-wall candidate list, both with a skin.

A pair (i, j) is listed when |x_j - x_i| < r_i + r_j + skin, a particle-wall candidate when the
distance to the segment is < r_i + skin. The lists stay valid while no particle has moved more than
skin/2 and no particle plus wall moved more than skin together since the build; the step loop checks
that and rebuilds. The tangential spring (and the rolling spring) beside each slot is carried over by
matching the partner.

Particles are put in cell order once at setup (`spatial_order`): rows of cells, so that the partners
j > i of i lie within about two rows of cells after i in memory, which keeps the sweep cache-resident
and makes the parallel chunks' overlap (ghost window) small.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from simshear.core import CELL_TOO_SMALL
from simshear.core.flags import JIT, JIT_INLINE, JIT_PAR
from simshear.core.periodic import min_image
from simshear.core.walls import nearest_point


def spatial_order(pos: np.ndarray, cell: float) -> np.ndarray:
    """Permutation putting particles in row-major cell order (cells of `cell` m); stable inside a cell."""
    x = pos[:, 0] - pos[:, 0].min()
    y = pos[:, 1] - pos[:, 1].min()
    cx = np.floor(x / cell).astype(np.int64)
    cy = np.floor(y / cell).astype(np.int64)
    return np.lexsort((x, cx, cy))


@njit(**JIT)
def cell_grid(pos, h, n, box, per):
    """Counting-sort cell list with cells of at least h: over the periodic cell of `box` (`layout.BOX`,
    lx > 0; the particles wrapped into it), else over the bounding box. Returns (xmin, ymin, hx, hy,
    nx, ny, start (ncell+1,), items (n,)); a periodic cell of fewer than 3 x 3 cells gives nx or ny < 3
    (the caller refuses it) and empty lists. per: None (no periodic cell) or True, a compiled variant
    each (see `pairs.pair_sweep`)."""
    bx = box[0]
    if per is not None:
        nx = int(bx.lx / h)
        ny = int(bx.ly / h)
        if nx < 3 or ny < 3:
            return bx.x0, bx.y0, h, h, nx, ny, np.zeros(1, dtype=np.int64), np.empty(0, dtype=np.int32)
        return _fill_grid(pos, n, bx.x0, bx.y0, bx.lx / nx, bx.ly / ny, nx, ny)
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
    # a single escaped particle must not make the grid huge
    while True:
        nx = int((xmax - xmin) / h) + 1
        ny = int((ymax - ymin) / h) + 1
        if nx * ny <= 4 * n + 16:
            break
        h *= 1.5
    return _fill_grid(pos, n, xmin, ymin, h, h, nx, ny)


@njit(**JIT)
def _fill_grid(pos, n, xmin, ymin, hx, hy, nx, ny):
    ncell = nx * ny
    start = np.zeros(ncell + 1, dtype=np.int64)
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        # min(): a wrapped coordinate may round to the cell's far edge
        c = min(int((pos[i, 0] - xmin) / hx), nx - 1) + nx * min(int((pos[i, 1] - ymin) / hy), ny - 1)
        cid[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, dtype=np.int32)
    for i in range(n):
        c = cid[i]
        items[fill[c]] = i
        fill[c] += 1
    return xmin, ymin, hx, hy, nx, ny, start, items


@njit(**JIT)
def build_rows(
    i0,
    i1,
    pos,
    rad,
    skin,
    grid,
    box,
    nbr_old,
    cnt_old,
    ft_old,
    nbr_new,
    cnt_new,
    ft_new,
    mr_old,
    mr_new,
    per,
):
    """Half Verlet rows i0..i1-1 into nbr_new/ft_new/mr_new (tangential and rolling springs carried from
    the old rows), over the
    `cell_grid` result `grid`; in a periodic `box` the partners are found through the cell's images
    (the rows of cells across the top and bottom shifted by the offset). Returns the largest number
    of partners any of these rows needed (> slots means overflow)."""
    xmin, ymin, hx, hy, nx, ny, start, items = grid
    bx = box[0]
    lx, ly, off = bx.lx, bx.ly, bx.offset
    ilx = 1.0 / lx if lx > 0.0 else 0.0
    ily = 1.0 / ly if ly > 0.0 else 0.0
    rmax = 0.5 * (min(hx, hy) - skin)  # cells are at least 2 r_max + skin wide
    slots = nbr_new.shape[1]
    need = 0
    for i in range(i0, i1):
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i] + skin
        cx = min(int((xi - xmin) / hx), nx - 1)
        cy = min(int((yi - ymin) / hy), ny - 1)
        c = 0
        if per is not None:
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
                g0 = int(math.floor((xa - ri - rmax) / hx))
                g1 = min(int(math.floor((xa + ri + rmax) / hx)), g0 + nx - 1)
                for gg in range(g0, g1 + 1):
                    g = gg % nx + nx * gy
                    for q in range(start[g], start[g + 1]):
                        j = items[q]
                        if j <= i:
                            continue
                        dx, dy, _ = min_image(pos[j, 0] - xi, pos[j, 1] - yi, lx, ly, ilx, ily, off)
                        rc = ri + rad[j]
                        if dx * dx + dy * dy < rc * rc:
                            c = _list_partner(
                                i, j, c, slots, nbr_old, cnt_old, ft_old, nbr_new, ft_new, mr_old, mr_new
                            )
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
                            c = _list_partner(
                                i, j, c, slots, nbr_old, cnt_old, ft_old, nbr_new, ft_new, mr_old, mr_new
                            )
        need = max(need, c)
        cnt_new[i] = min(c, slots)
    return need


@njit(**JIT_INLINE)
def _list_partner(i, j, c, slots, nbr_old, cnt_old, ft_old, nbr_new, ft_new, mr_old, mr_new):
    """Put j in slot c of row i (if there is one) with its tangential and rolling springs from the old
    row; returns c + 1."""
    if c < slots:
        nbr_new[i, c] = j
        f = 0.0
        g = 0.0
        for s in range(cnt_old[i]):
            if nbr_old[i, s] == j:
                f = ft_old[i, s]
                g = mr_old[i, s]
                break
        ft_new[i, c] = f
        mr_new[i, c] = g
    return c + 1


@njit(**JIT)
def build_wall_candidates(
    pos, rad, skin, p0, p1, old_p, old_w, old_ft, n_old, new_p, new_w, new_ft, old_mr, new_mr
):
    """Particle-wall candidates sorted by (particle, wall), springs carried over by a merge with the old
    (equally sorted) list. Returns the number of candidates found (> capacity means overflow)."""
    cap = new_p.shape[0]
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
                    f = 0.0
                    g = 0.0
                    if k < n_old and old_p[k] == i and old_w[k] == w:
                        f = old_ft[k]
                        g = old_mr[k]
                    new_p[c] = i
                    new_w[c] = w
                    new_ft[c] = f
                    new_mr[c] = g
                c += 1
    return c


@njit(**JIT_INLINE)
def _max_radius(rad):
    m = 0.0
    for i in range(rad.shape[0]):
        m = max(m, rad[i])
    return m


@njit(**JIT)
def _set_margin(rad, skin, box, per):
    """The neighbour cell 2 r_max + skin [m]; a periodic box keeps that plus a skin as its `margin`: a
    particle that far from every side at the build has no partner through the boundary (pairs.py)."""
    cell = 2.0 * _max_radius(rad) + skin
    if per is not None:
        box[0].margin = cell + skin
    return cell


@njit(**JIT)
def rebuild(b, h, s, w, box, skin, per):
    """Serial rebuild of both lists of h (`Lists`) into the scratch lists s, copied back if nothing
    overflowed (b `Bodies`, w `WallSet`, box the periodic cell `layout.BOX`, skin m). Returns (status,
    needed slots, needed wall capacity); the old lists are untouched on overflow or a periodic cell
    too small for its neighbour cells; per None or True as `cell_grid`)."""
    pos, rad = b.pos, b.rad
    n = pos.shape[0]
    grid = cell_grid(pos, _set_margin(rad, skin, box, per), n, box, per)
    if per is not None:
        if grid[4] < 3 or grid[5] < 3:
            return CELL_TOO_SMALL, 0, 0
    need = build_rows(
        0, n, pos, rad, skin, grid, box, h.nbr, h.cnt, h.ft, s.nbr, s.cnt, s.ft, h.mr, s.mr, per
    )
    return _finish(b, h, s, w, skin, need)


@njit(**JIT_PAR)
def rebuild_par(b, h, s, w, box, skin, nchunk, per):
    """As `rebuild`, rows built in parallel chunks (each chunk writes only its own rows)."""
    pos, rad = b.pos, b.rad
    nbr, cnt, ft, nbr_s, cnt_s, ft_s = h.nbr, h.cnt, h.ft, s.nbr, s.cnt, s.ft
    mr, mr_s = h.mr, s.mr
    n = pos.shape[0]
    grid = cell_grid(pos, _set_margin(rad, skin, box, per), n, box, per)
    if per is not None:
        if grid[4] < 3 or grid[5] < 3:
            return CELL_TOO_SMALL, 0, 0
    needs = np.zeros(nchunk, dtype=np.int64)
    for c in prange(nchunk):
        i0 = (n * c) // nchunk
        i1 = (n * (c + 1)) // nchunk
        needs[c] = build_rows(
            i0, i1, pos, rad, skin, grid, box, nbr, cnt, ft, nbr_s, cnt_s, ft_s, mr, mr_s, per
        )
    need = 0
    for c in range(nchunk):
        need = max(need, needs[c])
    return _finish(b, h, s, w, skin, need)


@njit(**JIT)
def _finish(b, h, s, w, skin, need):
    """Wall candidates, then the scratch lists copied into h unless something overflowed."""
    pos = b.pos
    slots = h.nbr.shape[1]
    if need > slots:
        return 4, need, 0
    nc = build_wall_candidates(
        pos, b.rad, skin, w.p0, w.p1, h.wc_p, h.wc_w, h.wc_ft, h.wc_n[0], s.wc_p, s.wc_w, s.wc_ft, h.wc_mr,
        s.wc_mr,
    )  # fmt: skip
    if nc > h.wc_p.shape[0]:
        return 5, need, nc
    nbr, cnt, ft, mr, xb = h.nbr, h.cnt, h.ft, h.mr, h.x_build
    for i in range(pos.shape[0]):
        k = s.cnt[i]
        cnt[i] = k
        for q in range(k):
            nbr[i, q] = s.nbr[i, q]
            ft[i, q] = s.ft[i, q]
            mr[i, q] = s.mr[i, q]
        xb[i, 0] = pos[i, 0]
        xb[i, 1] = pos[i, 1]
    for c in range(nc):
        h.wc_p[c] = s.wc_p[c]
        h.wc_w[c] = s.wc_w[c]
        h.wc_ft[c] = s.wc_ft[c]
        h.wc_mr[c] = s.wc_mr[c]
    h.wc_n[0] = nc
    for k in range(h.wall_disp.shape[0]):
        h.wall_disp[k] = 0.0
    return 0, need, nc


@njit(**JIT)
def brute_force_pairs(pos, rad, cutoff):
    """All pairs i < j with |x_j - x_i| < r_i + r_j + cutoff, O(N^2); for tests and small systems."""
    n = pos.shape[0]
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            rc = rad[i] + rad[j] + cutoff
            if (pos[j, 0] - pos[i, 0]) ** 2 + (pos[j, 1] - pos[i, 1]) ** 2 < rc * rc:
                out.append((i, j))
    return out


def max_displacement_ok(disp_p: float, disp_w: float, skin: float) -> bool:
    """The lists are valid while 2 max|dx_p| < skin and max|dx_p| + max|dx_w| < skin."""
    return 2.0 * disp_p < skin and disp_p + disp_w < skin and math.isfinite(disp_p)
