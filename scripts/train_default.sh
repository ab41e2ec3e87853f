#!/usr/bin/env bash
# Regenerates the shipped default policy from nothing: scripted demonstrations, both LIT stages (Stage 1 +
# Stage 2, then Stage 2 continued in five more legs: configs/train/default.yaml, default_extend.yaml,
# default_extend2.yaml ... default_extend5.yaml, each starting from the one before's model.safetensors), two
# takeover rounds (scripts/train_takeover.sh: default_takeover.yaml, default_takeover2.yaml) and the
# in-distribution evaluation, in process and through lit-server (docs/results.md, "Recipe"). Every step resumes:
# run it again after an interruption and it goes on where it stopped (finished steps are skipped; training
# continues from its last checkpoint with --resume; evaluations skip the episodes already in their .jsonl).
# All legs train on the current expert's demonstrations (fingers at rest, regrasps after slips). The shipped
# checkpoint's own legs 1-4 saw the older expert's (docs/results.md says which leg saw which).
#   STOP_AFTER=N     stop training after global step N (time-boxed sessions), then run again to continue
#   DATA             data directory (default data/sim64x50_regrasp); the runs are runs/default, runs/default_extend,
#                    ... runs/default_extend5
#   NPROC, THREADS   data-parallel ranks and threads per rank (default 2 x 1: both cores, docs/training.md)
set -euo pipefail
cd "$(dirname "$0")/.."
data=${DATA:-data/sim64x50_regrasp}
threads=${THREADS:-1}
nproc=${NPROC:-2}
[ -x build/models/train/lit-train ] && [ -x build/sim/lit-sim ] || bash scripts/build.sh

# 1. demonstrations: 50 per task (LIBERO's count), 64x64 cameras; layout seeds 0 * 1000003 + attempt; a quarter
# of the grasps slip (collect's default --slip-prob 0.25) so the expert shows regrasping. One process
# per task, two at a time (scripts/collect_all.sh); a task's file counts once it is marked done
bash scripts/collect_all.sh "$data" 0 --demos 50

# 2. training: Stage 1 + Stage 2, then Stage 2 continued five times; each leg resumable and skipped once finished
train_leg() {  # CONFIG RUN
  [ -f "$2/model.safetensors" ] && return 0
  local resume=() stop=() rc
  [ -f "$2/resume/state.json" ] && resume=(--resume)
  [ -n "${STOP_AFTER:-}" ] && stop=(--stop-after "$STOP_AFTER")
  set +e
  build/models/train/lit-train train --config "$1" --data "$data"/*.hdf5 --out "$2" --threads "$threads" \
    --nproc "$nproc" --no-progress "${resume[@]}" "${stop[@]}"
  rc=$?
  set -e
  if [ $rc -eq 130 ]; then echo "training stopped; run $0 again to continue"; exit 0; fi
  [ $rc -eq 0 ] || exit $rc
}
train_leg configs/train/default.yaml runs/default
train_leg configs/train/default_extend.yaml runs/default_extend
train_leg configs/train/default_extend2.yaml runs/default_extend2
train_leg configs/train/default_extend3.yaml runs/default_extend3
train_leg configs/train/default_extend4.yaml runs/default_extend4
train_leg configs/train/default_extend5.yaml runs/default_extend5
# then two takeover rounds (DAgger with the scripted expert as the teacher, docs/results.md): each policy drives,
# the expert takes over where it is, and Stage 2 continues on all the data so far; each round ends with its
# decision evaluation against its driver (configs/eval/protocol.md)
POLICY=runs/default_extend5/model.safetensors DEMOS="$data" RUN=runs/default_takeover bash scripts/train_takeover.sh
POLICY=runs/default_takeover/model.safetensors CONFIG=configs/train/default_takeover2.yaml SEED=4 DEMOS="$data" \
  PRIOR=data/sim64x50_takeover TAKEOVER=data/sim64x50_takeover2 RUN=runs/default_takeover2 bash scripts/train_takeover.sh
run=runs/default_takeover2

# 3. evaluation on the fixed protocol of configs/eval/protocol.md: 10 held-out layouts per task (160
# episodes), 4 of 8 actions executed per chunk; first in process, then through lit-server over DDS
OMP_NUM_THREADS=1 build/sim/lit-sim eval-local --checkpoint "$run/model.safetensors" --episodes 10 --jobs 2 --size 64 \
  --exec 4 --seed 0 --out "$run/eval_local"
domain=${DOMAIN:-78}
repo=$(mktemp -d)
OMP_NUM_THREADS=1 build/server/lit-server --config configs/server.yaml --domain "$domain" --repository "$repo" \
  --model default="$run/model.safetensors" --log-level warn &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$repo"' EXIT
build/sim/lit-sim eval --domain "$domain" --episodes 10 --jobs 2 --size 64 --exec 4 --seed 0 --out "$run/eval_server"
echo "reports: $run/eval_local.md, $run/eval_server.md; checkpoint: $run/model.safetensors"
