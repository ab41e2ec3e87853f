#!/usr/bin/env bash
# Builds the libFuzzer targets with clang + ASan/UBSan and runs each for FUZZ_SECONDS (default 60) from a
# generated seed corpus. Any crash is kept under build-fuzz/crashes/ and makes the script fail.
# FUZZ_TARGETS picks some of them (default: checkpoint image request).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${FUZZ_SECONDS:-60}
targets=${FUZZ_TARGETS:-checkpoint image request}
CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DLIT_BUILD_FUZZ=ON \
  -DLIT_SANITIZE="address;undefined" -DLIT_BUILD_TESTS=OFF -DLIT_BUILD_BENCH=OFF \
  -DLIT_WITH_TORCH=OFF -DLIT_WITH_DDS=ON -DLIT_WITH_MUJOCO=OFF >/dev/null
# DDS on for the request target's IDL types and server code (only the targets below are built)
cmake --build build-fuzz -j"$(nproc)" --target $(printf 'fuzz_%s ' $targets) lit-ckpt

corpus=build-fuzz/corpus
mkdir -p "$corpus/checkpoint" "$corpus/image" "$corpus/request" build-fuzz/crashes
# checkpoint seeds: tiny valid checkpoints of several variants
for cond in lit baseline stage1; do
  build-fuzz/models/lit-ckpt init --config configs/models/small.yaml --out "$corpus/checkpoint/$cond.safetensors" \
    --set d_model=16 --set n_layers=1 --set n_heads=2 --set image_size=16 --set n_latents=4 --set horizon=2 \
    --set conditioning=$cond --set pose_decoder=none >/dev/null
done
# image seeds: [encoding][width][height] + bytes, for the example PNGs and a raw 4x4 image
for f in examples/obs/*.png; do { printf '\x02\x00\x00'; cat "$f"; } > "$corpus/image/$(basename "$f")"; done
{ printf '\x00\x04\x04'; head -c 48 /dev/urandom; } > "$corpus/image/raw4x4"
# request seeds: serialized valid, invalid and ping requests and structured-mode inputs, written by the target
if [[ " $targets " == *" request "* ]]; then
  LIT_FUZZ_WRITE_SEEDS="$corpus/request" build-fuzz/tests/fuzz/fuzz_request
fi

status=0
for target in $targets; do
  echo "== fuzz_$target for ${seconds}s"
  if ! build-fuzz/tests/fuzz/fuzz_$target "$corpus/$target" -max_total_time="$seconds" -max_len=65536 \
       -artifact_prefix=build-fuzz/crashes/$target- -print_final_stats=1 2>&1 | tail -n 12; then
    status=1
  fi
done
exit $status
