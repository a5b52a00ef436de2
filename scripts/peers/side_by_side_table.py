#!/usr/bin/env python3
"""Markdown tables of an interleaved simshear/LAMMPS run (`side_by_side.sh`): medians per scene, engine,
size and thread/rank count, and the ratios that the performance targets are stated in (medians of the
per-round ratios). Scene "device":
simshear's wall scene beside LAMMPS's lammps_shear2d.in; "periodic": both on bench_core.py's periodic
packing (lammps_periodic2d.in). Runs written before the periodic scene existed have no "scene" field
and count as "device".

    python3 scripts/peers/side_by_side_table.py runs.jsonl
"""

from __future__ import annotations

import json
import statistics
import sys
from collections import defaultdict

SIZES = (467, 5000, 50000, 200000)
NAMES = {
    "device": {
        467: "467 / 467",
        5000: "5,000 / 5,137",
        50000: "50,000 / 49,969",
        200000: "200,000 / 199,876",
    },
    "periodic": {467: "467", 5000: "5,000", 50000: "50,000", 200000: "200,000"},
}


def size_class(n: int) -> int:
    """Sizes are paired by their class (467, ~5,000, ~50,000, ~200,000)."""
    return 467 if n < 1000 else (5000 if n < 20000 else (50000 if n < 100000 else 200000))


def scene_of(r: dict) -> str:
    s = r.get("scene", "device")
    return "device" if s == "walls" else s


def main(path: str) -> int:
    runs = defaultdict(list)
    extra = defaultdict(list)
    by_round = defaultdict(dict)
    for line in open(path, encoding="utf-8"):
        line = line.strip()
        if not line.startswith("{"):
            continue
        r = json.loads(line)
        eng = r.get("engine", "simshear")
        par = int(r.get("threads", r.get("ranks", 1)))
        key = (scene_of(r), eng, size_class(r["n"]), par)
        runs[key].append(float(r["us_per_particle_step"]))
        extra[key].append(r)
        if "round" in r:
            by_round[key][r["round"]] = float(r["us_per_particle_step"])

    def med(k):
        v = runs.get(k)
        return statistics.median(v) if v else float("nan")

    def ratio(num, den):
        """Median over rounds of num/den measured in the same round (the machine drifts between rounds);
        the ratio of the medians when the runs carry no round."""
        a, b = by_round.get(num, {}), by_round.get(den, {})
        common = sorted(set(a) & set(b))
        if common:
            return statistics.median(a[k] / b[k] for k in common)
        return med(num) / med(den)

    def cell(k):
        v = runs.get(k)
        return f"{statistics.median(v):.4f} ({min(v):.4f}-{max(v):.4f})" if v else "-"

    for scene in ("device", "periodic"):
        sizes = [s for s in SIZES if any(k[0] == scene and k[2] == s for k in runs)]
        if not sizes:
            continue
        rounds = max(len(v) for k, v in runs.items() if k[0] == scene)
        print(
            f"Scene {scene}: us per particle-step, median of {rounds} interleaved rounds (min-max); "
            "ratios: median of the per-round ratios\n"
        )
        print(
            "| N (simshear / LAMMPS) | simshear 1 thread | LAMMPS 1 rank | LAMMPS/simshear 1 core "
            "| simshear 2 threads | LAMMPS 2 ranks | LAMMPS/simshear 2 cores "
            "| simshear 2-thread speed-up | LAMMPS 2-rank speed-up |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for size in sizes:
            s1, l1 = (scene, "simshear", size, 1), (scene, "lammps", size, 1)
            s2, l2 = (scene, "simshear", size, 2), (scene, "lammps", size, 2)
            print(
                f"| {NAMES[scene][size]} | {cell(s1)} | {cell(l1)} | {ratio(l1, s1):.2f} | {cell(s2)} | {cell(l2)} "
                f"| {ratio(l2, s2):.2f} | {ratio(s1, s2):.2f} | {ratio(l1, l2):.2f} |"
            )
        if scene == "periodic":
            print()
            print("| N | engine | rebuild every (steps) | Z | area fraction | P (kPa) | shear stress / P |")
            print("|---|---|---|---|---|---|---|")
            for size in sizes:
                for eng in ("simshear", "lammps"):
                    rs = extra.get((scene, eng, size, 1), [])
                    if not rs:
                        continue
                    if eng == "lammps":
                        ri = [r["steps"] / r["neighbor_builds"] for r in rs if r.get("neighbor_builds")]
                        p = statistics.median(r["pressure_pa"] for r in rs)
                        mu = statistics.median(-r["shear_stress_pxy_pa"] / r["pressure_pa"] for r in rs)
                    else:
                        ri = [r["rebuild_interval_steps"] for r in rs if r.get("rebuild_interval_steps")]
                        p = statistics.median(r["pressure_pa"] for r in rs)
                        mu = statistics.median(r["shear_stress_ratio"] for r in rs)
                    z = statistics.median(r["coordination_number"] for r in rs)
                    phi = statistics.median(r["area_fraction"] for r in rs)
                    rtxt = f"{statistics.median(ri):.0f}" if ri else "-"
                    print(
                        f"| {NAMES[scene][size]} | {eng} | {rtxt} | {z:.2f} | {phi:.4f} | {p / 1e3:.0f} | {mu:.3f} |"
                    )
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
