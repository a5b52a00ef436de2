#!/usr/bin/env python3
"""Peer benchmark: LAMMPS (Debian `lammps` package) on simshear's sheared 2D packing.

Two scenes (`--scene`): `device` (default; lammps_shear2d.in, its own packing built inside LAMMPS,
the reference for simshear's wall scene) and `periodic` (lammps_periodic2d.in on the SAME packing as
`scripts/bench_core.py --scene periodic`, written by it as a LAMMPS data file; timed steps and warm-up
as bench_core's for that N, so both codes run the same strain).

Stdlib only. Runs the matrix sizes x MPI ranks x repeats, interleaved (every configuration once per
round, then the next round), and prints one JSON line per run and a Markdown table of medians.

    /work/main/.venv/bin/python scripts/peers/bench_lammps.py               # full matrix
    /work/main/.venv/bin/python scripts/peers/bench_lammps.py --sizes 467,5137 --repeats 3
    .venv/bin/python scripts/peers/bench_lammps.py --scene periodic --sizes 467,5000,50000,200000

The packing for each N is built once inside LAMMPS (mode prep of lammps_shear2d.in) and kept as a
restart file in --workdir; every timed run starts from that same restart, runs a short untimed shear
warm-up, then the timed sheared phase. Only the timed run's "Loop time" is used:
us/particle-step = loop_time * 1e6 / (N * steps).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
INPUT = HERE / "lammps_shear2d.in"
INPUT_PERIODIC = HERE / "lammps_periodic2d.in"
BENCH_CORE = HERE.parent / "bench_core.py"

LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")
CPU_RE = re.compile(r"([0-9.]+)% CPU use with (\d+) MPI tasks")
RESULT_RE = re.compile(
    r"RESULT n=(\d+) phi=([0-9.eE+-]+) Z=([0-9.eE+-]+) Z_norattlers=([0-9.eE+-]+) "
    r"P_Pa=([0-9.eE+-]+) Pxy_Pa=([0-9.eE+-]+) strain=([0-9.eE+-]+)"
)
VERSION_RE = re.compile(r"^LAMMPS \((.+)\)", re.M)
NEIGH_RE = re.compile(r"Neighbor list builds = (\d+)")


def periodic_steps(n: int) -> tuple[int, int]:
    """(timed, warm-up) steps of bench_core.py's periodic scene for N (its `default_steps`)."""
    return max(100, min(20000, int(3e7 / n))), max(100, min(2000, int(1e7 / n)))


def default_steps(n: int, work: float) -> int:
    """Timed steps so that N*steps is about `work` particle-steps (1,000 to 40,000 steps)."""
    s = int(round(work / n / 100.0)) * 100
    return max(1000, min(40000, s))


def mpi_cmd(args, ranks: int) -> list[str]:
    return [args.mpirun, "--allow-run-as-root", "-np", str(ranks), args.lmp]


def run_lmp(cmd: list[str], log: Path) -> str:
    with open(log, "w") as fh:
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, text=True)
    out = log.read_text()
    if proc.returncode != 0 or "ERROR" in out:
        tail = "\n".join(out.splitlines()[-15:])
        raise RuntimeError(f"LAMMPS failed ({proc.returncode}): {' '.join(cmd)}\n{tail}")
    return out


