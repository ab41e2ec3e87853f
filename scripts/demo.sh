#!/usr/bin/env bash
# The main job: build, start lit-server with the shipped default policy (models/default.safetensors) on loopback,
# and run simulated robots against it over DDS (lit-sim eval); prints success per task and suite and latency.
# EPISODES (default 1 per task), JOBS (robots in parallel, default 2) and VENDOR (fastdds|cyclone) tune it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh

checkpoint=models/default.safetensors
if [ ! -f "$checkpoint" ]; then
  checkpoint=build/random-bench.safetensors
  echo "no trained policy shipped: serving a randomly initialised checkpoint ($checkpoint)"
  build/models/lit-ckpt init --config configs/models/bench.yaml --out "$checkpoint" --seed 1
fi
domain=${DOMAIN:-77}
vendor=${VENDOR:-fastdds}
repo=$(mktemp -d)
# one engine thread: the simulated robots render on the same cores (docs/performance.md, "Threads")
OMP_NUM_THREADS=1 build/server/lit-server --config configs/server.yaml --vendor "$vendor" --domain "$domain" --repository "$repo" \
  --model default="$checkpoint" --log-level warn &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$repo"' EXIT

build/sim/lit-sim eval --vendor "$vendor" --domain "$domain" --episodes "${EPISODES:-1}" --jobs "${JOBS:-2}" \
  --size 64 --out build/demo_eval
echo "report: build/demo_eval.md, build/demo_eval.json"
