#!/usr/bin/env bash
# The main job, for now: build, then run a LIT policy on an observation given as image files + instruction + state.
# Uses models/default.safetensors when a trained policy is shipped, else writes a randomly initialised one.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
checkpoint=models/default.safetensors
if [ ! -f "$checkpoint" ]; then
  checkpoint=build/random-small.safetensors
  echo "no trained policy shipped yet: using a randomly initialised 'small' checkpoint ($checkpoint)"
  build/models/lit-ckpt init --config configs/models/small.yaml --out "$checkpoint" --seed 1
fi
build/models/lit-infer --checkpoint "$checkpoint" \
  --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png \
  --instruction "pick up the red cube and place it on the plate" \
  --state 0.05,-0.02,0.95,3.14,0,0,0.04,-0.04 --seed 7
