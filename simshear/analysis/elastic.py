"""Elastic strains of a disk packing, to turn the measured total strains into plastic ones (Eqs 17-22).

The paper's stress-dilatancy relations are written for plastic strain increments. The DEM gives total
ones; the elastic part follows from the measured stress increments and an elastic stiffness:

    d eps^e = (dp / K) I / 2 + ds / (2 G)          (2D isotropic: d eps_v^e = dp / K, d eps_s^e = |ds| / G)

with p = (s_xx + s_yy)/2, s the stress deviator and eps_s = 2 q(eps) the paper's shear measure (so an
isotropic elastic solid has q = G eps_s). The moduli are the affine (Voigt) estimate of an isotropic
packing of disks: a uniform strain eps moves contact c by eps . l_c, with normal and tangential contact
stiffnesses kn, kt; averaging over isotropic normals (<n_i n_j n_k n_l> = (d_ij d_kl + d_ik d_jl +
d_il d_jk)/8) gives

    K = N_c <l^2> kn / (4 A),    G = N_c <l^2> (kn + kt) / (8 A),

and with N_c = z N / 2 contacts, branch length l^2 ~ 4 <r^2> and solid fraction phi = N pi <r^2> / A = 1/(1+e):

    K = z phi kn / (2 pi),       G = z phi (kn + kt) / (4 pi).

Assumptions, said where the numbers are reported: isotropic fabric, affine contact displacements (the
Voigt bound: real packings are softer, mostly in shear, because particles also rearrange
non-affinely, so this correction is a LOWER bound of the elastic strain), moduli fixed at the
gamma = 0 state. Measured at the paper's settings (dense test, seeds 1-4: contact kn = 5e7, kt = 3e7 N/m,
z = 3.46-3.53 at gamma = 0, phi = 0.82): K = 2.26e7-2.30e7 and G = 1.81e7-1.84e7 Pa, i.e. 175 p and
140 p at p = 130 kPa, so the rise of q/p from 0.07 to 0.40 at the start of shear is an elastic eps_s of
about 2.4e-3.
"""

from __future__ import annotations

import math

import numpy as np

from simshear.analysis.tensors import as_tensor, mean_stress

__all__ = ["elastic_increments", "voigt_moduli"]


def voigt_moduli(
    kn: float, kt: float, coordination_number: float, solid_fraction: float
) -> tuple[float, float]:
    """Affine (Voigt) bulk and shear moduli (K, G) [Pa] of an isotropic 2D disk packing (module docstring).

    kn, kt: contact normal and tangential stiffness [N/m] (per unit thickness); coordination_number z
    (-); solid_fraction phi = 1 / (1 + e) (-). K = z phi kn / (2 pi), G = z phi (kn + kt) / (4 pi).
    """
    for name, v in (("kn", kn), ("kt", kt), ("coordination_number", coordination_number)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    if not 0 < solid_fraction <= 1:
        raise ValueError(f"solid_fraction must be in (0, 1], got {solid_fraction}")
    zphi = coordination_number * solid_fraction
    return zphi * kn / (2 * math.pi), zphi * (kn + kt) / (4 * math.pi)


def elastic_increments(stress, K: float, G: float) -> np.ndarray:
    """Elastic strain increments between records (T-1, 2, 2) from the stress (T, 2, 2) [Pa] and the
    moduli K, G [Pa] (compression positive, like the stress): (dp/K) I/2 + ds/(2G)."""
    s = as_tensor(stress)
    if s.ndim != 3:
        raise ValueError("stress must be a (T, 2, 2) series")
    if not (K > 0 and G > 0):
        raise ValueError("K and G must be positive")
    ds = np.diff(0.5 * (s + np.swapaxes(s, 1, 2)), axis=0)
    dp = mean_stress(ds)
    eye = np.eye(2)
    dev = ds - dp[:, None, None] * eye
    return (dp / K)[:, None, None] * 0.5 * eye + dev / (2.0 * G)
