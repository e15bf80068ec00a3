#!/bin/bash
# One shard of an active-damping study per Slurm array task. Submit with deploy/slurm/submit.sh
# (which sizes the tasks to the nodes, records the study for --resume and queues the merge); by
# hand, every resource given on the command line (it overrides the #SBATCH lines):
#   SHARDS=64 OUT_DIR=mc sbatch --array=0-63 --cpus-per-task=4 --mem=2G \
#       deploy/slurm/sweep.sbatch --monte-carlo 100000 --spread mhat=0.3 --seed 1
# Every task runs `active-damping sweep ARGS --shard I/N` with I = the array index and N =
# $SHARDS (default: the array size), and writes $OUT_DIR/shard-I.jsonl, renamed into place only
# when complete. No CPU or memory request here: a fixed one would pend on a smaller node.
#SBATCH --job-name=ad-sweep
#SBATCH --time=02:00:00
#SBATCH --output=ad-sweep-%A_%a.log
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?run as an array job: sbatch --array=0-(N-1) $0 SWEEP-ARGS}"
N="${SHARDS:-$SLURM_ARRAY_TASK_COUNT}"
OUT_DIR="${OUT_DIR:-shards}"
BIN="${AD_BIN:-active-damping}"
mkdir -p "$OUT_DIR"
# One rayon worker per allocated CPU (rayon reads RAYON_NUM_THREADS).
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
part="$OUT_DIR/shard-$SLURM_ARRAY_TASK_ID.jsonl.part"
"$BIN" sweep "$@" --shard "$SLURM_ARRAY_TASK_ID/$N" > "$part"
mv "$part" "$OUT_DIR/shard-$SLURM_ARRAY_TASK_ID.jsonl"
