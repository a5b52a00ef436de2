"""The Cambridge simple shear device (paper Section 2, Figs 1-3): specimen, consolidation, shear.

Walls (index: role): 0 bottom (fixed), 1 left and 2 right side walls (rotate about their toes, their
bottom ends, during shear), 3 top (servo-controlled vertically; moves horizontally during shear). All
walls are `walls.length` long; the bottom and top walls are centred on the specimen.

Stages, each a loop of chunks of steps over the same engine (what happens inside one step is
documented in `simshear.engine`):

1. preparation and consolidation, by one of three methods (`specimen.preparation`):
   - `oedometric` (default): disks placed at random (seeded) at a reduced size in a tall frame and
     grown frictionless to a loose gas (area fraction `gas_area_fraction`, no contact network), then
     compressed one-dimensionally by the top-wall servo to the consolidation stress at a compaction
     friction mu_p, the side and bottom walls fixed: the specimen and Oda's rods were loaded
     uniaxially "with no lateral expansion", which gives a K0 state (sigma_xx < sigma_yy) and a fabric
     leaning to the vertical;
   - `deposition`: the same gas first settles under gravity onto the bottom wall at mu_p, then the
     servo compresses it (gravity off);
   - `radius_expansion`: disks placed small in the frame of the target height
     h(e) = A_solid (1 + e) / width and grown to full size at mu_p with the walls fixed (they jam by
     themselves: a nearly isotropic start).
   Then the friction is set to the consolidation value and the top wall servo-controlled at the
   consolidation stress until the stress is within `stress_tolerance` of the target and the mean
   unbalanced force ratio is below `unbalanced_force_ratio` (three checks in a row). The void ratio
   reached grows with mu_p (friction jams the packing earlier, looser), so the stage is repeated with
   mu_p found by bracketing and secant until |e - target| <= `void_ratio_tolerance`.
2. shear. Friction switched to the shearing value; side walls rotate at -side_wall_rate (clockwise:
   their tops move in +x); the top wall keeps the normal stress by servo control and moves in +x
   either at `top_velocity` ("configured") or at side_wall_rate x current height ("follow_side_walls",
   the default, which keeps its ends on the rotating side walls at every height). With a fixed velocity
   the top of a side wall at height h moves at side_wall_rate x h while the top wall moves at
   top_velocity, so they drift apart at top_velocity - side_wall_rate x h from the start: the paper's
   8e-3 m/s is 0.05 rad/s x 0.16 m, the width, so with h0 = 0.155 m (e = 0.22) the top wall runs 3%
   ahead of the side walls before any dilation, (w - h) x side_wall_rate per second).

Shear strain gamma = (x_top - x_top0) / h, the top wall's displacement over the current height;
volumetric strain eps_v = (h0 - h) / h0, compression positive (soil mechanics).
"""

from __future__ import annotations

import math
import signal
import threading
import time as wallclock
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simshear import measure
from simshear.config import SimpleShearConfig, densest_void_ratio, dump, loads
from simshear.core import ENERGY_GROWTH, OVERLAP, NumericalError
from simshear.engine import Engine, warmup
from simshear.errors import ConfigError, Interrupted, RunFileError
from simshear.io.hdf5 import CONTACT_FIELDS, RunWriter, config_digest, read_checkpoint, read_run
from simshear.scenes import build_engine, in_config_terms
from simshear.specimen import mix_radii, place_disks
from simshear.state import Particles, Walls

BOTTOM, LEFT, RIGHT, TOP = 0, 1, 2, 3
INITIAL_SCALE = 0.6  # radii at placement, as a fraction of their final size (area fraction ~0.3)
GRAVITY = 9.81  # m/s^2, of the 'deposition' preparation only
PIECE_PARTICLE_STEPS = 20_000_000  # particle-steps per kernel call in the preparation (~1 s)


# ---------------------------------------------------------------------------------------------
# Geometry


def device_walls(width: float, length: float, height: float) -> Walls:
    """The four walls of the device around a width x height specimen with its bottom-left corner at 0."""
    over = 0.5 * (length - width)
    p0 = np.array([[-over, 0.0], [0.0, 0.0], [width, 0.0], [-over, height]])
    p1 = np.array([[width + over, 0.0], [0.0, length], [width, length], [width + over, height]])
    pivot = np.array([[0.5 * width, 0.0], [0.0, 0.0], [width, 0.0], [0.5 * width, height]])
    return Walls.from_segments(p0, p1, pivot=pivot)


def height(walls: Walls) -> float:
    """Specimen height: distance between the bottom and top walls [m]."""
    return float(walls.p0[TOP, 1] - walls.p0[BOTTOM, 1])


def side_angle(walls: Walls) -> float:
    """Rotation of the left side wall from the vertical, positive when its top has moved in +x [rad]."""
    d = walls.p1[LEFT] - walls.p0[LEFT]
    return math.atan2(d[0], d[1])


def specimen_corners(walls: Walls, width: float) -> np.ndarray:
    """The parallelogram bounded by the four walls, (4, 2) [m], counterclockwise from bottom-left."""
    h = height(walls)
    t = math.tan(side_angle(walls))
    x0 = walls.p0[LEFT, 0]
    return np.array([[x0, 0.0], [x0 + width, 0.0], [x0 + width + h * t, h], [x0 + h * t, h]])


