"""Simple shear of a Lees-Edwards periodic cell (issue 14): the paper's mix with no walls at all.

The paper blames part of its misfit on where it measures (a circle in the middle of a specimen between
walls); this scene removes the boundaries: a periodic cell (`simshear.core.periodic`) whose images
move at the shear rate, its height servo-held at the normal stress, its width fixed (as the device's
frame), and stress, strain rate and fabric from the whole cell. The cell's stress is the virial of
every contact over the cell's area (exact: nothing is cut by a boundary); its strain rate is the cell's
own deformation rate, [[0, -gamma_dot / 2], [-gamma_dot / 2, -dh/dt / h]] compression positive (a
particle fit, `particle_strain_rate`, is recorded beside it as a check).

Stages:

1. preparation and consolidation, never resumed (the device's 'oedometric' preparation without walls):
   the disks (`specimen.counts` x `specimen.copies`) placed at random at 0.6 of their size in a tall
   cell (width w = sqrt(A_solid (1 + e) x aspect_ratio), height A_solid / (gas_area_fraction w)),
   grown frictionless to full size (a loose gas), then compressed one-dimensionally by the height servo
   to the consolidation stress at a compaction friction mu_c (the width fixed: a K0 state like the
   device's), then settled at `consolidation.friction` until sigma_yy is within `stress_tolerance` and
   the unbalanced force ratio below its bound for three checks in a row. mu_c is found by the device's
   bracketing (`simple_shear._next_friction`) so that the void ratio (exact in a periodic cell:
   (w h - A_solid) / A_solid) meets `specimen.void_ratio`.
2. shear, resumable: friction `shear.friction`; the affine velocity profile gamma_dot (y - y_c) added
   to every disk (the state a steady shear has; without it the flow starts from the boundary, a
   transient of a few wave transits); the images move at gamma_dot h; the height servo holds
   `shear.normal_stress`. gamma = gamma_dot (t - t0) exactly; eps_v = (h0 - h) / h0.

Frames store the cell's four sides in place of walls (0 bottom, 1 left, 2 right, 3 top; pictures draw
them and take the cell from them). The records hold the simple-shear scene's observables where they
apply: `stress`, `strain_rate`, `spin`, the contact census, `fabric_circle` (the whole cell: the
cell is the measurement region) and `fabric_all`, void ratio, energy budget, `top_normal_stress` =
sigma_yy and `top_shear_stress` = -sigma_xy of the cell, plus `width`, `height`, `cell_offset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from simshear import measure
from simshear.config import PeriodicShearConfig
from simshear.core import OVERLAP, NumericalError
from simshear.driver import Driver
from simshear.engine import Engine
from simshear.errors import ConfigError
from simshear.scenes import ProgramMixin, SceneStateMixin, check_energy_growth, overlap_warning
from simshear.scenes.registry import AnalysisFacts, Scene, ScenePlan
from simshear.scenes.simple_shear import (
    INITIAL_SCALE,
    PLACEMENT_COST_S,
    ShearStage,
    _next_friction,
    contact_dict,
    max_overlap_ratio,
    unbalanced_ratio,
)
from simshear.specimen import mix_radii, place_disks
from simshear.state import Particles

__all__ = ["SCENE", "PeriodicShearTest", "PeriodicState", "cell_sides", "observe", "plan"]

#: the figures that apply: those of the simple-shear analysis (the cell is the measurement region)
FIGURES = (
    "fig04_stress_strain", "fig05_principal_directions", "fig07_rose_normals", "fig08_rose_normal_forces",
    "fig09_rose_tangential_forces", "specimen_gamma", "fig10_anisotropy", "fig11_directions",
    "fig12_stress_fabric", "fig13_stress_dilatancy", "fig13b_dilatancy_error_vs_M",
)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Geometry and state


def cell_sides(cell: dict[str, float]) -> np.ndarray:
    """The cell's four sides as segments (4, 2, 2) [m]: bottom, left, right, top (the order of the
    device's walls), each from its first to its second end point."""
    x0, y0 = cell["x0"], cell["y0"]
    x1, y1 = x0 + cell["lx"], y0 + cell["ly"]
    return np.array(
        [[[x0, y0], [x1, y0]], [[x0, y0], [x0, y1]], [[x1, y0], [x1, y1]], [[x0, y1], [x1, y1]]],
        dtype=np.float64,
    )


