#!/usr/bin/env bash
# First-answer time of a robot that starts up (docs/serving.md, "Discovery"): a lit-server of each vendor
# serves the shipped policy; for each client vendor, N fresh lit-client processes each create a participant,
# wait for the server (matched and answering a ping) and send one observation. Prints the median and range of
# each phase in ms, per (server, client) pair.
#   scripts/bench_discovery.sh [build dir] [runs per pair] [domain]
set -euo pipefail
build=${1:-build}
runs=${2:-5}
domain=${3:-171}
repo=$(mktemp -d /tmp/lit_discovery.XXXX)
server=
cleanup() { [ -n "$server" ] && kill -TERM "$server" 2> /dev/null && wait "$server" 2> /dev/null; rm -rf "$repo"; }
trap cleanup EXIT
profiles=${FASTDDS_PROFILES:-configs/qos/fastdds_loopback.xml}
client_args=(--fastdds-profiles "$profiles" --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png
  --instruction "put the red cube on the plate" --state 0,0,0.2,0,0,0,0.04,0.04 --domain "$domain")
median() { sort -n | awk '{v[NR]=$1} END {m = NR % 2 ? v[(NR+1)/2] : (v[NR/2] + v[NR/2+1]) / 2; printf "%.0f [%.0f-%.0f]", m, v[1], v[NR]}'; }
printf '%-8s %-8s %22s %22s %22s\n' server client participant_ms found_ms first_answer_ms
for sv in fastdds cyclone; do
  OMP_NUM_THREADS=1 "$build/server/lit-server" --config configs/server.yaml --fastdds-profiles "$profiles" --vendor "$sv" --domain "$domain" \
    --repository "$repo" --model default=models/default.safetensors --log-level error > "$repo/server-$sv.log" 2>&1 &
  server=$!
  "$build/client/lit-client" --vendor "$sv" "${client_args[@]}" > /dev/null  # the server is up and warm
  for cv in fastdds cyclone; do
    out=$(mktemp)
    for _ in $(seq "$runs"); do
      "$build/client/lit-client" --vendor "$cv" "${client_args[@]}" | grep '^first answer' >> "$out"
    done
    printf '%-8s %-8s %22s %22s %22s\n' "$sv" "$cv" \
      "$(sed -E 's/.*participant ([0-9]+) ms.*/\1/' "$out" | median)" \
      "$(sed -E 's/.*\) ([0-9]+) ms$/\1/' "$out" | median)" \
      "$(sed -E 's/^first answer ([0-9]+) ms.*/\1/' "$out" | median)"
    rm -f "$out"
  done
  kill -TERM "$server" && wait "$server" || true
  server=
done
