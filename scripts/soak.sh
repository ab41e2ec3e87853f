#!/usr/bin/env bash
# Soak test (docs/reliability.md): lit-server on loopback under a steady open-loop load for a long time, in
# fixed windows. Per window: the server's peak resident memory (VmRSS), p50/p99, throughput, counts by status
# and requests no reply came for. Pass when, after the warm-up windows,
#   - RSS grows by at most MAX_RSS_GROWTH_MIB (peak of the later windows - the first window's),
#   - p99 of the last windows <= MAX_P99_FACTOR x p99 of the first ones (+ P99_SLACK_MS): the median of the
#     per-window p99 over the first and the last third (at least 2 windows each), so one noisy window on a
#     shared machine does not decide,
#   - every request is answered, and answered OK (the rate is below capacity: BUSY or timeouts are failures),
#   - with SWAP_EVERY_S: every hot swap was picked up by the server (the checkpoint served from a watched
#     repository is replaced, atomically, by the other of CHECKPOINT and SWAP_WITH every SWAP_EVERY_S seconds),
#   - with CHURN_CLIENTS: every request of the clients that come and go was answered OK (CHURN_CLIENTS lit-load
#     processes at CHURN_RATE req/s each, each staying 5-20 s, leaving for 1-5 s, joining again, until the end).
#   SOAK_SECONDS=600 bash scripts/soak.sh build              # 20 windows of 30 s at 100 req/s
#   SOAK_SECONDS=60 WINDOW_S=6 bash scripts/soak.sh build    # CI-sized: 10 windows, about 65 s
#   SOAK_SECONDS=1800 WINDOW_S=60 SWAP_EVERY_S=60 CHURN_CLIENTS=3 bash scripts/soak.sh build   # 30 minutes, swaps, churn
# Per window also the machine's peak load average (load1_max), the server's CPU ms per request, the host's busy
# share of all cores and the steal share (CPU taken by the hypervisor), to tell p99 spikes caused by other work apart.
# Writes $OUT/soak.csv, $OUT/soak.json (windows and verdict), lit-load's table and lit-server's log; exits 1 on fail.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
SOAK_SECONDS=${SOAK_SECONDS:-600}
WINDOW_S=${WINDOW_S:-30}
WARMUP_WINDOWS=${WARMUP_WINDOWS:-1}
RATE=${RATE:-100}  # requests/s; well below what models/default.safetensors does on one core (~3.5 ms a request)
CHECKPOINT=${CHECKPOINT:-models/default.safetensors}
VENDOR=${VENDOR:-fastdds}
CLIENT_VENDOR=${CLIENT_VENDOR:-cyclone}
DOMAIN=${DOMAIN:-170}  # away from the tests' domains
MAX_RSS_GROWTH_MIB=${MAX_RSS_GROWTH_MIB:-16}
SWAP_EVERY_S=${SWAP_EVERY_S:-0}  # 0: no swaps
SWAP_WITH=${SWAP_WITH:-models/candidates/default_six_legs.safetensors}
CHURN_CLIENTS=${CHURN_CLIENTS:-0}
CHURN_RATE=${CHURN_RATE:-5}
MAX_P99_FACTOR=${MAX_P99_FACTOR:-2}
P99_SLACK_MS=${P99_SLACK_MS:-5}
OUT=${OUT:-$(mktemp -d /tmp/lit_soak.XXXX)}
# one engine thread: OpenMP's spinning collapses the engine when the cores are shared
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}

windows=$((SOAK_SECONDS / WINDOW_S))
if ((windows < WARMUP_WINDOWS + 2)); then
  echo "soak: need at least $((WARMUP_WINDOWS + 2)) windows of $WINDOW_S s" >&2
  exit 2