def frame_cell(endpoints: np.ndarray, cfg) -> np.ndarray:  # noqa: ARG001 (the sides say it all)
    """The cell (4, 2) [m], counterclockwise from bottom-left, from a frame's stored sides."""
    e = np.asarray(endpoints, dtype=np.float64)
    (x0, y0), (x1, _) = e[0]
    y1 = e[3, 0, 1]
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def void_ratio(eng: Engine, solid_area: float) -> float:
    """Void ratio of the cell, (area - solid area) / solid area (exact: nothing crosses a wall) [-]."""
    c = eng.cell
    return (c["lx"] * c["ly"] - solid_area) / solid_area


@dataclass
class PeriodicState(SceneStateMixin):
    """The scene's own checkpointed values (plain scalars)."""

    stage: str = "consolidation"  # consolidation | shear | done
    trial: int = 0
    mu_prep: float = 0.0  # the compaction friction that met the void ratio
    consolidation_void_ratio: float = math.nan
    h0: float = math.nan  # cell height at the start of the shear [m]
    t0: float = math.nan  # time at the start of the shear [s]
    gamma: float = 0.0
    h_last: float = math.nan  # height and time at the last record (the height's strain rate) [m], [s]
    t_last: float = math.nan
    elastic0: float = 0.0  # elastic energy at the start of the shear [J/m]
    shear_start_step: int = 0
    records: int = 0
    overlap_warned: bool = False
    warnings: str = ""  # one warning per line


# ---------------------------------------------------------------------------------------------
# Measurements


def cell_contact_stress(eng: Engine, c: dict[str, np.ndarray]) -> np.ndarray:
    """(1/A) sum F_a l_b over every contact of the contact list c (2, 2) [Pa], compression positive,
    not symmetrised: F by i on j, l = (r_i + r_j - overlap) n from i to j's nearest image."""
    rad = eng.particles.radius
    n = c["normal"]
    F = measure.contact_forces(n, c["fn"], c["ft"])
    l = (rad[c["i"]] + rad[c["j"]] - c["overlap"])[:, None] * n
    cell = eng.cell
    return F.T @ l / (cell["lx"] * cell["ly"])


def cell_strain_rate(shear_rate: float, height_rate: float) -> np.ndarray:
    """The cell's strain rate (2, 2) [1/s], compression positive, from its shear rate and the relative
    rate of change of its height [1/s] (the width is fixed)."""
    return np.array([[0.0, -0.5 * shear_rate], [-0.5 * shear_rate, -height_rate]])


def observe(eng: Engine, cfg: PeriodicShearConfig, st: PeriodicState) -> dict[str, Any]:
    """One record of the observables, SI units, compression positive (module docstring)."""
    p = eng.particles
    c = contact_dict(eng)
    cell = eng.cell
    lx, ly = cell["lx"], cell["ly"]
    raw = cell_contact_stress(eng, c)
    shearing = st.stage == "shear"
    gd = cfg.shear.shear_rate if shearing else 0.0
    dt = eng.time - st.t_last
    h_rate = (ly - st.h_last) / (ly * dt) if shearing and dt > 0 else 0.0
    rate = cell_strain_rate(gd, h_rate)  # the cell's, the boundary's and the region's alike
    centre = np.array([cell["x0"] + 0.5 * lx, cell["y0"] + 0.5 * ly])
    fit = measure.circle_strain_rate(p.pos, p.vel, centre, 10.0 * (lx + ly))  # every disk
    census = measure.contact_census(c["i"], c["j"], c["sliding"], p.n)
    e = void_ratio(eng, cfg.specimen.solid_area)
    row = {
        "shear_strain": st.gamma,
        "volumetric_strain": (st.h0 - ly) / st.h0 if shearing else 0.0,
        "height": ly,
        "width": lx,
        "cell_offset": cell["offset"],
        "top_normal_stress": raw[1, 1],
        "top_shear_stress": -raw[0, 1],
        "boundary_strain_rate": rate,
        "stress": 0.5 * (raw + raw.T),
        "strain_rate": rate.copy(),
        "particle_strain_rate": fit.strain_rate,
        "spin": fit.spin,
        "void_ratio": e,
        "circle_porosity": e / (1.0 + e),
        "contacts": census.contacts,
        "wall_contacts": census.wall_contacts,
        "coordination_number": census.coordination_number,
        "sliding_fraction": census.sliding_fraction,
        "unbalanced_force_ratio": unbalanced_ratio(eng, c),
        "max_overlap_ratio": max_overlap_ratio(p.radius, c),
    }
    row.update({f"energy_{k}": v for k, v in eng.energy().items()})
    fabric, tensor = measure.fabric_vectors(c["normal"], c["fn"], c["ft"], None)
    for region in ("circle", "all"):  # the cell is the measurement region: one fabric for both
        row[f"fabric_{region}"], row[f"fabric_{region}_tensor"] = fabric.copy(), tensor.copy()
    return row