# ---------------------------------------------------------------------------------------------
# Scene state (plain values: checkpointed as attributes)


@dataclass
class SceneState:
    stage: str = "consolidation"  # consolidation | shear | done
    trial: int = 0
    mu_prep: float = 0.0
    mu_lo: float = 0.0  # bracket of the preparation friction
    mu_hi: float = -1.0  # < 0: not bracketed yet
    e_lo: float = math.nan
    e_hi: float = math.nan
    h0: float = math.nan  # height at the start of shear [m]
    x_top0: float = math.nan  # top wall's x at the start of shear [m]
    gamma: float = 0.0
    gamma_per_step: float = 0.0  # shear strain per step over the last chunk
    next_record: float = 0.0  # next gamma at which to record the series
    next_frame: float = 0.0  # next gamma of a regular frame
    frames_done: list[float] = field(default_factory=list)  # requested strains already written
    consolidation_void_ratio: float = math.nan
    elastic0: float = 0.0  # elastic energy at the start of shear [J/m]
    overlap_warned: bool = False
    warnings: str = ""  # one warning per line

    def warn(self, text: str) -> None:
        self.warnings = f"{self.warnings}\n{text}" if self.warnings else text

    consolidation_steps: int = 0
    shear_start_step: int = 0
    records: int = 0

    def to_tree(self) -> dict[str, Any]:
        d = asdict(self)
        d["frames_done"] = np.array(self.frames_done, dtype=np.float64)
        return d

    @classmethod
    def from_tree(cls, tree: dict[str, Any]) -> SceneState:
        d = dict(tree)
        d["frames_done"] = [float(x) for x in np.atleast_1d(d.get("frames_done", []))]
        names = set(cls.__dataclass_fields__)
        return cls(**{k: (v.decode() if isinstance(v, bytes) else v) for k, v in d.items() if k in names})


# ---------------------------------------------------------------------------------------------
# Engine helpers


def contact_dict(eng: Engine) -> dict[str, np.ndarray]:
    """The engine's contact list as a mapping of arrays (see `simshear.state.ContactList`)."""
    c = eng.contacts()
    return {name: getattr(c, name) for name in CONTACT_FIELDS}


def _flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested groups read back from HDF5 -> the flat 'a/b' keys of `Engine.checkpoint`."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "/"))
        else:
            out[key] = np.asarray(v)
    return out


# ---------------------------------------------------------------------------------------------
# Measurements


def void_ratio(eng: Engine, width: float) -> float:
    """Void ratio of the whole specimen (void / solid area inside the four walls) [-]."""
    p = eng.particles
    return measure.void_ratio_polygon(p.pos, p.radius, specimen_corners(eng.walls, width)).e


def max_overlap_ratio(radius: np.ndarray, contacts: dict[str, np.ndarray]) -> float:
    """Largest overlap over the smaller radius of its pair (the disk's radius at a wall) [-]."""
    j = contacts["j"]
    if len(j) == 0:
        return 0.0
    r = radius[contacts["i"]]
    pp = j >= 0
    r = np.where(pp, np.minimum(r, radius[np.where(pp, j, 0)]), r)
    return float(np.max(contacts["overlap"] / r))


def unbalanced_ratio(eng: Engine, contacts: dict[str, np.ndarray]) -> float:
    """Mean unbalanced force over mean contact normal force (PFC-style equilibrium measure) [-]."""
    p = eng.particles
    free = ~p.fixed
    mean_contact = float(np.mean(contacts["fn"])) if len(contacts["fn"]) else 0.0
    if mean_contact == 0.0:
        return math.inf
    return float(np.mean(np.hypot(p.force[free, 0], p.force[free, 1]))) / mean_contact