fi
mkdir -p "$OUT"
# the model is served from a watched repository: soak.safetensors, replaced by the swapper below
mkdir -p "$OUT/repo"
cp "$CHECKPOINT" "$OUT/repo/soak.safetensors"
"$build/server/lit-server" --vendor "$VENDOR" --domain "$DOMAIN" --fastdds-profiles configs/qos/fastdds_loopback.xml \
  --cyclone-config configs/qos/cyclone_loopback.xml --repository "$OUT/repo" --watch --http-port 0 \
  > "$OUT/server.log" 2>&1 &
server=$!
sampler="" swapper="" churners=()
cleanup() {
  [[ -n $sampler ]] && kill "$sampler" 2> /dev/null || true
  [[ -n $swapper ]] && kill "$swapper" 2> /dev/null || true
  for c in "${churners[@]}"; do kill "$c" 2> /dev/null || true; done
  kill -TERM "$server" 2> /dev/null || true
  wait "$server" 2> /dev/null || true
}
trap cleanup EXIT

# once a second, stamped, for as long as the server lives: its VmRSS (KiB), the load average, the server's CPU
# time (utime + stime ticks) and the host's busy, total and steal ticks (/proc/stat), to tell a server doing
# more work per request from one starved by other work (inside this machine or, steal, on its host)
(while [[ -r /proc/$server/status ]]; do
  echo "$(date +%s.%N) $(awk '/^VmRSS:/ {print $2}' "/proc/$server/status") $(cut -d' ' -f1 /proc/loadavg)" \
    "$(awk '{print $14 + $15}' "/proc/$server/stat")" \
    "$(awk '/^cpu / {print $2 + $3 + $4 + $7 + $8 + $9, $2 + $3 + $4 + $5 + $6 + $7 + $8 + $9, $9}' /proc/stat)"
  sleep 1
done) > "$OUT/rss.txt" 2> /dev/null &
sampler=$!

# every SWAP_EVERY_S: the other checkpoint copied next to the served one, then moved over it (atomic: the watch
# never reads a half-written file); each swap stamped in swaps.txt
if ((SWAP_EVERY_S > 0)); then
  (next=$SWAP_WITH other=$CHECKPOINT
   while sleep "$SWAP_EVERY_S"; do
     cp "$next" "$OUT/repo/.soak.tmp" && mv -f "$OUT/repo/.soak.tmp" "$OUT/repo/soak.safetensors"
     echo "$(date +%s.%N) $next" >> "$OUT/swaps.txt"
     t=$next next=$other other=$t
   done) &
  swapper=$!
fi
# clients that come and go: each a loop of lit-load processes staying 5-20 s, then away for 1-5 s
for c in $(seq "$CHURN_CLIENTS"); do
  (k=0
   while true; do
     k=$((k + 1))
     "$build/client/lit-load" --vendor "$CLIENT_VENDOR" --domain "$DOMAIN" --rate "$CHURN_RATE" \
       --duration-s $((5 + RANDOM % 16)) --warmup-s 0 --timeout-ms 5000 --wait-ms 30000 \
       --json "$OUT/churn_${c}_$k.json" > /dev/null 2>&1 || true
     sleep $((1 + RANDOM % 5))
   done) &
  churners+=($!)
done

echo "soak: $windows windows of $WINDOW_S s at $RATE req/s, $CHECKPOINT on $VENDOR (client $CLIENT_VENDOR)," \
  "swap every ${SWAP_EVERY_S}s, $CHURN_CLIENTS churning clients, results in $OUT"
rates=$(for _ in $(seq "$windows"); do printf '%s,' "$RATE"; done)
rates=${rates%,}
"$build/client/lit-load" --vendor "$CLIENT_VENDOR" --domain "$DOMAIN" --rate "$rates" --duration-s "$WINDOW_S" \
  --warmup-s 0 --timeout-ms 5000 --wait-ms 30000 --label soak --json "$OUT/windows.json" > "$OUT/load.txt"
