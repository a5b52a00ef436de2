"""The generic `particles` scene: disks listed explicitly, optional walls and gravity, run for a duration.

It is what the verification tests and users' own small experiments run on, and it writes the same
kind of run file as the simple-shear scene: observables every `output.interval` steps (energies,
momentum, contact count) and a frame (particles, contacts, walls) at each of them.
"""

from __future__ import annotations

import math
import time as wallclock
from pathlib import Path

import numpy as np

from simshear.config import ParticlesConfig, dump
from simshear.engine import Engine, warmup
from simshear.errors import RunFileError
from simshear.io.hdf5 import CONTACT_FIELDS, RunWriter
from simshear.scenes import build_engine
from simshear.state import Particles, Walls

FLUSH_EVERY_S = 30.0  # wall-clock seconds between flushes of the run file


def build(cfg: ParticlesConfig) -> Engine:
    """The engine of a particles scene, at time 0."""
    d = cfg.disks
    particles = Particles.from_disks(
        pos=[x.position for x in d],
        radius=[x.radius for x in d],
        density=cfg.material.density,
        vel=[x.velocity for x in d],
        omega=[x.angular_velocity for x in d],
        fixed=[x.fixed for x in d],
    )
    if cfg.walls:
        walls = Walls.from_segments(
            [w.start for w in cfg.walls],
            [w.end for w in cfg.walls],
            vel=[w.velocity for w in cfg.walls],
            omega=[w.angular_velocity for w in cfg.walls],
            pivot=[w.pivot if w.pivot is not None else w.start for w in cfg.walls],
        )
    else:
        walls = Walls.empty()
    return build_engine(
        particles, walls, cfg.material, cfg.numerics, cfg.material.friction, gravity=cfg.gravity
    )


def observe(eng: Engine) -> dict[str, np.ndarray | float | int]:
    p = eng.particles
    c = eng.contacts()
    mom = (p.mass[:, None] * p.vel).sum(axis=0)
    ang = float(
        np.sum(p.mass * (p.pos[:, 0] * p.vel[:, 1] - p.pos[:, 1] * p.vel[:, 0]) + p.inertia * p.omega)
    )
    row: dict[str, np.ndarray | float | int] = {
        "momentum": mom,
        "angular_momentum": ang,
        "contacts": int(np.count_nonzero(c.j >= 0)),
        "wall_contacts": int(np.count_nonzero(c.j < 0)),
        "wall_force": eng.walls.force.copy(),
    }
    row.update({f"energy_{k}": v for k, v in eng.energy().items()})
    return row


def wall_sides(eng: Engine) -> np.ndarray:
    """(N, W) side of each wall each particle centre is on: +1 left of start->end, -1 right, 0 where
    its projection falls beyond the segment's ends (there a wall cannot be passed through)."""
    w = eng.walls
    x = eng.particles.pos
    if w.n == 0:
        return np.zeros((x.shape[0], 0))
    e = w.p1 - w.p0  # (W, 2)
    d = x[:, None, :] - w.p0[None, :, :]  # (N, W, 2)
    cross = e[None, :, 0] * d[..., 1] - e[None, :, 1] * d[..., 0]
    s = np.einsum("nwk,wk->nw", d, e) / np.einsum("wk,wk->w", e, e)[None, :]
    return np.where((s >= 0.0) & (s <= 1.0), np.sign(cross), 0.0)


def run(
    cfg: ParticlesConfig, out: Path, progress=None, overwrite: bool = False
) -> tuple[Engine, dict[str, float]]:
    """Run the scene for `cfg.duration` and write the run file `out`; returns the final engine and timing
    (compile_s: compiling or loading the kernels, loop_s: inside the step loop) [s], with the run's
    warnings under "warnings". A run that stops on an error is marked failed in its file (interrupted
    on SIGINT), with the message."""
    timing = {"compile_s": warmup(cfg.numerics.threads), "loop_s": 0.0}
    eng = build(cfg)
    writer = RunWriter.create(out, dump(cfg), "particles", overwrite=overwrite)
    try:
        warnings = _run(cfg, eng, writer, timing, progress)
    except KeyboardInterrupt:
        writer.discard()
        writer.flush(state="interrupted", message="interrupted (a particles run cannot be resumed)")
        raise
    except RunFileError:
        raise
    except Exception as exc:
        writer.discard()
        writer.flush(state="failed", message=" ".join(str(exc).split()))
        raise
    timing["warnings"] = warnings  # type: ignore[assignment]
    return eng, timing


def _run(cfg: ParticlesConfig, eng: Engine, writer: RunWriter, timing, progress) -> list[str]:
    total = math.ceil(cfg.duration / eng.dt - 1e-9)
    every = cfg.output.interval
    last = wallclock.perf_counter()
    warnings: list[str] = []
    sides0 = wall_sides(eng)  # a particle whose centre changes side of a wall passed through it

    def record() -> None:
        p = eng.particles
        writer.add_row(eng.step, eng.time, observe(eng))
        fields = {
            "position": p.pos,
            "velocity": p.vel,
            "rotation": p.rot,
            "angular_velocity": p.omega,
            "radius": p.radius,
        }
        walls = np.stack([eng.walls.p0, eng.walls.p1], axis=1) if eng.walls.n else np.zeros((0, 2, 2))
        c = eng.contacts()
        writer.add_frame(eng.step, eng.time, fields, {k: getattr(c, k) for k in CONTACT_FIELDS}, walls)
        if not warnings and sides0.size:
            crossed = np.nonzero(np.any(sides0 * wall_sides(eng) < 0.0, axis=1))[0]
            if len(crossed):
                k = int(eng.ids[crossed[0]])
                more = f" (and {len(crossed) - 1} more)" if len(crossed) > 1 else ""
                warnings.append(
                    f"disks[{k}]{more} passed through a wall by step {eng.step:,} (t = {eng.time:.4g} s) and "
                    "left the walls' domain: lower numerics.timestep_factor, raise material.wall_kn or "
                    "check gravity and velocities"
                )

    record()
    done = 0
    while done < total:
        n = min(every, total - done)
        t0 = wallclock.perf_counter()
        eng.run(n)
        timing["loop_s"] += wallclock.perf_counter() - t0
        done += n
        record()
        if progress:
            progress({"stage": "run", "step": done, "total": total})
        if wallclock.perf_counter() - last > FLUSH_EVERY_S:
            writer.flush(checkpoint={"engine": eng.checkpoint()})
            last = wallclock.perf_counter()
    writer.flush(
        checkpoint={"engine": eng.checkpoint()},
        state="complete",
        attrs={"step": eng.step, "time": eng.time, **timing, "warnings": "\n".join(warnings)},
    )
    return warnings
