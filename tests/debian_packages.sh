#!/usr/bin/env bash
# ctest DebianPackages: cpack -G DEB of this build (into a temporary folder), each package's control fields and
# contents checked, lintian run over them (no error allowed; warnings printed) where it is installed, client and
# server unpacked into an empty root and run from there: the unpacked lit-server serves a model (its config and
# QoS profiles from the root's share folder) and the unpacked lit-admin lists it.
#   tests/debian_packages.sh BUILD_DIR SOURCE_DIR DOMAIN [SANITIZERS]
set -euo pipefail
build=$1 src=$2 domain=$3
if [ -n "${4:-}" ]; then
  echo "skipped: a sanitizer build ($4); the Release build checks the packages"
  exit 77
fi
tmp=$(mktemp -d)
server=
cleanup() {
  [ -n "$server" ] && kill "$server" 2>/dev/null && wait "$server" 2>/dev/null
  rm -rf "$tmp"
}
trap cleanup EXIT
(cd "$build" && cpack -G DEB -B "$tmp/debs" > "$tmp/cpack.log") || { cat "$tmp/cpack.log"; exit 1; }
deb() { ls "$tmp"/debs/"$1"_*.deb; }
field() { dpkg-deb -f "$(deb "$1")" "$2"; }
# (whole outputs into variables: grep -q closing a pipe early would fail it under pipefail)
has() {
  local files
  files=$(dpkg-deb -c "$(deb "$1")" | awk '{print $6}')
  grep -qx "\./$2" <<< "$files" || { echo "$1 lacks $2"; exit 1; }
}
depends_on() { grep -q "$2" <<< "$(field "$1" Depends)" || { echo "$1 does not depend on $2"; exit 1; }; }
for p in lit-serve-client lit-serve-server lit-serve-dev; do [ "$(field $p Package)" = $p ] || { echo "no package $p"; exit 1; }; done
depends_on lit-serve-server "lit-serve-client (= "  # the QoS profiles
depends_on lit-serve-server libfastrtps              # dpkg-shlibdeps found its libraries
depends_on lit-serve-client libddsc
depends_on lit-serve-dev cyclonedds-dev
has lit-serve-client usr/bin/lit-client
has lit-serve-client usr/share/lit-serve/configs/qos/fastdds_loopback.xml
has lit-serve-server usr/bin/lit-server
has lit-serve-dev usr/include/lit/client.h
has lit-serve-dev usr/lib/cmake/lit_serve/lit_serveConfig.cmake
packages=(lit-serve-client lit-serve-server lit-serve-dev)
python_deb=$(ls "$tmp"/debs/python3-lit-serve_*.deb 2>/dev/null || true)  # a build with the Python binding
if [ -n "$python_deb" ]; then
  packages+=(python3-lit-serve)
  depends_on python3-lit-serve python3-numpy
  depends_on python3-lit-serve "lit-serve-client (= "
  has python3-lit-serve "$(dpkg-deb -c "$python_deb" | awk '{print $6}' | grep -o 'usr/lib/python3/dist-packages/lit_serve\..*\.so')"
fi
for p in "${packages[@]}"; do
  has $p usr/share/doc/$p/copyright
  has $p usr/share/doc/$p/changelog.gz
done
if [ -d "$build/man" ]; then  # help2man was found at configure time
  for t in lit-client lit-load lit-admin; do has lit-serve-client usr/share/man/man1/$t.1.gz; done
  has lit-serve-server usr/share/man/man1/lit-server.1.gz
fi
if command -v lintian > /dev/null; then
  # a root CI container is fine for lintian's static checks; --fail-on error: policy errors fail the test
  lintian --allow-root --tag-display-limit 0 --fail-on error "$tmp"/debs/*.deb > "$tmp/lintian.out" 2>&1 \
    || { cat "$tmp/lintian.out"; echo "lintian found errors in the packages"; exit 1; }
  echo "lintian: no error; its warnings:"
  cat "$tmp/lintian.out"
else
  echo "lintian not installed: the packages' policy check is skipped"
fi
# no file in two packages
dups=$(for p in "${packages[@]}"; do dpkg-deb -c "$(deb $p)" | awk '$1 !~ /^d/ {print $6}'; done | sort | uniq -d)
[ -z "$dups" ] || { echo "files in two packages: $dups"; exit 1; }

root=$tmp/root
for p in lit-serve-client lit-serve-server; do dpkg-deb -x "$(deb $p)" "$root"; done
"$root/usr/bin/lit-client" --help > /dev/null
if [ -n "$python_deb" ]; then
  dpkg-deb -x "$python_deb" "$root"
  PYTHONPATH=$root/usr/lib/python3/dist-packages /usr/bin/python3 -c "import lit_serve; print('import lit_serve:', lit_serve.__file__)"
fi
cd "$tmp"  # not the source tree: what the tools read must come from the unpacked root
unset LIT_SHARE_DIR
cp "$src/models/default.safetensors" "$tmp/shipped.safetensors"
OMP_NUM_THREADS=1 "$root/usr/bin/lit-server" --config "$root/usr/share/lit-serve/configs/server.yaml" --domain "$domain" \
  --http-port 0 --repository "$tmp" --log-level warn &
server=$!
"$root/usr/bin/lit-admin" --domain "$domain" list > "$tmp/list.out"
cat "$tmp/list.out"
grep -q "shipped" "$tmp/list.out" || { echo "the unpacked server does not serve the model"; exit 1; }
echo "Debian packages: control fields and contents as declared; the unpacked server and lit-admin work"
