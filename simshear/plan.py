"""What a run will do, worked out from its config alone: masses, stiffnesses, timestep, steps, time.

`simshear validate` prints this; the scenes use the same numbers, so what is printed is what runs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from simshear.config import Numerics, ParticlesConfig, SimpleShearConfig
from simshear.errors import ConfigError

#: the most rows of the series and frames a run may write (the paper's test writes 151 rows and 19
#: frames; 1e-9 in output.series_interval would ask for 1.5e8 rows, gigabytes of file)
MAX_RECORDS = 100_000
MAX_FRAMES = 10_000
#: memory of a run per particle [bytes]: engine arrays with their scratch copies and contact
#: evaluation measured at 810 B (N = 200,000), doubled for the run's bookkeeping (measurements,
#: buffered frames, the flush's copies)
BYTES_PER_PARTICLE = 1600
#: run-file bytes per particle and frame: 7 floats of particle fields (56 B) and about two contacts
#: (8 fields, 80 B each); the file budget is MAX_FILE_BYTES
FRAME_BYTES_PER_PARTICLE = 216
MAX_FILE_BYTES = 10 * 2**30
#: cost of a particle-step on one core [s] (README, Performance: 0.034-0.040 us) and of placing one
#: disk at random [s] (measured 25 us, pure Python, once per preparation trial)
STEP_COST_S = 0.04e-6
PLACEMENT_COST_S = 25e-6


@dataclass
class Plan:
    scene: str
    n_particles: int
    masses: dict[str, float]  # radius [m] as text -> mass [kg]
    contact_stiffness: dict[str, float]  # [N/m]
    critical_timestep: float  # [s]
    timestep: float  # [s]
    stages: list[dict] = field(default_factory=list)  # name, simulated time [s], steps
    notes: list[str] = field(default_factory=list)
    records: int = 0  # rows of the series the run will write (at most)
    frames: int = 0  # frames it will write (at most)
    memory_bytes: float = 0.0  # estimated peak memory [bytes]
    wall_s: float = 0.0  # estimated wall time on one core, at most [s]

    def as_dict(self) -> dict:
        return asdict(self)


def disk_mass(radius: float, density: float) -> float:
    """Mass of a disk of unit thickness [kg]."""
    return density * math.pi * radius * radius


def choose_timestep(numerics: Numerics, critical: float) -> float:
    """The timestep a run uses: the explicit one (checked against the limit) or factor x critical [s]."""
    if numerics.timestep is not None:
        if numerics.timestep > critical:
            raise ConfigError(
                f"numerics.timestep = {numerics.timestep:.4g} s is above the stability limit "
                f"{critical:.4g} s of this scene; use at most that, or drop it and set numerics.timestep_factor"
            )
        return numerics.timestep
    return numerics.timestep_factor * critical


def _critical(radii: list[float], density: float, stiff: dict[str, float]) -> float:
    """The core's stability bound for these disks (the same number the engine computes)."""
    from simshear.core.integrate import critical_timestep

    r = np.asarray(radii, dtype=np.float64)
    m = density * np.pi * r * r
    kn = max(stiff["kn_pp"], stiff["kn_pw"])
    ks = max(stiff["ks_pp"], stiff["ks_pw"])
    return critical_timestep(m, 0.5 * m * r * r, r, kn, ks)


def available_memory() -> float:
    """Memory this process may use [bytes]: MemAvailable of /proc/meminfo (inf where unknown)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return math.inf


def _check_budget(cfg, p: Plan) -> None:
    """Refuse a run that the output budget or the machine's memory cannot take, naming the keys."""
    problems = []
    if isinstance(cfg, SimpleShearConfig):
        rows_key, frames_key = "output.series_interval", "output.frame_interval"
    else:
        rows_key = frames_key = "output.interval"
    if p.records > MAX_RECORDS:
        problems.append(
            f"{rows_key}: the run would write {p.records:,} records of the series, more than the budget "
            f"of {MAX_RECORDS:,}; raise the interval"
        )
    if p.frames > MAX_FRAMES:
        problems.append(
            f"{frames_key}: the run would write {p.frames:,} frames, more than the budget of "
            f"{MAX_FRAMES:,}; raise the interval"
        )
    size = float(p.frames) * p.n_particles * FRAME_BYTES_PER_PARTICLE
    if size > MAX_FILE_BYTES and p.frames <= MAX_FRAMES:
        problems.append(
            f"{frames_key}: {p.frames:,} frames of {p.n_particles:,} particles make a run file of about "
            f"{size / 2**30:.0f} GiB, more than the budget of {MAX_FILE_BYTES // 2**30} GiB; raise the interval"
        )
    avail = available_memory()
    if p.memory_bytes > avail:
        fits = int(avail / BYTES_PER_PARTICLE)
        key = "specimen.counts" if isinstance(cfg, SimpleShearConfig) else "disks"
        problems.append(
            f"{key}: {p.n_particles:,} particles need about {p.memory_bytes / 2**30:.1f} GiB "
            f"({BYTES_PER_PARTICLE} bytes each), more than the {avail / 2**30:.1f} GiB available; "
            f"this machine fits about {fits:,}"
        )
    if problems:
        raise ConfigError(problems)


