#!/usr/bin/env bash
# Runs README.md's "first hour" block as written, on its own DDS domain and run folder, and fails if any command
# fails, if the hot swap lost a request, or if the swap did not show up in lit-load's versions.
set -euo pipefail
cd "$(dirname "$0")/.."
domain=${1:-147}
block=$(sed -n '/<!-- first-hour:begin -->/,/<!-- first-hour:end -->/p' README.md | sed '1,2d;$d' | sed '$d')
[ -n "$block" ] || { echo "README.md has no first-hour block"; exit 1; }
# the only edits: a private domain for every DDS tool (ctest runs tests side by side), a private run folder
block=$(printf '%s\n' "$block" |
  sed -E "s#(build/(server/lit-server|client/lit-client|client/lit-load|client/lit-admin))( |$)#\1 --domain $domain\3#g" |
  sed "s#runs/first_hour#runs/first_hour_test_$domain#g")
rm -rf "runs/first_hour_test_$domain"
trap 'kill %1 2>/dev/null || true; rm -rf "runs/first_hour_test_'"$domain"'"' EXIT
set -m  # job control, as in the interactive shell the block is written for (%1, %2)
printf '%s\n' "$block" > "/tmp/first_hour_$domain.sh"
bash -euo pipefail -m "/tmp/first_hour_$domain.sh"
# the swap under load: nothing but OK replies, and both versions of tiny answered
swap="runs/first_hour_test_$domain/swap.json"
if grep -Eq '"(INVALID_ARGUMENT|UNKNOWN_MODEL|BUSY|DEADLINE_EXCEEDED|INTERNAL)": [1-9]|"no_reply": [1-9]' "$swap"; then
  echo "requests failed during the hot swap:"; cat "$swap"; exit 1
fi
versions=$(grep -o '"tiny@[0-9a-f]*"' "$swap" | sort -u | wc -l)
[ "$versions" -eq 2 ] || { echo "expected both versions of tiny to answer, saw $versions:"; cat "$swap"; exit 1; }
echo "first hour: every command ran; the hot swap under load lost nothing"
