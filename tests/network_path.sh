#!/usr/bin/env bash
# The network path (issue 15): lit-server and a robot in two network namespaces made here, joined by a veth pair
# (10.231.0.1 and .2, nothing else on either side), with the shipped non-loopback profiles of both vendors and
# with the Fast DDS discovery server:
#   1. discovery and chunks equal to lit-infer's, each vendor serving the other's robot, and through a discovery
#      server (configs/qos/fastdds_discovery.xml with the server namespace's address);
#   2. a partition under load: the link goes down for 4 s and comes back; the same lit-load process gets OK
#      replies again afterwards, only from this server's version, without a restart;
#   3. a bandwidth-limited link (tc tbf, 8 Mbit/s): round trips with PNG and with raw images, and their bytes.
# Skipped (exit 77) where network namespaces are not permitted (not root, or no CAP_NET_ADMIN in a container).
#   tests/network_path.sh [BUILD_DIR] [DOMAIN]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build}
domain=${2:-151}
skip() { echo "network path test skipped: $1"; exit 77; }
fail() { echo "network path test FAILED: $1"; exit 1; }
[ "$(id -u)" = 0 ] || skip "needs root for ip netns"
command -v ip > /dev/null || skip "no ip (iproute2)"
tag=$$
srv=litsrv$tag rob=litrob$tag vs=vs$tag vr=vr$tag
ip netns add "$srv" 2> /dev/null || skip "ip netns add is not permitted here"
tmp=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2> /dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2> /dev/null || true; done
  ip netns del "$srv" 2> /dev/null || true
  ip netns del "$rob" 2> /dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
ip netns add "$rob"
ip link add "$vs" type veth peer name "$vr"
ip link set "$vs" netns "$srv"
ip link set "$vr" netns "$rob"
for side in "$srv $vs 10.231.0.1" "$rob $vr 10.231.0.2"; do
  set -- $side
  ip -n "$1" addr add "$3/24" dev "$2"
  ip -n "$1" link set lo up
  ip -n "$1" link set "$2" up
  ip -n "$1" route add 224.0.0.0/4 dev "$2"  # SPDP multicast leaves through the veth
done

# a realistic observation: the simulator's first frames of a task (PNG), else the repository's examples
obs=(--image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png)
if [ -x "$bin/sim/lit-sim" ] && "$bin/sim/lit-sim" render --task goal_red_cube_plate --size 64 --out "$tmp/frames" > /dev/null 2>&1; then
  obs=(--image "agentview=$tmp/frames/agentview.png" --image "wrist=$tmp/frames/wrist.png")
fi
ask=("${obs[@]}" --instruction "put the red cube on the plate" --state 0.1,-0.05,0.2,0,0,0.3,0.02,-0.02 --seed 7)
model=models/default.safetensors
want=$("$bin/models/lit-infer" --checkpoint "$model" --threads 1 "${ask[@]}" | grep '^  a\[')
network=(--fastdds-profiles configs/qos/fastdds.xml --cyclone-config configs/qos/cyclone.xml)

start_server() {  # VENDOR PROFILE-FLAGS...
  local vendor=$1; shift
  ip netns exec "$srv" env OMP_NUM_THREADS=1 "$bin/server/lit-server" --config configs/server.yaml --http-port 0 \
    --repository "$tmp" --model "default=$model" --vendor "$vendor" --domain "$domain" --log-level warn \
    --set "dds.fastdds_profiles=$1" --set dds.cyclone_config=configs/qos/cyclone.xml \
    --set models.precision=fp32 &  # lit-infer's products: the shipped auto serves bf16 on a CPU with it
  pids+=($!)
  server=$!
}
stop_server() { kill -TERM "$server"; wait "$server" || fail "lit-server exited with an error"; }
robot_chunk() {  # VENDOR PROFILE-FLAGS... ; prints the chunk lit-client got
  local vendor=$1; shift
  ip netns exec "$rob" "$bin/client/lit-client" --vendor "$vendor" --domain "$domain" "$@" --wait-ms 20000 \
    --timeout-ms 5000 "${ask[@]}" > "$tmp/client.out" 2>&1 || { cat "$tmp/client.out"; fail "lit-client ($vendor) got no answer"; }
  grep '^  a\[' "$tmp/client.out"
}

# 1. discovery and correct chunks across the link, each vendor serving the other's robot
for pair in "fastdds cyclone" "cyclone fastdds"; do
  set -- $pair
  start_server "$1" configs/qos/fastdds.xml
  got=$(robot_chunk "$2" "${network[@]}")
  [ "$got" = "$want" ] || fail "$1 server, $2 robot: the chunk differs from lit-infer's"
  echo "$1 server, $2 robot across the veth: chunk equal to lit-infer's ($(grep -o 'first answer [0-9]* ms' "$tmp/client.out"))"
  stop_server
