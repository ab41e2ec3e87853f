#!/usr/bin/env bash
# Engine threads, idle and loaded (docs/performance.md, "Threads"): the shipped policy in process
# (lit-load --engine, batch 1 and 8) with 1 thread, 2 threads and `auto`, first on the machine as it is, then
# with every core kept busy by another process (one `yes` per core), back to back so both see the same machine.
#   scripts/bench_threads.sh [build dir] [seconds per step] [checkpoint]
set -euo pipefail
build=${1:-build}
secs=${2:-5}
ckpt=${3:-models/default.safetensors}
unset OMP_NUM_THREADS  # it would fix the count for every setting
out=$(mktemp -d /tmp/lit_threads.XXXX)
hogs=()
cleanup() { for p in "${hogs[@]}"; do kill "$p" 2> /dev/null || true; done; }
trap cleanup EXIT
printf '%-7s %-8s %-7s %10s %10s %s\n' load threads batch p50_ms p99_ms chosen
for load in idle loaded; do
  if [ "$load" = loaded ]; then
    for _ in $(seq "$(nproc)"); do yes > /dev/null & hogs+=($!); done
    sleep 1
  fi
  for t in 1 2 auto; do
    "$build/client/lit-load" --engine "$ckpt" --threads "$t" --concurrency 1,8 --duration-s "$secs" --warmup-s 1 \
      --json "$out/$load-$t.json" > "$out/$load-$t.txt"
    chosen=$(grep -m1 "engine threads" "$out/$load-$t.txt" | sed 's/^engine threads: //')
    for b in 1 8; do
      line=$(grep -E "^engine +$b " "$out/$load-$t.txt")
      printf '%-7s %-8s %-7s %10s %10s %s\n' "$load" "$t" "$b" "$(echo "$line" | awk '{print $4}')" \
        "$(echo "$line" | awk '{print $7}')" "$chosen"
    done
  done
done
echo "raw output: $out"