# ---------------------------------------------------------------------------------------------
# The run


class PeriodicShearTest(ProgramMixin):
    """The periodic cell's program (`simshear.driver.Program`): preparation with its friction trials and
    consolidation (`prepare`), then the shear stage (`PeriodicShearStage`)."""

    timing_keys = ("prepare_s", "shear_s")
    preparation_key = "prepare_s"
    state_class = PeriodicState

    def __init__(self, cfg: PeriodicShearConfig):
        self.cfg = cfg
        self.st = PeriodicState()
        self.driver: Driver | None = None
        self._gas_state: dict[str, np.ndarray] | None = None

    # -- what the driver asks (and `ProgramMixin`) ----------------------------------------------
    def stages(self, eng: Engine) -> list[PeriodicShearStage]:  # noqa: ARG002
        return [] if self.finished else [PeriodicShearStage(self)]

    def status(self) -> dict[str, Any]:
        st = self.st
        return {
            "shear_strain": st.gamma,
            "stage": st.stage,
            "consolidation_void_ratio": st.consolidation_void_ratio,
            "preparation_friction": st.mu_prep,
        }

    def numerics_changed(self) -> None:
        """Nothing to re-measure: the strain per step is the shear rate x dt."""

    # -- stage 1 -------------------------------------------------------------------------------
    def gas(self) -> Engine:
        """A fresh copy of the loose gas: disks placed at INITIAL_SCALE of their size in the tall cell and
        grown frictionless to full size (40 increments, each relaxed). Made once per run, copied per trial."""
        if self._gas_state is None:
            cfg = self.cfg
            sp = cfg.specimen
            rng = np.random.default_rng(cfg.seed)
            radius = mix_radii(sp.radii, [c * sp.copies for c in sp.counts], rng)
            w, h = sp.width, sp.gas_height
            pos = place_disks(radius * INITIAL_SCALE, (0.0, 0.0, w, h), rng, check=self.driver.check_stop)
            self.driver.warmup(cfg.numerics.threads, periodic=True)
            k = cfg.material.contact_stiffness()
            m = cfg.material
            eng = Engine(
                Particles.from_disks(pos, radius, m.density),
                None,
                kn_pp=k["kn_pp"],
                ks_pp=k["ks_pp"],
                mu_pp=0.0,
                alpha=m.local_damping,
                beta_n=m.normal_damping_ratio,
                beta_t=m.tangential_damping_ratio,
                dt=cfg.numerics.timestep,
                dt_factor=cfg.numerics.timestep_factor,
                threads=cfg.numerics.threads,
                overlap_limit=cfg.numerics.max_overlap_ratio,
                cell=(0.0, 0.0, w, h),
            )
            full = eng.particles.radius.copy()
            relax = max(20, int(0.002 / eng.dt))
            for s in np.linspace(INITIAL_SCALE, 1.0, 41):
                eng.set_radii(full * s)
                self.driver.advance(eng, relax)
            self.driver.advance(eng, 5 * relax)
            self._gas_state = eng.checkpoint()
        return Engine.from_checkpoint(self._gas_state)

    def settle(self, eng: Engine, friction: float, label: str, rate_max: float) -> Engine:
        """The height on the servo at the consolidation stress (its strain rate at most `rate_max`
        [1/s]), friction `friction`, until sigma_yy is within `stress_tolerance` and the unbalanced force
        ratio below its bound for three checks in a row (every 2 ms of simulated time)."""
        cfg = self.cfg
        con = cfg.consolidation
        eng.mu_pp = friction
        eng.set_cell_motion(0.0, target_yy=con.normal_stress, gain_y=cfg.servo.gain, rate_max=rate_max)
        chunk = max(50, int(0.002 / eng.dt))
        t_end = eng.time + con.max_time
        settled = 0
        while settled < 3:
            self.driver.advance(eng, chunk)
            sigma = float(eng.cell_stress()[1, 1])
            err = abs(sigma - con.normal_stress) / con.normal_stress
            ubf = unbalanced_ratio(eng, contact_dict(eng))
            self.driver.progress(
                {"stage": f"{label} (trial {self.st.trial + 1})", "stress": sigma, "ubf": ubf}
            )
            settled = settled + 1 if err < con.stress_tolerance and ubf < con.unbalanced_force_ratio else 0
            if settled < 3 and eng.time > t_end:
                raise ConfigError(
                    f"{label} did not settle within consolidation.max_time={con.max_time} s (friction "
                    f"{friction:.3g}, stress error {err:.3%}, unbalanced force ratio {ubf:.2e}); raise max_time "
                    "or loosen consolidation.stress_tolerance / unbalanced_force_ratio"
                )
        return eng

    def consolidate_once(self, mu: float) -> Engine:
        """One trial: the gas compressed one-dimensionally at compaction friction mu, then consolidated."""
        cfg = self.cfg
        eng = self.settle(self.gas(), mu, "one-dimensional compression", cfg.specimen.compaction_strain_rate)
        return self.settle(eng, cfg.consolidation.friction, "consolidation", cfg.servo.max_strain_rate)

    def prepare(self, driver: Driver) -> Engine:
        """Stage 1: the compaction friction that meets the void ratio (frictionless first, the densest;
        then 0.1 doubled until bracketed, then `_next_friction`); the consolidated engine."""
        self.driver = driver
        sp = self.cfg.specimen
        st = self.st
        target = sp.void_ratio
        tried: list[tuple[float, float]] = []
        lo: tuple[float, float] | None = None
        hi: tuple[float, float] | None = None
        mu = 0.0
        for trial in range(sp.max_preparation_trials):
            st.trial, st.mu_prep = trial, mu
            try:
                eng = self.consolidate_once(mu)
            except NumericalError as exc:
                if exc.cause == OVERLAP:
                    raise ConfigError(
                        f"the disks overlap by more than numerics.max_overlap_ratio while the cell is compressed "
                        f"(trial {trial + 1}, mu_c = {mu:g}): lower specimen.compaction_strain_rate or servo.gain"
                    ) from None
                raise
            e = void_ratio(eng, sp.solid_area)
            tried.append((mu, e))
            if abs(e - target) <= sp.void_ratio_tolerance:
                st.consolidation_void_ratio = e
                return eng
            if e < target:
                lo = (mu, e)
            else:
                hi = (mu, e)
            if lo is None:
                raise ConfigError(
                    f"specimen.void_ratio={target}: the densest cell this preparation makes (frictionless "
                    f"compaction) has e = {e:.4f} after consolidation; choose a void ratio of at least "
                    f"{e - sp.void_ratio_tolerance:.4f}"
                )
            mu = (0.1 if mu == 0.0 else 2.0 * mu) if hi is None else _next_friction(tried, lo, hi, target)
        got = ", ".join(f"mu_c={m:.3g}: e={e:.4f}" for m, e in tried)
        raise ConfigError(
            f"specimen.void_ratio={target} was not reached within {sp.void_ratio_tolerance} in "
            f"{sp.max_preparation_trials} trials ({got}); change the void ratio, raise "
            "specimen.max_preparation_trials or specimen.void_ratio_tolerance"
        )

    # -- stage 2 -------------------------------------------------------------------------------
    def start_shear(self, eng: Engine) -> None:
        """Stage 2 begins: shearing friction, the affine profile added, the images moving, the height on
        the servo at the shear's normal stress."""
        cfg = self.cfg
        sh = cfg.shear
        st = self.st
        cell = eng.cell
        st.stage = "shear"
        st.h0, st.t0, st.gamma = cell["ly"], eng.time, 0.0
        st.h_last, st.t_last = cell["ly"], eng.time
        st.shear_start_step = eng.step
        eng.mu_pp = sh.friction
        p = eng.particles
        yc = cell["y0"] + 0.5 * cell["ly"]
        free = ~p.fixed
        p.vel[free, 0] += sh.shear_rate * (p.pos[free, 1] - yc)
        eng.set_cell_motion(
            sh.shear_rate,
            target_yy=sh.normal_stress,
            gain_y=cfg.servo.gain,
            rate_max=cfg.servo.max_strain_rate,
        )
        eng.reset_energy()  # the budget is reported over the shear stage
        st.elastic0 = eng.reference_energy["elastic"]

    def check_record(self, eng: Engine, row: dict[str, Any]) -> None:
        """Health checks at every record: energy growing without a source, and a warning (once) for
        overlaps beyond `numerics.overlap_warning_ratio`."""
        check_energy_growth(eng.step, row, self.st.elastic0)
        warn_at = self.cfg.numerics.overlap_warning_ratio
        if row["max_overlap_ratio"] > warn_at and not self.st.overlap_warned:
            self.st.overlap_warned = True
            self.st.warn(overlap_warning(row["max_overlap_ratio"], warn_at, f"gamma = {self.st.gamma:.4f}"))


