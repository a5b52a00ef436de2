"""The Python layer over the numba step loop: an `Engine` holds the state (particles, walls, contact
history, energy accumulators, clock) and its parameters (a validated `Contact`, the numerics), checks
them, and runs many steps per call inside numba (`simshear.core.loop`).

Order of operations in a step (see `simshear.core.loop` for the details):

1. rebuild neighbour / wall-candidate lists if flagged (history carried over);
2. particle-wall contacts; 3. particle-particle contacts, gravity, local damping, leapfrog update;
4. wall motion (servo, follow, prescribed); 5. clock, status checks, rebuild flag.

Parameters are set through the Engine's API (`set_contact`, `set_friction`, `set_damping`,
`set_rolling`, `set_numerics`, `set_timestep`, `set_cell_motion`), each checked; its attributes are
read-only to the rest of simshear.

Particle order: the Engine reorders the particles spatially once at construction. All arrays it
exposes (`engine.particles`, `contacts().i/.j`, `checkpoint()`) are in this INTERNAL order; `engine.ids`
(N,) gives the user's index of each internal row, and `engine.user_order(a)` puts any per-particle
array back in the user's order.
"""

from __future__ import annotations

import math
import sys
import time
from collections import namedtuple
from dataclasses import fields

import numba
import numpy as np
from numba.core.registry import CPUDispatcher

from simshear.core import (
    GHOST_GROW,
    NONFINITE,
    OK,
    OUT_OF_BOUNDS,
    SLOT_OVERFLOW,
    WALL_OVERFLOW,
    NumericalError,
)
from simshear.core import cache as _cache
from simshear.core import laws as _laws  # noqa: F401 (registers the sub-models)
from simshear.core import type_memo as _type_memo
from simshear.core.dispatch import (
    K_CHUNK,
    K_CLOSE,
    K_DEFER,
    K_FINISH,
    K_PAIR,
    K_REBUILD,
    K_ROWS,
    K_WALL,
    LAW,
    NKERN,
    NSTATE,
    Kernels,
    by_reference,
    gc_paused,
)
from simshear.core.integrate import critical_timestep
from simshear.core.laws import hertz_mindlin, linear
from simshear.core.laws.rolling import rolling_part
from simshear.core.layout import (
    BOX_FIELDS,
    COUNTER_FIELDS,
    COUNTERS,
    ENERGY,
    ENERGY_FIELDS,
    LIST_FIELDS,
    NTALLY,
    NVIR,
    SCRATCH_FIELDS,
    T_ELASTIC,
    WALL_FIELDS,
    Bodies,
    Boundary,
    Clock,
    Law,
    Lists,
    Work,
    box,
    params,
    records,
)
from simshear.core.loop import chunk, close_step, defer_rows, ghost_windows, run_parallel, run_serial
from simshear.core.model import SLOTS, Contact, ContactModel
from simshear.core.neighbors import (
    GRID_PROTO,
    build_rows,
    finish_rebuild,
    grid_capacity,
    rebuild,
    rebuild_par,
    spatial_order,
)
from simshear.core.pairs import pair_sweep
from simshear.core.periodic import folded_order
from simshear.core.walls import wall_sweep
from simshear.state import ContactHistory, ContactList, Particles, Walls


def _core_dispatchers():
    for name, mod in list(sys.modules.items()):
        if name.startswith("simshear.core") and mod is not None:
            yield from (v for v in vars(mod).values() if isinstance(v, CPUDispatcher))


_cache.lock_numba_index()
_cache.ensure_fresh(_core_dispatchers())
_type_memo.install()  # a cold compile -22% (simshear.core.type_memo)

#: default timestep as a fraction of `critical_timestep`: 0.2 keeps a dashpot impact within 0.5% of the
#: closed form (the leapfrog alone is 0.64% off in contact duration at 0.8); see tests/test_core_impact.py.
#: The scenes take theirs from `numerics.timestep_factor` (0.8 by default: no dashpots in the paper's test).
DEFAULT_DT_FACTOR = 0.2
#: default skin as a fraction of the smallest radius (tuned with scripts/bench_core.py)
DEFAULT_SKIN_FRACTION = 0.3

#: 2: one contact-history array and the contact model in the checkpoint (1: the springs ft, mr apart)
CHECKPOINT_SCHEMA = 2

#: the numerics checkpointed as scalars
_SCALARS = ("alpha", "dt", "skin", "overlap_limit", "threads", "dt_crit")

