#!/bin/bash
# Submits an N-shard study as a Slurm job array plus a merge job that runs once every shard has
# succeeded (and is cancelled by Slurm if one fails: --kill-on-invalid-dep=yes), or re-submits
# only the missing shards of such a study plus a new merge:
#   deploy/slurm/submit.sh [OPTIONS] SHARDS SWEEP-ARGS…
#   deploy/slurm/submit.sh [OPTIONS] --resume OUT_DIR
# e.g. deploy/slurm/submit.sh --out kbd-grid 64 --vary kbd=0:200:401 --vary kp1=10:60:51
# Result: OUT_DIR/study.jsonl (run lines in index order, then the summary), byte for byte what
# the unsharded `active-damping sweep SWEEP-ARGS…` prints.
#
# OPTIONS (each also read from the environment; a flag wins):
#   --out DIR         OUT_DIR   the study's own directory (default: ad-study-DATE-TIME); it must
#                               be new or empty, so an old study.jsonl can never pass for this
#                               study's result. It holds the study's arguments, the job ids,
#                               the shards, the logs (logs/) and at last study.jsonl.
#   --cpus N          AD_CPUS   CPUs per shard (default: 4, or fewer if the largest node has fewer)
#   --mem SIZE        AD_MEM    memory per shard (default: 2G, or the largest node's if smaller)
#   --time T          AD_TIME   time limit per shard (default: 02:00:00)
#   --merge-time T    AD_MERGE_TIME  time limit of the merge (default: 00:30:00)
#   --partition P     AD_PARTITION   partition for every job (default: the cluster's default)
#   AD_BIN: the binary (default: active-damping on the nodes' PATH; a path is made absolute).
# Every path is quoted: an OUT_DIR with spaces works.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
usage() {
    sed -n '5,6p' "$0" | sed 's/^# *//' >&2
    exit 2
}

OUT_DIR="${OUT_DIR:-}"
CPUS="${AD_CPUS:-}"
MEM="${AD_MEM:-}"
TIME="${AD_TIME:-02:00:00}"
MERGE_TIME="${AD_MERGE_TIME:-00:30:00}"
PARTITION="${AD_PARTITION:-}"
RESUME=""
while [ $# -gt 0 ]; do
    case "$1" in
        --out) OUT_DIR="${2:?--out needs a directory}"; shift 2 ;;
        --cpus) CPUS="${2:?--cpus needs a count}"; shift 2 ;;
        --mem) MEM="${2:?--mem needs a size}"; shift 2 ;;
        --time) TIME="${2:?--time needs a limit}"; shift 2 ;;
        --merge-time) MERGE_TIME="${2:?--merge-time needs a limit}"; shift 2 ;;
        --partition) PARTITION="${2:?--partition needs a name}"; shift 2 ;;
        --resume) RESUME="${2:?--resume needs the study directory}"; shift 2 ;;
        -h | --help) usage ;;
        --) shift; break ;;
        *) break ;;
    esac
done

part_args=()
[ -n "$PARTITION" ] && part_args=(--partition="$PARTITION")

# The largest node's CPUs and memory [MB], so the defaults never ask for more than any node has
# (a request above every node pends forever or is refused).
largest() {
    sinfo -h -N "${part_args[@]}" -o "$1" 2>/dev/null | tr -dc '0-9\n' | sort -n | tail -n 1
}
if [ -z "$CPUS" ]; then
    CPUS=4
    most="$(largest %c)"
    [ -n "$most" ] && [ "$most" -gt 0 ] && [ "$most" -lt "$CPUS" ] && CPUS="$most"
fi
if [ -z "$MEM" ]; then
    MEM=2048M
    most="$(largest %m)"
    [ -n "$most" ] && [ "$most" -gt 0 ] && [ "$most" -lt 2048 ] && MEM="${most}M"
fi

