"""The Cambridge simple shear device (paper Section 2, Figs 1-3): specimen, consolidation, shear.

Walls (index: role): 0 bottom (fixed), 1 left and 2 right side walls (rotate about their toes, their
bottom ends, during shear), 3 top (servo-controlled vertically; moves horizontally during shear). All
walls are `walls.length` long; the bottom and top walls are centred on the specimen.

Stages, each a loop of chunks of steps over the same engine (what happens inside one step is
documented in `simshear.engine`):

1. preparation and consolidation. Disks are placed at random (seeded) at a reduced size in the frame
   of the target height h(e) = A_solid (1 + e) / width, then grown to full size at a preparation
   friction mu_p with the walls fixed (radius expansion), then consolidated: friction switched to the
   consolidation value, top wall under servo control at the consolidation stress, until the stress is
   within `stress_tolerance` of the target and the mean unbalanced force ratio is below
   `unbalanced_force_ratio`. The void ratio reached depends on mu_p (a higher mu_p jams the growing
   packing earlier, looser), so the stage is repeated with mu_p found by bisection/secant until
   |e - target| <= `void_ratio_tolerance`.
2. shear. Friction switched to the shearing value; side walls rotate at -side_wall_rate (clockwise:
   their tops move in +x); the top wall keeps the normal stress by servo control and moves in +x
   either at `top_velocity` ("configured") or at side_wall_rate x current height ("follow_side_walls",
   the default, which keeps its ends on the rotating side walls once the specimen dilates: with a fixed
   velocity they drift apart by (h - h0) x side_wall_rate per second).

Shear strain gamma = (x_top - x_top0) / h, the top wall's displacement over the current height;
volumetric strain eps_v = (h0 - h) / h0, compression positive (soil mechanics).
"""

from __future__ import annotations

import math
import signal
import time as wallclock
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simshear import measure
from simshear.analysis.boundary import boundary_average_stress
from simshear.analysis.fabric import fabric_vectors, tangent
from simshear.config import SimpleShearConfig, dump, loads
from simshear.core import ENERGY_GROWTH, NumericalError
from simshear.core.loop import I_REBUILD
from simshear.engine import Engine, warmup
from simshear.errors import ConfigError, Interrupted
from simshear.io.hdf5 import CONTACT_FIELDS, RunWriter, read_checkpoint, read_run
from simshear.scenes import build_engine, in_config_terms
from simshear.specimen import mix_radii, place_disks
from simshear.state import Particles, Walls

BOTTOM, LEFT, RIGHT, TOP = 0, 1, 2, 3
INITIAL_SCALE = 0.6  # radii at placement, as a fraction of their final size (area fraction ~0.3)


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


def set_radii(eng: Engine, radius: np.ndarray) -> None:
    """Change the radii (masses stay) and have the neighbour lists rebuilt before the next step."""
    eng.particles.radius[:] = radius
    eng.ist[I_REBUILD] = 1