#: the kernels each loop calls by address (`simshear.core.dispatch`), with their argument tuples (of the
#: bundles b, h, bnd, work, clk, law, rec): the chunk and the sweeps take them all by reference; the
#: kernels that do not evaluate contacts take the state's reference (b, h, bnd, work, clk) and the
#: numerics (law.prm), so they compile once for every contact model
_CHUNK_ARGS = lambda *bundles: (0, by_reference(bundles))  # noqa: E731
_STATE_ARGS = lambda *bundles: (by_reference(bundles[:NSTATE]), bundles[LAW].prm)  # noqa: E731
_ROWS_ARGS = lambda *bundles: (0, 1, by_reference(bundles[:NSTATE]), GRID_PROTO, 0.0)  # noqa: E731
_FINISH_ARGS = lambda *bundles: (by_reference(bundles[:NSTATE]), bundles[LAW].prm, 0)  # noqa: E731
_SHARED = {
    K_WALL: (wall_sweep, _CHUNK_ARGS),
    K_PAIR: (pair_sweep, _CHUNK_ARGS),
    K_CHUNK: (chunk, _CHUNK_ARGS),
    K_CLOSE: (close_step, _STATE_ARGS),
    K_ROWS: (build_rows, _ROWS_ARGS),
    K_FINISH: (finish_rebuild, _FINISH_ARGS),
}
_SERIAL = Kernels({**_SHARED, K_REBUILD: (rebuild, _STATE_ARGS)})
_PARALLEL = Kernels({**_SHARED, K_REBUILD: (rebuild_par, _STATE_ARGS), K_DEFER: (defer_rows, _STATE_ARGS)})

#: what a run compiles, as one value: the loop (threads > 1: the parallel one), the contact model's
#: sub-model names and the periodic cell; each is a compiled variant of the kernels (`warmup`)
Variant = namedtuple("Variant", "parallel model periodic")


