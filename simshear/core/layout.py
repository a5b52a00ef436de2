"""What the kernels take: the state and parameters of a step, bundled and named.

Arrays travel in named tuples (numba passes them as structs; a field is read once at the top of a
kernel): `Bodies` (the particles), `Lists` (neighbour lists and contact history; the same type for the
scratch lists a rebuild fills), `WallSet` (the walls and their records) and `Records` (a contact list
being filled by the contact evaluation). Scalars travel in one-element structured arrays with named
fields: `PARAMS` (contact laws, damping, gravity, timestep, skin, limits), `COUNTERS` (step, rebuild
flag, status, clock) and `ENERGY` (the energy budget's accumulators). Structured arrays rather than
named tuples of floats because numba's parallel regions accept arrays but not tuples of scalars as
captured variables; a field is read as `prm[0].dt` and written as `ctr[0].step += 1`. `BOX` is the
periodic (Lees-Edwards) cell: its size, image offset, shear rate and servo, and the contact virial of
the last step (`lx` = 0: no periodic cell; see `simshear.core.periodic`).

The Python layer (`simshear.engine`) builds these by name (`params(...)`, `Bodies(...)`), so no
position of a value in an array is known outside this module.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

#: particles, internal order: pos (N, 2) m, vel (N, 2) m/s at t - dt/2, rot (N,) rad, omg (N,) rad/s,
#: rad (N,) m, mass (N,) kg, invm (N,) 1/kg and invI (N,) 1/(kg m^2) (0 for fixed particles),
#: force (N, 2) N and moment (N,) N m of the last step (dashpot velocity estimate), acc (N, 3) the
#: force accumulator [fx, fy, mz], zero between steps
Bodies = namedtuple("Bodies", "pos vel rot omg rad mass invm invI force moment acc")

#: neighbour lists and history (see `simshear.state.ContactHistory` for shapes and units)
Lists = namedtuple("Lists", "nbr cnt ft mr x_build wc_p wc_w wc_ft wc_mr wc_n wall_disp")

#: walls (see `simshear.state.Walls`): p0, p1 (W, 2) m, vel (W, 2) m/s, omega (W,) rad/s, pivot (W, 2) m,
#: servo_dir (W, 2), servo_target (W,) N, servo_gain (W,), servo_vmax (W,) m/s, follow_rate (W,) 1/s,
#: follow_yref (W,) m; records of the last step: force (W, 2) N, moment (W,) N m, ncontacts (W,)
WallSet = namedtuple(
    "WallSet",
    "p0 p1 vel omega pivot servo_dir servo_target servo_gain servo_vmax follow_rate follow_yref "
    "force moment ncontacts",
)

#: a contact list being filled (capacity C): i, j (C,) int64 (j = -(k + 1) for wall k), point (C, 2) m,
#: normal (C, 2), fn, ft (C,) N, sliding (C,) bool, overlap (C,) m, moment (C,) N m (the rolling moment
#: on i); see `simshear.state.ContactList`
Records = namedtuple("Records", "i j point normal fn ft sliding overlap moment")

#: a contact law's parameters: kn, ks N/m, mu -, cbn, cbt = 2 beta sqrt(k) (times sqrt(m_eff): N s/m);
#: rolling resistance: mur - (the limit is mur R_eff fn), krf N/m (k_r = krf R_eff^2 N m/rad; 0: off)
Law = namedtuple("Law", "kn ks mu cbn cbt mur krf")

PARAMS = np.dtype(
    [
        ("kn_pp", "f8"),
        ("ks_pp", "f8"),
        ("mu_pp", "f8"),
        ("cbn_pp", "f8"),
        ("cbt_pp", "f8"),
        ("kn_pw", "f8"),
        ("ks_pw", "f8"),
        ("mu_pw", "f8"),
        ("cbn_pw", "f8"),
        ("cbt_pw", "f8"),
        ("alpha", "f8"),  # local damping, -
        ("gx", "f8"),  # gravity, m/s^2
        ("gy", "f8"),
        ("dt", "f8"),  # s
        ("skin", "f8"),  # m
        ("overlap_limit", "f8"),  # fraction of the smaller radius
        ("xmin", "f8"),  # bounding box, m (infinite: none)
        ("ymin", "f8"),
        ("xmax", "f8"),
        ("ymax", "f8"),
        # rolling resistance (0: off): mur -, krf = stiffness factor x ks N/m (k_r = krf R_eff^2)
        ("mur_pp", "f8"),
        ("krf_pp", "f8"),
        ("mur_pw", "f8"),
        ("krf_pw", "f8"),
    ]
)

#: the periodic cell (state, changed by the step loop): the cell [x0, x0 + lx) x [y0, y0 + ly) m, lx = 0 for
#: none; `offset` m the x shift of the images above (the image of particle j one cell up is at
#: (x_j + offset, y_j + ly) with velocity v_j + (shear_rate ly, 0)); `shear_rate` 1/s; the servo of each
#: side: target stress `target_xx`, `target_yy` Pa (compression positive), `gain_x`, `gain_y` (0: that
#: side is fixed) and the largest strain rate of a side `rate_max` 1/s; the contact virial of the last
#: step `sxx`, `sxy`, `syx`, `syy` = sum over contacts of F_on_j (x) l_ij, N m per m (stress = virial / area,
#: compression positive); the cell at the last list build `offset_build`, `lx_build`, `ly_build` m; and the
#: x momentum the Lees-Edwards velocity remaps have added, `px_remap` kg m/s per m; `margin` m (set at a
#: list build): a particle farther than this from every side has no partner through the boundary
BOX = np.dtype(
    [
        (f, "f8")
        for f in (
            "x0",
            "y0",
            "lx",
            "ly",
            "offset",
            "shear_rate",
            "target_xx",
            "target_yy",
            "gain_x",
            "gain_y",
            "rate_max",
            "sxx",
            "sxy",
            "syx",
            "syy",
            "offset_build",
            "lx_build",
            "ly_build",
            "px_remap",
            "margin",
        )
    ]
)

#: the step loop's counters; the field order is also the layout of a checkpoint's "ist" (6,) int64
COUNTER_FIELDS = ("step", "rebuild", "n_rebuild", "status", "need_slots", "need_wall_capacity")
COUNTERS = np.dtype([(f, "i8") for f in COUNTER_FIELDS] + [("time", "f8")])

#: the energy budget's accumulators, J per m; the order is the layout of a checkpoint's "energy_acc"
#: ("rolling", the plastic rolling dissipation, was appended: a checkpoint without it has 5 values)
ENERGY_FIELDS = ("boundary_work", "gravity_work", "friction", "damping", "dashpot", "rolling")
ENERGY = np.dtype([(f, "f8") for f in ENERGY_FIELDS])


def params(**values: float) -> np.ndarray:
    """A (1,) PARAMS array from every field by name (a missing or unknown name is a KeyError)."""
    names = set(PARAMS.names)
    if set(values) != names:
        raise KeyError(
            f"params: missing {sorted(names - set(values))}, unknown {sorted(set(values) - names)}"
        )
    out = np.zeros(1, dtype=PARAMS)
    for k, v in values.items():
        out[k] = v
    return out


def box(**values: float) -> np.ndarray:
    """A (1,) BOX array, the fields given by name and the others 0 (no periodic cell: `box()`)."""
    out = np.zeros(1, dtype=BOX)
    for k, v in values.items():
        if k not in BOX.names:
            raise KeyError(f"box: unknown field {k!r}; fields: {', '.join(BOX.names)}")
        out[k] = v
    return out


def records(capacity: int) -> Records:
    """Empty contact records of `capacity` rows."""
    c = int(capacity)
    return Records(
        np.empty(c, np.int64),
        np.empty(c, np.int64),
        np.empty((c, 2)),
        np.empty((c, 2)),
        np.empty(c),
        np.empty(c),
        np.empty(c, np.bool_),
        np.empty(c),
        np.empty(c),
    )
