#!/usr/bin/env bash
# Builds and runs the whole test suite (GoogleTest through ctest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh "$@"
# build/ctest-junit.xml: what ran and what skipped, for .ci/check_skips.py
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 600 --output-junit ctest-junit.xml