done
# ... and through a Fast DDS discovery server in the server's namespace (no multicast needed)
# (the server binary itself: `fastdds discovery` is a wrapper whose child outlived the wrapper's SIGTERM, one
# leaked discovery server per run)
if command -v fast-discovery-server > /dev/null; then
  sed 's#<address>discovery</address>#<address>10.231.0.1</address>#' configs/qos/fastdds_discovery.xml > "$tmp/discovery.xml"
  ip netns exec "$srv" fast-discovery-server -i 0 -l 10.231.0.1 -p 11811 > "$tmp/discovery.log" 2>&1 &
  pids+=($!)
  start_server fastdds "$tmp/discovery.xml"
  got=$(robot_chunk fastdds --fastdds-profiles "$tmp/discovery.xml")
  [ "$got" = "$want" ] || fail "discovery server: the chunk differs from lit-infer's"
  echo "fastdds through the discovery server at 10.231.0.1:11811: chunk equal to lit-infer's"
  stop_server
fi

# 2. a partition under load, then heal: twelve 2 s steps of 4 closed-loop robots (1 s timeouts) in one lit-load
# process; the link goes down 8 s after it starts and comes back 4 s later. Steps are told apart by their start
# times: those that ended before the link went down are all OK, one during it lost replies, and every step that
# began 2 s after the link came back is all OK again, from this server's model: recovered without a restart.
start_server cyclone configs/qos/fastdds.xml
ip netns exec "$rob" "$bin/client/lit-load" --vendor cyclone --domain "$domain" "${network[@]}" "${obs[@]}" \
  --concurrency 4,4,4,4,4,4,4,4,4,4,4,4 --duration-s 2 --warmup-s 0 --timeout-ms 1000 --wait-ms 20000 \
  --json "$tmp/partition.json" > "$tmp/partition.out" 2>&1 &
load=$!
pids+=($load)
sleep 8
down=$(date +%s.%N)
ip -n "$rob" link set "$vr" down
sleep 4
ip -n "$rob" link set "$vr" up
up=$(date +%s.%N)
wait "$load" || true
python3 - "$tmp/partition.json" "$down" "$up" << 'EOF' || { cat "$tmp/partition.out"; fail "partition and heal"; }
import json, sys
steps = json.load(open(sys.argv[1]))
down, up = float(sys.argv[2]), float(sys.argv[3])
before = [s for s in steps if s["start_unix_s"] + 2 < down]
during = [s for s in steps if s["start_unix_s"] < up and s["start_unix_s"] + 2 > down]
after = [s for s in steps if s["start_unix_s"] > up + 2]
ok = lambda s: s["status"]["OK"] > 0 and s["no_reply"] == 0 and s["status"]["OK"] == s["requests"]
print("partition: %d steps before (OK %s), %d during (no reply %s), %d after heal (OK %s)" % (
    len(before), [s["status"]["OK"] for s in before], len(during), [s["no_reply"] for s in during],
    len(after), [s["status"]["OK"] for s in after]))
assert before and all(ok(s) for s in before), "traffic before the partition was not clean"
assert any(s["no_reply"] > 0 for s in during), "the link going down did not show"
assert after and all(ok(s) for s in after), "not every step after the heal was answered"
for s in steps:  # one server, one model: nothing answered by anyone else
    assert all(v.startswith("default@") for v in s.get("versions", {})), s.get("versions")
EOF
stop_server

# 3. a bandwidth-limited link: 8 Mbit/s each way, one robot, PNG and raw images
for dev in "$srv $vs" "$rob $vr"; do
  set -- $dev
  tc -n "$1" qdisc add dev "$2" root tbf rate 8mbit burst 32kbit latency 400ms
done
start_server cyclone configs/qos/fastdds.xml
for kind in png raw; do
  flag=(); [ $kind = raw ] && flag=(--raw)
  ip netns exec "$rob" "$bin/client/lit-load" --vendor cyclone --domain "$domain" "${network[@]}" "${obs[@]}" "${flag[@]}" \
    --concurrency 1 --duration-s 3 --warmup-s 1 --timeout-ms 5000 --wait-ms 20000 --json "$tmp/$kind.json" > /dev/null
done
python3 - "$tmp/png.json" "$tmp/raw.json" "${obs[1]#*=}" "${obs[3]#*=}" << 'EOF' || fail "bandwidth-limited link"
import json, os, struct, sys
png, raw = (json.load(open(f))[0] for f in sys.argv[1:3])
png_bytes = sum(os.path.getsize(f) for f in sys.argv[3:5])
raw_bytes = 0
for f in sys.argv[3:5]:
    w, h = struct.unpack(">II", open(f, "rb").read()[16:24])
    raw_bytes += w * h * 3
for name, s in (("png", png), ("raw", raw)):
    assert s["status"]["OK"] > 0 and s["status"]["OK"] == s["requests"], f"{name}: not every request answered"
print("8 Mbit/s link: PNG %d bytes per request, p50 %.1f ms; raw %d bytes, p50 %.1f ms" %
      (png_bytes, png["p50_ms"], raw_bytes, raw["p50_ms"]))
# the larger payload takes longer on a slow link (at 8 Mbit/s a KiB costs about 1 ms)
small, large = (png, raw) if png_bytes < raw_bytes else (raw, png)
assert small["p50_ms"] < large["p50_ms"], "the smaller payload was not faster on the limited link"
EOF
stop_server
echo "network path: discovery, chunks, partition and heal, and the limited link all as expected"