def observe(eng: Engine, cfg: SimpleShearConfig, st: SceneState) -> dict[str, Any]:
    """One record of the observables, SI units, compression positive."""
    width = cfg.specimen.width
    w = eng.walls
    p = eng.particles
    c = contact_dict(eng)
    h = height(w)
    corners = specimen_corners(w, width)
    centre = corners.mean(axis=0)
    R = cfg.measurement.circle_radius
    stress = measure.circle_stress(
        p.pos, p.radius, c["i"], c["j"], c["point"], c["normal"], c["fn"], c["ft"], centre, R
    )
    rate = measure.circle_strain_rate(p.pos, p.vel, centre, R)
    pp = c["j"] >= 0
    census = measure.contact_census(c["j"], c["sliding"], p.n)
    energy = eng.energy()
    row = {
        "shear_strain": st.gamma,
        "volumetric_strain": (st.h0 - h) / st.h0 if st.stage == "shear" else 0.0,
        "height": h,
        "side_wall_angle": side_angle(w),
        "top_normal_stress": w.force[TOP, 1] / width,
        "top_shear_stress": -w.force[TOP, 0] / width,
        "stress": stress.sigma,
        "strain_rate": rate.strain_rate,
        "boundary_strain_rate": boundary_strain_rate(w),
        "spin": rate.spin,
        "void_ratio": measure.void_ratio_polygon(p.pos, p.radius, corners).e,
        "circle_porosity": stress.porosity,
        "contacts": census.contacts,
        "wall_contacts": census.wall_contacts,
        "coordination_number": census.coordination_number,
        "sliding_fraction": census.sliding_fraction,
        "unbalanced_force_ratio": unbalanced_ratio(eng, c),
        "max_overlap_ratio": max_overlap_ratio(p.radius, c),
        "wall_force": w.force.copy(),
        "wall_position": np.stack([w.p0, w.p1], axis=1),
        # the specimen's mean stress from the first moment of the wall contact forces (what the
        # resultants in wall_force cannot give: the side walls' pressure varies along them)
        "wall_stress": measure.boundary_average_stress(
            c["point"][~pp], measure.contact_forces(c["normal"][~pp], c["fn"][~pp], c["ft"][~pp]), width * h
        ),
    }
    row.update({f"energy_{k}": v for k, v in energy.items()})
    # contact-normal and contact-force anisotropies at every record (Eqs 3-8), particle-particle contacts
    # in the circle (contact point inside) and in the whole specimen: [a, theta_a, a_n, theta_n, a_t,
    # theta_t, f0] with angles in rad counterclockwise from +y (see simshear.measure.fabric_vectors)
    inside = measure.circle_mask(c["point"], centre, R)
    for region, sel in (("circle", inside & pp), ("all", pp)):
        row[f"fabric_{region}"], row[f"fabric_{region}_tensor"] = measure.fabric_vectors(
            c["normal"], c["fn"], c["ft"], sel
        )
    return row


def boundary_strain_rate(walls: Walls) -> np.ndarray:
    """Strain rate of the specimen from the walls' motion, compression positive (2, 2) [1/s].

    The width between the side walls is constant, the height changes at the top wall's vertical speed
    and the shear rate is the top wall's horizontal speed over the height."""
    h = height(walls)
    vx, vy = walls.vel[TOP]
    return np.array([[0.0, -0.5 * vx / h], [-0.5 * vx / h, -vy / h]])


# ---------------------------------------------------------------------------------------------
# The run


ProgressFn = Callable[[dict[str, Any]], None]


