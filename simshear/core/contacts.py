"""Contact law: linear spring (kn, ks), Coulomb slider (mu), optional dashpots (PFC2D linear model
with viscous damping after Qian et al.).

Conventions (used by every kernel and by `Engine.contacts`): for a contact between i and j (or a disk
i and a wall j), n is the unit normal from i to j, t = n rotated by +90 deg. The force exerted BY i ON
j is F = fn n + ft t (fn > 0 repulsive); the force on i is -F. The relative velocity is that of j's
material point at the contact minus i's: vn = v_rel . n (> 0 separating), vt = v_rel . t.

The law is a scalar function of overlap, relative velocity and history, kept apart from the loops that
apply it:

    fn = kn overlap - cn vn'                        (no tension cut-off: the dashpot may pull at the end,
                                                     which is what the closed-form oscillator assumes)
    ft_spring = ft_old - ks vt dt                   (incremental tangential spring)
    |ft_spring| > mu kn overlap  ->  sliding: ft = ft_spring = +-mu kn overlap, no tangential dashpot
    otherwise                        ft = ft_spring - ct vt'

vt (the velocity at t - dt/2 of the leapfrog) advances the spring; the dashpots use vn', vt', an
estimate of the velocity at t (v(t - dt/2) + a(t - dt) dt/2), and a weight on the first and last step
of a contact (see `dashpot_weight`). Both keep the scheme second order with a dashpot; without them
the restitution coefficient is first order in dt (about 10% off at 8 steps per contact).

with cn = 2 beta_n sqrt(m_eff kn), ct = 2 beta_t sqrt(m_eff ks), m_eff = 1/(1/m_i + 1/m_j). The
Coulomb limit uses the elastic normal force so that the slider never sees the dashpot.

Optional rolling resistance (`rolling_contact`; off unless the stiffness factor is > 0): an elastic-
plastic rolling spring (Iwashita & Oda 1998; Jiang et al. 2005; Ai et al. 2011, "type C" without its
dashpot). M_r is the moment ON i (j receives -M_r, a wall records it):

    M_r_spring = M_r_old - k_r (omega_i - omega_j) dt      (omega_j: the wall's spin for a wall)
    |M_r_spring| > mu_r R_eff kn overlap  ->  rolling: M_r = +-mu_r R_eff kn overlap
    k_r = beta ks R_eff^2 [N m/rad per m],  R_eff = r_i r_j / (r_i + r_j)  (r_i on a wall)

so a relative spin of i against j is resisted (omega_i > omega_j makes M_r on i negative). The rolling
dissipation is |M_r| x the part of the rotation increment the spring did not store, its elastic energy
M_r^2 / (2 k_r). Objective in 2D: a rigid rotation of the pair spins both disks alike.
"""

from __future__ import annotations

import math

from numba import njit

from simshear.core.flags import JIT, JIT_INLINE


@njit(**JIT_INLINE)
def linear_contact(overlap, vn, vt, vnd, vtd, ft_old, kn, ks, mu, cn, ct, dt):
    """One contact, one step.

    overlap m (> 0), vn, vt m/s (spring), vnd, vtd m/s (dashpots), ft_old N (stored spring),
    kn, ks N/m, mu -, cn, ct N s/m, dt s.
    Returns (fn N, ft N, ft_spring N (to store), sliding bool, d_friction J, d_dashpot J): the
    friction dissipation is |ft| x slip increment, the slip increment being the part of ks vt dt the
    slider did not store.
    """
    fn_el = kn * overlap
    fn = fn_el - cn * vnd
    ftr = ft_old - ks * vt * dt
    flim = mu * fn_el
    if ftr * ftr > flim * flim:
        fts = flim if ftr > 0.0 else -flim
        dfric = flim * abs(ftr - fts) / ks
        return fn, fts, fts, True, dfric, cn * vnd * vnd * dt
    return fn, ftr - ct * vtd, ftr, False, 0.0, (cn * vnd * vnd + ct * vtd * vtd) * dt


@njit(**JIT_INLINE)
def rolling_contact(m_old, wrel, kr, mlim, dt):
    """The rolling spring of one contact, one step: m_old N m (stored, on i), wrel = omega_i - omega_j
    rad/s, kr N m/rad (> 0), mlim = mu_r R_eff fn_el N m (>= 0), dt s. Returns (M_r N m on i, to store
    and apply; d_rolling J, the plastic rolling dissipation)."""
    m = m_old - kr * wrel * dt
    if m * m > mlim * mlim:
        ms = mlim if m > 0.0 else -mlim
        return ms, mlim * abs(m - ms) / kr
    return m, 0.0


@njit(**JIT_INLINE)
def dashpot_weight(overlap, vnd, dt):
    """Fraction of the impulse window [t - dt/2, t + dt/2] of the current step during which the contact
    exists, for the dashpot force that jumps at onset and separation. overlap/|vn| is the time since
    onset (approaching) or until separation (separating); on the first and last step of a contact it is
    below dt and the weight is 1/2 + overlap/(|vn| dt) in [1/2, 3/2), which also books the part of the
    window missed by the step before; otherwise 1."""
    a = abs(vnd) * dt
    if overlap < a:
        return 0.5 + overlap / a
    return 1.0


@njit(**JIT)
def damping_coefficients(beta_n, beta_t, kn, ks):
    """2 beta sqrt(k): multiply by sqrt(m_eff) to get the dashpot coefficient in N s/m."""
    return 2.0 * beta_n * math.sqrt(kn), 2.0 * beta_t * math.sqrt(ks)


@njit(**JIT_INLINE)
def pair_contact(
    dx, dy, d2, rs, ri, rj, dvx, dvy, wi, wj, ft_old, law, dashpot, dt, adx, ady, awi, awj, sinv
):
    """Geometry and law of one particle pair in contact (d2 < rs^2), scalars only (nothing is
    reference-counted in the hot loop). (dx, dy) = x_j - x_i m, d2 its square, rs = r_i + r_j m,
    (dvx, dvy) = v_j - v_i m/s, wi, wj rad/s, ft_old N the stored spring, law a `Law`. With a dashpot,
    (adx, ady) is the change of the relative velocity and awi, awj of the spins over half a step
    estimated from the last step's forces, sinv = 1/m_i + 1/m_j.
    Returns (Fx, Fy on j N, fn N, ft N, arm_i m, arm_j m, spring to store N, overlap m, d_friction J,
    d_dashpot J, sliding, nx, ny)."""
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
        cn = law.cbn * sm
        ct = law.cbt * sm
    fn, ft, fts, sl, df, dd = linear_contact(ov, vn, vt, vnd, vtd, ft_old, law.kn, law.ks, law.mu, cn, ct, dt)
    return fn * nx - ft * ny, fn * ny + ft * nx, fn, ft, ai, aj, fts, ov, df, dd, sl, nx, ny
