#!/bin/bash
# Submits an N-shard study as a Slurm job array and a merge job that runs when every shard
# succeeded:  deploy/slurm/submit.sh 64 --vary kbd=0:200:401 --vary kp1=10:60:51 --duration 30
# Result: $OUT_DIR/study.jsonl (run lines in index order, then the summary), byte for byte what
# the unsharded `active-damping sweep …` would print.
set -euo pipefail
N="${1:?usage: $0 SHARDS SWEEP-ARGS…}"
shift
OUT_DIR="${OUT_DIR:-shards}"
BIN="${AD_BIN:-active-damping}"
here="$(cd "$(dirname "$0")" && pwd)"
array=$(SHARDS="$N" OUT_DIR="$OUT_DIR" sbatch --parsable --export=ALL --array="0-$((N - 1))" \
    "$here/sweep.sbatch" "$@")
sbatch --parsable --dependency="afterok:$array" --job-name=ad-merge --time=00:30:00 \
    --output=ad-merge-%j.log \
    --wrap "$BIN merge $OUT_DIR/shard-*.jsonl > $OUT_DIR/study.jsonl.part && mv $OUT_DIR/study.jsonl.part $OUT_DIR/study.jsonl"
echo "array job $array; merge queued after it; result in $OUT_DIR/study.jsonl"
