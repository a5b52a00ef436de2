"""The Python layer over the numba step loop: an `Engine` holds the state (particles, walls, contact
history, energy accumulators, clock) and the contact parameters, checks them, and runs many steps per
call inside numba (`simshear.core.loop`).

Order of operations in a step (see `simshear.core.loop` for the details):

1. rebuild neighbour / wall-candidate lists if flagged (history carried over);
2. particle-wall contacts; 3. particle-particle contacts, gravity, local damping, leapfrog update;
4. wall motion (servo, follow, prescribed); 5. clock, status checks, rebuild flag.

Particle order: the Engine reorders the particles spatially once at construction. All arrays it
exposes (`engine.particles`, `contacts().i/.j`, `checkpoint()`) are in this INTERNAL order; `engine.ids`
(N,) gives the user's index of each internal row, and `engine.user_order(a)` puts any per-particle
array back in the user's order.
"""

from __future__ import annotations

import math
import time
from dataclasses import fields

import numba
import numpy as np

from simshear.core import GHOST_GROW, OK, SLOT_OVERFLOW, WALL_OVERFLOW, NumericalError
from simshear.core.integrate import critical_timestep
from simshear.core.layout import (
    BOX,
    COUNTER_FIELDS,
    COUNTERS,
    ENERGY,
    ENERGY_FIELDS,
    Bodies,
    Lists,
    WallSet,
    box,
    params,
    records,
)
from simshear.core.loop import run_parallel, run_serial
from simshear.core.neighbors import spatial_order
from simshear.core.periodic import folded_order
from simshear.state import ContactHistory, ContactList, Particles, Walls

#: default timestep as a fraction of `critical_timestep`: 0.2 keeps a dashpot impact within 0.5% of the
#: closed form (the leapfrog alone is 0.64% off in contact duration at 0.8); see tests/test_core_impact.py
DEFAULT_DT_FACTOR = 0.2
#: default skin as a fraction of the smallest radius (tuned with scripts/bench_core.py)
DEFAULT_SKIN_FRACTION = 0.3

CHECKPOINT_SCHEMA = 1

_SCALARS = (
    "kn_pp",
    "ks_pp",
    "mu_pp",
    "kn_pw",
    "ks_pw",
    "mu_pw",
    "beta_n",
    "beta_t",
    "alpha",
    "dt",
    "skin",
    "overlap_limit",
    "threads",
    "dt_crit",
)
#: the rolling-resistance scalars, checkpointed beside _SCALARS (0 in a checkpoint from before them)
_ROLLING_SCALARS = ("mur_pp", "mur_pw", "beta_r")


