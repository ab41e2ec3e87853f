#!/usr/bin/env bash
# issue 12 item 4: the trainer before both speed-ups (c39fa31, the commit before 2e87f68's attention change and
# kept heap) against today's, fp32 and bf16, alternated in one run on a quiet machine; `small` Stage 2
set -uo pipefail
cd /work/main
data=(data/sim64x50_regrasp/*.hdf5)
OLD=/work/oldtrain/build/models/train/lit-train
NEW=build-dev/models/train/lit-train
out=runs/trainspeed
t() { echo "$(date -u +%FT%TZ) $* load $(cut -d' ' -f1-3 /proc/loadavg)" >> $out/times; }
for rep in 1 2; do
  for v in old_fp32 new_fp32 new_bf16; do
    case $v in old_fp32) cmd=($OLD train);; new_fp32) cmd=($NEW train --precision fp32);; new_bf16) cmd=($NEW train --precision bf16);; esac
    t start $v $rep
    "${cmd[@]}" --config configs/experiment/lit_no_stage1.yaml --model configs/models/small.yaml --data "${data[@]}" \
      --threads 1 --stop-after 22 --no-progress --out $out/${v}_$rep > $out/${v}_$rep.log 2>&1
  done
done
t end
