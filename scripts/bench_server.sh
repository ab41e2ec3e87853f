#!/usr/bin/env bash
# Server benchmark of docs/performance.md ("Server"), measured side by side in one run on loopback:
#   batching      lit-server with dynamic batching (max_batch_size 32, max_queue_delay 100 us)
#   one_at_a_time lit-server with max_batch_size 1 (openpi's design)
#   engine        the engine alone in-process, batch size = concurrency
#   raw_dds       the DDS round trip of the same payload (lit-echo answers without computing)
# at closed-loop concurrency 1, 4, 16, 32 with the small model and the example images. The four run
# back to back at each concurrency, so they see the same machine load.
#   scripts/bench_server.sh [build dir] [vendor] [seconds per step]
set -euo pipefail
# one engine thread unless told otherwise: on a shared 2-core machine OpenMP's spinning barriers collapse
# under other load (batch-1 latency went from 11 ms to 2.7 s); server and engine-alone run the same way
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
build=${1:-build-dds}
vendor=${2:-fastdds}
secs=${3:-5}
base=$((200 + RANDOM % 20))  # away from the tests' domains (120-132, 190)
out=$(mktemp -d /tmp/lit_bench.XXXX)
mkdir -p "$out/repo"
"$build/models/lit-ckpt" init --config configs/models/small.yaml --out "$out/repo/small.safetensors" --seed 1 > /dev/null
pids=()
cleanup() { for p in "${pids[@]}"; do kill -TERM "$p" 2> /dev/null || true; done; }
trap cleanup EXIT

serve() {  # serve <domain> <extra lit-server flags...>
  local domain=$1; shift
  "$build/server/lit-server" --config configs/server.yaml --http-port 0 --vendor "$vendor" --domain "$domain" --repository "$out/repo" \
    --log-level warn "$@" & pids+=($!)
}
serve "$base" --max-batch-size 32 --max-queue-delay-us 100
serve $((base + 1)) --max-batch-size 1 --max-queue-delay-us 0
"$build/client/lit-echo" --vendor "$vendor" --domain $((base + 2)) > /dev/null & pids+=($!)

for c in 1 4 16 32; do
  common=(--concurrency "$c" --duration-s "$secs" --warmup-s 1 --max-requests 20000)
  net=(--vendor "$vendor" --timeout-ms 10000)
  "$build/client/lit-load" "${net[@]}" --domain "$base" "${common[@]}" --label batching --json "$out/batching_$c.json"
  "$build/client/lit-load" "${net[@]}" --domain $((base + 1)) "${common[@]}" --label one_at_a_time --json "$out/one_at_a_time_$c.json"
  "$build/client/lit-load" --engine "$out/repo/small.safetensors" "${common[@]}" --label engine --json "$out/engine_$c.json"
  "$build/client/lit-load" "${net[@]}" --domain $((base + 2)) "${common[@]}" --label raw_dds --json "$out/raw_dds_$c.json"
done | grep -v "^mode"

python3 - "$out" "$vendor" <<'PY'
import glob, json, os, sys
d, vendor = sys.argv[1], sys.argv[2]
runs = {}
for f in glob.glob(f"{d}/*_*.json"):
    for r in json.load(open(f)):
        runs.setdefault(r["label"], {})[int(r["load"])] = r
b, o, e, r = (runs[k] for k in ["batching", "one_at_a_time", "engine", "raw_dds"])
print(f"\nvendor {vendor}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, results in {d}\n")
print("| concurrency | batching p50 / p99 ms | batching req/s | mean batch | max_batch_size=1 p50 / p99 ms | max_batch_size=1 req/s | engine alone p50 ms | engine alone req/s | raw DDS p50 / p99 ms |")
print("|---|---|---|---|---|---|---|---|---|")
for c in sorted(b):
    print(f"| {c} | {b[c]['p50_ms']:.1f} / {b[c]['p99_ms']:.1f} | {b[c]['throughput_rps']:.1f} | {b[c]['mean_batch_size']:.1f} | "
          f"{o[c]['p50_ms']:.1f} / {o[c]['p99_ms']:.1f} | {o[c]['throughput_rps']:.1f} | {e[c]['p50_ms']:.1f} | "
          f"{e[c]['throughput_rps']:.1f} | {r[c]['p50_ms']:.3f} / {r[c]['p99_ms']:.3f} |")
top = max(b)
print(f"\nconcurrency {top}: batching / one at a time = {b[top]['throughput_rps'] / o[top]['throughput_rps']:.2f}x throughput; "
      f"batching / engine alone = {100 * b[top]['throughput_rps'] / e[top]['throughput_rps']:.0f}%")
added = b[1]["outside_engine_p50_ms"] - r[1]["p50_ms"]
print(f"concurrency 1: p50 of (latency - the request's engine time in the server) = {b[1]['outside_engine_p50_ms']:.3f} ms; "
      f"minus the raw round trip p50 {r[1]['p50_ms']:.3f} ms = {added:.3f} ms added by the server "
      f"(engine alone p50 {e[1]['p50_ms']:.2f} ms, server p50 {b[1]['p50_ms']:.2f} ms)")
non_ok = {k: sum(sum(v for s, v in x["status"].items() if s != "OK") for x in runs[k].values()) for k in runs}
print(f"non-OK replies: {non_ok}")
PY
