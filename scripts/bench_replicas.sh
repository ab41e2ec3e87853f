#!/usr/bin/env bash
# Replicas, measured (docs/serving.md, "Replicas"): one vs two lit-server replicas on one DDS domain at a fixed
# open-loop rate from one lit-load (its client spreads requests over every live server), then failover: two
# replicas under the same load, one SIGKILLed after 4 s; 1-second windows show when traffic is all on the
# survivor, and the counts by status and by server say what was lost and who answered.
#   scripts/bench_replicas.sh [build dir] [rate req/s] [checkpoint]
set -euo pipefail
build=${1:-build}
rate=${2:-100}
ckpt=${3:-models/default.safetensors}
domain=$((150 + RANDOM % 20))
out=$(mktemp -d /tmp/lit_replicas.XXXX)
mkdir -p "$out/repo"
cp "$ckpt" "$out/repo/default.safetensors"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -TERM "$p" 2> /dev/null || true; done; }
trap cleanup EXIT
replica() {  # replica <id>
  OMP_NUM_THREADS=1 "$build/server/lit-server" --config configs/server.yaml --http-port 0 --domain "$domain" \
    --repository "$out/repo" --server-id "$1" --log-level warn > "$out/$1.log" 2>&1 &
  pids+=($!)
}
load() {  # load <label> <lit-load args...>
  local label=$1; shift
  "$build/client/lit-load" --domain "$domain" --timeout-ms 2000 --json "$out/$label.json" "$@" > "$out/$label.txt"
  echo "== $label"; cat "$out/$label.txt"
}
replica a
sleep 2
load one_replica --rate "$rate" --duration-s 10
replica b
sleep 3
load two_replicas --rate "$rate" --duration-s 10
# failover: twelve 1 s windows, replica a killed 4 s in
rates=$(printf "$rate,%.0s" $(seq 12)); rates=${rates%,}
"$build/client/lit-load" --domain "$domain" --timeout-ms 2000 --warmup-s 0 --rate "$rates" --duration-s 1 \
  --json "$out/failover.json" > "$out/failover.txt" &
loader=$!
sleep 4
kill -KILL "${pids[0]}"
killed=$(date +%s.%N)
wait "$loader" || true
echo "== failover: replica a SIGKILLed at unix $killed"; cat "$out/failover.txt"
# per window: seconds from the kill, who answered, what was lost
python3 - "$out/failover.json" "$killed" <<'PY' || true
import json, sys
killed = float(sys.argv[2])
for s in json.load(open(sys.argv[1])):
    lost = {k: v for k, v in s["status"].items() if v and k != "OK"}
    print(f"{s['start_unix_s'] - killed:+6.2f} s  {s['seconds']:.2f} s  servers {s['servers']}  lost {lost}  no reply {s['no_reply']}")
PY
fastdds shm clean > /dev/null 2>&1 || true
echo "raw output: $out"
