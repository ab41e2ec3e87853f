#!/usr/bin/env bash
# issue 12: capacity with --repeats 3, fp32 vs bf16, pinned vs unpinned (docs/eval/capacity/protocol_2026-12-20_repeats.md)
set -uo pipefail
cd /work/main
out=runs/capacity_repeats
B=build-dev
[ -f $out/small.safetensors ] || $B/models/lit-ckpt init --config configs/models/small.yaml --seed 1 --out $out/small.safetensors
search() {  # name checkpoint start precision pinning
  local name=$1 ck=$2 start=$3 prec=$4 pin=$5 extra=()
  [ $prec = bf16 ] && extra+=(--server-arg=--set --server-arg=models.precision=bf16)
  [ $pin = pinned ] && extra+=(--server-cpus 1 --load-cpus 0)
  echo "$(date -u +%FT%TZ) start $name load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times
  python3 bench/capacity.py --bin $B --checkpoint $ck --robots 64 --start-rate $start --duration-s 8 --warmup-s 2 \
    --repeats 3 --label "$name" "${extra[@]}" --json $out/$name.json >> $out/run.log 2>&1
}
search default_fp32 models/default.safetensors 128 fp32 unpinned
search default_bf16 models/default.safetensors 128 bf16 unpinned
search default_fp32_pinned models/default.safetensors 128 fp32 pinned
search default_bf16_pinned models/default.safetensors 128 bf16 pinned
search small_fp32 $out/small.safetensors 16 fp32 unpinned
search small_bf16 $out/small.safetensors 16 bf16 unpinned
search small_fp32_pinned $out/small.safetensors 16 fp32 pinned
search small_bf16_pinned $out/small.safetensors 16 bf16 pinned
echo "$(date -u +%FT%TZ) end load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times
