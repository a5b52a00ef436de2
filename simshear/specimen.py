"""Seeded random placement of a polydisperse disk mix in a rectangle, without overlaps.

This is the first step of specimen preparation (see `simshear.scenes.simple_shear` for the rest:
radius expansion at a preparation friction, then servo consolidation, iterated on the friction until
the void ratio after consolidation meets the target).
"""

from __future__ import annotations

import math

import numpy as np


def mix_radii(radii: list[float], counts: list[int], rng: np.random.Generator) -> np.ndarray:
    """The disks' radii (N,) [m] in random order."""
    r = np.repeat(np.asarray(radii, dtype=np.float64), np.asarray(counts, dtype=np.int64))
    rng.shuffle(r)
    return r


def place_disks(
    radius: np.ndarray,
    box: tuple[float, float, float, float],
    rng: np.random.Generator,
    max_attempts: int = 2000,
    check=None,
) -> np.ndarray:
    """Random sequential placement of disks (largest first) inside box = (x0, y0, x1, y1) [m].

    Returns centres (N, 2) [m] in the order of `radius`; no two disks overlap and every disk lies inside
    the box. Raises ValueError when a disk finds no free spot in `max_attempts` tries (the box is too
    full for random sequential addition: about 0.5 area fraction is the practical limit). `check`, if
    given, is called every 1000 disks (about 25 ms), e.g. to stop on a signal by raising.
    """
    x0, y0, x1, y1 = box
    n = radius.shape[0]
    rmax = float(radius.max())
    cell = 2.0 * rmax
    nx = max(1, int((x1 - x0) / cell))
    ny = max(1, int((y1 - y0) / cell))
    grid: dict[tuple[int, int], list[int]] = {}
    pos = np.zeros((n, 2))
    order = np.argsort(-radius, kind="stable")
    for k, i in enumerate(order):
        if check is not None and k % 1000 == 999:
            check()
        r = radius[i]
        if x1 - x0 < 2 * r or y1 - y0 < 2 * r:
            raise ValueError(f"disk of radius {r} m does not fit in the box {box}")
        for _ in range(max_attempts):
            p = np.array([rng.uniform(x0 + r, x1 - r), rng.uniform(y0 + r, y1 - r)])
            cx = min(nx - 1, int((p[0] - x0) / cell))
            cy = min(ny - 1, int((p[1] - y0) / cell))
            ok = True
            for gx in range(cx - 1, cx + 2):
                for gy in range(cy - 1, cy + 2):
                    for j in grid.get((gx, gy), ()):
                        d = pos[j] - p
                        if d[0] * d[0] + d[1] * d[1] < (radius[j] + r) ** 2:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[i] = p
                grid.setdefault((cx, cy), []).append(int(i))
                break
        else:
            frac = float(np.sum(math.pi * radius[order[:k]] ** 2)) / ((x1 - x0) * (y1 - y0))
            raise ValueError(
                f"random placement failed at disk {k + 1} of {n} (area fraction {frac:.3f}); use a larger box"
            )
    return pos
