#!/usr/bin/env bash
# A takeover round (DAgger's first round, the scripted expert as the teacher) on top of a policy: the policy
# drives each collection attempt for a drawn 0-40% of the task's steps, the expert takes over from wherever the
# episode is, and only the expert's steps are kept (lit-sim collect --takeover). Then Stage 2 continues from the
# policy on its demonstrations plus these (configs/train/default_takeover.yaml), and the candidate and the policy
# are evaluated side by side through lit-server on the decision protocol of configs/eval/protocol.md
# ("Takeover demonstrations"). Every step resumes: run it again after an interruption.
#   POLICY      the policy that drives and that training starts from (lit-train --init; default the six-leg
#               policy the first round started from, models/candidates/default_six_legs.safetensors)
#   CONFIG      the candidate's training config (default configs/train/default_takeover.yaml)
#   SEED        collection seed of this round's takeovers (default 3; layout seeds SEED * 1000003 + attempt)
#   DEMOS       the default's demonstrations (default data/sim64x50_regrasp, collected as scripts/train_default.sh does)
#   PRIOR       earlier rounds' takeover directories, trained on too (default none)
#   TAKEOVER    output directory of this round's takeover demonstrations (default data/sim64x50_takeover)
#   RUN         training run directory (default runs/default_takeover)
# The second round: POLICY=runs/default_takeover/model.safetensors CONFIG=configs/train/default_takeover2.yaml
#   SEED=4 PRIOR=data/sim64x50_takeover TAKEOVER=data/sim64x50_takeover2 RUN=runs/default_takeover2
#   STOP_AFTER  stop training after global step N; NPROC, THREADS as in scripts/train_default.sh
#   DECIDE      0 skips the decision evaluation (a recipe that runs its rounds without deciding between them)
set -euo pipefail
cd "$(dirname "$0")/.."
policy=${POLICY:-models/candidates/default_six_legs.safetensors}
config=${CONFIG:-configs/train/default_takeover.yaml}
seed=${SEED:-3}
prior=(${PRIOR:-})
demos=${DEMOS:-data/sim64x50_regrasp}
takeover=${TAKEOVER:-data/sim64x50_takeover}
run=${RUN:-runs/default_takeover}
bin=${BIN:-build}
[ -x "$bin/models/train/lit-train" ] && [ -x "$bin/sim/lit-sim" ] || bash scripts/build.sh

# 1. demonstrations, one process per task, two at a time (scripts/collect_all.sh; done tasks are skipped)
BIN=$bin bash scripts/collect_all.sh "$demos" 0 --demos 50
BIN=$bin bash scripts/collect_all.sh "$takeover" "$seed" --demos 30 --takeover "$policy" --takeover-exec 4 --takeover-horizon 0.4

# 2. Stage 2 continued from the policy on all the sets; resumable, skipped once finished
if [ ! -f "$run/model.safetensors" ]; then
  resume=() stop=()
  [ -f "$run/resume/state.json" ] && resume=(--resume)
  [ -n "${STOP_AFTER:-}" ] && stop=(--stop-after "$STOP_AFTER")
  set +e
  prior_files=()
  for d in "${prior[@]}"; do prior_files+=("$d"/*.hdf5); done
  "$bin/models/train/lit-train" train --config "$config" --init "$policy" --data "$demos"/*.hdf5 "${prior_files[@]}" \
    "$takeover"/*.hdf5 --out "$run" --threads "${THREADS:-1}" --nproc "${NPROC:-2}" --no-progress "${resume[@]}" "${stop[@]}"
  rc=$?
  set -e
  if [ $rc -eq 130 ]; then echo "training stopped; run $0 again to continue"; exit 0; fi
  [ $rc -eq 0 ] || exit $rc
fi

# 3. the decision protocol: candidate and policy on the same 80 episodes through one lit-server
[ "${DECIDE:-1}" = 0 ] && exit 0
domain=${DOMAIN:-77}
repo=$(mktemp -d)
OMP_NUM_THREADS=1 "$bin/server/lit-server" --config configs/server.yaml --domain "$domain" --repository "$repo" \
  --http-port 0 --model candidate="$run/model.safetensors" --model policy="$policy" --log-level warn &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$repo"' EXIT
for m in policy candidate; do
  "$bin/sim/lit-sim" eval --domain "$domain" --model "$m" --suite all --episodes 5 --seed 1 --exec 4 --size 64 \
    --jobs 2 --out "$run/decision_$m"
done
python3 scripts/compare_evals.py "$run/decision_policy.jsonl" "$run/decision_candidate.jsonl"