def reset_energy(eng: Engine) -> None:
    """Start the energy budget afresh from the current state (at the start of a stage)."""
    eng.energy_acc[:] = 0.0
    eng.energy_ref[:] = (eng.kinetic_energy(), eng.elastic_energy())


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
    n_pp = int(np.count_nonzero(pp))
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
        "contacts": n_pp,
        "wall_contacts": int(len(pp) - n_pp),
        "coordination_number": 2.0 * n_pp / p.n,
        "sliding_fraction": float(np.mean(c["sliding"][pp])) if n_pp else 0.0,
        "unbalanced_force_ratio": unbalanced_ratio(eng, c),
        "max_overlap_ratio": max_overlap_ratio(p.radius, c),
        "wall_force": w.force.copy(),
        "wall_position": np.stack([w.p0, w.p1], axis=1),
        # the specimen's mean stress from the first moment of the wall contact forces (what the
        # resultants in wall_force cannot give: the side walls' pressure varies along them)
        "wall_stress": boundary_average_stress(
            c["point"][~pp],
            c["fn"][~pp, None] * c["normal"][~pp] + c["ft"][~pp, None] * tangent(c["normal"][~pp]),
            width * h,
        ),
    }
    row.update({f"energy_{k}": v for k, v in energy.items()})
    # contact-normal and contact-force anisotropies at every record (Eqs 3-8), particle-particle contacts
    # in the circle (contact point inside) and in the whole specimen: [a, theta_a, a_n, theta_n, a_t,
    # theta_t, f0] with angles in rad counterclockwise from +y (see simshear.analysis.fabric)
    inside = measure.circle_mask(c["point"], centre, R)
    for region, sel in (("circle", inside & pp), ("all", pp)):
        row[f"fabric_{region}"], row[f"fabric_{region}_tensor"] = fabric_vectors(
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
    ):
        """`specimen`: a consolidated engine and its scene state (from `prepare`) to shear instead of
        preparing a new one, e.g. to shear one specimen at several settings (`simshear study`)."""
        self._specimen = specimen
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

    # -- engine construction ---------------------------------------------------------------------
    def _engine(self, particles: Particles, walls: Walls, friction: float) -> Engine:
        cfg = self.cfg
        return build_engine(particles, walls, cfg.material, cfg.numerics, friction, bbox=self._bbox())

    def _bbox(self) -> tuple[float, float, float, float]:
        w = self.cfg.specimen.width
        L = self.cfg.walls.length
        return (-L, -0.5 * L, w + L, 1.5 * L)

    def _fresh_specimen(self) -> tuple[Particles, Walls]:
        """Full-size disks (positions placed at INITIAL_SCALE of their radii) and the device's walls."""
        sp = self.cfg.specimen
        rng = np.random.default_rng(self.cfg.seed)
        radius = mix_radii(sp.radii, sp.counts, rng)
        h = sp.height
        small = radius * INITIAL_SCALE
        pos = place_disks(small, (0.0, 0.0, sp.width, h), rng)
        particles = Particles.from_disks(pos, radius, self.cfg.material.density)
        return particles, device_walls(sp.width, self.cfg.walls.length, h)

    # -- stage 1 -------------------------------------------------------------------------------
    def _consolidate_once(self, mu_prep: float) -> Engine:
        cfg = self.cfg
        particles, walls = self._fresh_specimen()
        # compile (or load from cache) before the first engine, so that compiling is not counted as running
        self.timing["compile_s"] += warmup(cfg.numerics.threads)
        eng = self._engine(particles, walls, friction=mu_prep)
        full = eng.particles.radius.copy()  # internal (reordered) particle order
        set_radii(eng, full * INITIAL_SCALE)  # placed small (masses and timestep are of the full disks)
        # radius expansion: 40 increments, each followed by relaxation, walls fixed
        n_inc = 40
        relax = max(20, int(0.002 / eng.dt))
        for s in np.linspace(INITIAL_SCALE, 1.0, n_inc + 1)[1:]:
            set_radii(eng, full * s)
            self._advance(eng, relax)
        self._advance(eng, 5 * relax)
        # consolidation: friction to the consolidation value, top wall on the servo
        eng.mu_pp = cfg.consolidation.friction
        target = cfg.consolidation.normal_stress * cfg.specimen.width
        eng.walls.set_servo(TOP, (0.0, 1.0), target, gain=cfg.servo.gain, vmax=cfg.servo.max_velocity)
        chunk = max(50, int(0.002 / eng.dt))
        t_end = eng.time + cfg.consolidation.max_time
        settled = 0
        while True:
            self._advance(eng, chunk)
            sigma = eng.walls.force[TOP, 1] / cfg.specimen.width
            err = abs(sigma - cfg.consolidation.normal_stress) / cfg.consolidation.normal_stress
            ubf = unbalanced_ratio(eng, contact_dict(eng))
            self.progress(
                {"stage": f"consolidation (trial {self.st.trial + 1})", "stress": sigma, "ubf": ubf}
            )
            settled = (
                settled + 1
                if (
                    err < cfg.consolidation.stress_tolerance
                    and ubf < cfg.consolidation.unbalanced_force_ratio
                )
                else 0
            )
            if settled >= 3:
                return eng
            if eng.time > t_end:
                raise ConfigError(
                    f"consolidation did not settle within consolidation.max_time={cfg.consolidation.max_time} s "
                    f"(stress error {err:.3%}, unbalanced force ratio {ubf:.2e}); raise max_time or loosen "
                    "consolidation.stress_tolerance / unbalanced_force_ratio"
                    + (
                        "; with material.local_damping = 0 nothing damps the motion: set it (0.7 in the paper)"
                        if cfg.material.local_damping == 0 and cfg.material.normal_damping_ratio == 0
                        else ""
                    )
                )

    def prepare(self) -> Engine:
        """Stage 1: find the preparation friction that meets the void ratio; return the consolidated engine."""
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
            eng = self._consolidate_once(mu)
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
            if lo is None:  # frictionless preparation is the densest this method makes
                raise ConfigError(
                    f"specimen.void_ratio={target}: the densest specimen this preparation makes (frictionless "
                    f"radius expansion) has e = {e:.4f} after consolidation; choose a void ratio of at least "
                    f"{e - sp.void_ratio_tolerance:.4f} (smaller specimens are looser near the walls)"
                )
            if hi is None:  # not bracketed yet: a higher preparation friction makes a looser packing
                mu = 0.25 if mu == 0.0 else 2.0 * mu
            else:  # secant inside the bracket, kept away from its ends
                f = (target - lo[1]) / (hi[1] - lo[1])
                mu = lo[0] + min(0.85, max(0.15, f)) * (hi[0] - lo[0])
        got = ", ".join(f"mu_p={m:.3g}: e={e:.4f}" for m, e in tried)
        raise ConfigError(
            f"specimen.void_ratio={target} was not reached within {sp.void_ratio_tolerance} in "
            f"{sp.max_preparation_trials} trials ({got}); this mix and stress may not reach it: "
            "change the void ratio, raise specimen.max_preparation_trials or specimen.void_ratio_tolerance"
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
        reset_energy(eng)  # the budget is reported over the shear stage
        st.elastic0 = float(eng.energy_ref[1])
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
        eng.run(steps)
        dt = wallclock.perf_counter() - t0
        self.timing["loop_s"] += dt
        self.timing["shear_s" if self.st.stage == "shear" else "prepare_s"] += dt
        if self._stop and self.st.stage != "shear":  # the shear loop stops between its own steps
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
        return {"engine": eng.checkpoint(), "scene": self.st.to_tree(), "timing": dict(self.timing)}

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
        self.writer = RunWriter.create(self.out, dump(self.cfg), "simple_shear")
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
        cfg = loads(run.config_yaml, overrides)
        sim = cls(cfg, out, progress)
        tree = read_checkpoint(out)
        if "engine" not in tree:
            raise ConfigError(
                f"{out}: has no checkpoint to resume from (it stopped before the shear stage); run again"
            )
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
            except NumericalError as exc:
                self._failed(exc)
                raise
        return self.st

    def _failed(self, exc: NumericalError) -> None:
        """Keep the last good checkpoint (drop what came after it) and say why the run stopped."""
        if self.writer is None:
            return
        self.writer.discard()
        resumable = self.eng is not None and self.st.stage == "shear"
        hint = (
            f"; resume from the last checkpoint with: simshear run --resume {self.out} "
            "--set numerics.timestep_factor=<smaller>"
            if resumable
            else ""
        )
        msg = in_config_terms(str(exc)) + hint
        self.writer.flush(state="failed", message=msg)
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
        for s in (signal.SIGINT, signal.SIGTERM):
            self.saved[s] = signal.signal(s, self.handler)
        return self

    def __exit__(self, *exc):
        for s, h in self.saved.items():
            signal.signal(s, h)
        return False
