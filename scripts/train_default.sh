#!/usr/bin/env bash
# Regenerates the shipped default policy from nothing (docs/results.md, "A three-hour recipe, third design"; 163
# min here): scripted demonstrations, both LIT stages in one leg (configs/train/recipe3h_leg.yaml: 4,000 Stage-1 +
# 12,000 Stage-2 steps from a random backbone), Stage 2 continued by 30,000 steps (recipe3hc_leg2.yaml), two
# takeover rounds (scripts/train_takeover.sh: recipe3hc_takeover.yaml, recipe3hc_takeover2.yaml, collection
# seeds 11 and 12) and the in-distribution evaluation, in process and through lit-server. Every step resumes:
# run it again after an interruption and it goes on where it stopped (finished steps are skipped; training
# continues from its last checkpoint with --resume; evaluations skip the episodes already in their .jsonl).
#   STOP_AFTER=N     stop training after global step N (time-boxed sessions), then run again to continue
#   DATA             data directory (default data/sim64x50_regrasp); the runs are runs/recipe3h_leg,
#                    runs/recipe3hc_leg2, runs/recipe3hc_takeover, runs/recipe3hc_takeover2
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

# 2. training: Stage 1 + Stage 2, then Stage 2 continued; each leg resumable and skipped once finished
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
train_leg configs/train/recipe3h_leg.yaml runs/recipe3h_leg
train_leg configs/train/recipe3hc_leg2.yaml runs/recipe3hc_leg2
# then two takeover rounds (DAgger with the scripted expert as the teacher, docs/results.md): each policy drives,
# the expert takes over where it is, and Stage 2 continues on all the data so far; no decision between them
POLICY=runs/recipe3hc_leg2/model.safetensors CONFIG=configs/train/recipe3hc_takeover.yaml SEED=11 DEMOS="$data" \
  TAKEOVER=data/sim64x50_recipe3hc_takeover RUN=runs/recipe3hc_takeover DECIDE=0 bash scripts/train_takeover.sh
POLICY=runs/recipe3hc_takeover/model.safetensors CONFIG=configs/train/recipe3hc_takeover2.yaml SEED=12 DEMOS="$data" \
  PRIOR=data/sim64x50_recipe3hc_takeover TAKEOVER=data/sim64x50_recipe3hc_takeover2 RUN=runs/recipe3hc_takeover2 \
  DECIDE=0 bash scripts/train_takeover.sh
run=runs/recipe3hc_takeover2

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