if [ -n "$RESUME" ]; then
    [ $# -eq 0 ] || { echo "--resume takes no study arguments (they are in $RESUME)" >&2; exit 2; }
    OUT_DIR="$RESUME"
    [ -f "$OUT_DIR/study.shards" ] || { echo "$OUT_DIR: not a study directory of submit.sh" >&2; exit 2; }
    OUT_DIR="$(cd "$OUT_DIR" && pwd)"
    N="$(cat "$OUT_DIR/study.shards")"
    mapfile -d '' args < "$OUT_DIR/study.args"
    BIN="${AD_BIN:-$(cat "$OUT_DIR/study.bin")}"
    # Re-submitting a shard that is still queued or running would run it twice.
    if [ -f "$OUT_DIR/jobs" ]; then
        queued="$(squeue -h -o '%F' 2>/dev/null | sort -u)"
        while read -r _ id _; do
            if grep -qx "$id" <<< "$queued"; then
                echo "job $id of this study is still queued or running: wait, or scancel $id, then resume" >&2
                exit 1
            fi
        done < "$OUT_DIR/jobs"
    fi
    if [ -f "$OUT_DIR/study.jsonl" ]; then
        echo "$OUT_DIR/study.jsonl is complete; nothing to resume"
        exit 0
    fi
    rm -f "$OUT_DIR"/*.part
    missing=()
    for ((i = 0; i < N; i++)); do
        [ -f "$OUT_DIR/shard-$i.jsonl" ] || missing+=("$i")
    done
else
    N="${1:?usage: $0 [OPTIONS] SHARDS SWEEP-ARGS… (or --resume OUT_DIR)}"
    shift
    [[ "$N" =~ ^[1-9][0-9]*$ ]] || { echo "SHARDS must be a positive count, not '$N'" >&2; exit 2; }
    args=("$@")
    OUT_DIR="${OUT_DIR:-ad-study-$(date +%Y%m%d-%H%M%S)}"
    if [ -e "$OUT_DIR" ] && [ -n "$(ls -A "$OUT_DIR")" ]; then
        echo "$OUT_DIR is not empty: give each study its own directory (or --resume $OUT_DIR)" >&2
        exit 2
    fi
    mkdir -p "$OUT_DIR"
    OUT_DIR="$(cd "$OUT_DIR" && pwd)"
    BIN="${AD_BIN:-active-damping}"
    case "$BIN" in */*) BIN="$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")" ;; esac
    printf '%s\0' "${args[@]}" > "$OUT_DIR/study.args"
    printf '%s' "$BIN" > "$OUT_DIR/study.bin"
    echo "$N" > "$OUT_DIR/study.shards"
    missing=()
    for ((i = 0; i < N; i++)); do missing+=("$i"); done
fi
mkdir -p "$OUT_DIR/logs"

# Slurm expands % in --output; %% is a literal one.
logs="${OUT_DIR//%/%%}/logs"
indices="$(IFS=,; echo "${missing[*]}")"
export OUT_DIR AD_BIN="$BIN" SHARDS="$N"
if [ "${#missing[@]}" -gt 0 ]; then
    array=$(sbatch --parsable --export=ALL "${part_args[@]}" --array="$indices" \
        --cpus-per-task="$CPUS" --mem="$MEM" --time="$TIME" \
        --output="$logs/shard-%a-job-%A.log" "$here/sweep.sbatch" "${args[@]}")
    array="${array%%;*}"
    echo "array $array $indices" >> "$OUT_DIR/jobs"
    dependency=(--dependency="afterok:$array" --kill-on-invalid-dep=yes)
else
    dependency=()
fi
merge=$(sbatch --parsable --export=ALL "${part_args[@]}" "${dependency[@]}" \
    --cpus-per-task=1 --mem="$MEM" --time="$MERGE_TIME" \
    --output="$logs/merge-job-%j.log" "$here/merge.sbatch")
merge="${merge%%;*}"
echo "merge $merge" >> "$OUT_DIR/jobs"
echo "shards [$indices] of $N: array job ${array:-none}; merge job $merge after it; result in $OUT_DIR/study.jsonl"
