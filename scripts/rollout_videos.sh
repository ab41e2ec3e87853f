#!/usr/bin/env bash
# Rollout videos of two successes and two failures per suite, chosen from a finished evaluation's records
# (PREFIX.jsonl of `lit-sim eval-local`), replayed in process with the same seeds and converted to MP4 (H.264).
#   bash scripts/rollout_videos.sh CHECKPOINT EVAL_PREFIX OUT_DIR      (needs ffmpeg)
# The episode settings must be the evaluation's: --episodes 10 --seed 0 --exec 4 --size 64 (configs/eval/protocol.md).
set -euo pipefail
cd "$(dirname "$0")/.."
checkpoint=$1 records=$2.jsonl out=$3
command -v ffmpeg > /dev/null || { echo "$0 needs ffmpeg (apt-get install ffmpeg)" >&2; exit 1; }
mkdir -p "$out"
# ids: the first two successes and the first two failures of each suite, in id order
ids=$(python3 - "$records" <<'PY'
import json, sys
lines = open(sys.argv[1]).read().splitlines()[1:]
eps = sorted((json.loads(l) for l in lines if l.strip()), key=lambda e: e["id"])
chosen = []
for suite in ["spatial", "object", "goal", "long"]:
    for want in (True, False):
        chosen += [e["id"] for e in eps if e["suite"] == suite and e["success"] == want][:2]
print(",".join(map(str, chosen)))
PY
)
echo "episodes: $ids"
OMP_NUM_THREADS=1 build/sim/lit-sim eval-local --checkpoint "$checkpoint" --episodes 10 --seed 0 --exec 4 --size 64 \
  --jobs 2 --ids "$ids" --videos 99 --out "$out/rollouts"
for f in "$out"/rollouts_*.avi; do
  ffmpeg -loglevel error -y -i "$f" -vf "scale=256:-2:flags=neighbor" -c:v libx264 -pix_fmt yuv420p -crf 28 "${f%.avi}.mp4"
  rm "$f"
done
ls -la "$out"/*.mp4