class Engine:
    """A 2D DEM simulation of disks and walls.

    Parameters (SI units; stiffnesses are CONTACT stiffnesses, N/m per m of thickness):

    particles : Particles (copied and reordered).
    walls : Walls or None (copied).
    kn_pp, ks_pp : particle-particle normal / tangential stiffness, N/m.
    mu_pp : particle-particle friction coefficient, -. Can be changed between calls to `run`.
    kn_pw, ks_pw, mu_pw : particle-wall values (default: the particle-particle ones).
    beta_r : rolling stiffness factor, -: rolling resistance with k_r = beta_r ks R_eff^2 N m/rad
        (ks of the contact, R_eff = r_i r_j / (r_i + r_j), r_i on a wall); 0 (default) = none.
    mur_pp, mur_pw : rolling friction coefficients, -: the rolling moment is limited to
        mur R_eff kn overlap (default for walls: mur_pp). Need beta_r > 0.
    beta_n, beta_t : normal / tangential dashpot as a fraction of critical damping, -
        (c = 2 beta sqrt(m_eff k)); 0 = no dashpot.
    alpha : PFC local damping coefficient in [0, 1), -.
    gravity : (gx, gy), m/s^2.
    dt : explicit timestep, s; refused (ValueError) above `critical_timestep`.
    dt_factor : timestep as a fraction in (0, 1] of `critical_timestep` (default 0.2 if dt is None).
    skin : Verlet skin, m (default 0.3 x smallest radius).
    slots : initial neighbour slots per particle (grown automatically on overflow).
    threads : numba threads; 1 selects the serial kernel.
    overlap_limit : stop (NumericalError) when an overlap exceeds this fraction of the smaller radius.
    bbox : (xmin, ymin, xmax, ymax) m, or None; a particle outside stops the run (checked at rebuilds,
        which any particle leaving the box triggers, and at the end of each call).
    n_contacts : contacts per particle assumed by `critical_timestep` (6: hexagonal packing).
    reorder : put particles in spatial order once (True) for memory locality.
    cell : (x0, y0, lx, ly) m, or None: a periodic (Lees-Edwards) cell instead of walls
        (`simshear.core.periodic`); its shear and servo are set by `set_cell_motion`. Every side must
        hold three neighbour cells: lx, ly >= 3 (2 r_max + skin).
    """

    def __init__(
        self,
        particles: Particles,
        walls: Walls | None = None,
        *,
        kn_pp: float,
        ks_pp: float,
        mu_pp: float,
        kn_pw: float | None = None,
        ks_pw: float | None = None,
        mu_pw: float | None = None,
        beta_n: float = 0.0,
        beta_t: float = 0.0,
        alpha: float = 0.0,
        gravity=(0.0, 0.0),
        dt: float | None = None,
        dt_factor: float | None = None,
        skin: float | None = None,
        slots: int = 8,
        threads: int = 1,
        overlap_limit: float = 0.5,
        bbox=None,
        n_contacts: int = 6,
        reorder: bool = True,
        cell=None,
        beta_r: float = 0.0,
        mur_pp: float = 0.0,
        mur_pw: float | None = None,
    ):
        walls = Walls.empty() if walls is None else walls.copy()
        if particles.n < 1:
            raise ValueError("particles: need at least one particle")
        self.kn_pp, self.ks_pp, self.mu_pp = float(kn_pp), float(ks_pp), float(mu_pp)
        self.kn_pw = self.kn_pp if kn_pw is None else float(kn_pw)
        self.ks_pw = self.ks_pp if ks_pw is None else float(ks_pw)
        self.mu_pw = self.mu_pp if mu_pw is None else float(mu_pw)
        for name in ("kn_pp", "ks_pp", "kn_pw", "ks_pw"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 N/m, got {getattr(self, name)}")
        self._set_rolling(beta_r, mur_pp, mur_pw)
        self.beta_n, self.beta_t, self.alpha = float(beta_n), float(beta_t), float(alpha)
        if not 0.0 <= self.alpha < 1.0:
            raise ValueError(f"alpha (local damping) must be in [0, 1), got {alpha}")
        if not (0.0 <= self.beta_n < 1.0 and 0.0 <= self.beta_t < 1.0):
            raise ValueError("beta_n, beta_t (damping ratios) must be in [0, 1)")
        self.gravity = np.array(gravity, dtype=np.float64).reshape(2)
        self.overlap_limit = float(overlap_limit)
        self.bbox = None if bbox is None else np.array(bbox, dtype=np.float64).reshape(4)
        self.threads = int(threads)
        if self.threads < 1:
            raise ValueError("threads must be >= 1")

        rmin = float(particles.radius.min())
        self.skin = DEFAULT_SKIN_FRACTION * rmin if skin is None else float(skin)
        if not self.skin > 0:
            raise ValueError("skin must be > 0 m")
        self._box = box()
        nbr_cell = 2.0 * float(particles.radius.max()) + self.skin
        if cell is not None:
            x0, y0, lx, ly = (float(v) for v in cell)
            if walls.n > 0:
                raise ValueError("a periodic cell has no walls: give walls=None with cell")
            if not (min(lx, ly) >= 3.0 * nbr_cell and math.isfinite(lx * ly * x0 * y0)):
                raise ValueError(
                    f"cell = ({lx:.4g} x {ly:.4g}) m: every side of a periodic cell must be at least 3 x (2 r_max "
                    f"+ skin) = {3.0 * nbr_cell:.4g} m (the minimum image is then unique)"
                )
            self._box = box(x0=x0, y0=y0, lx=lx, ly=ly)
        if reorder and cell is not None:
            order = folded_order(particles.pos, nbr_cell, *cell)
        elif reorder:
            order = spatial_order(particles.pos, nbr_cell)
        else:
            order = np.arange(particles.n)
        self.particles = particles.take(order)
        self.ids = np.ascontiguousarray(order, dtype=np.int64)
        self.walls = walls
        self._derive_inverse()

        self.dt_crit = self.stability_limit(
            self.particles, self.kn_pp, self.ks_pp, self.kn_pw, self.ks_pw, n_contacts, self.beta_r
        )
        self.dt = self._choose_dt(dt, dt_factor)

        wcap = max(64, 4 * walls.n + int(4 * math.sqrt(particles.n)) * max(walls.n, 1))
        self.history = ContactHistory.allocate(particles.n, walls.n, int(slots), wcap)
        self._scratch = ContactHistory.allocate(particles.n, walls.n, int(slots), wcap)
        self._acc = np.zeros((particles.n, 3))
        self._energy = np.zeros(1, dtype=ENERGY)
        self._ctr = np.zeros(1, dtype=COUNTERS)
        self._ctr["rebuild"] = 1
        self._no_records = records(0)
        self.compile_s = None
        self._rebuild_now()
        self.energy_ref = np.array([self.kinetic_energy(), self.elastic_energy()])

    # ------------------------------------------------------------------ set-up helpers
    def _set_rolling(self, beta_r, mur_pp, mur_pw):
        self.beta_r, self.mur_pp = float(beta_r), float(mur_pp)
        self.mur_pw = self.mur_pp if mur_pw is None else float(mur_pw)
        for name in ("beta_r", "mur_pp", "mur_pw"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"{name} (rolling resistance) must be a finite number >= 0, got {v}")
        if self.beta_r == 0 and (self.mur_pp > 0 or self.mur_pw > 0):
            raise ValueError(
                f"mur_pp = {self.mur_pp}, mur_pw = {self.mur_pw} (rolling friction) need a rolling "
                "stiffness: beta_r > 0 (k_r = beta_r ks R_eff^2)"
            )

    @property
    def rolling(self) -> bool:
        """Rolling resistance is on (beta_r > 0)."""
        return self.beta_r > 0

    def set_rolling(self, beta_r: float, mur_pp: float, mur_pw: float | None = None) -> float:
        """Switch rolling resistance on (beta_r > 0) or off (0) between calls to `run`: stiffness factor
        beta_r [-], rolling friction mur_pp, mur_pw [-] (as in the constructor). The stability limit
        follows (a rolling spring lowers it); the timestep is left as it is: call `set_timestep` next.
        The rolling springs already stored are kept (zero if it was off). Returns the new dt_crit [s]."""
        old = self.stability_limit(
            self.particles, self.kn_pp, self.ks_pp, self.kn_pw, self.ks_pw, 6, self.beta_r
        )
        self._set_rolling(beta_r, mur_pp, mur_pw)
        new = self.stability_limit(
            self.particles, self.kn_pp, self.ks_pp, self.kn_pw, self.ks_pw, 6, self.beta_r
        )
        self.dt_crit *= new / old  # a ratio: keeps the n_contacts and mass scaling of the present limit
        return self.dt_crit

    def _derive_inverse(self):
        p = self.particles
        self._invm = np.where(p.fixed, 0.0, 1.0 / p.mass)
        self._invI = np.where(p.fixed, 0.0, 1.0 / p.inertia)

    def _choose_dt(self, dt, dt_factor):
        if dt is not None:
            dt = float(dt)
            if not dt > 0:
                raise ValueError(f"dt must be > 0 s, got {dt}")
            if dt > self.dt_crit:
                raise ValueError(
                    f"dt = {dt:.4g} s is above the stability limit {self.dt_crit:.4g} s "
                    f"(timestep factor {dt / self.dt_crit:.3g} > 1); use dt <= {self.dt_crit:.4g} s "
                    f"or a dt_factor in (0, 1]"
                )
            return dt
        f = DEFAULT_DT_FACTOR if dt_factor is None else float(dt_factor)
        if not 0.0 < f <= 1.0:
            raise ValueError(f"dt_factor must be in (0, 1], got {dt_factor}")
        return f * self.dt_crit

    def set_timestep(self, dt: float | None = None, factor: float | None = None) -> float:
        """Set the timestep: `dt` in s (refused above the stability limit `dt_crit`), or `factor` x
        `dt_crit` with factor in (0, 1] (the default factor when both are None). Returns the new dt."""
        self.dt = self._choose_dt(dt, factor)
        return self.dt

    def scale_masses(self, factor: float) -> None:
        """Multiply every mass and moment of inertia by `factor` > 0 (density or mass scaling). The
        stability limit follows (dt_crit scales with sqrt(mass)); the timestep is left as it is: call
        `set_timestep` next. The kinetic-energy reference of the energy budget is scaled with it."""
        factor = float(factor)
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"mass scaling factor must be a finite number > 0, got {factor}")
        p = self.particles
        p.mass[:] *= factor
        p.inertia[:] *= factor
        self._derive_inverse()
        self.dt_crit *= math.sqrt(factor)
        self.energy_ref[0] *= factor

    def _prm(self) -> np.ndarray:
        """The kernels' PARAMS (see `simshear.core.layout`) from the current settings."""
        box = (-np.inf, -np.inf, np.inf, np.inf) if self.bbox is None else tuple(self.bbox)
        return params(
            kn_pp=self.kn_pp,
            ks_pp=self.ks_pp,
            mu_pp=self.mu_pp,
            cbn_pp=2.0 * self.beta_n * math.sqrt(self.kn_pp),
            cbt_pp=2.0 * self.beta_t * math.sqrt(self.ks_pp),
            kn_pw=self.kn_pw,
            ks_pw=self.ks_pw,
            mu_pw=self.mu_pw,
            cbn_pw=2.0 * self.beta_n * math.sqrt(self.kn_pw),
            cbt_pw=2.0 * self.beta_t * math.sqrt(self.ks_pw),
            alpha=self.alpha,
            gx=self.gravity[0],
            gy=self.gravity[1],
            dt=self.dt,
            skin=self.skin,
            overlap_limit=self.overlap_limit,
            xmin=box[0],
            ymin=box[1],
            xmax=box[2],
            ymax=box[3],
            mur_pp=self.mur_pp,
            krf_pp=self.beta_r * self.ks_pp,
            mur_pw=self.mur_pw,
            krf_pw=self.beta_r * self.ks_pw,
        )

    def _bodies(self) -> Bodies:
        p = self.particles
        return Bodies(
            p.pos,
            p.vel,
            p.rot,
            p.omega,
            p.radius,
            p.mass,
            self._invm,
            self._invI,
            p.force,
            p.moment,
            self._acc,
        )

    @staticmethod
    def _lists(h: ContactHistory) -> Lists:
        return Lists(*(getattr(h, f) for f in Lists._fields))

    def _wallset(self) -> WallSet:
        return WallSet(*(getattr(self.walls, f) for f in WallSet._fields))

    def _grow(self, slots=None, wall_capacity=None):
        self.history = self.history.grown(slots, wall_capacity)
        self._scratch = ContactHistory.allocate(
            self.particles.n, self.walls.n, self.history.slots, self.history.wc_p.shape[0]
        )

    def _kernel_args(self, rec):
        return (
            self._bodies(),
            self._lists(self.history),
            self._lists(self._scratch),
            self._wallset(),
            self._box,
            self._prm(),
            self._energy,
            self._ctr,
            rec,
            True if self.rolling else None,  # a compiled variant per type: without rolling, the plain sweeps
            True if self.periodic else None,  # the same for the periodic cell
        )

    def _serial(self, nsteps: int, rec):
        """One call of the serial kernel, growing the lists and calling again on overflow. Returns what
        `run_serial` returns: (steps done, mw, m, elastic energy)."""
        while True:
            out = run_serial(nsteps, *self._kernel_args(rec))
            c = self._ctr[0]
            st = int(c["status"])
            if st == SLOT_OVERFLOW:
                self._grow(slots=int(c["need_slots"]) + 4)
            elif st == WALL_OVERFLOW:
                self._grow(wall_capacity=2 * int(c["need_wall_capacity"]))
            else:
                return out

    def _rebuild_now(self):
        """Rebuild the lists now if flagged (the same rebuild the next step would do)."""
        if self._ctr[0]["rebuild"]:
            self._serial(0, self._no_records)

    def _check_arrays(self):
        p = self.particles
        n = p.n
        for name, shape in (
            ("pos", (n, 2)),
            ("vel", (n, 2)),
            ("rot", (n,)),
            ("omega", (n,)),
            ("radius", (n,)),
            ("mass", (n,)),
            ("force", (n, 2)),
            ("moment", (n,)),
        ):
            a = getattr(p, name)
            if a.shape != shape or a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError(f"particles.{name} must be a C-contiguous float64 array of shape {shape}")
        for f in fields(self.walls):
            a = getattr(self.walls, f.name)
            if not a.flags.c_contiguous:
                raise ValueError(f"walls.{f.name} must be C-contiguous")

    # ------------------------------------------------------------------ running
    @property
    def step(self) -> int:
        """Number of steps done."""
        return int(self._ctr[0]["step"])

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return float(self._ctr[0]["time"])

    @property
    def n_rebuilds(self) -> int:
        """Number of neighbour-list builds so far."""
        return int(self._ctr[0]["n_rebuild"])

    def set_fixed(self, fixed) -> None:
        """Change which particles are fixed (fixed (N,) bool, internal order)."""
        self.particles.fixed[:] = np.asarray(fixed, dtype=bool)
        self._derive_inverse()

    # ------------------------------------------------------------------ what scenes may change
    def request_rebuild(self) -> None:
        """Have the neighbour and wall-candidate lists rebuilt before the next step (after moving walls
        or particles by hand, or changing radii). The contact history is carried over by partner."""
        self._ctr["rebuild"] = 1

    def set_radii(self, radius) -> None:
        """Set the radii (N,) m, internal order; masses and moments of inertia stay as they are (the
        preparation grows disks at constant mass). The lists are rebuilt before the next step."""
        radius = np.asarray(radius, dtype=np.float64)
        if radius.shape != self.particles.radius.shape or not np.all(radius > 0):
            raise ValueError(f"radius must be {self.particles.radius.shape} values > 0 m")
        self.particles.radius[:] = radius
        self.request_rebuild()

    def translate_wall(self, k: int, shift) -> None:
        """Translate wall k with its pivot by shift (2,) m; the lists are rebuilt before the next step."""
        d = np.asarray(shift, dtype=np.float64).reshape(2)
        w = self.walls
        w.p0[k] += d
        w.p1[k] += d
        w.pivot[k] += d
        self.request_rebuild()

    @property
    def periodic(self) -> bool:
        """The engine is a periodic cell (`cell` given)."""
        return bool(self._box[0]["lx"] > 0.0)

    @property
    def cell(self) -> dict[str, float]:
        """The periodic cell's state (a copy; `simshear.core.layout.BOX`): x0, y0, lx, ly, offset [m],
        shear_rate [1/s], servo targets [Pa] and gains, the last step's contact virial sxx .. syy
        [N m per m], px_remap [kg m/s per m]."""
        return {f: float(self._box[0][f]) for f in BOX.names}

    def set_cell_motion(
        self,
        shear_rate: float | None = None,
        *,
        target_xx: float | None = None,
        target_yy: float | None = None,
        gain_x: float | None = None,
        gain_y: float | None = None,
        rate_max: float | None = None,
    ) -> None:
        """Drive the periodic cell: `shear_rate` [1/s] of the images (the offset grows at shear_rate ly);
        a side's servo holds its stress at `target_xx` / `target_yy` [Pa, compression positive] with
        `gain_x` / `gain_y` (0: the side keeps its length; see `simshear.core.periodic`), each side's
        strain rate at most `rate_max` [1/s]. Arguments left None keep their values."""
        if not self.periodic:
            raise ValueError("set_cell_motion: this engine has no periodic cell")
        for name, v in (
            ("shear_rate", shear_rate),
            ("target_xx", target_xx),
            ("target_yy", target_yy),
            ("gain_x", gain_x),
            ("gain_y", gain_y),
            ("rate_max", rate_max),
        ):
            if v is None:
                continue
            v = float(v)
            if not math.isfinite(v) or (name != "shear_rate" and v < 0):
                raise ValueError(
                    f"set_cell_motion: {name} must be a finite number{'' if name == 'shear_rate' else ' >= 0'}, got {v}"
                )
            self._box[name] = v

    def cell_stress(self) -> np.ndarray:
        """The periodic cell's contact stress of the last step, (1/A) sum F_a l_b over every contact
        (2, 2) [Pa], compression positive, not symmetrised (F by i on j, l from i to j's image)."""
        b = self._box[0]
        area = float(b["lx"] * b["ly"])
        return np.array([[b["sxx"], b["sxy"]], [b["syx"], b["syy"]]], dtype=np.float64) / area

    def reset_energy(self) -> None:
        """Start the energy budget afresh from the current state (the boundary work, dissipations and
        changes of `energy()` then count from here; used at the start of a stage)."""
        self._energy[0] = 0.0
        self.energy_ref[:] = (self.kinetic_energy(), self.elastic_energy())

    @property
    def reference_energy(self) -> dict[str, float]:
        """Kinetic and elastic energy (J per m) at the start of the budget (construction or the last
        `reset_energy`)."""
        return {"kinetic": float(self.energy_ref[0]), "elastic": float(self.energy_ref[1])}

    @staticmethod
    def stability_limit(
        particles: Particles,
        kn_pp: float,
        ks_pp: float,
        kn_pw: float | None = None,
        ks_pw: float | None = None,
        n_contacts: int = 6,
        beta_r: float = 0.0,
    ) -> float:
        """The stability limit `dt_crit` [s] that an engine of these particles (fixed ones excluded),
        contact stiffnesses [N/m] and rolling stiffness factor beta_r [-] has, without building one: what
        `simshear.plan` checks and prints before a run (the constructor computes its `dt_crit` from the
        same arguments)."""
        kn_pw = kn_pp if kn_pw is None else kn_pw
        ks_pw = ks_pp if ks_pw is None else ks_pw
        return critical_timestep(
            particles.mass,
            particles.inertia,
            particles.radius,
            max(float(kn_pp), float(kn_pw)),
            max(float(ks_pp), float(ks_pw)),
            n_contacts,
            particles.fixed,
            beta_r,
        )

    def warmup(self) -> float:
        """Compile (or load from cache) the kernels this engine uses; returns seconds (also `compile_s`)."""
        self.compile_s = warmup(self.threads, self.rolling, self.periodic)
        return self.compile_s

    def run(self, nsteps: int) -> Engine:
        """Advance `nsteps` steps inside numba. Raises NumericalError on blow-up (state left as it was
        after the failing step, for inspection)."""
        nsteps = int(nsteps)
        if nsteps < 0:
            raise ValueError("nsteps must be >= 0")
        self._check_arrays()
        left = nsteps
        while left > 0:
            args = self._kernel_args(self._no_records)
            if self.threads > 1:
                numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
                done = run_parallel(left, *args, self.threads)
            else:
                done = run_serial(left, *args)[0]
            left -= done
            c = self._ctr[0]
            st = int(c["status"])
            if st == SLOT_OVERFLOW:
                self._grow(slots=int(c["need_slots"]) + 4)
            elif st == WALL_OVERFLOW:
                self._grow(wall_capacity=2 * int(c["need_wall_capacity"]))
            elif st == GHOST_GROW:  # lists rebuilt, step not begun: the next call sizes its buffer
                continue
            elif st != OK:
                raise NumericalError(st, self.step, f"dt = {self.dt:.4g} s, dt_crit = {self.dt_crit:.4g} s")
        p = self.particles
        if not (np.all(np.isfinite(p.pos)) and np.all(np.isfinite(p.vel)) and np.all(np.isfinite(p.omega))):
            raise NumericalError(1, self.step, f"dt = {self.dt:.4g} s, dt_crit = {self.dt_crit:.4g} s")
        if self.bbox is not None:
            x, y = p.pos[:, 0], p.pos[:, 1]
            b = self.bbox
            if np.any((x < b[0]) | (x > b[2]) | (y < b[1]) | (y > b[3])):
                raise NumericalError(3, self.step)
        return self

    # ------------------------------------------------------------------ results
    def contacts(self) -> ContactList:
        """Current contacts (particle-particle, then particle-wall), evaluated at the current positions
        and velocities exactly as the next step will apply them (nothing in the state changes, except
        that a pending list rebuild is done now). See `ContactList` for the sign conventions:
        the force BY i ON j is fn n + ft t, t = n rotated by +90 deg, n from i to j (to the wall)."""
        out, _ = self._evaluate()
        return out

    def _evaluate(self):
        h = self.history
        rec = records(self.particles.n * h.slots + int(h.wc_n[0]) + 1)  # + 1: never empty
        _, mw, m, e_el = self._serial(0, rec)  # a pending rebuild first, as the next step would
        order = np.r_[mw:m, 0:mw]  # particle-particle contacts first, then particle-wall
        return ContactList(*(a[order] for a in rec)), e_el

    def coordination_number(self, exclude_rattlers: bool = False) -> float:
        """Mean number of particle-particle contacts per particle (2 M_pp / N)."""
        c = self.contacts()
        pp = c.j >= 0
        n = self.particles.n
        if exclude_rattlers:
            deg = np.bincount(c.i[pp], minlength=n) + np.bincount(c.j[pp], minlength=n)
            n = max(int(np.count_nonzero(deg >= 2)), 1)
        return 2.0 * np.count_nonzero(pp) / n

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J per m) of the free particles, from the stored
        (half-step) velocities."""
        p = self.particles
        free = ~p.fixed
        return float(
            0.5 * np.sum(p.mass[free] * np.sum(p.vel[free] ** 2, axis=1))
            + 0.5 * np.sum(p.inertia[free] * p.omega[free] ** 2)
        )

    def elastic_energy(self) -> float:
        """Energy stored in the contact springs, sum fn^2/(2 kn) + ft^2/(2 ks) (+ M_r^2/(2 k_r) with
        rolling resistance) (J per m)."""
        return float(self._evaluate()[1])

    def energy(self) -> dict:
        """Energy budget since construction (J per m of thickness):
        boundary_work + gravity_work = d_kinetic + d_elastic + friction + damping + dashpot (+ rolling,
        the plastic rolling dissipation, a key only with rolling resistance) + error."""
        ek, eel = self.kinetic_energy(), self.elastic_energy()
        names = [f for f in ENERGY_FIELDS if self.rolling or f != "rolling"]
        out = {name: float(self._energy[0][name]) for name in names}
        out.update(
            {
                "kinetic": ek,
                "elastic": eel,
                "d_kinetic": ek - float(self.energy_ref[0]),
                "d_elastic": eel - float(self.energy_ref[1]),
            }
        )
        out["error"] = (
            out["boundary_work"]
            + out["gravity_work"]
            - out["d_kinetic"]
            - out["d_elastic"]
            - out["friction"]
            - out["damping"]
            - out["dashpot"]
            - out.get("rolling", 0.0)
        )
        return out

    def user_order(self, a: np.ndarray) -> np.ndarray:
        """A per-particle array (internal order) in the user's original order."""
        out = np.empty_like(a)
        out[self.ids] = a
        return out

    # ------------------------------------------------------------------ checkpoint
    def checkpoint(self) -> dict:
        """Every array needed to continue bit for bit (copies), keys 'particles/...', 'walls/...',
        'history/...', plus counters, energy accumulators, clock and parameters as 0-d arrays."""
        d = {"schema": np.array(CHECKPOINT_SCHEMA)}
        for prefix, obj in (("particles", self.particles), ("walls", self.walls), ("history", self.history)):
            for f in fields(obj):
                d[f"{prefix}/{f.name}"] = getattr(obj, f.name).copy()
        d["ids"] = self.ids.copy()
        # the layouts of schema 1: energy_acc (6,) (5 before the rolling term) and ist (6,) in the field
        # order of ENERGY and COUNTERS
        d["energy_acc"] = np.array([self._energy[0][f] for f in ENERGY_FIELDS])
        d["energy_ref"] = self.energy_ref.copy()
        d["clock"] = np.array([self._ctr[0]["time"]])
        d["ist"] = np.array([self._ctr[0][f] for f in COUNTER_FIELDS], dtype=np.int64)
        d["gravity"] = self.gravity.copy()
        d["bbox"] = np.full(4, np.nan) if self.bbox is None else self.bbox.copy()
        if self.periodic:  # absent for walls: those checkpoints stay as they were
            d["box"] = np.array([self._box[0][f] for f in BOX.names])
        for k in _SCALARS + _ROLLING_SCALARS:
            d[k] = np.array(getattr(self, k))
        return d

    @classmethod
    def from_checkpoint(cls, d: dict) -> Engine:
        """An Engine restored from `checkpoint()` (no reordering, no rebuild)."""
        if int(d["schema"]) != CHECKPOINT_SCHEMA:
            raise ValueError(f"checkpoint schema {int(d['schema'])}, expected {CHECKPOINT_SCHEMA}")
        e = cls.__new__(cls)

        def grab(klass, prefix):
            return klass(**{f.name: np.array(d[f"{prefix}/{f.name}"]) for f in fields(klass)})

        e.particles = grab(Particles, "particles")
        e.walls = grab(Walls, "walls")
        e.history = _grab_history(d)
        e._scratch = ContactHistory.allocate(
            e.particles.n, e.walls.n, e.history.slots, e.history.wc_p.shape[0]
        )
        e.ids = np.array(d["ids"])
        e._energy = np.zeros(1, dtype=ENERGY)
        acc = np.asarray(d["energy_acc"])
        if acc.shape[0] not in (len(ENERGY_FIELDS) - 1, len(ENERGY_FIELDS)):
            raise ValueError(
                f"checkpoint energy_acc has {acc.shape[0]} values, expected {len(ENERGY_FIELDS)}"
            )
        for f, v in zip(ENERGY_FIELDS, acc, strict=False):  # 5 values: from before the rolling term
            e._energy[f] = v
        e.energy_ref = np.array(d["energy_ref"])
        e._ctr = np.zeros(1, dtype=COUNTERS)
        for f, v in zip(COUNTER_FIELDS, np.asarray(d["ist"]), strict=True):
            e._ctr[f] = v
        e._ctr["time"] = np.asarray(d["clock"])[0]
        e._no_records = records(0)
        e.gravity = np.array(d["gravity"])
        bbox = np.array(d["bbox"])
        e.bbox = None if np.all(np.isnan(bbox)) else bbox
        e._box = box()
        if "box" in d:
            for f, v in zip(BOX.names, np.asarray(d["box"]), strict=True):
                e._box[f] = v
        for k in _SCALARS:
            v = d[k].item()
            setattr(e, k, int(v) if k == "threads" else float(v))
        for k in _ROLLING_SCALARS:
            setattr(e, k, float(d[k].item()) if k in d else 0.0)
        e._acc = np.zeros((e.particles.n, 3))
        e.compile_s = None
        e._derive_inverse()
        return e