class Engine:
    """A 2D DEM simulation of disks and walls.

    Parameters (SI units; stiffnesses are CONTACT stiffnesses, N/m per m of thickness):

    particles : Particles (copied and reordered).
    walls : Walls or None (copied).
    contact : the contact law and its parameters for pairs and walls (`simshear.core.model.Contact`,
        e.g. `simshear.core.laws.hertz_mindlin.contact(...)`). Instead of it, the linear law's keywords
        (`simshear.core.laws.linear.contact`): kn_pp, ks_pp [N/m], mu_pp [-], kn_pw, ks_pw, mu_pw (default:
        the pairs' values), beta_n, beta_t (dashpots, fractions of critical damping), beta_r, mur_pp,
        mur_pw (rolling resistance; beta_r 0: none).
    alpha : PFC local damping coefficient in [0, 1), -.
    gravity : (gx, gy), m/s^2.
    dt : explicit timestep, s; refused (ValueError) above `critical_timestep`.
    dt_factor : timestep as a fraction in (0, 1] of `critical_timestep` (default 0.2 if dt is None).
    skin : Verlet skin, m (default 0.3 x smallest radius).
    slots : initial neighbour slots per particle (grown automatically on overflow).
    threads : numba threads; 1 selects the serial loop.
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
        contact: Contact | None = None,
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
        **linear_law: float,
    ):
        walls = Walls.empty() if walls is None else walls.copy()
        if particles.n < 1:
            raise ValueError("particles: need at least one particle")
        if contact is None:
            contact = linear.contact(**linear_law)
        elif linear_law:
            raise ValueError(
                f"give the contact law either as `contact` or as keywords, not both ({', '.join(linear_law)})"
            )
        self._contact = contact
        self._alpha = 0.0
        self._threads = 1
        self._overlap_limit = 0.5
        self.set_damping(alpha)
        self.set_numerics(threads=threads, overlap_limit=overlap_limit)
        self._gravity = _frozen(np.array(gravity, dtype=np.float64).reshape(2))
        self._bbox = None if bbox is None else _frozen(np.array(bbox, dtype=np.float64).reshape(4))

        rmin = float(particles.radius.min())
        self._skin = DEFAULT_SKIN_FRACTION * rmin if skin is None else float(skin)
        if not self._skin > 0:
            raise ValueError("skin must be > 0 m")
        self._box = box()
        nbr_cell = 2.0 * float(particles.radius.max()) + self._skin
        if cell is not None:
            x0, y0, lx, ly = (float(v) for v in cell)
            if walls.n > 0:
                raise ValueError("a periodic cell has no walls: give walls=None with cell")
            if not (min(lx, ly) >= 3.0 * nbr_cell and math.isfinite(lx * ly * x0 * y0)):
                raise ValueError(
                    f"cell = ({lx:.4g} x {ly:.4g}) m: every side of a periodic cell must be at least 3 x (2 r_max "
                    f"+ skin) = {3.0 * nbr_cell:.4g} m (the minimum image is then unique)"
                )
            self._box = box(periodic=True, x0=x0, y0=y0, lx=lx, ly=ly)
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

        self._n_contacts = int(n_contacts)
        self.dt_crit = self.stability_limit(self.particles, contact, self._n_contacts)
        self._dt = self._choose_dt(dt, dt_factor)

        wcap = max(64, 4 * walls.n + int(4 * math.sqrt(particles.n)) * max(walls.n, 1))
        self.history = ContactHistory.allocate(particles.n, walls.n, int(slots), wcap, contact.model.width)
        self._acc = np.zeros((particles.n, 3))
        self._energy = np.zeros(1, dtype=ENERGY)
        self._ctr = np.zeros(1, dtype=COUNTERS)
        self._ctr["rebuild"] = 1
        self.compile_s = None
        self._setup()
        self._rebuild_now()
        self.energy_ref = np.array([self.kinetic_energy(), self.elastic_energy()])

    # ------------------------------------------------------------------ parameters
    @property
    def contact(self) -> Contact:
        """The contact law and its parameters (read-only; `set_contact` changes it)."""
        return self._contact

    @property
    def mu_pp(self) -> float:
        """Particle-particle friction coefficient [-]."""
        return self._contact.pair["mu"]

    @property
    def mu_pw(self) -> float:
        """Particle-wall friction coefficient [-]."""
        return self._contact.wall["mu"]

    @property
    def alpha(self) -> float:
        """PFC local damping coefficient [-]."""
        return self._alpha

    @property
    def threads(self) -> int:
        return self._threads

    @property
    def overlap_limit(self) -> float:
        """The run stops when an overlap exceeds this fraction of the smaller radius [-]."""
        return self._overlap_limit

    @property
    def rolling(self) -> bool:
        """Rolling resistance is on."""
        return self._contact.model.subs["rolling"].name != "none"

    @property
    def beta_r(self) -> float:
        """The rolling stiffness factor [-] (0: no rolling resistance)."""
        return self._contact.rolling_factor()

    @property
    def variant(self) -> Variant:
        """What this engine's runs compile (`warmup(variant)`)."""
        return Variant(self._threads > 1, tuple(self._contact.model.names()[s] for s in SLOTS), self.periodic)

    @property
    def dt(self) -> float:
        """The timestep [s] (`set_timestep` changes it)."""
        return self._dt

    @property
    def skin(self) -> float:
        """The Verlet skin [m]."""
        return self._skin

    @property
    def gravity(self) -> np.ndarray:
        """(2,) m/s^2, read-only (`set_gravity` changes it)."""
        return self._gravity

    @property
    def bbox(self) -> np.ndarray | None:
        """(xmin, ymin, xmax, ymax) m, read-only, or None."""
        return self._bbox

    def set_gravity(self, gravity) -> None:
        """Set gravity (gx, gy) [m/s^2] between calls to `run`."""
        g = np.array(gravity, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(g)):
            raise ValueError(f"gravity must be finite, got {gravity}")
        self._gravity = _frozen(g)
        self._law = self._law_bundle()

    def set_contact(self, contact: Contact) -> float:
        """Change the contact law or its parameters between calls to `run`. The stability limit follows;
        the timestep is left as it is (call `set_timestep` next). History values the new model keeps
        under the same name are kept, new ones start at zero (a rolling spring switched on), others are
        dropped. Returns the new dt_crit [s]."""
        if not isinstance(contact, Contact):
            raise TypeError(f"set_contact: a simshear.core.model.Contact, got {type(contact).__name__}")
        old = self.stability_limit(self.particles, self._contact, 6)
        new = self.stability_limit(self.particles, contact, 6)
        if contact.model.history != self._contact.model.history:
            self.history = _remap_history(self.history, self._contact.model.history, contact.model.history)
        self._contact = contact
        self.dt_crit *= new / old  # a ratio: keeps the n_contacts and mass scaling of the present limit
        self._setup()
        return self.dt_crit

    def set_friction(self, mu_pp: float, mu_pw: float | None = None) -> None:
        """Set the particle-particle (and particle-wall) friction coefficient [-] between calls to `run`."""
        self._contact = self._contact.with_values({"mu": mu_pp}, None if mu_pw is None else {"mu": mu_pw})
        self._law = self._law_bundle()

    def set_damping(
        self, alpha: float | None = None, beta_n: float | None = None, beta_t: float | None = None
    ) -> None:
        """Local damping alpha in [0, 1) [-] and the dashpots' fractions of critical damping beta_n,
        beta_t in [0, 1) [-] (pairs and walls); None keeps a value."""
        if alpha is not None:
            a = float(alpha)
            if not 0.0 <= a < 1.0:
                raise ValueError(f"alpha (local damping) must be in [0, 1), got {alpha}")
            self._alpha = a
        dash = {k: v for k, v in (("beta_n", beta_n), ("beta_t", beta_t)) if v is not None}
        if dash:
            self._contact = self._contact.with_values(dash, dash)
        if hasattr(self, "_law"):
            self._law = self._law_bundle()

    def set_numerics(self, threads: int | None = None, overlap_limit: float | None = None) -> None:
        """The number of numba threads (1: the serial loop) and the overlap limit (a fraction > 0 of the
        smaller radius) between calls to `run`."""
        if threads is not None:
            t = int(threads)
            if t < 1 or t != threads:
                raise ValueError(f"threads must be an integer >= 1, got {threads}")
            self._threads = t
        if overlap_limit is not None:
            o = float(overlap_limit)
            if not (o > 0.0 and math.isfinite(o)):
                raise ValueError(f"overlap_limit must be a finite number > 0, got {overlap_limit}")
            self._overlap_limit = o
        if hasattr(self, "_law"):
            self._setup()

    def set_rolling(self, beta_r: float, mur_pp: float, mur_pw: float | None = None) -> float:
        """Switch rolling resistance on (beta_r > 0: k_r = beta_r k_t R*^2) or off (0) between calls to
        `run`, with rolling friction mur_pp, mur_pw [-]. The stability limit follows; the timestep is left
        as it is (call `set_timestep` next). Returns the new dt_crit [s]."""
        roll = rolling_part(beta_r, mur_pp, mur_pw)
        c = self._contact
        names = c.model.names()
        model = ContactModel(
            names["normal"], names["tangential"], names["damping"], "elastic_plastic" if roll else "none"
        )
        strip = ("mur", "beta_r")
        pair = {k: v for k, v in c.pair.items() if k not in strip}
        wall = {k: v for k, v in c.wall.items() if k not in strip}
        if roll:
            pair.update(mur=roll[0], beta_r=beta_r)
            wall.update(mur=roll[1], beta_r=beta_r)
        return self.set_contact(Contact(model, pair, wall, c.reference_overlap))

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
        self._dt = self._choose_dt(dt, factor)
        self._law = self._law_bundle()
        return self._dt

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
        self._setup()

    # ------------------------------------------------------------------ the kernels' bundles
    def _law_bundle(self) -> Law:
        """The kernels' `Law`: the numerics (PARAMS) and the contact model's parameter rows."""
        lim = (-np.inf, -np.inf, np.inf, np.inf) if self.bbox is None else tuple(self.bbox)
        kw, kp = self._contact.servo_stiffness(self.particles.radius)
        prm = params(
            alpha=self._alpha,
            gx=self.gravity[0],
            gy=self.gravity[1],
            dt=self.dt,
            skin=self.skin,
            overlap_limit=self._overlap_limit,
            xmin=lim[0],
            ymin=lim[1],
            xmax=lim[2],
            ymax=lim[3],
            kservo_w=kw,
            kservo_c=kp,
        )
        return Law(prm, **self._contact.arrays())

    def _setup(self) -> None:
        """(Re)build the bundles that do not change between calls: the law, the clock and the loop's
        work buffers (sized for the thread count and the lists)."""
        self._law = self._law_bundle()
        self._clock = Clock(self._ctr, self._energy)
        self._work = self._work_buffers(ghost=1)
        self._no_records = records(0)
        self._lists_now()

    def _work_buffers(self, ghost: int) -> Work:
        n = self.particles.n
        nch = self._threads if self._threads > 1 else 1
        nw = self.walls.n
        h = self.history
        return Work(
            bounds=np.array([(n * c) // nch for c in range(nch + 1)], dtype=np.int64),
            dfirst=np.zeros(nch, dtype=np.int64),
            gwin=np.zeros(nch, dtype=np.int64),
            cb=np.array([0] * nch + [int(h.wc_n[0])], dtype=np.int64),
            ghost=np.zeros((nch, max(int(ghost), 1), 3)),
            vir=np.zeros((nch, NVIR)),
            wrec_f=np.zeros((nch, nw, 2)),
            wrec_m=np.zeros((nch, nw)),
            wrec_n=np.zeros((nch, nw), dtype=self.walls.ncontacts.dtype),
            tally=np.zeros((nch, NTALLY)),
            flags=np.zeros(nch, dtype=np.int64),
            count=np.zeros(2, dtype=np.int64),
            needs=np.zeros(nch, dtype=np.int64),
            kern=np.zeros(NKERN, dtype=np.int64),
            grid=np.zeros(grid_capacity(n), dtype=np.int64),
        )

    def _lists_now(self) -> None:
        """The kernels' `Lists`: the history's arrays and scratch arrays of the same shapes (made again
        when the history is)."""
        h = self.history
        s = ContactHistory.allocate(h.nbr.shape[0], h.wall_disp.shape[0], h.slots, h.wc_p.shape[0], h.width)
        self._lists = Lists(*(getattr(h, f) for f in LIST_FIELDS), *(getattr(s, f) for f in SCRATCH_FIELDS))

    def _bodies(self) -> Bodies:
        p = self.particles
        return Bodies(
            p.pos, p.vel, p.rot, p.omega, p.radius, p.mass, self._invm, self._invI, p.force, p.moment, self._acc
        )  # fmt: skip

    def _bundles(self, work: Work, rec=None) -> tuple:
        """(b, h, bnd, work, clk, law, rec) for a call, with the kernels' addresses filled in."""
        if self._lists.nbr is not self.history.nbr:  # the history was replaced (grown, remapped)
            self._lists_now()
        bnd = Boundary(*(getattr(self.walls, f) for f in WALL_FIELDS), self._box)
        rec = self._no_records if rec is None else rec
        out = (self._bodies(), self._lists, bnd, work, self._clock, self._law, rec)
        table = _PARALLEL if work.bounds.shape[0] > 2 else _SERIAL
        work.kern[:] = table.addresses(out)
        return out

    def _grow(self, slots=None, wall_capacity=None):
        self.history = self.history.grown(slots, wall_capacity)
        g = self._work.ghost.shape[1]
        self._work = self._work_buffers(ghost=g)

    def _serial(self, nsteps: int, rec=None):
        """One call of the serial loop (records `rec` filled: the contact evaluation), growing the
        lists and calling again on overflow. Returns the steps done."""
        while True:
            work = self._work if self._threads == 1 else self._serial_work()
            work.count[:] = 0
            done = run_serial(nsteps, by_reference(self._bundles(work, rec)))
            st = int(self._ctr[0]["status"])
            if st == SLOT_OVERFLOW:
                self._grow(slots=int(self._ctr[0]["need_slots"]) + 4)
            elif st == WALL_OVERFLOW:
                self._grow(wall_capacity=2 * int(self._ctr[0]["need_wall_capacity"]))
            else:
                return done, work

    def _serial_work(self) -> Work:
        """One chunk's work buffers (the contact evaluation of a parallel engine runs the serial loop)."""
        w = getattr(self, "_work1", None)
        if w is None or w.wrec_f.shape[1] != self.walls.n:
            t, self._threads = self._threads, 1
            try:
                w = self._work_buffers(ghost=1)
            finally:
                self._threads = t
            self._work1 = w
        return w

    def _rebuild_now(self):
        """Rebuild the lists now if flagged (the same rebuild the next step would do)."""
        if self._ctr[0]["rebuild"]:
            self._serial(0)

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

    # ------------------------------------------------------------------ what scenes may change
    def set_fixed(self, fixed) -> None:
        """Change which particles are fixed (fixed (N,) bool, internal order): a fixed disk is not
        integrated (zero inverse mass and inertia) and moves with its own velocity, zero for one at rest
        (the pluviation keeps the disks still to fall fixed beside the frame)."""
        self.particles.fixed[:] = np.asarray(fixed, dtype=bool)
        self._derive_inverse()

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
        return "no_cell" not in self._box.dtype.names

    @property
    def cell(self) -> dict[str, float]:
        """The periodic cell's state (a copy; `simshear.core.layout.BOX`): x0, y0, lx, ly, offset [m],
        shear_rate [1/s], servo targets [Pa] and gains, the last step's contact virial sxx .. syy
        [N m per m], px_remap [kg m/s per m]."""
        return {f: float(self._box[0][f]) for f in BOX_FIELDS}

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
    def stability_limit(particles: Particles, contact: Contact, n_contacts: int = 6) -> float:
        """The stability limit `dt_crit` [s] that an engine of these particles (fixed ones excluded) and
        this contact law has, without building one: what `simshear.plan` checks and prints before a run
        (the constructor computes its `dt_crit` from the same arguments). A law whose stiffness grows
        with the overlap is taken at the contact's `reference_overlap`."""
        kn, ks = contact.stiffness(particles.radius)
        return critical_timestep(
            particles.mass, particles.inertia, particles.radius, kn, ks, n_contacts, particles.fixed,
            contact.rolling_factor(),
        )  # fmt: skip

    def warmup(self) -> float:
        """Compile (or load from cache) the kernels this engine uses; returns seconds (also `compile_s`)."""
        self.compile_s = warmup(self.variant)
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
            if self._threads > 1:
                numba.set_num_threads(min(self._threads, numba.config.NUMBA_NUM_THREADS))
                done = run_parallel(left, by_reference(self._bundles(self._work)))
            else:
                done = self._serial(left)[0]
            left -= done
            c = self._ctr[0]
            st = int(c["status"])
            if st == SLOT_OVERFLOW:
                self._grow(slots=int(c["need_slots"]) + 4)
            elif st == WALL_OVERFLOW:
                self._grow(wall_capacity=2 * int(c["need_wall_capacity"]))
            elif st == GHOST_GROW:  # the next call gets a buffer for the present windows
                w = self._work
                g = int(ghost_windows(self.history.nbr, self.history.cnt, w.bounds, w.gwin, w.dfirst))
                self._work = self._work_buffers(ghost=g + g // 4 + 1)
            elif st != OK:
                raise NumericalError(st, self.step, f"dt = {self.dt:.4g} s, dt_crit = {self.dt_crit:.4g} s")
        p = self.particles
        if not (np.all(np.isfinite(p.pos)) and np.all(np.isfinite(p.vel)) and np.all(np.isfinite(p.omega))):
            raise NumericalError(
                NONFINITE, self.step, f"dt = {self.dt:.4g} s, dt_crit = {self.dt_crit:.4g} s"
            )
        if self.bbox is not None:
            x, y = p.pos[:, 0], p.pos[:, 1]
            b = self.bbox
            if np.any((x < b[0]) | (x > b[2]) | (y < b[1]) | (y > b[3])):
                raise NumericalError(OUT_OF_BOUNDS, self.step)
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
        _, work = self._serial(0, rec)  # a pending rebuild first, as the next step would
        mw, m = int(work.count[0]), int(work.count[1])
        order = np.r_[mw:m, 0:mw]  # particle-particle contacts first, then particle-wall
        return ContactList(*(a[order] for a in rec)), float(work.tally[0, T_ELASTIC])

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
        """Energy stored in the contact springs: the normal and tangential springs' (fn^2/(2 kn) +
        ft^2/(2 ks) for the linear law) and the rolling springs' M_r^2/(2 k_r) (J per m)."""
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

    def history_values(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The contact history column `name` (a column of `contact.model.history`, or its last part, e.g.
        "ft" for the tangential spring [N], "mr" for the rolling spring [N m]): its values for every
        listed pair (N, S) and wall candidate (C,), internal order (copies)."""
        cols = self._contact.model.history
        hits = [k for k, c in enumerate(cols) if c == name or c.rsplit(".", 1)[-1] == name]
        if len(hits) != 1:
            raise KeyError(
                f"history column {name!r}: the model {self._contact.model} keeps {', '.join(cols)}"
            )
        a, w = self.history.column(hits[0])
        return a.copy(), w.copy()

    # ------------------------------------------------------------------ checkpoint
    def checkpoint(self) -> dict:
        """Every array needed to continue bit for bit (copies), keys 'particles/...', 'walls/...',
        'history/...' (the contact history, its columns named in 'contact/history'), 'contact/...' (the
        model's sub-models and the parameters of pairs and walls), plus counters, energy accumulators,
        clock and numerics as 0-d arrays."""
        d = {"schema": np.array(CHECKPOINT_SCHEMA)}
        for prefix, obj in (("particles", self.particles), ("walls", self.walls), ("history", self.history)):
            for f in fields(obj):
                d[f"{prefix}/{f.name}"] = getattr(obj, f.name).copy()
        d["ids"] = self.ids.copy()
        # energy_acc (6,) and ist (6,) in the field order of ENERGY and COUNTERS
        d["energy_acc"] = np.array([self._energy[0][f] for f in ENERGY_FIELDS])
        d["energy_ref"] = self.energy_ref.copy()
        d["clock"] = np.array([self._ctr[0]["time"]])
        d["ist"] = np.array([self._ctr[0][f] for f in COUNTER_FIELDS], dtype=np.int64)
        d["gravity"] = self.gravity.copy()
        d["bbox"] = np.full(4, np.nan) if self.bbox is None else self.bbox.copy()
        if self.periodic:  # absent for walls
            d["box"] = np.array([self._box[0][f] for f in BOX_FIELDS])
        for k in _SCALARS:
            d[k] = np.array(getattr(self, k))
        c = self._contact
        d["contact/model"] = np.array([c.model.names()[s] for s in SLOTS], dtype="S")  # bytes: HDF5 strings
        d["contact/history"] = np.array(c.model.history if c.model.history else [""], dtype="S")
        d["contact/reference_overlap"] = np.array(c.reference_overlap)
        for row, values in (("pair", c.pair), ("wall", c.wall)):
            for k, v in values.items():
                d[f"contact/{row}/{k}"] = np.array(v)
        return d

    @classmethod
    def from_checkpoint(cls, d: dict) -> Engine:
        """An Engine restored from `checkpoint()` (no reordering, no rebuild); a checkpoint of schema 1
        (before the contact model: the linear law's springs ft, mr apart) is converted."""
        schema = int(d["schema"])
        if schema not in (1, CHECKPOINT_SCHEMA):
            raise ValueError(f"checkpoint schema {schema}, expected {CHECKPOINT_SCHEMA} (or 1)")
        e = cls.__new__(cls)

        def grab(klass, prefix):
            return klass(**{f.name: np.array(d[f"{prefix}/{f.name}"]) for f in fields(klass)})

        e.particles = grab(Particles, "particles")
        e.walls = grab(Walls, "walls")
        if schema == 1:
            e._contact, e.history = _from_schema_1(d)
        else:
            e._contact = _contact_from(d)
            e.history = grab(ContactHistory, "history")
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
        e._gravity = _frozen(np.array(d["gravity"]))
        bbox = np.array(d["bbox"])
        e._bbox = None if np.all(np.isnan(bbox)) else _frozen(bbox)
        e._box = box()
        if "box" in d:
            e._box = box(periodic=True)
            for f, v in zip(BOX_FIELDS, np.asarray(d["box"]), strict=True):
                e._box[f] = v
        e._alpha = float(d["alpha"].item())
        e._threads = int(d["threads"].item())
        e._overlap_limit = float(d["overlap_limit"].item())
        e._dt = float(d["dt"].item())
        e._skin = float(d["skin"].item())
        e.dt_crit = float(d["dt_crit"].item())
        e._n_contacts = 6
        e._acc = np.zeros((e.particles.n, 3))
        e.compile_s = None
        e._derive_inverse()
        e._setup()
        return e


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _remap_history(h: ContactHistory, old: tuple[str, ...], new: tuple[str, ...]) -> ContactHistory:
    """The history `h` with columns named `old` laid out as `new` (kept by name, new ones zero)."""
    out = ContactHistory.allocate(h.nbr.shape[0], h.wall_disp.shape[0], h.slots, h.wc_p.shape[0], len(new))
    for f in ("nbr", "cnt", "x_build", "wc_p", "wc_w", "wc_n", "wall_disp"):
        getattr(out, f)[...] = getattr(h, f)
    for k, name in enumerate(new):
        if name in old:
            q = old.index(name)
            out.hist[:, :, k] = h.hist[:, :, q]
            out.wc_hist[:, k] = h.wc_hist[:, q]
    return out


def _contact_from(d: dict) -> Contact:
    names = [_text(x) for x in np.atleast_1d(d["contact/model"])]
    model = ContactModel(*names)
    stored = tuple(t for t in (_text(x) for x in np.atleast_1d(d["contact/history"])) if t)
    if stored != model.history:
        raise ValueError(
            f"checkpoint contact history columns {stored} do not match the model {model} ({model.history})"
        )

    def row(prefix):
        p = f"contact/{prefix}/"
        return {k[len(p) :]: float(np.asarray(v)) for k, v in d.items() if k.startswith(p)}

    return Contact(model, row("pair"), row("wall"), float(np.asarray(d["contact/reference_overlap"])))


def _text(x) -> str:
    return x.decode() if isinstance(x, bytes) else str(x)


def _from_schema_1(d: dict) -> tuple[Contact, ContactHistory]:
    """The contact and history of a schema-1 checkpoint (the linear law; the tangential springs
    history/ft, wc_ft and, from the rolling resistance on, the rolling springs history/mr, wc_mr)."""

    def s(k, default=0.0):
        return float(np.asarray(d[k]).item()) if k in d else default

    beta_r = s("beta_r")
    contact = linear.contact(
        kn_pp=s("kn_pp"), ks_pp=s("ks_pp"), mu_pp=s("mu_pp"), kn_pw=s("kn_pw"), ks_pw=s("ks_pw"), mu_pw=s("mu_pw"),
        beta_n=s("beta_n"), beta_t=s("beta_t"), beta_r=beta_r, mur_pp=s("mur_pp") if beta_r > 0 else 0.0,
        mur_pw=s("mur_pw") if beta_r > 0 else 0.0,
    )  # fmt: skip
    ft, wc_ft = np.asarray(d["history/ft"]), np.asarray(d["history/wc_ft"])
    cols, wcols = [ft], [wc_ft]
    if contact.model.width == 2:
        cols.append(np.asarray(d["history/mr"]) if "history/mr" in d else np.zeros_like(ft))
        wcols.append(np.asarray(d["history/wc_mr"]) if "history/wc_mr" in d else np.zeros_like(wc_ft))
    h = ContactHistory(
        nbr=np.array(d["history/nbr"]),
        cnt=np.array(d["history/cnt"]),
        hist=np.ascontiguousarray(np.stack(cols, axis=-1)),
        x_build=np.array(d["history/x_build"]),
        wc_p=np.array(d["history/wc_p"]),
        wc_w=np.array(d["history/wc_w"]),
        wc_hist=np.ascontiguousarray(np.stack(wcols, axis=-1)),
        wc_n=np.array(d["history/wc_n"]),
        wall_disp=np.array(d["history/wall_disp"]),
    )
    return contact, h


_WARM: set[Variant] = set()


def variant(threads: int = 1, rolling: bool = False, periodic: bool = False, law: str = "linear") -> Variant:
    """The `Variant` of a run with this many threads, rolling resistance, periodic cell and contact law
    ("linear" or "hertz_mindlin")."""
    names = {"linear": ("linear", "linear"), "hertz_mindlin": ("hertz", "mindlin")}
    if law not in names:
        raise ValueError(f"law = {law!r}: one of {', '.join(names)}")
    n, t = names[law]
    return Variant(
        int(threads) > 1, (n, t, "viscous", "elastic_plastic" if rolling else "none"), bool(periodic)
    )


def warmup(
    v: Variant | int | None = None,
    rolling: bool = False,
    periodic: bool = False,
    law: str = "linear",
    threads: int | None = None,
) -> float:
    """Compile (or load from numba's cache) every kernel of a variant's step loop on a tiny system, once
    per process and variant; returns the seconds it took (0 when already done). The variant is a
    `Variant` (`Engine.variant`), or given by `threads` (the first argument may be it), `rolling`,
    `periodic` and `law`. Call it before building the real engine so that compile time is not counted
    as run time."""
    if not isinstance(v, Variant):
        v = variant(threads if threads is not None else (1 if v is None else int(v)), rolling, periodic, law)
    if v in _WARM:
        return 0.0
    t0 = time.perf_counter()
    with gc_paused():
        _warm(v)
    _WARM.add(v)
    return time.perf_counter() - t0


def _warm(v: Variant) -> None:
    """`warmup`'s tiny run of variant v (compiles what it uses)."""
    normal, tangential, damping, roll = v.model
    model = ContactModel(normal, tangential, damping, roll)
    extra = {"mur": 0.1, "beta_r": 2.0} if roll != "none" else {}
    if normal == "hertz":
        e, g = hertz_mindlin.effective_moduli(1e8, 0.3, 1e8, 0.3)
        vals = {"E_star": e, "G_star": g}
    else:
        vals = {"kn": 1e6, "ks": 5e5}
    contact = Contact(model, {**vals, "mu": 0.5, "beta_n": 0.1, "beta_t": 0.0, **extra})
    threads = 2 if v.parallel else 1
    if v.periodic:  # 3 x 3 disks filling a cell of 3 x 3 neighbour cells
        gr = (np.arange(3) + 0.5) * 0.0025
        pos = np.stack(np.meshgrid(gr, gr), axis=-1).reshape(-1, 2)
        tiny = Particles.from_disks(pos, np.full(9, 1e-3), 2700.0)
        e = Engine(tiny, None, contact=contact, threads=threads, skin=0.5e-3, cell=(0.0, 0.0, 0.0075, 0.0075))
        e.set_cell_motion(1.0, target_yy=1.0, gain_y=0.01, rate_max=1.0)
    else:
        pos = np.array([[0.0, 0.0], [0.0019, 0.0], [0.0, 0.0019]])
        tiny = Particles.from_disks(pos, np.full(3, 1e-3), 2700.0)
        walls = Walls.from_segments([[-0.01, -0.001]], [[0.01, -0.001]])
        e = Engine(tiny, walls, contact=contact, threads=threads, reorder=False)
    e.run(2)
    e.contacts()
    e.energy()