class PeriodicShearStage(ShearStage):
    """Stage 2 (`simshear.driver.Stage`): the simple-shear scene's stage (its triggers, records, frames,
    checks and progress on the clock of the shear strain) with the cell's clock gamma = gamma_dot
    (t - t0), its observables, and frames that store the cell's sides."""

    def clock(self, eng: Engine) -> float:
        st = self.test.st
        st.gamma = self.test.cfg.shear.shear_rate * (eng.time - st.t0)
        return st.gamma

    def step_toward(self, driver: Driver, eng: Engine, goal: float) -> None:
        st = self.test.st
        per_step = self.test.cfg.shear.shear_rate * eng.dt
        driver.advance(eng, max(1, math.ceil((goal - st.gamma) / per_step - 1e-6)))

    def observe(self, eng: Engine) -> dict[str, Any]:
        return observe(eng, self.test.cfg, self.test.st)

    def _record(self, eng: Engine, row: dict[str, Any], labels: list[str]) -> None:
        super()._record(eng, row, labels)
        # the height's strain rate of the next record is measured from this one (observing changes
        # nothing, so a record can be observed again)
        st = self.test.st
        st.h_last, st.t_last = eng.cell["ly"], eng.time

    def _write_frame(self, eng: Engine, label: str) -> None:
        self.test.driver.write_frame(eng, label, shear_strain=self.test.st.gamma, walls=cell_sides(eng.cell))


