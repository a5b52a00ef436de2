"""Benchmark of the DEM step loop on a dense packing of the paper's mix (radii 3/4/5 mm, 243:146:78).

Packing (`make_packing`, cached under $TMPDIR/simshear_bench keyed by N and seed): disks on a
triangular lattice with radii shrunk to 0.75, grown back to full size in damped stages inside a box of
4 walls at area fraction 0.85, then quenched to rest; N = 50,000 and 200,000 are tiled from the
N = 5,000 packing. Benchmark: the top wall moves down slowly (contacts keep changing), kn 1e8,
ks 6e7, mu 0.4, dt 2e-6 s, local damping 0.7, no gravity, after an untimed warm-up. Reports
microseconds per particle-step = loop time / (N x steps), medians of repeats interleaving 1 and 2
threads, with the speed-up a trivially parallel loop gets at the same moment (the machine is shared),
the list rebuild interval, and compile times apart (numba cache load, and an empty cache).

    python scripts/bench_core.py                       # Markdown table for N = 467 ... 200,000
    python scripts/bench_core.py --n 5000 --steps 2000 --threads 1 --json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from simshear.engine import Engine, warmup  # noqa: E402
from simshear.state import Particles, Walls  # noqa: E402

RADII = np.array([0.003, 0.004, 0.005])
COUNTS = np.array([243, 146, 78])
RHO, KN, KS, MU, DT = 2700.0, 1.0e8, 6.0e7, 0.4, 2.0e-6
#: larger packings are tiled from this one (see make_packing)
TILE = 5000


def _box(lo, hi):
    p0 = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return Walls.from_segments(p0, np.roll(p0, -1, axis=0))


def make_packing(n: int, seed: int = 0, target_phi: float = 0.85, verbose: bool = False):
    """(pos, radius, lo, hi, info) of a dense packing AT REST; cached on disk ($TMPDIR/simshear_bench).

    Disks on a triangular lattice with radii shrunk to 0.75 are grown back to full size in damped
    stages (mu 0.1, so that they can densify), then relaxed with the benchmark's friction by quenching:
    every 500 steps all velocities are set to zero (local damping alone does not stop rattlers, which
    carry no force, and a packing that is still collapsing rebuilds its lists every ~100 steps), until
    the fastest disk after 500 steps is below 5 cm/s or 12 rounds are done. `info` holds the
    generation time (s), the number of quench rounds and the final max speed (m/s).

    N > TILE that is a multiple of TILE is made of kx x ky copies of the TILE packing (its inner walls
    removed), then quenched the same way: grown and quenched directly, a packing of 50,000 disks is
    still collapsing after 12 rounds (pressure waves need ~4,000 steps to cross it and quenching
    relaxes them diffusively), which is not the state to time. The seams only see the wall overlaps
    of the copies (micrometres)."""
    cache = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "simshear_bench"
    f = cache / f"pack_n{n}_s{seed}_v3.npz"
    if f.exists():
        d = np.load(f)
        return d["pos"], d["radius"], d["lo"], d["hi"], json.loads(str(d["info"]))
    t_start = time.perf_counter()
    if n > TILE and n % TILE == 0:
        return _tiled_packing(n, seed, f, t_start, verbose)
    rng = np.random.default_rng(seed)
    rad = rng.choice(RADII, size=n, p=COUNTS / COUNTS.sum())
    area = np.pi * np.sum(rad**2)
    a = math.sqrt(area / (target_phi * n * math.sqrt(3) / 2))  # triangular lattice spacing
    nx = int(math.ceil(math.sqrt(n * 2 / math.sqrt(3))))
    k = np.arange(n)
    row, col = k // nx, k % nx
    pos = np.stack([(col + 0.5 * (row % 2)) * a, row * a * math.sqrt(3) / 2], axis=1)
    lo = pos.min(0) - 0.5 * a
    hi = pos.max(0) + 0.5 * a
    # scale so that the area fraction of the walled box (not of the lattice) is target_phi
    fac = math.sqrt(area / (target_phi * np.prod(hi - lo)))
    pos, lo, hi, a = pos * fac, lo * fac, hi * fac, a * fac
    pos += rng.normal(0, 0.02 * a, pos.shape)
    s0 = 0.75
    p = Particles.from_disks(pos, rad * s0, RHO)
    e = Engine(
        p,
        _box(lo, hi),
        kn_pp=KN,
        ks_pp=KS,
        mu_pp=0.1,
        dt=DT,
        alpha=0.7,
        overlap_limit=0.9,
        threads=1,  # serial: on a shared 2-core machine the 2-thread loop is often slower
    )
    base = rad[e.ids]
    for s in np.linspace(s0, 1.0, 26)[1:]:
        q = e.particles
        q.radius[:] = base * s
        q.mass[:] = RHO * np.pi * q.radius**2
        q.inertia[:] = 0.5 * q.mass * q.radius**2
        e._derive_inverse()
        e.request_rebuild()
        e.run(150)
    e.mu_pp = e.mu_pw = MU
    return _quench_and_save(e, n, lo, hi, f, t_start, verbose, {})


def _quench_and_save(e, n, lo, hi, f, t_start, verbose, info, max_rounds=12):
    rounds, vmax = 0, math.inf
    while rounds < max_rounds and vmax > 0.05:
        e.particles.vel[:] = 0.0
        e.particles.omega[:] = 0.0
        e.run(500)
        rounds += 1
        vmax = float(np.max(np.abs(e.particles.vel)))
        if verbose:
            print(f"  packing n={n}: quench round {rounds}, max speed {vmax:.3g} m/s", file=sys.stderr)
    info.update(generation_s=time.perf_counter() - t_start, quench_rounds=rounds, final_vmax=vmax)
    pos, rad = e.user_order(e.particles.pos), e.user_order(e.particles.radius)
    f.parent.mkdir(parents=True, exist_ok=True)
    np.savez(f, pos=pos, radius=rad, lo=lo, hi=hi, info=json.dumps(info))
    return pos, rad, lo, hi, info


def _tiled_packing(n, seed, f, t_start, verbose):
    k = n // TILE
    kx = max(d for d in range(1, int(math.isqrt(k)) + 1) if k % d == 0)
    kx, ky = k // kx, kx
    pos0, rad0, lo0, hi0, _ = make_packing(TILE, seed, verbose=verbose)
    size = hi0 - lo0
    shifts = np.array([[ix * size[0], iy * size[1]] for iy in range(ky) for ix in range(kx)])
    pos = (pos0[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    rad = np.tile(rad0, k)
    lo, hi = lo0, lo0 + size * np.array([kx, ky])
    e = Engine(
        Particles.from_disks(pos, rad, RHO),
        _box(lo, hi),
        kn_pp=KN,
        ks_pp=KS,
        mu_pp=MU,
        dt=DT,
        alpha=0.7,
        overlap_limit=0.9,
    )
    return _quench_and_save(e, n, lo, hi, f, t_start, verbose, {"tiles": [kx, ky, TILE]}, max_rounds=6)


def parallel_capacity(seconds: float = 0.3) -> float:
    """Speed-up of a trivially parallel loop (no shared data) on 2 threads over 1, measured now: the
    most any kernel can get from a second thread at this moment (other jobs on the machine take
    cores away)."""
    import numba

    from simshear.core.flags import JIT_PAR

    @numba.njit(**dict(JIT_PAR, cache=False))
    def spin(a, nch, reps):
        out = np.zeros(nch)
        m = a.shape[0] // nch
        for r in range(reps):
            for c in numba.prange(nch):
                s = 0.0
                for i in range(c * m, (c + 1) * m):
                    s += math.sqrt(a[i] + r)
                out[c] += s
        return out

    a = np.random.default_rng(0).random(100_000)
    t = {}
    for th in (1, 2, 1, 2):
        numba.set_num_threads(th)
        spin(a, th, 1)
        t0 = time.perf_counter()
        spin(a, th, 200)
        t.setdefault(th, []).append(time.perf_counter() - t0)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return min(t[1]) / min(t[2])


def default_steps(n: int) -> tuple[int, int]:
    """(timed steps, untimed warm-up steps) for N: about 3e7 timed and 1e7 warm-up particle-steps."""
    steps = max(100, min(20000, int(3e7 / n)))
    warm = max(100, min(2000, int(1e7 / n)))
    return steps, warm


def cold_compile_s() -> dict:
    """Compile time of every step-loop kernel with an empty numba cache (in a fresh process)."""
    import subprocess

    code = (
        "import json, time; from simshear.engine import warmup; "
        "print(json.dumps({'serial': warmup(1), 'parallel': warmup(2)}))"
    )
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        out = subprocess.run(
            [sys.executable, "-c", code],
            env=env,
            capture_output=True,
            text=True,
            check=True,
            cwd=str(Path(__file__).resolve().parents[1]),
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench(n: int, steps: int, threads: int, repeats: int = 3, seed: int = 0, warm: int | None = None):
    """One engine on the cached packing: warm-up (compile or cache load, timed apart as compile_s),
    `warm` untimed steps of compression, then `repeats` timed runs of `steps` steps. Times are wall
    clock (perf_counter); cpu_us_per_particle_step is process CPU time (all threads) for comparison."""
    compile_s = warmup(threads)  # before anything else runs a kernel in this process
    pos, rad, lo, hi, info = make_packing(n, seed)
    p = Particles.from_disks(pos, rad, RHO)
    w = _box(lo, hi)
    w.vel[2] = [0.0, -0.01]  # the top wall compresses slowly: contacts keep changing
    e = Engine(p, w, kn_pp=KN, ks_pp=KS, mu_pp=MU, dt=DT, alpha=0.7, threads=threads)
    e.run(default_steps(n)[1] if warm is None else warm)
    r0 = e.n_rebuilds
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        e.run(steps)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    nreb = e.n_rebuilds - r0
    t = statistics.median(times)
    box = (hi[0] - lo[0]) * (hi[1] - lo[1])
    return {
        "n": n,
        "steps": steps,
        "threads": threads,
        "repeats": repeats,
        "us_per_particle_step": 1e6 * t / (n * steps),
        "us_per_particle_step_all": [1e6 * x / (n * steps) for x in times],
        "cpu_us_per_particle_step": 1e6 * statistics.median(cpu) / (n * steps),
        "coordination_number": e.coordination_number(),
        "area_fraction": float(np.pi * np.sum(rad**2) / box),
        "compile_s": compile_s,
        "rebuilds": nreb,
        "rebuild_interval_steps": (repeats * steps / nreb) if nreb else None,
        "max_speed_m_s": float(np.max(np.abs(e.particles.vel))),
        "slots": e.history.slots,
        "mean_list_partners": float(np.mean(e.history.cnt)),
        "skin_m": e.skin,
        "packing": info,
        "loadavg1": os.getloadavg()[0],
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=None)
    ap.add_argument("--sizes", default="467,5000,50000,200000", help="table: comma list of N")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-cold", action="store_true", help="table: skip the empty-cache compile timing")
    a = ap.parse_args(argv)
    if a.n is not None:
        r = bench(a.n, a.steps or default_steps(a.n)[0], a.threads, a.repeats)
        print(json.dumps(r) if a.json else r)
        return
    sizes = [int(x) for x in a.sizes.split(",")]
    load_s = {1: warmup(1), 2: warmup(2)}
    for n in sizes:  # generate (or load) the packings first, untimed
        info = make_packing(n, verbose=True)[4]
        print(f"packing N={n}: generated in {info['generation_s']:.1f} s (cached), {info}", file=sys.stderr)
    rows = []
    for n in sizes:
        steps = a.steps or default_steps(n)[0]
        cap = parallel_capacity()
        r1, r2 = [], []
        for _ in range(a.repeats):  # interleaved: 1 thread, 2 threads, 1, 2, ...
            r1.append(bench(n, steps, 1, 1))
            r2.append(bench(n, steps, 2, 1))
        u1 = statistics.median(x["us_per_particle_step"] for x in r1)
        u2 = statistics.median(x["us_per_particle_step"] for x in r2)
        c1 = statistics.median(x["cpu_us_per_particle_step"] for x in r1)
        # best of the repeats: on a shared machine noise only adds time, so the minimum is the
        # steadiest figure (the median is given beside it)
        b1 = min(x["us_per_particle_step"] for x in r1)
        b2 = min(x["us_per_particle_step"] for x in r2)
        ri = [x["rebuild_interval_steps"] for x in r1 if x["rebuild_interval_steps"]]
        rows.append((n, steps, u1, c1, u2, b1, b2, cap, r1[0], statistics.median(ri) if ri else None))
        print(f"N={n}: {b1:.4f} / {b2:.4f} us best ({time.strftime('%H:%M')})", file=sys.stderr)
    base = next((r[5] for r in rows if r[0] == 5000), rows[0][5])
    print(
        f"simshear bench_core, {time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores, "
        f"best and median of {a.repeats} interleaved repeats"
    )
    print()
    print(
        "| N | steps | us/particle-step 1 thread, best (median) | 2 threads, best (median) | speed-up, best (median) "
        "| trivial-loop speed-up now | cost vs N=5,000 (1 thread, best) | 1-thread CPU time (median) | Z "
        "| area fraction | rebuild every (steps) | packing generation s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n, steps, u1, c1, u2, b1, b2, cap, r, rint in rows:
        rtxt = f"{rint:.0f}" if rint else f"> {a.repeats * steps}"
        print(
            f"| {n:,} | {steps} | {b1:.4f} ({u1:.4f}) | {b2:.4f} ({u2:.4f}) | {b1 / b2:.2f} ({u1 / u2:.2f}) "
            f"| {cap:.2f} | {b1 / base:.2f} | {c1:.4f} | {r['coordination_number']:.2f} | {r['area_fraction']:.3f} "
            f"| {rtxt} | {r['packing']['generation_s']:.1f} |"
        )
    print()
    print(f"kernels loaded from numba's cache: serial {load_s[1]:.2f} s, parallel {load_s[2]:.2f} s")
    if not a.no_cold:
        c = cold_compile_s()
        print(f"compile with an empty cache: serial {c['serial']:.1f} s, parallel {c['parallel']:.1f} s")


if __name__ == "__main__":
    main()
