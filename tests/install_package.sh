#!/usr/bin/env bash
# ctest InstallPackage: `cmake --install` of this build into a fresh prefix, then examples/robot (an out-of-tree
# project) built against the installed files only, once with find_package(lit_serve COMPONENTS client) and once
# with the pkg-config file, and both robots run against the installed lit-server started outside the source tree.
#   tests/install_package.sh BUILD_DIR SOURCE_DIR DOMAIN [SANITIZERS]
set -euo pipefail
build=$1 src=$2 domain=$3
if [ -n "${4:-}" ]; then
  echo "skipped: a sanitizer build ($4); the Release build checks the installed package"
  exit 77
fi
tmp=$(mktemp -d)
server=
cleanup() {
  [ -n "$server" ] && kill "$server" 2>/dev/null && wait "$server" 2>/dev/null
  rm -rf "$tmp"
}
trap cleanup EXIT
prefix=$tmp/prefix
cmake --install "$build" --prefix "$prefix" > "$tmp/install.log"
for f in include/lit/client.h include/lit/observation.h include/lit/msg.h lib/cmake/lit_serve/lit_serveConfig.cmake \
         lib/pkgconfig/lit-serve-client.pc share/lit-serve/idl/lit.idl share/lit-serve/configs/qos/fastdds_loopback.xml \
         bin/lit-server bin/lit-client; do
  [ -e "$prefix/$f" ] || { echo "not installed: $f"; exit 1; }
done
# the client's headers include nothing of the engine
! grep -l "lit/policy.h\|lit/config.h" "$prefix"/include/lit/*.h || { echo "an installed header includes the engine"; exit 1; }
# nor anything of a DDS vendor (lit/msg.h is the messages' own mapping)
! grep -l "fastdds/\|fastrtps/\|fastcdr/\|dds/dds.h" "$prefix"/include/lit/*.h || { echo "an installed header includes a DDS vendor"; exit 1; }

# 1. CMake: find_package from the prefix
cmake -S "$src/examples/robot" -B "$tmp/robot" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" > "$tmp/cmake.log"
cmake --build "$tmp/robot" > "$tmp/build.log" || { cat "$tmp/build.log"; exit 1; }
# 2. pkg-config: the same source compiled with the .pc file's flags alone
PKG_CONFIG_PATH=$prefix/lib/pkgconfig c++ -O1 -o "$tmp/robot_pc" "$src/examples/robot/robot.cpp" \
  $(PKG_CONFIG_PATH=$prefix/lib/pkgconfig pkg-config --cflags --libs lit-serve-client)

# the installed server, run from the temporary folder: its config and QoS profiles come from the prefix
cd "$tmp"
export LIT_SHARE_DIR=$prefix/share/lit-serve OMP_NUM_THREADS=1
"$prefix/bin/lit-server" --config "$prefix/share/lit-serve/configs/server.yaml" --domain "$domain" --http-port 0 \
  --repository "$tmp" --model default="$src/models/default.safetensors" --log-level warn &
server=$!
for robot in "$tmp/robot/robot" "$tmp/robot_pc"; do
  "$robot" --domain "$domain" --steps 5 --fastdds-profiles configs/qos/fastdds_loopback.xml | tee "$tmp/robot.out"
  grep -q "5 of 5 requests answered OK" "$tmp/robot.out"
done
# 3. Python: the installed module alone (where the build has the binding), the example's policy loop
if compgen -G "$prefix/lib/python3/dist-packages/lit_serve*.so" > /dev/null; then
  PYTHONPATH=$prefix/lib/python3/dist-packages /usr/bin/python3 "$src/examples/python/policy_loop.py" \
    --domain "$domain" --ticks 5 | tee "$tmp/python.out"
  [ "$(grep -c '^tick [0-9]*: action' "$tmp/python.out")" -eq 5 ] || { echo "the Python loop missed actions"; exit 1; }
  imported=$(PYTHONPATH=$prefix/lib/python3/dist-packages /usr/bin/python3 -c 'import lit_serve; print(lit_serve.__file__)')
  [[ $imported == "$prefix"/* ]] || { echo "imported $imported, not the installed module"; exit 1; }
fi
echo "installed package: headers, CMake config and pkg-config file build a robot, and the Python module runs a policy loop, each getting chunks from the installed lit-server"