def plan(cfg: SimpleShearConfig | ParticlesConfig) -> Plan:
    """What `cfg` will do; raises ConfigError for what it cannot do (an explicit timestep above the
    stability limit, more records or frames than the budget, more memory than the machine has)."""
    stiff = cfg.material.contact_stiffness()
    if isinstance(cfg, SimpleShearConfig):
        radii = list(cfg.specimen.radii)
        n = cfg.specimen.n_particles
    else:
        radii = sorted({d.radius for d in cfg.disks})
        n = len(cfg.disks)
    crit = _critical(radii, cfg.material.density, stiff)
    dt = choose_timestep(cfg.numerics, crit)
    p = Plan(
        scene=cfg.scene,
        n_particles=n,
        masses={f"{r:g}": disk_mass(r, cfg.material.density) for r in radii},
        contact_stiffness=stiff,
        critical_timestep=crit,
        timestep=dt,
    )
    if isinstance(cfg, SimpleShearConfig):
        sh = cfg.shear
        h = cfg.specimen.height
        rate = sh.side_wall_rate if sh.top_motion == "follow_side_walls" else sh.top_velocity / h
        t_shear = sh.target_shear_strain / rate
        p.stages = [
            {
                "name": "preparation and consolidation",
                "time_s": cfg.consolidation.max_time,
                "steps": math.ceil(cfg.consolidation.max_time / dt),
                "bound": "at most",
            },
            {"name": "shear", "time_s": t_shear, "steps": math.ceil(t_shear / dt), "bound": "about"},
        ]
        p.notes.append(f"specimen height for e = {cfg.specimen.void_ratio}: {h:.5g} m")
        p.notes.append(f"nominal shear rate {rate:.4g} 1/s")
        if sh.top_motion == "configured" and not math.isclose(
            sh.top_velocity, sh.side_wall_rate * h, rel_tol=0.02
        ):
            p.notes.append(
                f"top_velocity {sh.top_velocity:g} m/s differs from side_wall_rate x height "
                f"{sh.side_wall_rate * h:.4g} m/s: the top wall's ends drift along the side walls"
            )
        out = cfg.output
        p.records = math.floor(sh.target_shear_strain / out.series_interval + 1e-9) + 1
        p.frames = (
            math.floor(sh.target_shear_strain / out.frame_interval + 1e-9) + 1 + len(set(out.frame_strains))
        )
        placement = cfg.specimen.max_preparation_trials * n * PLACEMENT_COST_S
    else:
        p.stages = [
            {"name": "run", "time_s": cfg.duration, "steps": math.ceil(cfg.duration / dt), "bound": ""}
        ]
        p.records = p.frames = p.stages[0]["steps"] // cfg.output.interval + 1
        placement = 0.0
    p.memory_bytes = float(n) * BYTES_PER_PARTICLE
    steps = sum(st["steps"] for st in p.stages)
    if isinstance(cfg, SimpleShearConfig):  # every preparation trial may run to consolidation.max_time
        steps += (cfg.specimen.max_preparation_trials - 1) * p.stages[0]["steps"]
    p.wall_s = placement + steps * n * STEP_COST_S
    p.notes.append(
        f"estimated memory {p.memory_bytes / 2**20:.3g} MiB; wall time at most about {_duration(p.wall_s)} "
        "on one core"
    )
    _check_budget(cfg, p)
    return p


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
