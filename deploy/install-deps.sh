#!/usr/bin/env bash
# Installs the Debian 12 packages powerflex needs, only those missing. Idempotent.
# Usage: deploy/install-deps.sh [--peers | --build-only]
#   --peers: also the benchmarks' PyTorch peer (python3-torch, about 160 MB installed;
#            bench/target_peer.py), which .ci/run installs for its smoke test.
#   --build-only: only what building the binaries needs (tests and benchmarks off), as in the
#            build stage of deploy/docker/Dockerfile.
set -euo pipefail
PEERS=0
BUILD_ONLY=0
for arg in "$@"; do
  case "$arg" in
    --peers) PEERS=1 ;;
    --build-only) BUILD_ONLY=1 ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "deploy/install-deps.sh: unknown option $arg (see --help)" >&2; exit 2 ;;
  esac
done

if [ "$PEERS" -eq 1 ] && [ "$BUILD_ONLY" -eq 1 ]; then
  echo "deploy/install-deps.sh: --peers and --build-only exclude each other" >&2; exit 2
fi

# Building the binaries with POWERFLEX_BUILD_TESTS=OFF and POWERFLEX_BUILD_BENCH=OFF.
COMPILE_PKGS=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools
  nlohmann-json3-dev libtomlplusplus-dev libcli11-dev libspdlog-dev libssl-dev
)
# The tests, benchmarks and tools around them.
BUILD_PKGS=(
  "${COMPILE_PKGS[@]}"
  libgtest-dev libgmock-dev libbenchmark-dev
  time   # /usr/bin/time: peak RSS of the processes bench/run.sh starts
  clang libclang-rt-dev libomp-dev   # the libFuzzer build of tests/fuzz/run.sh (ctest fuzz_short)
  python3
  openssl tcpdump  # deploy/security/make-pki.sh; tests/security/security_test.sh capture
  cyclonedds-dev cyclonedds-tools  # tests/interop: a Cyclone DDS client (C API, idlc) of the service
  # tests/deploy and `powerflex plot`: compose validation, manifest parsing, the figures
  docker-compose python3-yaml python3-matplotlib
  python3-kubernetes  # tests/deploy/k8s_manifests_test.py: the Kubernetes API schema (its models)
  python3-scipy  # bench/fit_peer.py: the fit's peer (SciPy least_squares, MINPACK LM)
)
if [ "$PEERS" -eq 1 ]; then
  BUILD_PKGS+=(python3-torch)  # bench/target_peer.py: the Bellman kernel's PyTorch peer
fi
if [ "$BUILD_ONLY" -eq 1 ]; then
  BUILD_PKGS=("${COMPILE_PKGS[@]}")
fi

missing=()
for p in "${BUILD_PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "powerflex: installing missing Debian packages: ${missing[*]}" >&2
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    SUDO=sudo
  else
    echo "powerflex: not root and no sudo; install these packages first: ${missing[*]}" >&2
    exit 1
  fi
else
  SUDO=
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
