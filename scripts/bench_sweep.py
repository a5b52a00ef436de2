"""Benchmark of the sweep's executors: N runs of a config (seeds 1..N) with -j 1, -j 2 and --dask local
(2 workers), interleaved over rounds, each a fresh `simshear sweep` process into a fresh directory.

    python scripts/bench_sweep.py [--config configs/oda_dense.yaml] [--runs 16] [--rounds 1] [--study]

Wall time is that of the whole command (start-up, the runs, each run's summary analysis for runs.csv).
The machine may be shared: the load average (1 min) is read before and after each measurement and
printed beside it, and the executors take turns so that a change of load hits all of them. With
`--study`, the study's wall time with -j 1 and -j 2 on a small ladder is measured too. Prints a
markdown table, and one JSON object per measurement with `--json`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXECUTORS = {
    "-j 1": ["-j", "1"],
    "-j 2": ["-j", "2"],
    "--dask local (2 workers)": ["--dask", "local", "-j", "2"],
}
STUDY = ["-k", "timestep_factor=0.8,1.0", "-k", "shear_rate=1,4", "-r", "2"]


def load() -> float:
    return os.getloadavg()[0]


def pressure() -> float:
    """CPU pressure: % of the last 10 s in which some runnable task waited for a CPU (Linux PSI; NaN
    without it). Unlike the load average it sees the load of other containers on the same cores."""
    try:
        line = Path("/proc/pressure/cpu").read_text().splitlines()[0]
        return float(line.split("avg10=")[1].split()[0])
    except (OSError, IndexError, ValueError):
        return float("nan")


def timed(cmd: list[str]) -> tuple[float, float, float, float]:
    """(wall s, load before, load after, CPU pressure before [%]) of one command, which must succeed."""
    before, psi = load(), pressure()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, before, load(), psi


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "oda_dense.yaml"))
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--study", action="store_true", help="also time a small study with -j 1 and -j 2")
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--keep", type=Path, help="keep the first -j 2 sweep's directory here (an ensemble to analyse)"
    )
    ap.add_argument(
        "--executors", default=",".join(EXECUTORS), help="comma-separated subset of: " + ", ".join(EXECUTORS)
    )
    args = ap.parse_args()
    chosen = [e.strip() for e in args.executors.split(",")]
    simshear = [sys.executable, "-m", "simshear"]
    results = []

    def record(what: str, rnd: int, runs: int | None, cmd: list[str]) -> None:
        wall, l0, l1, psi = timed(cmd)
        rec = {"what": what, "round": rnd, "runs": runs, "wall_s": wall, "load_before": l0, "load_after": l1}
        rec["cpu_pressure_before"] = psi
        results.append(rec)
        if args.json:
            print(json.dumps(rec), flush=True)

    work = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        for rnd in range(args.rounds):
            for name in chosen:
                out = work / f"r{rnd}_{name.split()[0].strip('-')}{len(results)}"
                cmd = [
                    *simshear,
                    "sweep",
                    args.config,
                    "--seeds",
                    str(args.runs),
                    "-o",
                    str(out),
                    "-q",
                    *EXECUTORS[name],
                ]
                record(f"sweep {name}", rnd, args.runs, cmd)
                if args.keep is not None and name == "-j 2" and not args.keep.exists():
                    shutil.move(out, args.keep)
                else:
                    shutil.rmtree(out)
            if args.study:
                for j in ("1", "2"):
                    out = work / f"study_r{rnd}_j{j}"
                    cmd = [*simshear, "study", args.config, *STUDY, "-o", str(out), "-q", "-j", j]
                    record(f"study -j {j}", rnd, None, cmd)
                    shutil.rmtree(out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(
        f"\n{args.runs} runs of {Path(args.config).name} (seeds 1..{args.runs}), {os.cpu_count()} cores; load = 1-min load average"
    )
    print(
        "| round | executor | wall [s] | speed-up vs -j 1 (same round) | load before | load after | CPU pressure before [%] |"
    )
    print("|---|---|---|---|---|---|---|")
    for rec in results:
        base = next(
            (
                r
                for r in results
                if r["round"] == rec["round"] and r["what"] == rec["what"].split()[0] + " -j 1"
            ),
            None,
        )
        sp = f"{base['wall_s'] / rec['wall_s']:.2f}" if base else "-"
        print(
            f"| {rec['round']} | {rec['what']} | {rec['wall_s']:.1f} | {sp} | {rec['load_before']:.2f} | {rec['load_after']:.2f} | {rec['cpu_pressure_before']:.1f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