# the churners stop joining; the ones under way finish their run (a killed lit-load writes no JSON)
for c in "${churners[@]}"; do kill "$c" 2> /dev/null || true; done
churners=()
wait_s=0
while pgrep -f "lit-load .*--json $OUT/churn_" > /dev/null && ((wait_s < 40)); do sleep 1; wait_s=$((wait_s + 1)); done
[[ -n $swapper ]] && kill "$swapper" 2> /dev/null || true
swapper=""

python3 - "$OUT" "$WARMUP_WINDOWS" "$MAX_RSS_GROWTH_MIB" "$MAX_P99_FACTOR" "$P99_SLACK_MS" "$RATE" << 'PY'
import glob, json, os, sys
out, warmup, max_growth, factor, slack, rate = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
steps = json.load(open(f"{out}/windows.json"))
samples = [[float(x) for x in line.split()] for line in open(f"{out}/rss.txt") if len(line.split()) == 7]
rss = [(x[0], x[1] / 1024, x[2]) for x in samples]
tick_ms = 1000 / os.sysconf("SC_CLK_TCK")
def deltas(start, end):
    # server CPU ms per request, host busy share (all cores) and steal share over [start, end]
    inside = [x for x in samples if start <= x[0] <= end]
    if len(inside) < 2: return None, None, None
    a, b = inside[0], inside[-1]
    total = b[5] - a[5]
    return (b[3] - a[3]) * tick_ms, (b[4] - a[4]) / total if total else None, (b[6] - a[6]) / total if total else None
rows = []
for i, s in enumerate(steps):
    start, end = s["start_unix_s"], s["start_unix_s"] + s["seconds"]
    inside = [(m, l) for t, m, l in rss if start <= t <= end]
    cpu_ms, host_busy, steal = deltas(start, end)
    # load1: the machine's, so p99 spikes from other work on a shared machine can be told apart
    rows.append({"window": i, "start_unix_s": round(start, 3), "rss_mib": round(max(m for m, _ in inside), 1) if inside else None,
                 "load1_max": max(l for _, l in inside) if inside else None,
                 "server_cpu_ms_per_request": round(cpu_ms / s["requests"], 3) if cpu_ms is not None and s["requests"] else None,
                 "host_busy": round(host_busy, 3) if host_busy is not None else None,
                 "steal": round(steal, 3) if steal is not None else None,
                 "p50_ms": round(s["p50_ms"], 3), "p99_ms": round(s["p99_ms"], 3),
                 "throughput_rps": round(s["throughput_rps"], 2), "requests": s["requests"],
                 "no_reply": s["no_reply"], **{k: v for k, v in s["status"].items()}})
codes = list(steps[0]["status"].keys())
with open(f"{out}/soak.csv", "w") as f:
    cols = ["window", "start_unix_s", "rss_mib", "load1_max", "server_cpu_ms_per_request", "host_busy", "steal", "p50_ms", "p99_ms", "throughput_rps", "requests", "no_reply"] + codes
    f.write(",".join(cols) + "\n")
    for r in rows:
        f.write(",".join("" if r[c] is None else str(r[c]) for c in cols) + "\n")

