#!/usr/bin/env bash
# issue 12 item 5: the engine and server tables refreshed, one run each, load recorded; plus the engine's
# attention beside batched products and 1 vs 2 engine threads per precision (the ceiling for `small`)
set -uo pipefail
cd /work/main
out=runs/refresh
B=build-dev/bench/bench_engine
t() { echo "$(date -u +%FT%TZ) $* load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times; }
agg=(--benchmark_repetitions=3 --benchmark_report_aggregates_only=true)
t start engine_full
$B --benchmark_repetitions=5 --benchmark_min_time=0.5 --benchmark_report_aggregates_only=true \
  --benchmark_filter='BM_(Engine|Sgemm|EigenGemm|LibTorch)/' > $out/engine_full.txt 2>&1
t start attention
OMP_NUM_THREADS=1 $B --benchmark_filter='Attention' "${agg[@]}" --benchmark_min_time=0.3 > $out/attention_1thread.txt 2>&1
for ck in small default; do for prec in fp32 bf16; do for th in 1 2; do
  t start threads $ck $prec $th
  env $([ $ck = default ] && echo LIT_BENCH_CHECKPOINT=models/default.safetensors) LIT_BENCH_PRECISION=$prec OMP_NUM_THREADS=$th \
    $B --benchmark_filter='BM_Engine/(1|8|16|64)/' "${agg[@]}" --benchmark_min_time=0.3 > $out/engine_${ck}_${prec}_${th}.txt 2>&1
done; done; done
t start server fastdds
scripts/bench_server.sh build-dev fastdds 5 > $out/server_fastdds.txt 2>&1
t start server cyclone
scripts/bench_server.sh build-dev cyclone 5 > $out/server_cyclone.txt 2>&1
t end
