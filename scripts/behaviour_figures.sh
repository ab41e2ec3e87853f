#!/usr/bin/env bash
# The paper's behavioural analysis (Fig. 4 and 5) for two checkpoints side by side, default the experiment's
# baseline and LIT (scripts/experiment.sh): the attention read-out on a clean and a perturbed observation of one
# episode (lit-infer --attention) and the counterfactual interventions of that episode (lit-sim intervene).
#   bash scripts/behaviour_figures.sh [BASELINE.safetensors LIT.safetensors [OUT_DIR]]
# The episode (goal_red_cube_plate, layout seed 2^40, the first in-distribution evaluation layout) and the
# perturbed instance (lighting level 3 of configs/sim_perturb.json) are fixed here, not picked from results.
set -euo pipefail
cd "$(dirname "$0")/.."
baseline=${1:-models/experiment/baseline_s0.safetensors}
lit=${2:-models/experiment/lit_s0.safetensors}
out=${3:-docs/behaviour}
bin=${BIN:-build}
task=goal_red_cube_plate seed=1099511627776 instance=lighting/goal_red_cube_plate/3/0
mkdir -p "$out"
frames=$(mktemp -d)
trap 'rm -rf "$frames"' EXIT
"$bin/sim/lit-sim" render --task $task --seed $seed --size 64 --out "$frames/clean" > "$frames/clean.txt"
"$bin/sim/lit-sim" render --manifest configs/sim_perturb.json --instance $instance --size 64 --out "$frames/perturbed" \
  > "$frames/perturbed.txt"
for name in baseline lit; do
  ckpt=$baseline
  [ $name = lit ] && ckpt=$lit
  for obs in clean perturbed; do
    OMP_NUM_THREADS=1 "$bin/models/lit-infer" --checkpoint "$ckpt" --image agentview="$frames/$obs/agentview.png" \
      --image wrist="$frames/$obs/wrist.png" --instruction "$(cat "$frames/$obs.txt")" \
      --state "$(cat "$frames/$obs/state.csv")" --seed 1 --attention "$out/attention_${name}_$obs.png" | tail -1
  done
  OMP_NUM_THREADS=1 "$bin/sim/lit-sim" intervene --checkpoint "$ckpt" --task $task --seed $seed --size 64 \
    --out "$out/intervene_$name"
done