class SimpleShear:
    """Runs (or resumes) one simple-shear test and writes its run file."""

    def __init__(
        self,
        cfg: SimpleShearConfig,
        out: Path,
        progress: ProgressFn | None = None,
        specimen: tuple[Engine, SceneState] | None = None,
        overwrite: bool = False,
    ):
        """`specimen`: a consolidated engine and its scene state (from `prepare`) to shear instead of
        preparing a new one, e.g. to shear one specimen at several settings (`simshear study`).
        `overwrite`: replace an existing run file at `out` (kept until the first flush of data)."""
        self._specimen = specimen
        self._overwrite = overwrite
        self.cfg = cfg
        self.out = Path(out)
        self.progress = progress or (lambda info: None)
        self.st = SceneState()
        self.eng: Engine | None = None
        self.writer: RunWriter | None = None
        self._stop: str | None = None
        # compile_s: compiling or loading kernels; loop_s: inside the step loop (prepare_s and shear_s
        # split it by stage); bookkeeping_s: measurements, frames and file writes during the shear
        self.timing = {
            "compile_s": 0.0,
            "loop_s": 0.0,
            "prepare_s": 0.0,
            "shear_s": 0.0,
            "bookkeeping_s": 0.0,
        }
        self._last_flush = wallclock.perf_counter()
        self._gas_state: dict[str, np.ndarray] | None = None  # the one-dimensional preparations' gas

    # -- engine construction ---------------------------------------------------------------------
    def _engine(self, particles: Particles, walls: Walls, friction: float) -> Engine:
        cfg = self.cfg
        return build_engine(particles, walls, cfg.material, cfg.numerics, friction, bbox=self._bbox())

    def _bbox(self) -> tuple[float, float, float, float]:
        w = self.cfg.specimen.width
        L = self.cfg.walls.length
        return (-L, -0.5 * L, w + L, 1.5 * L)

    def _fresh_specimen(self, h: float) -> tuple[Particles, Walls]:
        """Full-size disks (positions placed at INITIAL_SCALE of their radii) in a frame of height h [m]."""
        sp = self.cfg.specimen
        rng = np.random.default_rng(self.cfg.seed)
        radius = mix_radii(sp.radii, sp.counts, rng)
        small = radius * INITIAL_SCALE
        pos = place_disks(small, (0.0, 0.0, sp.width, h), rng, check=self._check_stop)
        particles = Particles.from_disks(pos, radius, self.cfg.material.density)
        return particles, device_walls(sp.width, self.cfg.walls.length, h)

    def _grown(self, h: float, friction: float) -> Engine:
        """Disks placed small in a frame of height h [m] and grown to full size at `friction`, walls fixed
        (40 increments, each followed by relaxation)."""
        particles, walls = self._fresh_specimen(h)
        # compile (or load from cache) before the first engine, so that compiling is not counted as running
        self.timing["compile_s"] += warmup(self.cfg.numerics.threads)
        eng = self._engine(particles, walls, friction=friction)
        full = eng.particles.radius.copy()  # internal (reordered) particle order
        eng.set_radii(full * INITIAL_SCALE)  # placed small (masses and timestep are of the full disks)
        n_inc = 40
        relax = max(20, int(0.002 / eng.dt))
        for s in np.linspace(INITIAL_SCALE, 1.0, n_inc + 1)[1:]:
            eng.set_radii(full * s)
            self._advance(eng, relax)
        self._advance(eng, 5 * relax)
        return eng

    def _gas(self) -> Engine:
        """A fresh copy of the loose gas the one-dimensional preparations start from: frictionless growth
        in the tall frame (area fraction `specimen.gas_area_fraction`, well below jamming, so no contact
        network spans it). Made once per run and copied for every trial of the friction bracketing, so
        that the trials differ only in the compaction friction."""
        if self._gas_state is None:
            self._gas_state = self._grown(self.cfg.specimen.gas_height, 0.0).checkpoint()
        return Engine.from_checkpoint(self._gas_state)

    def _settle(self, eng: Engine, friction: float, label: str, vmax: float | None = None) -> Engine:
        """Top wall on the servo at the consolidation stress (speed limit `vmax` [m/s], default
        `servo.max_velocity`), interparticle friction `friction`, until the stress is within
        `stress_tolerance` and the unbalanced force ratio below its bound for three checks in a row
        (every 2 ms of simulated time)."""
        cfg = self.cfg
        eng.mu_pp = friction
        target = cfg.consolidation.normal_stress * cfg.specimen.width
        vmax = cfg.servo.max_velocity if vmax is None else vmax
        eng.walls.set_servo(TOP, (0.0, 1.0), target, gain=cfg.servo.gain, vmax=vmax)
        chunk = max(50, int(0.002 / eng.dt))
        t_end = eng.time + cfg.consolidation.max_time
        settled = 0
        while True:
            self._advance(eng, chunk)
            sigma = eng.walls.force[TOP, 1] / cfg.specimen.width
            err = abs(sigma - cfg.consolidation.normal_stress) / cfg.consolidation.normal_stress
            ubf = unbalanced_ratio(eng, contact_dict(eng))
            self.progress({"stage": f"{label} (trial {self.st.trial + 1})", "stress": sigma, "ubf": ubf})
            ok = err < cfg.consolidation.stress_tolerance and ubf < cfg.consolidation.unbalanced_force_ratio
            settled = settled + 1 if ok else 0
            if settled >= 3:
                return eng
            if eng.time > t_end:
                raise ConfigError(
                    f"{label} did not settle within consolidation.max_time={cfg.consolidation.max_time} s "
                    f"(friction {friction:.3g}, stress error {err:.3%}, unbalanced force ratio {ubf:.2e}); "
                    "raise max_time or loosen consolidation.stress_tolerance / unbalanced_force_ratio"
                    + (
                        "; with material.local_damping = 0 nothing damps the motion: set it (0.7 in the paper)"
                        if cfg.material.local_damping == 0 and cfg.material.normal_damping_ratio == 0
                        else ""
                    )
                )

    def _deposit(self, eng: Engine, friction: float) -> Engine:
        """Let the gas settle under gravity (9.81 m/s^2, -y) onto the bottom wall at `friction` until the
        unbalanced force ratio stays below 10 x its consolidation bound (a deposit at rest, for a few
        kPa of self-weight), then switch gravity off and bring the top wall down to the top of the
        deposit (it would otherwise travel the empty height at the servo's speed limit)."""
        cfg = self.cfg
        eng.mu_pp = friction
        eng.gravity[:] = (0.0, -GRAVITY)
        chunk = max(50, int(0.002 / eng.dt))
        t_end = eng.time + cfg.consolidation.max_time
        # free fall over the gas height takes sqrt(2 h / g); no check can pass before the disks land
        self._advance(eng, int(math.sqrt(2.0 * cfg.specimen.gas_height / GRAVITY) / eng.dt))
        settled = 0
        while settled < 3:
            self._advance(eng, chunk)
            ubf = unbalanced_ratio(eng, contact_dict(eng))
            self.progress({"stage": f"deposition (trial {self.st.trial + 1})", "ubf": ubf})
            settled = settled + 1 if ubf < 10.0 * cfg.consolidation.unbalanced_force_ratio else 0
            if eng.time > t_end:
                raise ConfigError(
                    f"deposition did not come to rest within consolidation.max_time={cfg.consolidation.max_time} s "
                    f"(friction {friction:.3g}, unbalanced force ratio {ubf:.2e}); raise max_time"
                )
        eng.gravity[:] = 0.0
        p = eng.particles
        top = float(np.max(p.pos[:, 1] + p.radius))
        eng.translate_wall(TOP, (0.0, top - height(eng.walls)))
        return eng

    def _consolidate_once(self, mu: float) -> Engine:
        """One trial of stage 1 at preparation (compaction) friction mu: make the specimen as
        `specimen.preparation` says, then consolidate it at `consolidation.friction`."""
        cfg = self.cfg
        method = cfg.specimen.preparation
        if method == "radius_expansion":
            eng = self._grown(cfg.specimen.height, mu)
        else:
            eng = self._gas()
            if method == "deposition":
                self._deposit(eng, mu)
            # one-dimensional compression: 0.02, 0.05 and 0.2 m/s gave the same K0, fabric and void ratio
            # within the seed-to-seed scatter (README), so the default is the fastest of them
            self._settle(eng, mu, "one-dimensional compression", vmax=cfg.specimen.compaction_velocity)
        return self._settle(eng, cfg.consolidation.friction, "consolidation")

    def prepare(self) -> Engine:
        """Stage 1: find the preparation friction that meets the void ratio; return the consolidated engine.

        The void ratio after consolidation grows with the preparation friction (friction jams the packing
        earlier, looser). Trials start frictionless (the densest); the friction is then doubled from 0.1
        until the target is bracketed, then chosen inside the bracket by `_next_friction`. The search
        stops at the first trial within the tolerance."""
        if self._specimen is not None:
            eng, self.st = self._specimen
            return eng
        cfg = self.cfg
        sp = cfg.specimen
        st = self.st
        target = sp.void_ratio
        tried: list[tuple[float, float]] = []
        lo: tuple[float, float] | None = None  # (mu_p, e) with e below the target
        hi: tuple[float, float] | None = None  # (mu_p, e) with e above the target
        mu = 0.0
        for trial in range(sp.max_preparation_trials):
            st.trial = trial
            st.mu_prep = mu
            try:
                eng = self._consolidate_once(mu)
            except NumericalError as exc:
                # the overlap the consolidation stress itself makes, F / kn ~ 2 r sigma / kn over r
                # (0.5% at 130 kPa on 5e7 N/m): far below the limit, an overlap in the densest
                # (frictionless) trial means the disks do not fit the frame of this void ratio, a
                # target below what this preparation reaches (issue 10 case 15), not a numerical failure
                load = 2.0 * cfg.consolidation.normal_stress / cfg.material.contact_stiffness()["kn_pp"]
                # (only radius expansion grows the disks in the frame of the target void ratio; the
                # one-dimensional preparations grow them in the tall gas frame, whatever the target)
                fits = sp.preparation != "radius_expansion" or lo is not None
                if exc.cause != OVERLAP or fits or load > 0.5 * cfg.numerics.max_overlap_ratio:
                    raise
                raise ConfigError(
                    f"specimen.void_ratio={target}: the disks overlap by more than numerics.max_overlap_ratio "
                    f"while growing to full size in the frame of this void ratio (trial {trial + 1}, mu_p = "
                    f"{mu:g}), so it is below the densest specimen this preparation makes; choose a larger "
                    f"void ratio (frictionless radius expansion reaches about 0.18 with the paper's mix; "
                    f"no packing of these disks is denser than e = {densest_void_ratio(sp.radii):.4f})"
                ) from None
            e = void_ratio(eng, sp.width)
            tried.append((mu, e))
            if abs(e - target) <= sp.void_ratio_tolerance:
                st.consolidation_void_ratio = e
                st.consolidation_steps = eng.step
                return eng
            if e < target:
                lo = (mu, e)
            else:
                hi = (mu, e)
            if lo is None:  # the frictionless preparation is the densest this method makes
                other = "radius_expansion" if sp.preparation != "radius_expansion" else "oedometric"
                raise ConfigError(
                    f"specimen.void_ratio={target}: the densest specimen the '{sp.preparation}' preparation "
                    f"makes (frictionless) has e = {e:.4f} after consolidation; choose a void ratio of at "
                    f"least {e - sp.void_ratio_tolerance:.4f}, or specimen.preparation={other} (the methods "
                    "reach different densities; small specimens are looser near the walls)"
                )
            if hi is None:  # not bracketed yet: a higher friction makes a looser packing
                mu = 0.1 if mu == 0.0 else 2.0 * mu
            else:
                mu = _next_friction(tried, lo, hi, target)
        got = ", ".join(f"mu_p={m:.3g}: e={e:.4f}" for m, e in tried)
        raise ConfigError(
            f"specimen.void_ratio={target} was not reached within {sp.void_ratio_tolerance} in "
            f"{sp.max_preparation_trials} trials of the '{sp.preparation}' preparation ({got}); this mix and "
            "stress may not reach it: change the void ratio, raise specimen.max_preparation_trials or "
            "specimen.void_ratio_tolerance"
        )

    # -- stage 2 -------------------------------------------------------------------------------
    def _start_shear(self, eng: Engine) -> None:
        cfg = self.cfg
        sh = cfg.shear
        st = self.st
        st.stage = "shear"
        st.h0 = height(eng.walls)
        st.x_top0 = float(eng.walls.p0[TOP, 0])
        st.gamma = 0.0
        st.shear_start_step = eng.step
        eng.mu_pp = sh.friction
        eng.reset_energy()  # the budget is reported over the shear stage
        st.elastic0 = eng.reference_energy["elastic"]
        w = eng.walls
        w.omega[LEFT] = w.omega[RIGHT] = -sh.side_wall_rate
        w.set_servo(
            TOP,
            (0.0, 1.0),
            sh.normal_stress * cfg.specimen.width,
            gain=cfg.servo.gain,
            vmax=cfg.servo.max_velocity,
        )
        if sh.top_motion == "follow_side_walls":
            w.follow_rate[TOP] = sh.side_wall_rate
            w.follow_yref[TOP] = float(w.p0[BOTTOM, 1])
        else:
            w.vel[TOP, 0] = sh.top_velocity

    def _gamma(self, eng: Engine) -> float:
        return (float(eng.walls.p0[TOP, 0]) - self.st.x_top0) / height(eng.walls)

    def _gamma_rate(self, eng: Engine) -> float:
        sh = self.cfg.shear
        if sh.top_motion == "follow_side_walls":
            return sh.side_wall_rate
        return sh.top_velocity / height(eng.walls)

    def _shear(self, eng: Engine) -> None:
        cfg = self.cfg
        st = self.st
        out = cfg.output
        target = cfg.shear.target_shear_strain
        requested = sorted(set(out.frame_strains))
        tol = 1e-9
        while st.stage == "shear":
            if self._stop:  # a signal arrived: the state is complete here, checkpoint it and stop
                raise Interrupted(self._stop)
            # The loop's decisions depend only on the engine state, so a run resumed from a checkpoint
            # taken anywhere in it repeats exactly the chunks of a run that was never interrupted.
            st.gamma = self._gamma(eng)
            pending = [s for s in requested if s not in st.frames_done]
            goal = min([st.next_record, st.next_frame, target, *pending])
            if st.gamma + tol < goal:
                # strain per step as measured over the last chunk (the nominal rate ignores the change of
                # height), so that each event is reached within about one step
                per_step = st.gamma_per_step if st.gamma_per_step > 0 else self._gamma_rate(eng) * eng.dt
                steps = max(1, math.ceil((goal - st.gamma) / per_step - 1e-6))
                g0, s0 = st.gamma, eng.step
                self._advance(eng, steps)
                st.gamma_per_step = (self._gamma(eng) - g0) / (eng.step - s0)
                continue
            t0 = wallclock.perf_counter()
            row = observe(eng, cfg, st)
            self._check(eng, row)
            if st.gamma + tol >= st.next_record:
                self.writer.add_row(eng.step, eng.time, row)
                st.records += 1
                st.next_record += out.series_interval
            hits = [s for s in pending if st.gamma + tol >= s]
            if hits or st.gamma + tol >= st.next_frame:
                label = ",".join(f"gamma={s:g}" for s in hits) or "regular"
                self._frame(eng, label)
                st.frames_done.extend(hits)
                if st.gamma + tol >= st.next_frame:
                    st.next_frame += out.frame_interval
            if st.gamma + tol >= target:
                st.stage = "done"
            self.timing["bookkeeping_s"] += wallclock.perf_counter() - t0
            self.progress(
                {
                    "stage": "shear",
                    "gamma": st.gamma,
                    "target": target,
                    "stress_ratio": _ratio(row["stress"]),
                    "step": eng.step,
                }
            )
            self._maybe_checkpoint(eng, force=st.stage == "done")

    def _check(self, eng: Engine, row: dict[str, Any]) -> None:
        """Cheap health checks at every record (the kernel checks non-finite values and overlaps itself).

        Energy growing without a source: every joule the integration creates by itself shows up as the
        error of the energy budget (boundary work = d kinetic + d elastic + dissipation + error), while a
        stable run keeps it at O(dt^2) of the energy turned over (measured ~1e-4). An error above 10% of
        the turnover (work, stored and kinetic energy, dissipation, all in magnitude) means the
        integration is injecting energy: a timestep too large for the stiffness, usually."""
        keys = ("boundary_work", "gravity_work", "kinetic", "elastic", "friction", "damping", "dashpot")
        turnover = self.st.elastic0 + sum(abs(float(row[f"energy_{k}"])) for k in keys)
        if turnover > 0 and abs(row["energy_error"]) > 0.1 * turnover:
            raise NumericalError(
                ENERGY_GROWTH,
                eng.step,
                f"energy budget error {row['energy_error']:.3g} J/m against {turnover:.3g} J/m turned over",
            )
        warn_at = self.cfg.numerics.overlap_warning_ratio
        if row["max_overlap_ratio"] > warn_at and not self.st.overlap_warned:
            self.st.overlap_warned = True
            self.st.warn(
                f"overlaps reach {row['max_overlap_ratio']:.1%} of the smaller radius at gamma = {self.st.gamma:.4f} "
                f"(more than numerics.overlap_warning_ratio = {warn_at:.0%}): contacts are soft for this stress; "
                "raise material.kn or lower the stress"
            )

    # -- bookkeeping ---------------------------------------------------------------------------
    def _advance(self, eng: Engine, steps: int) -> None:
        t0 = wallclock.perf_counter()
        if self.st.stage == "shear":  # the shear loop stops between its own chunks (resumable)
            eng.run(steps)
        else:
            # the preparation is never resumed: stop within about a second of a signal, however large
            # the specimen (pieces of at most PIECE_PARTICLE_STEPS; splitting a call changes nothing)
            piece = max(1, PIECE_PARTICLE_STEPS // eng.particles.n)
            left = steps
            while left > 0:
                k = min(piece, left)
                eng.run(k)
                left -= k
                if left:
                    self._check_stop()
        dt = wallclock.perf_counter() - t0
        self.timing["loop_s"] += dt
        self.timing["shear_s" if self.st.stage == "shear" else "prepare_s"] += dt
        if self.st.stage != "shear":
            self._check_stop()

    def _check_stop(self) -> None:
        """Raise Interrupted if a signal arrived (outside the shear loop, which checkpoints first)."""
        if self._stop:
            raise Interrupted(self._stop)

    def _frame(self, eng: Engine, label: str) -> None:
        p = eng.particles
        c = contact_dict(eng)
        particles = {
            "position": p.pos,
            "velocity": p.vel,
            "rotation": p.rot,
            "angular_velocity": p.omega,
            "radius": p.radius,
        }
        walls = np.stack([eng.walls.p0, eng.walls.p1], axis=1)
        self.writer.add_frame(
            eng.step, eng.time, particles, c, walls, label=label, shear_strain=self.st.gamma
        )

    def _checkpoint_tree(self, eng: Engine) -> dict[str, Any]:
        # the digest ties the checkpoint to the config it was made with (a resume refuses a mismatch)
        return {
            "engine": eng.checkpoint(),
            "scene": self.st.to_tree(),
            "timing": dict(self.timing),
            "config_sha256": config_digest(dump(self.cfg)),
        }

    def _maybe_checkpoint(self, eng: Engine, force: bool = False) -> None:
        now = wallclock.perf_counter()
        if force or now - self._last_flush >= self.cfg.output.checkpoint_interval:
            t0 = now
            state = "complete" if self.st.stage == "done" else "running"
            self.writer.flush(
                checkpoint=self._checkpoint_tree(eng), state=state, attrs=self._status_attrs(eng)
            )
            self._last_flush = wallclock.perf_counter()
            self.timing["bookkeeping_s"] += self._last_flush - t0

    def _status_attrs(self, eng: Engine) -> dict[str, Any]:
        return {
            "step": eng.step,
            "time": eng.time,
            "shear_strain": self.st.gamma,
            "stage": self.st.stage,
            "consolidation_void_ratio": self.st.consolidation_void_ratio,
            "preparation_friction": self.st.mu_prep,
            "timestep": eng.dt,
            "warnings": self.st.warnings,
            **{k: v for k, v in self.timing.items()},
        }

    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        self._stop = "interrupted by " + signal.Signals(signum).name

    # -- entry points --------------------------------------------------------------------------
    def run(self) -> SceneState:
        """Fresh run: prepare and consolidate, shear to the target, write everything."""
        self.writer = RunWriter.create(self.out, dump(self.cfg), "simple_shear", overwrite=self._overwrite)
        return self._guarded(self._fresh)

    def _fresh(self) -> None:
        eng = self.prepare()
        self.eng = eng
        self._start_shear(eng)
        at_zero = [s for s in self.cfg.output.frame_strains if s == 0.0]
        self._frame(eng, "gamma=0" if at_zero else "start of shear")
        self.st.frames_done.extend(at_zero)
        self.st.next_frame = self.cfg.output.frame_interval
        self._maybe_checkpoint(eng, force=True)
        self._shear(eng)

    @classmethod
    def resume(
        cls, out: Path, progress: ProgressFn | None = None, overrides: list[str] | None = None
    ) -> SimpleShear:
        """Reopen an interrupted or failed run at its last checkpoint.

        `overrides` may change only `numerics.*` (e.g. a smaller timestep factor after a blow-up); the
        physics of the run stays as configured."""
        overrides = list(overrides or [])
        bad = [o for o in overrides if not o.startswith("numerics.")]
        if bad:
            raise ConfigError(
                f"--set {bad[0]}: a resumed run keeps its physics; only numerics.* keys "
                "(timestep_factor, timestep, threads, max_overlap_ratio) may change"
            )
        run = read_run(out)
        if run.status.get("state") == "complete":
            raise ConfigError(f"{out}: the run is complete; there is nothing to resume")
        tree = read_checkpoint(out)
        if "engine" not in tree:
            raise ConfigError(
                f"{out}: has no checkpoint to resume from (it stopped before the shear stage); run again"
            )
        stored = tree.get("config_sha256")
        if stored is not None and str(stored) != config_digest(run.config_yaml):
            raise RunFileError(
                f"{out}: /parameters/config_yaml is not the config its checkpoint was made with (SHA-256 "
                "differs): the file was edited; refusing to resume it"
            )
        cfg = loads(run.config_yaml, overrides)
        sim = cls(cfg, out, progress)
        sim.st = SceneState.from_tree(tree["scene"])
        sim.timing.update({k: float(v) for k, v in tree.get("timing", {}).items()})
        eng = Engine.from_checkpoint(_flatten(tree["engine"]))
        if overrides:
            eng.set_timestep(cfg.numerics.timestep, cfg.numerics.timestep_factor)
            eng.threads = cfg.numerics.threads
            eng.overlap_limit = cfg.numerics.max_overlap_ratio
            sim.st.gamma_per_step = 0.0  # re-measured with the new timestep
        sim.eng = eng
        sim.writer = RunWriter.reopen(out)
        if overrides:  # the file records the config it now runs with
            sim.writer.set_config(dump(cfg))
            sim.st.warn(f"resumed at step {eng.step:,} with " + ", ".join(f"--set {o}" for o in overrides))
        return sim

    def continue_run(self) -> SceneState:
        """Shear on from the checkpoint to the target strain."""
        return self._guarded(lambda: self._shear(self.eng))

    def _guarded(self, body: Callable[[], None]) -> SceneState:
        """Run `body` with SIGINT/SIGTERM caught; on interrupt or numerical failure mark the file."""
        with _signals(self._on_signal):
            try:
                body()
            except Interrupted:
                self._interrupted()
                raise
            except RunFileError:  # the file itself cannot be written: nothing more to write into it
                raise
            except NumericalError as exc:
                self._failed(exc, resumable=self.eng is not None and self.st.stage == "shear")
                raise
            except Exception as exc:  # a refusal in the preparation (ConfigError) or any other stop
                self._failed(exc, resumable=False)
                raise
        return self.st

    def _failed(self, exc: Exception, resumable: bool) -> None:
        """Keep the last good checkpoint (drop what came after it) and say why the run stopped."""
        if self.writer is None:
            return
        self.writer.discard()
        hint = (
            f"; resume from the last checkpoint with: simshear run --resume {self.out} "
            "--set numerics.timestep_factor=<smaller>"
            if resumable
            else ""
        )
        text = in_config_terms(str(exc)).removeprefix("invalid config:").strip()
        msg = " ".join(line.strip() for line in text.splitlines()) + hint
        self.writer.flush(state="failed", message=msg)
        if self.writer.kept_old:
            kept = f" ({self.out}: the run it was to replace is kept as it was)"
            if isinstance(exc, ConfigError):
                exc.problems[-1] += kept
                exc.args = (str(exc.args[0]) + kept,)
            else:
                exc.args = (str(exc) + kept,)
        elif isinstance(exc, NumericalError):
            exc.args = (msg,)

    def _interrupted(self) -> None:
        """Checkpoint where the signal stopped the loop (between two chunks) and mark the file."""
        if self.writer is None:
            return
        msg = self._stop or "interrupted"
        if self.eng is not None and self.st.stage == "shear":
            self.writer.flush(
                checkpoint=self._checkpoint_tree(self.eng),
                state="interrupted",
                message=msg,
                attrs=self._status_attrs(self.eng),
            )
        else:
            self.writer.flush(state="interrupted", message=msg + " before the shear stage; nothing to resume")
        if self.writer.kept_old:
            self._stop = msg + f" ({self.out}: the run it was to replace is kept as it was)"


def _next_friction(
    tried: list[tuple[float, float]], lo: tuple[float, float], hi: tuple[float, float], target: float
) -> float:
    """The next preparation friction inside the bracket lo = (mu, e < target), hi = (mu, e > target).

    e(mu) is monotone on average but chaotic in detail: neighbouring frictions scatter by up to 0.008 in
    e on the loose side (measured), more than the usual tolerance of 0.005, so a plain secant through
    the bracket's ends chases noise. The root is predicted instead from a least-squares line through
    every trial within 0.03 of the target in e (the bracket's ends among them; with only those two it is
    the secant), and kept at least 15% of the bracket's width away from its ends (safeguarded regula
    falsi). A friction is never tried twice (a trial is deterministic)."""
    near = [(m, e) for m, e in tried if abs(e - target) <= 0.03] or [lo, hi]
    m = np.array([x[0] for x in near])
    e = np.array([x[1] for x in near])
    slope, icpt = np.polyfit(m, e, 1) if len(near) >= 2 and np.ptp(m) > 0 else (0.0, 0.0)
    if slope > 0:
        root = (target - icpt) / slope
    else:  # no usable trend among the near points: the secant of the bracket
        root = lo[0] + (target - lo[1]) / (hi[1] - lo[1]) * (hi[0] - lo[0])
    width = hi[0] - lo[0]
    mu = min(hi[0] - 0.15 * width, max(lo[0] + 0.15 * width, root))
    done = {x[0] for x in tried}
    while mu in done:  # pragma: no cover - only if the clamp lands exactly on an earlier trial
        mu = 0.5 * (mu + hi[0])
    return float(mu)


def _ratio(sigma: np.ndarray) -> float:
    p = 0.5 * (sigma[0, 0] + sigma[1, 1])
    q = math.hypot(0.5 * (sigma[0, 0] - sigma[1, 1]), sigma[0, 1])
    return q / p if p > 0 else math.nan


class _signals:
    """Route SIGINT and SIGTERM to a handler for the duration of a block."""

    def __init__(self, handler):
        self.handler = handler
        self.saved: dict[int, Any] = {}

    def __enter__(self):
        # only the main thread may install handlers; a run in a worker thread (a dask worker runs its
        # tasks in threads) is stopped by its worker process instead
        if threading.current_thread() is not threading.main_thread():
            return self
        for s in (signal.SIGINT, signal.SIGTERM):
            self.saved[s] = signal.signal(s, self.handler)
        return self

    def __exit__(self, *exc):
        for s, h in self.saved.items():
            signal.signal(s, h)
        return False
