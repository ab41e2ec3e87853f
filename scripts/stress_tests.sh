#!/usr/bin/env bash
# The tests a loaded machine could reorder (ctest label `timing`: threads, processes, clocks, DDS discovery), RUNS
# times in a row beside stress-ng keeping every core busy (docs/reliability.md, "Under load"). Every run goes to
# the end; the script fails if any run failed and names the tests that did.
#   BUILD   build directory (default build)          RUNS    how many runs (default 20)
#   LABEL   ctest label (default timing; "" runs the whole suite)   TESTS   a ctest -R regex (default: all)
#   JOBS    tests at once (default: one per core)
#   STRESS  stress-ng's arguments (default: one matrix-product worker per core); "none": no stress-ng, the load
#           being whatever else the machine runs (the load average is printed with every run)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${BUILD:-build}
runs=${RUNS:-20}
label=${LABEL-timing}
tests=${TESTS:-}
jobs=${JOBS:-$(nproc)}
stress=${STRESS:---cpu $(nproc) --cpu-method matrixprod}
logs=$(mktemp -d /tmp/lit_stress.XXXXXX)
if [ "$stress" != none ]; then
  command -v stress-ng > /dev/null || { echo "needs stress-ng (apt-get install stress-ng)" >&2; exit 1; }
  stress-ng $stress --timeout 0 --quiet &
  load=$!
  trap 'kill $load 2> /dev/null; wait $load 2> /dev/null || true' EXIT
  sleep 2  # the load runs before the first test starts
fi
failed=0
for i in $(seq 1 "$runs"); do
  start=$(date +%s)
  status=pass
  ctest --test-dir "$build" ${label:+-L "$label"} ${tests:+-R "$tests"} -j"$jobs" --timeout 600 --output-on-failure > "$logs/run$i.txt" 2>&1 ||
    status=FAIL
  echo "run $i/$runs: $status in $(($(date +%s) - start)) s; $(grep -E 'tests passed' "$logs/run$i.txt");" \
    "load average $(cut -d' ' -f1 /proc/loadavg)"
  if [ $status = FAIL ]; then
    failed=$((failed + 1))
    sed -n '/The following tests FAILED/,$p' "$logs/run$i.txt"
  fi
done
echo "$((runs - failed)) of $runs runs passed (stress-ng: $stress; logs: $logs)"
[ $failed -eq 0 ]