# ---------------------------------------------------------------------------------------------
# What a config will do, and the scene's entry in the registry


def plan(cfg: PeriodicShearConfig) -> ScenePlan:
    """The stages, records and frames of a config (every preparation trial may run to twice
    consolidation.max_time: compaction and consolidation; the shear lasts target / shear_rate)."""
    sp = cfg.specimen
    sh = cfg.shear
    out = cfg.output
    return ScenePlan(
        radius=np.asarray(sp.radii, dtype=np.float64),
        mass_radii=list(sp.radii),
        n_particles=sp.n_particles,
        stages=[
            {
                "name": "preparation and consolidation",
                "time_s": 2.0 * cfg.consolidation.max_time,
                "bound": "at most",
            },
            {"name": "shear", "time_s": sh.target_shear_strain / sh.shear_rate, "bound": ""},
        ],
        records=math.floor(sh.target_shear_strain / out.series_interval + 1e-9) + 1,
        frames=math.floor(sh.target_shear_strain / out.frame_interval + 1e-9)
        + 1
        + len(set(out.frame_strains)),
        keys={
            "records": "output.series_interval",
            "frames": "output.frame_interval",
            "particles": "specimen.counts",
        },
        notes=[
            f"cell {sp.width:.5g} m wide, {sp.height:.5g} m high at e = {sp.void_ratio} "
            f"({sp.width / sp.neighbour_cell:.1f} x {sp.height / sp.neighbour_cell:.1f} neighbour cells)",
            f"image velocity jump {sh.shear_rate * sp.height:.4g} m/s (shear_rate x height)",
        ],
        repeats=sp.max_preparation_trials - 1,
        extra_wall_s=sp.n_particles * PLACEMENT_COST_S,
    )


def _summary(driver: Driver) -> tuple[dict[str, str], list[str]]:
    st = driver.program.st
    return {"gamma": f"{st.gamma:.4f}", "e_consolidated": f"{st.consolidation_void_ratio:.4f}"}, []


SCENE = Scene(
    name="periodic_shear",
    config=PeriodicShearConfig,
    program=PeriodicShearTest,
    plan=plan,
    analysis=AnalysisFacts(walls=(), circle=False, shear=True, figures=FIGURES, cell=frame_cell),
    first_stage="the shear stage",
    summary=_summary,
)