def _grab_history(d: dict) -> ContactHistory:
    """The contact history of a checkpoint; arrays added later (`ContactHistory.LATER`, the rolling
    springs) are zeros when the checkpoint is from before them."""
    out = {}
    for f in fields(ContactHistory):
        key = f"history/{f.name}"
        if key in d:
            out[f.name] = np.array(d[key])
        elif f.name in ContactHistory.LATER:
            out[f.name] = np.zeros_like(np.asarray(d[key.replace("mr", "ft")]))
        else:
            raise KeyError(key)
    return ContactHistory(**out)


_WARM: set[tuple[int, bool, bool]] = set()


def warmup(threads: int = 1, rolling: bool = False, periodic: bool = False) -> float:
    """Compile (or load from numba's cache) every kernel of the step loop on a tiny system, once per
    process, thread setting, rolling resistance and periodic cell (each on or off: a compiled variant
    each); returns the seconds it took (0 when already done). Call it before building the real engine
    so that compile time is not counted as run time."""
    key = (int(threads), bool(rolling), bool(periodic))
    if key in _WARM:
        return 0.0
    t0 = time.perf_counter()
    roll = {"beta_r": 2.0, "mur_pp": 0.1} if rolling else {}
    if periodic:  # 3 x 3 disks filling a cell of 3 x 3 neighbour cells
        g = (np.arange(3) + 0.5) * 0.0025
        pos = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
        tiny = Particles.from_disks(pos, np.full(9, 1e-3), 2700.0)
        e = Engine(tiny, None, kn_pp=1e6, ks_pp=5e5, mu_pp=0.5, threads=threads, skin=0.5e-3,
                   cell=(0.0, 0.0, 0.0075, 0.0075), **roll)  # fmt: skip
        e.set_cell_motion(1.0, target_yy=1.0, gain_y=0.01, rate_max=1.0)
    else:
        pos = np.array([[0.0, 0.0], [0.0019, 0.0], [0.0, 0.0019]])
        tiny = Particles.from_disks(pos, np.full(3, 1e-3), 2700.0)
        walls = Walls.from_segments([[-0.01, -0.001]], [[0.01, -0.001]])
        e = Engine(tiny, walls, kn_pp=1e6, ks_pp=5e5, mu_pp=0.5, threads=threads, reorder=False, **roll)
    e.run(2)
    e.contacts()
    e.energy()
    _WARM.add(key)
    return time.perf_counter() - t0
