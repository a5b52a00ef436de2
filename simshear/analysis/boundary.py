"""Stress and strain of the whole specimen from its walls (the "boundary" region of the analysis).

The measurement circle sees about half of the disks; the walls see all of them. This module turns the
recorded wall forces and the walls' motion into the same objects the circle gives: a stress tensor
(compression positive, Pa) and strain increments (compression positive, -), so that every relation of
the paper (K0, q/p, theta_sigma, Eqs 21 and 22) can be evaluated on either region without mixing them.

Walls (simple-shear scene): 0 bottom, 1 left, 2 right, 3 top; ``wall_force`` (T, 4, 2) [N/m] is the force
each wall RECEIVES from the particles. The side walls have turned by phi (``side_wall_angle``, positive
when their tops moved in +x), so the specimen is a parallelogram of width w and height h. A uniform
compression-positive stress sigma pushes a wall of outward normal n and length L with F = sigma n L:

    top    (n = (0, 1), L = w):                         F = (sigma_xy, sigma_yy) w
    right  (n = (cos phi, -sin phi), L = h / cos phi):  F_x = (sigma_xx - sigma_xy tan phi) h
    left   (n = -(cos phi, -sin phi)):                  F_x = -(sigma_xx - sigma_xy tan phi) h

hence sigma_yy = F_top,y / w, sigma_xy = F_top,x / w (the top wall's shear stress tau = -sigma_xy) and
sigma_xx = (F_right,x - F_left,x) / (2 h) + sigma_xy tan phi (:func:`boundary_stress`). The vertical
stress is the TOP wall's, the one the servo holds at the consolidation stress: friction on the side walls
carries part of the vertical load, so the bottom wall sees less (about 17% less at gamma = 0 in the dense
test). This is what K0 "from the walls" means (side walls' horizontal stress over the top wall's
vertical stress), but it is NOT the specimen's mean stress once it is sheared: the rotating side walls
push with a pressure that varies along them, a couple that carries much of the shear and that the
resultants do not see (dense test, gamma 0.06-0.15: q/p 0.15-0.22 from the resultants against 0.28-0.35
from the contacts, the circle's 0.32-0.41).

The specimen's mean stress from its boundary is the first moment of the wall contact forces
(:func:`boundary_average_stress`): for a body in equilibrium, the average of sigma over its area A equals
(1/A) sum over the boundary forces of F (x) x, whatever the stress inside, and the sum does not depend
on the origin when the forces balance. With F the force a wall RECEIVES at contact point x this is
compression positive. It is what the ``boundary`` region of the stress-dilatancy comparison uses.
"""

from __future__ import annotations

import numpy as np

from simshear.analysis.spec import analysis_spec
from simshear.measure import boundary_average_stress  # measured at every record of a run (one copy)

__all__ = [
    "BOTTOM",
    "LEFT",
    "RIGHT",
    "TOP",
    "boundary_average_stress",
    "boundary_strain_increments",
    "boundary_stress",
]

# the simple-shear scene's wall order, from the one place that knows it
_WALLS = analysis_spec("simple_shear").walls
BOTTOM, LEFT, RIGHT, TOP = _WALLS.bottom, _WALLS.left, _WALLS.right, _WALLS.top


def boundary_stress(wall_force, height, width: float, side_wall_angle=None) -> np.ndarray:
    """Specimen stress from the wall forces (module docstring), compression positive, (T, 2, 2) [Pa].

    wall_force (T, 4, 2) [N/m] received by walls bottom, left, right, top; height (T,) [m] between the
    bottom and top walls; width [m] between the side walls; side_wall_angle (T,) [rad] (0 if None).
    The tensor is symmetric by construction (sigma_yx := sigma_xy).
    """
    f = np.asarray(wall_force, dtype=float)
    if f.ndim != 3 or f.shape[1:] != (_WALLS.count, 2):
        raise ValueError(f"wall_force must be (T, 4, 2), got {f.shape}")
    T = f.shape[0]
    h = np.asarray(height, dtype=float)
    if h.shape != (T,):
        raise ValueError("height must be (T,) like wall_force")
    if not width > 0:
        raise ValueError("width must be positive")
    phi = np.zeros(T) if side_wall_angle is None else np.asarray(side_wall_angle, dtype=float)
    if phi.shape != (T,):
        raise ValueError("side_wall_angle must be (T,) like wall_force")
    s = np.empty((T, 2, 2))
    sxy = f[:, TOP, 0] / width
    s[:, 1, 1] = f[:, TOP, 1] / width
    s[:, 0, 1] = s[:, 1, 0] = sxy
    with np.errstate(divide="ignore", invalid="ignore"):
        s[:, 0, 0] = (f[:, RIGHT, 0] - f[:, LEFT, 0]) / (2.0 * h) + sxy * np.tan(phi)
    return s


def boundary_strain_increments(shear_strain, volumetric_strain) -> np.ndarray:
    """Strain increments of the specimen between records from the walls, (T-1, 2, 2), compression +.

    shear_strain (T,) gamma (top displacement / height) and volumetric_strain (T,) eps_v (from the
    height, compression +): the width is fixed, so d eps = [[0, -d gamma / 2], [-d gamma / 2, d eps_v]]
    (the sign of the shear part is that of ``simple_shear.boundary_strain_rate``: its major direction is
    +45 deg for gamma increasing). Then tr = d eps_v and 2 q(d eps) = sqrt(d gamma^2 + d eps_v^2).
    """
    g = np.asarray(shear_strain, dtype=float)
    v = np.asarray(volumetric_strain, dtype=float)
    if g.ndim != 1 or v.shape != g.shape:
        raise ValueError("shear_strain and volumetric_strain must be (T,) arrays")
    dg, dv = np.diff(g), np.diff(v)
    d = np.zeros((dg.size, 2, 2))
    d[:, 0, 1] = d[:, 1, 0] = -0.5 * dg
    d[:, 1, 1] = dv
    return d
