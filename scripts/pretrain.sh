#!/usr/bin/env bash
# The premise experiment's pretrained backbone (issue 36; docs/pretraining.md; gates in configs/eval/protocol.md,
# "LIT where its premise holds"): renders the pretraining scenes and the gate sets, then pretrains conv64x8 on
# them. Resumable at every step: a written data file is kept, an interrupted pretraining continues.
#   CONFIG      pretraining yaml (default configs/pretrain/conv64x8.yaml)
#   OUT         run directory (default runs/pretrain_conv64x8); DATA data directory (default data/pretrain)
#   STOP_AFTER  stop after step N (time-boxed; run again to continue); THREADS trainer threads (default 1)
#   ANSWER_FROM the head's readout, pointed (default: chosen on the decision set) or pooled (docs/pretraining.md)
#   FREEZE      1: the gates' random-backbone control (the backbone stays at its initialisation; OUT defaults to
#               runs/pretrain_conv64x8_random)
#   BIN         the build directory (default build)
set -euo pipefail
cd "$(dirname "$0")/.."
default_out=runs/pretrain_conv64x8 freeze=()
[ "${FREEZE:-0}" = 1 ] && default_out=runs/pretrain_conv64x8_random freeze=(--freeze-backbone)
config=${CONFIG:-configs/pretrain/conv64x8.yaml} out=${OUT:-$default_out} data=${DATA:-data/pretrain}
bin=${BIN:-build}
[ -x "$bin/models/train/lit-train" ] && [ -x "$bin/sim/lit-sim" ] || bash scripts/build.sh
mkdir -p "$data" "$out"
scenes() {  # COUNT SEED SOURCE NAME [PHRASING]: one file, written once (a file is renamed into place when whole)
  [ -f "$data/$4.hdf5" ] && return 0
  OMP_NUM_THREADS=1 "$bin/sim/lit-sim" pretrain-data --scenes "$1" --seed "$2" --source "$3" \
    --phrasing "${5:-train}" --out "$data/$4.part.hdf5"
  mv "$data/$4.part.hdf5" "$data/$4.hdf5"
}
# training scenes (seeds 1 and 2) two at a time, then the held-out wide scenes and the gate sets
scenes 12000 1 wide train_a & scenes 12000 2 wide train_b & wait
scenes 2000 3 wide heldout
scenes 320 4 tasks report_tasks
scenes 320 5 tasks:lighting report_tasks_lighting
scenes 320 6 tasks:background report_tasks_background
scenes 320 7 tasks:camera report_tasks_camera
scenes 320 8 tasks report_tasks_paraphrase heldout
[ -f "$out/pretrain_report.json" ] && exit 0
resume=() stop=()
[ -f "$out/resume/state.json" ] && resume=(--resume)
[ -n "${STOP_AFTER:-}" ] && stop=(--stop-after "$STOP_AFTER")
"$bin/models/train/lit-train" pretrain --config "$config" --data "$data/train_a.hdf5" "$data/train_b.hdf5" \
  --heldout "$data/heldout.hdf5" --report tasks="$data/report_tasks.hdf5" \
  --report lighting="$data/report_tasks_lighting.hdf5" --report background="$data/report_tasks_background.hdf5" \
  --report camera="$data/report_tasks_camera.hdf5" --report paraphrase="$data/report_tasks_paraphrase.hdf5" --out "$out" --threads "${THREADS:-1}" --no-progress \
  --answer-from "${ANSWER_FROM:-pointed}" "${freeze[@]}" "${resume[@]}" "${stop[@]}"
