#!/usr/bin/env bash
# openpi's WebSocket protocol against DDS, one lit-server answering both (docs/performance.md, "openpi clients"):
#   dds      lit-load over DDS (one client, N requests in flight)
#   openpi   lit-load --openpi (N WebSocket connections, one request each in flight, as openpi robots)
# at closed-loop concurrency 1 and 32 with the small model and the example images (raw RGB over WebSocket,
# PNG over DDS, as each protocol's clients send them), back to back at each concurrency.
#   scripts/bench_openpi.sh [build dir] [seconds per step]
set -euo pipefail
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
build=${1:-build}
secs=${2:-5}
domain=$((220 + RANDOM % 10))
port=$((18000 + RANDOM % 1000))
out=$(mktemp -d /tmp/lit_bench_openpi.XXXX)
mkdir -p "$out/repo"
"$build/models/lit-ckpt" init --config configs/models/small.yaml --out "$out/repo/small.safetensors" --seed 1 > /dev/null
"$build/server/lit-server" --config configs/server.yaml --http-port 0 --domain "$domain" --repository "$out/repo" \
  --websocket-port "$port" --max-batch-size 32 --log-level warn &
server=$!
trap 'kill -TERM $server 2> /dev/null || true' EXIT
sleep 2

for c in 1 32; do
  common=(--concurrency "$c" --duration-s "$secs" --warmup-s 1 --max-requests 20000 --timeout-ms 10000)
  "$build/client/lit-load" --domain "$domain" "${common[@]}" --label dds --json "$out/dds_$c.json"
  "$build/client/lit-load" --openpi "ws://127.0.0.1:$port" "${common[@]}" --label openpi --json "$out/openpi_$c.json"
done | grep -v "^mode"

python3 - "$out" <<'PY'
import glob, json, os, sys
d = sys.argv[1]
runs = {}
for f in glob.glob(f"{d}/*_*.json"):
    for r in json.load(open(f)):
        runs.setdefault(r["label"], {})[int(r["load"])] = r
print(f"\nOMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, results in {d}\n")
print("| concurrency | DDS p50 / p99 ms | DDS req/s | DDS mean batch | WebSocket p50 / p99 ms | WebSocket req/s | WebSocket mean batch |")
print("|---|---|---|---|---|---|---|")
for c in sorted(runs["dds"]):
    a, b = runs["dds"][c], runs["openpi"][c]
    print(f"| {c} | {a['p50_ms']:.2f} / {a['p99_ms']:.2f} | {a['throughput_rps']:.1f} | {a['mean_batch_size']:.1f} | "
          f"{b['p50_ms']:.2f} / {b['p99_ms']:.2f} | {b['throughput_rps']:.1f} | {b['mean_batch_size']:.1f} |")
PY
