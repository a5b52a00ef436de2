#!/bin/bash
# A simshear sweep as a SLURM job array: one array task per run, each a pure function of its config.
#
#   N=$(simshear sweep configs/oda_dense.yaml --seeds 16 -o out/dense --count)
#   sbatch --array=0-$((N - 1)) scripts/cluster/sweep.sbatch configs/oda_dense.yaml --seeds 16 -o out/dense
#   # when the array is done (or after a resubmission of the tasks that did not finish):
#   simshear sweep configs/oda_dense.yaml --seeds 16 -o out/dense --collect    # writes out/dense/runs.csv
#   simshear analyze out/dense
#
# The arguments after the script are those of `simshear sweep` (base config, --grid, --seeds or
# --replicas, --set, -o DIR) and must be the same for every task and for --collect, so that every task
# plans the same sweep; the output directory must be on a file system that all nodes share. A task that
# is killed (time limit, preemption) leaves its run interrupted or running; resubmitting the array (or
# only its index) resumes it from its checkpoint, and a complete run is never redone.
#SBATCH --job-name=simshear-sweep
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=00:30:00
#SBATCH --output=simshear-sweep-%A_%a.out
#SBATCH --requeue
set -euo pipefail
export NUMBA_NUM_THREADS=1   # one numba thread per run (the sweep sets numerics.threads=1 too)
exec simshear sweep "$@" --index "${SLURM_ARRAY_TASK_ID:?run this script with sbatch --array}"
