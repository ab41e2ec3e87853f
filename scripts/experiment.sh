#!/usr/bin/env bash
# The paper's experiment on our suite (docs/results.md, "The paper's experiment"; protocol fixed before the runs
# in configs/eval/protocol.md): the variants of configs/experiment/ trained at one budget on the same
# demonstrations, two at a time (one thread each), then each evaluated in process on the 160 in-distribution
# episodes and the 560 perturbation instances of configs/sim_perturb.json. Resumable at every step: a finished
# run or evaluation is skipped, an interrupted one continues (lit-train --resume, lit-sim's PREFIX.jsonl).
#   EXPERIMENT paper (default: configs/experiment/, a random backbone, in-distribution evaluation seed 0) or
#              premise (issue 36: configs/experiment/premise/, conv64x8 from the pretrained backbone that
#              scripts/pretrain.sh makes, evaluation seed 2, its protocol's arms; refused until
#              scripts/check_gates.py passes on the backbone's report)
#   RUNS       "variant:seed ..." in the protocol's order (default below); the machine cuts the end of the list
#   DATA       demonstrations (default data/sim64x50_regrasp, as scripts/train_default.sh collects them)
#   OUT        run directories (default runs/experiment); EVAL_OUT records (default docs/eval/experiment)
#   PERTURB_SHARDS  the halves of the manifest, in order (default "0/2 1/2": every other instance first, each
#              half balanced over dimensions, levels and suites; lit-sim merge joins them); " " runs none
#              (in-distribution only, the manifest left for a later call)
#   STOP_AFTER stop each training after global step N (time-boxed); BIN the build directory (default build)
# Then: scripts/experiment_report.py EVAL_OUT OUT writes the tables and plots.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BIN:-build}
[ -x "$bin/models/train/lit-train" ] && [ -x "$bin/sim/lit-sim" ] || bash scripts/build.sh
case ${EXPERIMENT:-paper} in
paper)
  default_runs="lit:0 baseline:0 lit:1 baseline:1 lit:2 baseline:2 lit_no_stage1:0 lit_no_pose:0 lit_direct_visual:0
    lit_no_stage1_no_pose:0 la4vla:0 baseline_pose:0"
  configs=configs/experiment eval_seed=0 out=${OUT:-runs/experiment} eval_out=${EVAL_OUT:-docs/eval/experiment} ;;
premise)
  # configs/eval/protocol.md, "The comparison (after the gates pass)", in its order
  default_runs="lit:0 baseline:0 lit:1 baseline:1 lit:2 baseline:2 lit:3 baseline:3 lit:4 baseline:4
    lit_long:0 lit_long:1 lit_long:2 lit_switch:0 lit_switch:1 lit_switch:2 lit_no_stage1:0 lit_no_pose:0 lit_direct_visual:0 lit_no_stage1:1 lit_no_pose:1
    lit_direct_visual:1 lit_no_stage1_no_pose:0 la4vla:0 baseline_pose:0"
  configs=configs/experiment/premise eval_seed=2 out=${OUT:-runs/premise} eval_out=${EVAL_OUT:-docs/eval/premise}
  BIN=$bin bash scripts/pretrain.sh
  python3 scripts/check_gates.py runs/pretrain_conv64x8/pretrain_report.json ||
    { echo "experiment.sh: the backbone is not gated; the premise comparison does not start" >&2; exit 1; }
  cp runs/pretrain_conv64x8/backbone.safetensors models/pretrained/backbone_conv64x8.safetensors ;;
*) echo "experiment.sh: EXPERIMENT is paper or premise" >&2; exit 1 ;;
esac
runs=(${RUNS:-$default_runs})
data=${DATA:-data/sim64x50_regrasp}
BIN=$bin bash scripts/collect_all.sh "$data" 0 --demos 50
mkdir -p "$out" "$eval_out"

train() {  # VARIANT SEED: one rank, one thread; skipped once finished, resumed if interrupted
  local run="$out/$1_s$2" resume=() stop=()
  [ -f "$run/model.safetensors" ] && return 0
  [ -f "$run/resume/state.json" ] && resume=(--resume)
  [ -n "${STOP_AFTER:-}" ] && stop=(--stop-after "$STOP_AFTER")
  "$bin/models/train/lit-train" train --config "$configs/$1.yaml" --data "$data"/*.hdf5 --seed "$2" \
    --out "$run" --threads 1 --nproc 1 --no-progress "${resume[@]}" "${stop[@]}" > "$run.log" 2>&1
}

evaluate() {  # VARIANT SEED: both protocols, two simulated robots; lit-sim resumes from its .jsonl
  local run="$out/$1_s$2" prefix="$eval_out/$1_s$2"
  [ -f "$run/model.safetensors" ] || return 0  # a time-boxed training that has not finished
  [ -f "$prefix"_indist.md ] || OMP_NUM_THREADS=1 "$bin/sim/lit-sim" eval-local --checkpoint "$run/model.safetensors" \
    --threads 1 --suite all --episodes 10 --seed "$eval_seed" --exec 4 --size 64 --jobs 2 --out "$prefix"_indist
  for shard in ${PERTURB_SHARDS:-0/2 1/2}; do
    local part="$prefix"_perturb_${shard/\//of}
    [ -f "$part".md ] || OMP_NUM_THREADS=1 "$bin/sim/lit-sim" eval-local --checkpoint "$run/model.safetensors" \
      --threads 1 --manifest configs/sim_perturb.json --shard "$shard" --exec 4 --size 64 --jobs 2 --out "$part"
  done
}

# two runs side by side, each evaluated as soon as it is trained, pair after pair
for ((i = 0; i < ${#runs[@]}; i += 2)); do
  pids=()
  for r in "${runs[@]:i:2}"; do (train "${r%%:*}" "${r##*:}" && evaluate "${r%%:*}" "${r##*:}") & pids+=($!); done
  for p in "${pids[@]}"; do wait "$p"; done
done
