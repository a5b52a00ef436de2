#!/usr/bin/env bash
# Side-by-side speed of simshear and LAMMPS on this machine, interleaved: for every size and round,
# simshear 1 thread, LAMMPS 1 rank, simshear 2 threads, LAMMPS 2 ranks, one after the other, so that
# both see the same machine (its speed drifts by up to 1.5x over minutes on shared 2-core machines).
# One JSON line per run on stdout (simshear: scripts/bench_core.py --json; LAMMPS: bench_lammps.py).
#   scripts/peers/side_by_side.sh [ROUNDS] [SCENE] > runs.jsonl
#   python3 scripts/peers/side_by_side_table.py runs.jsonl
# SCENE: device (default: simshear's wall scene beside lammps_shear2d.in's periodic shear, each with its
# own packing), periodic (both codes on bench_core.py's periodic packing, lammps_periodic2d.in, simple
# shear at 1 /s at FIXED height in both: LAMMPS has no counterpart of simshear's height servo; one timed run
# each, so that both codes reach the same strain and state), or both.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
ROUNDS=${1:-3}
SCENE=${2:-device}
case "$SCENE" in
  device) PAIRS=("device 467 467" "device 5000 5137" "device 50000 49969") ;;
  periodic) PAIRS=("periodic 467 467" "periodic 5000 5000" "periodic 50000 50000" "periodic 200000 200000") ;;
  both) PAIRS=("device 467 467" "device 5000 5137" "device 50000 49969"
               "periodic 467 467" "periodic 5000 5000" "periodic 50000 50000" "periodic 200000 200000") ;;
  *) echo "SCENE must be device, periodic or both" >&2; exit 2 ;;
esac
for round in $(seq "$ROUNDS"); do
  for pair in "${PAIRS[@]}"; do
    set -- $pair
    for t in 1 2; do
      if [ "$1" = periodic ]; then
        $PY scripts/bench_core.py --scene periodic --fixed-height --n "$2" --threads "$t" --repeats 1 --json \
          | sed "s/^{/{\"engine\": \"simshear\", \"round\": $round, /"
        $PY scripts/peers/bench_lammps.py --scene periodic --python "$PY" --sizes "$3" --ranks "$t" --repeats 1 \
          2>/dev/null | grep '^{' | sed "s/^{/{\"round\": $round, /"
      else
        $PY scripts/bench_core.py --scene walls --n "$2" --threads "$t" --json \
          | sed "s/^{/{\"engine\": \"simshear\", \"round\": $round, /"
        $PY scripts/peers/bench_lammps.py --sizes "$3" --ranks "$t" --repeats 1 2>/dev/null \
          | grep '^{' | sed "s/^{/{\"round\": $round, /"
      fi
    done
  done
done
