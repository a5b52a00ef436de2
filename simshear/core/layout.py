"""What the kernels take: the state and parameters of a step, in six bundles.

Every kernel of the step loop takes the same few bundles (numba passes a named tuple as a struct; a
kernel reads each field it needs once, at its top):

- `Bodies` b: the particles;
- `Lists` h: the neighbour and wall-candidate lists with the contact history, one history row per
  listed pair or candidate (`hist` (N, S, H), `wc_hist` (C, H)) whose H values the contact model's
  sub-models own (`simshear.core.model`: the lists carry them without knowing what they hold), and the
  scratch lists a rebuild fills (`s_*`);
- `Boundary` bnd: the walls (with their records) and the periodic cell (`cell`, a (1,) array of dtype
  `BOX` for a Lees-Edwards cell or `NO_CELL` for none: its dtype is the compile-time variant, see
  `simshear.core.periodic`);
- `Law` law: the numerics (`PARAMS`: damping, gravity, timestep, skin, limits) and the contact model's
  parameters, one (2,) structured array per sub-model slot (row 0 pairs, row 1 walls) whose dtype
  names the sub-model (`simshear.core.model`);
- `Work` work: scratch of the step loop, sized by the Python layer (per-chunk tallies, wall records and
  ghost forces, the kernels' addresses);
- `Clock` clk: the counters (`COUNTERS`: step, rebuild flag, status, time) and the energy budget's
  accumulators (`ENERGY`);
- `Records` rec: the contact list being filled by the contact evaluation (empty for a step).

The bundles are flat named tuples of arrays: numba's parallel regions cannot take a named tuple that
holds another.

Scalars travel in one-element structured arrays with named fields rather than named tuples of floats,
because numba's parallel regions accept arrays but not tuples of scalars as captured variables; a field
is read as `law.prm[0].dt` and written as `clk.ctr[0].step += 1`.

The Python layer (`simshear.engine`) builds these by name, so no position of a value in an array is
known outside this module.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

#: particles, internal order: pos (N, 2) m, vel (N, 2) m/s at t - dt/2, rot (N,) rad, omg (N,) rad/s,
#: rad (N,) m, mass (N,) kg, invm (N,) 1/kg and invI (N,) 1/(kg m^2) (0 for fixed particles),
#: force (N, 2) N and moment (N,) N m of the last step (dashpot velocity estimate), acc (N, 3) the
#: force accumulator [fx, fy, mz], zero between steps
Bodies = namedtuple("Bodies", "pos vel rot omg rad mass invm invI force moment acc")

#: the persistent lists and history (see `simshear.state.ContactHistory` for shapes and units)
LIST_FIELDS = ("nbr", "cnt", "hist", "x_build", "wc_p", "wc_w", "wc_hist", "wc_n", "wall_disp")
#: the part of them a rebuild fills in scratch first (copied back when nothing overflowed)
SCRATCH_FIELDS = ("nbr", "cnt", "hist", "wc_p", "wc_w", "wc_hist")
#: neighbour lists and contact history, and their scratch copies s_nbr ... s_wc_hist
Lists = namedtuple("Lists", LIST_FIELDS + tuple(f"s_{f}" for f in SCRATCH_FIELDS))

#: the walls (see `simshear.state.Walls`): p0, p1 (W, 2) m, vel (W, 2) m/s, omega (W,) rad/s, pivot (W, 2)
#: m, servo_dir (W, 2), servo_target (W,) N, servo_gain (W,), servo_vmax (W,) m/s, follow_rate (W,) 1/s,
#: follow_yref (W,) m; records of the last step: force (W, 2) N, moment (W,) N m, ncontacts (W,)
WALL_FIELDS = (
    "p0 p1 vel omega pivot servo_dir servo_target servo_gain servo_vmax follow_rate follow_yref force moment "
    "ncontacts"
).split()
#: the walls and the periodic cell (a scene has one or the other; `cell` (1,) BOX or NO_CELL)
Boundary = namedtuple("Boundary", WALL_FIELDS + ["cell"])

#: a contact list being filled (capacity C): i, j (C,) int64 (j = -(k + 1) for wall k), point (C, 2) m,
#: normal (C, 2), fn, ft (C,) N, sliding (C,) bool, overlap (C,) m, moment (C,) N m (the rolling moment
#: on i); see `simshear.state.ContactList`
Records = namedtuple("Records", "i j point normal fn ft sliding overlap moment")

#: the numerics and the contact model: prm (1,) PARAMS; normal, damping, tangential, rolling: (2,)
#: structured arrays of the sub-models' parameters, row 0 particle-particle, row 1 particle-wall
Law = namedtuple("Law", "prm normal damping tangential rolling")

#: scratch of the step loop (chunks = 1 for the serial loop): bounds (chunks + 1,) rows of each chunk,
#: dfirst (chunks,) the first row no earlier chunk reaches, gwin (chunks,) each chunk's ghost window,
#: cb (chunks + 1,) the wall candidates of each chunk, ghost (chunks, G, 3) the ghost forces, vir
#: (chunks, NVIR) the periodic cell's sums, wrec_f (chunks, W, 2), wrec_m, wrec_n (chunks, W) the wall
#: records of each chunk, tally (chunks, NTALLY) energy terms and largest displacement, flags (chunks,)
#: status, count (2,) int64 contacts recorded (walls, all), needs (chunks,) a parallel rebuild's slots,
#: kern (NKERN,) int64 the kernels' addresses (`simshear.core.dispatch`), grid (`neighbors.grid_capacity`,)
#: int64 the list rebuild's cell grid (so that no kernel allocates)
Work = namedtuple(
    "Work", "bounds dfirst gwin cb ghost vir wrec_f wrec_m wrec_n tally flags count needs kern grid"
)

#: the counters and the energy budget: ctr (1,) COUNTERS, energy (1,) ENERGY
Clock = namedtuple("Clock", "ctr energy")

#: the numerics of a step (the contact parameters are the sub-models' own, `Law`): local damping alpha -,
#: gravity gx, gy m/s^2, dt s, skin m, overlap_limit (fraction of the smaller radius), the bounding box
#: xmin .. ymax m (infinite: none), and the stiffness the servos scale their gain by: kservo_w for the
#: wall servos, kservo_c for the periodic cell's, N/m (the contact stiffness of a linear law; a Hertz
#: law's at the expected overlap)
PARAMS = np.dtype(
    [
        (f, "f8")
        for f in (
            "alpha",
            "gx",
            "gy",
            "dt",
            "skin",
            "overlap_limit",
            "xmin",
            "ymin",
            "xmax",
            "ymax",
            "kservo_w",
            "kservo_c",
        )
    ]
)

#: the periodic cell (state, changed by the step loop): the cell [x0, x0 + lx) x [y0, y0 + ly) m;
#: `offset` m the x shift of the images above (the image of particle j one cell up is at
#: (x_j + offset, y_j + ly) with velocity v_j + (shear_rate ly, 0)); `shear_rate` 1/s; the servo of each
#: side: target stress `target_xx`, `target_yy` Pa (compression positive), `gain_x`, `gain_y` (0: that
#: side is fixed) and the largest strain rate of a side `rate_max` 1/s; the contact virial of the last
#: step `sxx`, `sxy`, `syx`, `syy` = sum over contacts of F_on_j (x) l_ij, N m per m (stress = virial / area,
#: compression positive); the cell at the last list build `offset_build`, `lx_build`, `ly_build` m; and the
#: x momentum the Lees-Edwards velocity remaps have added, `px_remap` kg m/s per m; `margin` m (set at a
#: list build): a particle farther than this from every side has no partner through the boundary
BOX_FIELDS = (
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
BOX = np.dtype([(f, "f8") for f in BOX_FIELDS])
#: no periodic cell: the same fields and a marker, so that numba compiles the wall scenes' own variant (the
#: dtype is the variant: `periodic.is_periodic`) and the kernels' periodic code still types in it
NO_CELL = np.dtype([(f, "f8") for f in BOX_FIELDS] + [("no_cell", "u1")])

#: the step loop's counters; the field order is also the layout of a checkpoint's "ist" (6,) int64
COUNTER_FIELDS = ("step", "rebuild", "n_rebuild", "status", "need_slots", "need_wall_capacity")
COUNTERS = np.dtype([(f, "i8") for f in COUNTER_FIELDS] + [("time", "f8")])

#: the energy budget's accumulators, J per m; the order is the layout of a checkpoint's "energy_acc"
#: ("rolling", the plastic rolling dissipation, was appended: a checkpoint without it has 5 values)
ENERGY_FIELDS = ("boundary_work", "gravity_work", "friction", "damping", "dashpot", "rolling")
ENERGY = np.dtype([(f, "f8") for f in ENERGY_FIELDS])

#: columns of a chunk's tally: energy terms J per m (continued by chunk 0 from the budget), the largest
#: squared displacement since the list build m^2, and the elastic energy of recorded contacts J per m
T_FRICTION, T_DASHPOT, T_GRAVITY, T_DAMPING, T_ROLLING, T_DISP2, T_ELASTIC = range(7)
#: the same three terms of a chunk's deferred rows (the parallel step's, `loop.defer_rows`)
T_DEF_GRAVITY, T_DEF_DAMPING, T_DEF_DISP2 = range(7, 10)
NTALLY = 10

#: columns of a chunk's periodic-cell sums `vir`: the contact virial sum F_on_j (x) l (N m per m) and the
#: sum of k F_on_j,x over the contacts through the top or bottom (N)
VIR_XX, VIR_XY, VIR_YX, VIR_YY, VIR_KFX = range(5)
NVIR = 5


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


def box(periodic: bool = False, **values: float) -> np.ndarray:
    """A (1,) cell array: `BOX` (periodic) with the fields given by name and the others 0, or `NO_CELL`."""
    out = np.zeros(1, dtype=BOX if periodic else NO_CELL)
    for k, v in values.items():
        if k not in BOX_FIELDS:
            raise KeyError(f"box: unknown field {k!r}; fields: {', '.join(BOX_FIELDS)}")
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
