#!/usr/bin/env bash
# A lit-serve build with one DDS vendor (docs/serving.md, "One vendor or both"), checked from the outside:
#   1. configured with LIT_WITH_<other>=OFF and the other vendor's CMake packages made unfindable, so nothing
#      of it can reach the build; the server and the client tools built;
#   2. ldd: no library of the other vendor linked into any of them;
#   3. the shipped policy served on the vendor to lit-client (an action chunk comes back), and a request for
#      the other vendor refused by name.
# Usage: scripts/build_single_vendor.sh fastdds|cyclone [BUILD_DIR (default build-VENDOR)]   DOMAIN (default 178/179)
set -euo pipefail
cd "$(dirname "$0")/.."
vendor=${1:?usage: scripts/build_single_vendor.sh fastdds|cyclone [BUILD_DIR]}
case $vendor in
  fastdds) off=CYCLONE other=cyclone other_libs='libddsc' domain=${DOMAIN:-178}
           hide=(-DCMAKE_DISABLE_FIND_PACKAGE_CycloneDDS=ON) ;;
  cyclone) off=FASTDDS other=fastdds other_libs='libfastrtps|libfastcdr' domain=${DOMAIN:-179}
           hide=(-DCMAKE_DISABLE_FIND_PACKAGE_fastrtps=ON -DCMAKE_DISABLE_FIND_PACKAGE_fastcdr=ON) ;;
  *) echo "unknown vendor '$vendor' (fastdds or cyclone)" >&2; exit 2 ;;
esac
dir=${2:-build-$vendor}

cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DLIT_WITH_$off=OFF "${hide[@]}" \
  -DLIT_BUILD_TESTS=OFF -DLIT_BUILD_BENCH=OFF -DLIT_WITH_TORCH=OFF -DLIT_WITH_MUJOCO=OFF -DLIT_WITH_PYTHON=OFF
tools=(server/lit-server client/lit-client client/lit-load client/lit-admin client/lit-echo)
cmake --build "$dir" -j"$(nproc)" --target $(for t in "${tools[@]}"; do basename "$t"; done)

for t in "${tools[@]}"; do
  if ldd "$dir/$t" | grep -E "$other_libs"; then
    echo "single vendor ($vendor): $t links a library of $other (above)" >&2; exit 1
  fi
done

log=$(mktemp)
trap 'kill "$server" 2>/dev/null || true; rm -f "$log"' EXIT
"$dir/server/lit-server" --config configs/server.yaml --vendor "$vendor" --domain "$domain" --http-port 0 \
  --threads 1 --model default=models/default.safetensors > "$log" 2>&1 &
server=$!
query=(--domain "$domain" --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png
       --instruction "put the red cube on the plate" --state 0,0,0.2,0,0,0,0.04,0.04)
if ! "$dir/client/lit-client" --vendor "$vendor" "${query[@]}"; then
  echo "single vendor ($vendor): lit-client got no chunk; the server's log:" >&2; cat "$log" >&2; exit 1
fi
if out=$("$dir/client/lit-client" --vendor "$other" "${query[@]}" 2>&1); then
  echo "single vendor ($vendor): lit-client --vendor $other succeeded in a build without it" >&2; exit 1
fi
grep -q "has no $other adapter" <<< "$out" || { echo "unexpected refusal: $out" >&2; exit 1; }
kill "$server" && wait "$server"
echo "single vendor ($vendor): built without $other, links none of it, serves a chunk; $other refused by name"
