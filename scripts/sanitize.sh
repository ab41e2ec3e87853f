#!/usr/bin/env bash
# Builds a sanitizer preset of CMakePresets.json and runs the whole test suite under it:
#   bash scripts/sanitize.sh [asan|tsan]    (default asan: AddressSanitizer + UndefinedBehaviorSanitizer)
# Every executable of the build carries its sanitizer options and third-party suppressions
# (tests/sanitizer_options.cpp.in, tests/lsan.supp, tests/tsan.supp), so the lit-server processes the
# loopback tests spawn run sanitized too. Extra arguments go to ctest (e.g. -R test_policy, -LE slow).
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-asan}
shift || true
case "$preset" in
  asan | tsan) ;;
  *) echo "usage: $0 [asan|tsan] [ctest arguments...]" >&2; exit 2 ;;
esac
start=$(date +%s)
cmake --preset "$preset" >/dev/null
cmake --build "build-$preset" -j"$(nproc)"
built=$(date +%s)
# sanitized code runs 2-15x slower: a generous per-test timeout; one test per core.
# build-$preset/ctest-junit.xml: what ran and what skipped, for .ci/check_skips.py
ctest --test-dir "build-$preset" --output-on-failure -j"$(nproc)" --timeout 900 --output-junit ctest-junit.xml "$@"
echo "sanitize.sh $preset: build $((built - start)) s, tests $(($(date +%s) - built)) s"
