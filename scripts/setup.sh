#!/usr/bin/env bash
# Installs every Debian package lit-serve needs. Idempotent: apt-get skips what is already installed.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  # inference engine
  libeigen3-dev libopencv-dev libopenblas-dev nlohmann-json3-dev libyaml-cpp-dev libspdlog-dev libcli11-dev
  libdnnl-dev  # oneDNN: bf16 and fp32 products (bench_engine's BM_DnnlGemm; issue 12)
  ocl-icd-opencl-dev  # dnnl-config.cmake finds OpenCL; only a Recommends of libdnnl-dev, skipped with --no-install-recommends
  # training
  libtorch-dev libhdf5-dev libgloo-dev  # libgloo-dev: the headers of c10d's ProcessGroupGloo (data-parallel lit-train)
  # TorchScript policies: exported by examples/torchscript and made by the tests (python3-torch is libtorch's 1.13);
  # python3-h5py reads the sim's demonstrations for examples/torchscript/train.py
  python3-torch python3-h5py
  # DDS, both vendors (with their DDS Security plugins: built into libfastrtps, libddsc0debian for Cyclone)
  libfastrtps-dev libfastcdr-dev fastdds-tools cyclonedds-dev cyclonedds-tools
  # the server's HTTP endpoints (health, Prometheus metrics); prometheus itself for promtool and the scrape test
  prometheus-cpp-dev libcpp-httplib-dev prometheus
  # the openpi WebSocket front end (Boost.Beast, msgpack-cxx) and its Python test client
  libboost-dev libmsgpack-cxx-dev python3 python3-websockets python3-msgpack python3-numpy
  # the experiment's report plots (scripts/experiment_report.py)
  python3-matplotlib
  # the Python binding of the client (python/)
  pybind11-dev python3-dev
  # simulation (libqhull-dev: mujoco's CMake target names its include dir; libgl1-mesa-dri: llvmpipe for EGL)
  libmujoco-dev libqhull-dev libegl-dev libegl-mesa0 libgl-dev libgl1-mesa-dri
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  stress-ng  # the timing tests under load (scripts/stress_tests.sh)
  # fuzzing and sanitizers; openssl also makes the secure mode's keystore (scripts/make_keystore.sh)
  clang libclang-rt-dev openssl
  # the network path test: namespaces, a veth pair, tc (iproute2)
  iproute2
  # the Debian packages: manual pages from the tools' --help, and lintian's check of the built .debs
  help2man lintian
)

sudo_cmd=()
[ "$(id -u)" = 0 ] || sudo_cmd=(sudo)
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update
"${sudo_cmd[@]}" apt-get install -y --no-install-recommends "${packages[@]}"