def prep_periodic(args, n: int) -> Path:
    """The data file of bench_core.py's periodic packing of N (written by it unless present)."""
    data = Path(args.workdir) / f"periodic_{n}.data"
    if data.exists() and not args.force_prep:
        return data
    cmd = [args.python, str(BENCH_CORE), "--write-lammps", str(n), "--lammps-data", str(data)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return data


def prep(args, n: int) -> Path:
    if args.scene == "periodic":
        return prep_periodic(args, n)
    restart = Path(args.workdir) / f"pack_{n}.restart"
    if restart.exists() and not args.force_prep:
        return restart
    log = Path(args.workdir) / f"prep_{n}.out"
    cmd = mpi_cmd(args, args.prep_ranks) + [
        "-in",
        str(INPUT),
        "-log",
        "none",
        "-var",
        "mode",
        "prep",
        "-var",
        "N",
        str(n),
        "-var",
        "restart",
        str(restart),
        "-var",
        "seed",
        str(args.seed),
        "-var",
        "newton",
        args.newton,
    ]
    t0 = time.time()
    out = run_lmp(cmd, log)
    m = RESULT_RE.search(out)
    print(f"# prepared N={n} in {time.time() - t0:.1f} s wall: {m.group(0) if m else '?'}", file=sys.stderr)
    return restart


def timed_run(args, n: int, ranks: int, steps: int, restart: Path, rep: int) -> dict:
    log = Path(args.workdir) / f"run_{args.scene}_{n}_np{ranks}_rep{rep}.out"
    if args.scene == "periodic":
        settings = {
            "data": restart,
            "steps": steps,
            "warm": args.warm if args.warm_set else periodic_steps(n)[1],
            "rate": args.shear_rate,
            "skin": args.skin,
            "newton": args.newton,
        }
        inp = INPUT_PERIODIC
    else:
        settings = {
            "mode": "run",
            "N": n,
            "restart": restart,
            "steps": steps,
            "warm": args.warm,
            "newton": args.newton,
        }
        inp = INPUT
    cmd = mpi_cmd(args, ranks) + ["-in", str(inp), "-log", "none"]
    for k, v in settings.items():
        cmd += ["-var", k, str(v)]
    load_before = os.getloadavg()[0]
    out = run_lmp(cmd, log)
    timed = out.split("TIMED_RUN_BEGIN", 1)[1].split("TIMED_RUN_END", 1)[0]
    loop = LOOP_RE.search(timed)
    if loop is None:
        raise RuntimeError(f"no Loop time in timed section of {log}")
    t, procs, s, natoms = float(loop.group(1)), int(loop.group(2)), int(loop.group(3)), int(loop.group(4))
    cpu = CPU_RE.search(timed)
    res = RESULT_RE.search(out)
    ver = VERSION_RE.search(out)
    nb = NEIGH_RE.search(timed)
    rec = {
        "engine": "lammps",
        "scene": args.scene,
        "neighbor_builds": int(nb.group(1)) if nb else None,
        "version": ver.group(1) if ver else None,
        "n": natoms,
        "ranks": procs,
        "steps": s,
        "rep": rep,
        "loop_time_s": t,
        "us_per_particle_step": t * 1e6 / (natoms * s),
        "cpu_use_percent": float(cpu.group(1)) if cpu else None,
        # loop time scaled by LAMMPS's "% CPU use" (CPU time / wall time of the run): less sensitive
        # to other processes taking the cores, still not immune (shared caches, memory bandwidth)
        "cpu_us_per_particle_step": (t * 1e6 / (natoms * s)) * float(cpu.group(1)) / 100.0 if cpu else None,
        "loadavg1_before": round(load_before, 2),
        "area_fraction": float(res.group(2)) if res else None,
        "coordination_number": float(res.group(3)) if res else None,
        "coordination_number_no_rattlers": float(res.group(4)) if res else None,
        "pressure_pa": float(res.group(5)) if res else None,
        "shear_stress_pxy_pa": float(res.group(6)) if res else None,
        "shear_strain_end": float(res.group(7)) if res else None,
        "newton_pair": args.newton,
    }
    return rec


def med(vals):
    return statistics.median(vals) if vals else float("nan")


def print_table(records, sizes, ranks, steps, repeats, newton) -> None:
    version = records[0]["version"] if records else "?"
    print()
    print(
        f"LAMMPS {version}, gran/hooke/history, newton pair {newton}, median of {repeats} interleaved "
        "runs, us/particle-step = loop time / (N x steps), wall (min-max) and CPU-time-scaled median"
    )
    print()
    print(
        "| N | steps | "
        + " | ".join(
            f"{r} rank{'s' if r > 1 else ''} wall | {r} rank{'s' if r > 1 else ''} cpu" for r in ranks
        )
        + " | area fraction | Z (all) | Z (no rattlers) | P (MPa) | -Pxy/P |"
    )
    print("|---|---|" + "---|---|" * len(ranks) + "---|---|---|---|---|")
    for n in sizes:
        cells = []
        for r in ranks:
            one = [x for x in records if x["n"] == n and x["ranks"] == r]
            v = [x["us_per_particle_step"] for x in one]
            c = [
                x.get("cpu_us_per_particle_step") or x["us_per_particle_step"] * x["cpu_use_percent"] / 100.0
                for x in one
            ]
            cells.append(f"{med(v):.4f} ({min(v):.4f}-{max(v):.4f}) | {med(c):.4f}" if v else "- | -")
        one = [x for x in records if x["n"] == n]
        if not one:
            continue
        phi = med([x["area_fraction"] for x in one])
        z = med([x["coordination_number"] for x in one])
        znr = med([x["coordination_number_no_rattlers"] for x in one])
        p = med([x["pressure_pa"] for x in one])
        mu = med([-x["shear_stress_pxy_pa"] / x["pressure_pa"] for x in one])
        print(
            f"| {n} | {steps.get(n, '?')} | "
            + " | ".join(cells)
            + f" | {phi:.4f} | {z:.3f} | {znr:.3f} | {p / 1e6:.3f} | {mu:.3f} |"
        )


def summarize(path: str) -> int:
    records = [json.loads(line) for line in open(path) if line.strip().startswith("{")]
    sizes = sorted({x["n"] for x in records})
    ranks = sorted({x["ranks"] for x in records})
    steps = {x["n"]: x["steps"] for x in records}
    repeats = max(x["rep"] for x in records) + 1
    print_table(records, sizes, ranks, steps, repeats, records[0].get("newton_pair", "?"))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--sizes",
        default="467,5137,49969,199876",
        help="comma list of N (multiples of 467 keep the 243:146:78 mix exact)",
    )
    ap.add_argument("--ranks", default="1,2", help="comma list of MPI rank counts")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=float, default=1e8, help="target particle-steps per timed run")
    ap.add_argument("--steps", type=int, default=0, help="fixed timed steps for every N (0: from --work)")
    ap.add_argument(
        "--warm",
        type=int,
        default=None,
        help="untimed shear steps before the timed run (200; periodic: bench_core's)",
    )
    ap.add_argument("--scene", default="device", choices=["device", "periodic"])
    ap.add_argument("--shear-rate", type=float, default=1.0, help="periodic scene: shear rate, 1/s")
    ap.add_argument("--skin", type=float, default=0.0009, help="periodic scene: neighbour skin, m")
    ap.add_argument("--python", default=sys.executable, help="periodic scene: python that runs bench_core.py")
    ap.add_argument("--workdir", default="/tmp/simshear_lammps")
    ap.add_argument("--lmp", default="lmp")
    ap.add_argument("--mpirun", default="mpirun")
    ap.add_argument("--prep-ranks", type=int, default=2, help="MPI ranks used to build the packings")
    ap.add_argument("--force-prep", action="store_true", help="rebuild packings even if restarts exist")
    ap.add_argument("--newton", default="off", choices=["on", "off"], help="newton pair setting")
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--jsonl", default="", help="also append the JSON lines to this file")
    ap.add_argument(
        "--summarize",
        default="",
        metavar="JSONL",
        help="only print the table from JSON lines written earlier (e.g. by --jsonl)",
    )
    args = ap.parse_args()
    args.warm_set = args.warm is not None
    if args.warm is None:
        args.warm = 200
    if args.summarize:
        return summarize(args.summarize)

    for exe in (args.lmp, args.mpirun):
        if shutil.which(exe) is None:
            print(f"{exe} not found: apt-get install -y lammps (brings openmpi-bin)", file=sys.stderr)
            return 2
    Path(args.workdir).mkdir(parents=True, exist_ok=True)
    sizes = [int(x) for x in args.sizes.split(",") if x]
    ranks = [int(x) for x in args.ranks.split(",") if x]

    restarts = {n: prep(args, n) for n in sizes}
    if args.scene == "periodic":
        steps = {n: (args.steps or periodic_steps(n)[0]) for n in sizes}
    else:
        steps = {n: (args.steps or default_steps(n, args.work)) for n in sizes}

    records: list[dict] = []
    jf = open(args.jsonl, "a") if args.jsonl else None
    for rep in range(args.repeats):  # interleaved: each configuration once per round
        for n in sizes:
            for r in ranks:
                rec = timed_run(args, n, r, steps[n], restarts[n], rep)
                line = json.dumps(rec, sort_keys=True)
                print(line, flush=True)
                if jf:
                    jf.write(line + "\n")
                    jf.flush()
                records.append(rec)
    if jf:
        jf.close()

    print_table(records, sizes, ranks, steps, args.repeats, args.newton)
    return 0


if __name__ == "__main__":
    sys.exit(main())
