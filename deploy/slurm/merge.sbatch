#!/bin/bash
# Joins the N shards of the study in $OUT_DIR (N = $SHARDS, or OUT_DIR/study.shards) into
# $OUT_DIR/study.jsonl: exactly the unsharded output. Queued by deploy/slurm/submit.sh after the
# shards' array (afterok, cancelled if a shard fails). Each shard is named, not globbed, so a
# missing one is an error, and `merge` refuses shards of different studies or repeated runs;
# study.jsonl appears (renamed into place) only when the merge succeeded.
#SBATCH --job-name=ad-merge
#SBATCH --time=00:30:00
#SBATCH --output=ad-merge-%j.log
set -euo pipefail
: "${OUT_DIR:?set OUT_DIR to the study directory}"
N="${SHARDS:-$(cat "$OUT_DIR/study.shards")}"
BIN="${AD_BIN:-active-damping}"
shards=()
for ((i = 0; i < N; i++)); do shards+=("$OUT_DIR/shard-$i.jsonl"); done
"$BIN" merge "${shards[@]}" > "$OUT_DIR/study.jsonl.part"
mv "$OUT_DIR/study.jsonl.part" "$OUT_DIR/study.jsonl"
