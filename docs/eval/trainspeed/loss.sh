#!/usr/bin/env bash
# issue 12 item 4: `small` Stage 2's loss curve over 400 steps, fp32 vs bf16 (seed 0), and fp32 seed 1 for the
# seed-to-seed spread; the first two side by side (one thread each), then the third
set -uo pipefail
cd /work/main
data=(data/sim64x50_regrasp/*.hdf5)
T=build-dev/models/train/lit-train
out=runs/trainspeed
t() { echo "$(date -u +%FT%TZ) $* load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times; }
run() {  # precision seed
  $T train --config configs/experiment/lit_no_stage1.yaml --model configs/models/small.yaml --data "${data[@]}" \
    --threads 1 --steps 400 --seed $2 --precision $1 --no-progress --out $out/loss_$1_s$2 > $out/loss_$1_s$2.log 2>&1
}
t start loss fp32 s0 + bf16 s0
run fp32 0 & run bf16 0 & wait
t start loss fp32 s1
run fp32 1
t end loss
