#!/bin/bash
# issue 40: the present default, fp32 and bf16, seeds 301 and 302 (configs/eval/protocol.md)
cd /work/wt42
export OMP_NUM_THREADS=1
S=runs/bf16eval/lit-sim
O=docs/eval/bf16_decision
mkdir -p $O
for seed in 301 302; do
  for p in fp32 bf16; do
    ref=""; [ $p = bf16 ] && ref="--reference-precision fp32"
    echo "start seed $seed $p $(date -u +%FT%TZ)"
    $S eval-local --checkpoint models/default.safetensors --precision $p $ref --episodes 10 --jobs 1 \
      --size 64 --exec 4 --seed $seed --threads 1 --out $O/seed${seed}_$p
    echo "done seed $seed $p rc=$? $(date -u +%FT%TZ)"
  done
done
