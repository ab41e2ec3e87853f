#!/usr/bin/env bash
# Demonstrations for every task, one lit-sim process per task, two at a time (separate processes share nothing of
# Mesa), 64x64 cameras; a task's file counts once it is marked done, so a second run collects only what is missing.
#   scripts/collect_all.sh OUT SEED [lit-sim collect flags, e.g. --demos 50 or --takeover CKPT]   (BIN: build dir)
#   DEMOS_FROM=FILE   each task's --demos from FILE, one "task count" line per task (a takeover round focused on
#                     the tasks that fail); the flags then must not name --demos
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1 seed=$2
shift 2
export BIN_DIR=${BIN:-build} DEMOS_FROM=${DEMOS_FROM:-}
collect_task() {  # OUT SEED TASK [collect flags]
  [ -f "$1/$3.done" ] && return 0
  local demos=()
  if [ -n "$DEMOS_FROM" ]; then
    demos=(--demos "$(awk -v t="$3" '$1 == t {print $2}' "$DEMOS_FROM")")
    [ -n "${demos[1]}" ] || { echo "$DEMOS_FROM names no count for $3" > "$1/$3.log"; return 1; }
  fi
  OMP_NUM_THREADS=1 "$BIN_DIR/sim/lit-sim" collect --task "$3" --size 64 --jobs 1 --seed "$2" --out "$1" "${demos[@]}" \
    "${@:4}" > "$1/$3.log" 2>&1 && touch "$1/$3.done"
}
export -f collect_task
mkdir -p "$out"
"$BIN_DIR/sim/lit-sim" tasks --suite all | xargs -P 2 -I{} bash -c 'collect_task "$@"' _ "$out" "$seed" {} "$@"
for t in $("$BIN_DIR/sim/lit-sim" tasks --suite all); do
  [ -f "$out/$t.done" ] || { echo "collecting $t failed: $out/$t.log"; exit 1; }
done