measured = rows[warmup:]
rss_first = measured[0]["rss_mib"]
rss_last = measured[-1]["rss_mib"]
rss_peak = max(r["rss_mib"] for r in measured if r["rss_mib"] is not None)
third = max(2, len(measured) // 3)
median = lambda v: sorted(v)[len(v) // 2] if len(v) % 2 else sum(sorted(v)[len(v) // 2 - 1:len(v) // 2 + 1]) / 2
p99_first = median([r["p99_ms"] for r in measured[:third]])
p99_last = median([r["p99_ms"] for r in measured[-third:]])
requests = sum(r["requests"] for r in rows)
lost = sum(r["no_reply"] for r in rows)
not_ok = requests - sum(r["OK"] for r in rows)
swaps = sum(1 for _ in open(f"{out}/swaps.txt")) if os.path.exists(f"{out}/swaps.txt") else 0
# the server's initial load says "serving soak version ..."; each swap it picks up, "watch: now serving soak ..."
swaps_seen = sum("watch: now serving soak" in line for line in open(f"{out}/server.log"))
churn = [json.load(open(p))[0] for p in sorted(glob.glob(f"{out}/churn_*.json"))]
churn_requests = sum(c["requests"] for c in churn)
churn_lost = sum(c["no_reply"] for c in churn)
churn_not_ok = churn_requests - sum(c["status"]["OK"] for c in churn)
checks = {
    "rss_growth": rss_peak - rss_first <= max_growth,
    "p99_stable": p99_last <= factor * p99_first + slack,
    "none_lost": lost == 0 and churn_lost == 0,
    "all_ok": not_ok == 0 and churn_not_ok == 0,
    # a swap in the last second may not have been scanned yet
    "swaps_picked_up": swaps_seen >= swaps - 1,
}
# windows where the machine had more runnable work than cores: their tails measure the neighbours too
cores = os.cpu_count()
overloaded = [r["window"] for r in measured if r["load1_max"] is not None and r["load1_max"] > cores]
verdict = {"pass": all(checks.values()), "checks": checks, "cores": cores, "overloaded_windows": overloaded, "rate_rps": rate, "windows": len(rows),
           "window_s": steps[0]["seconds"], "warmup_windows": warmup, "requests": requests, "no_reply": lost,
           "not_ok": not_ok, "rss_mib_first": rss_first, "rss_mib_last": rss_last, "rss_mib_peak": rss_peak,
           "rss_growth_limit_mib": max_growth, "p99_ms_first": round(p99_first, 3), "p99_ms_last": round(p99_last, 3),
           "p99_limit_ms": round(factor * p99_first + slack, 3), "p99_windows_compared": third,
           "throughput_rps_mean": round(sum(r["throughput_rps"] for r in measured) / len(measured), 2),
           "swaps": swaps, "swaps_seen": swaps_seen, "churn_runs": len(churn), "churn_requests": churn_requests,
           "churn_no_reply": churn_lost, "churn_not_ok": churn_not_ok}
json.dump({"verdict": verdict, "windows": rows}, open(f"{out}/soak.json", "w"), indent=2)
print(f"{'window':>6} {'rss MiB':>8} {'load1':>6} {'cpu/req':>7} {'busy':>5} {'steal':>5} {'p50 ms':>8} {'p99 ms':>8} {'req/s':>8} {'requests':>8} {'no reply':>8} not OK")
for r in rows:
    print(f"{r['window']:>6} {r['rss_mib']!s:>8} {r['load1_max']!s:>6} {r['server_cpu_ms_per_request']!s:>7} "
          f"{r['host_busy']!s:>5} {r['steal']!s:>5} {r['p50_ms']:>8.2f} {r['p99_ms']:>8.2f} {r['throughput_rps']:>8.1f} "
          f"{r['requests']:>8} {r['no_reply']:>8} {r['requests'] - r['OK']}")
print(f"RSS {rss_first} -> {rss_last} MiB (peak {rss_peak}, limit +{max_growth}); p99 {p99_first:.2f} -> {p99_last:.2f} ms "
      f"(limit {factor * p99_first + slack:.2f}); {requests} requests, {lost} without reply, {not_ok} not OK")
print(f"hot swaps: {swaps} made, {swaps_seen} picked up; clients coming and going: {len(churn)} runs, "
      f"{churn_requests} requests, {churn_lost} without reply, {churn_not_ok} not OK")
if overloaded:
    print(f"note: load average above the {cores} cores in windows {overloaded}; a p99 failure there may be the neighbours")
print("soak: PASS" if verdict["pass"] else f"soak: FAIL {[k for k, v in checks.items() if not v]}")
sys.exit(0 if verdict["pass"] else 1)
PY
