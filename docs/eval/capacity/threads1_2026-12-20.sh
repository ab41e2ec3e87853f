#!/usr/bin/env bash
# exploratory, decided after the repeated-probe searches: unpinned with one engine thread, to tell the second
# OpenMP thread's share of the unpinned tail from the robots' share of the server's cores
set -uo pipefail
cd /work/main
out=runs/capacity_threads1
for run in "default models/default.safetensors 128" "small runs/capacity_repeats/small.safetensors 16"; do set -- $run
  echo "$(date -u +%FT%TZ) start $1 load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times
  python3 bench/capacity.py --bin build-dev --checkpoint $2 --robots 64 --start-rate $3 --duration-s 8 --warmup-s 2 \
    --repeats 3 --label "${1}_fp32_threads1" --server-arg=--threads=1 --json $out/${1}_fp32_threads1.json >> $out/run.log 2>&1
done
echo "$(date -u +%FT%TZ) end load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times
