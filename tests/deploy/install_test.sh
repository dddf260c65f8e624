#!/usr/bin/env bash
# `cmake --install` into a temporary prefix, then a tiny consumer project (consumer/) found
# through find_package(powerflex CONFIG REQUIRED) against that prefix only, built and run.
#
#   install_test.sh BUILD_DIR SOURCE_DIR [idl]
#   idl: the consumer also links powerflex::idl (COMPONENTS idl)
set -euo pipefail
BUILD=$1
SRC=$2
WITH_IDL=OFF
[ "${3:-}" = idl ] && WITH_IDL=ON
TMP=$(mktemp -d -t pf-install-XXXXXX)
trap 'rc=$?; [ $rc -eq 0 ] && rm -rf "$TMP"; exit $rc' EXIT
fail() { echo "FAIL: $*"; exit 1; }

cmake --install "$BUILD" --prefix "$TMP/prefix" > "$TMP/install.log" || {
  cat "$TMP/install.log"; fail "cmake --install failed"; }
P=$TMP/prefix
for f in bin/powerflex bin/check-health include/powerflex/core/mlp.h \
         include/powerflex/core/vehicle_model.h include/powerflex/io/config_loader.h \
         lib/cmake/powerflex/powerflexConfig.cmake lib/cmake/powerflex/powerflexConfigVersion.cmake \
         lib/cmake/powerflex/powerflexTargets.cmake share/powerflex/data/fc_prius_jpn_fuel_map.csv \
         share/powerflex/configs/paper.toml share/powerflex/plot/powerflex_plot.py; do
  [ -e "$P/$f" ] || fail "not installed: $f"
done
if [ "$WITH_IDL" = ON ]; then
  for f in bin/powerflex-coordinator bin/powerflex-worker bin/powerflex-controller \
           include/powerflex/idl/conversion.h include/powerflex/idl/powerflex.h \
           include/powerflex/idl/powerflexPubSubTypes.h share/powerflex/idl/powerflex.idl \
           share/powerflex/qos/powerflex_profiles.xml share/powerflex/qos/powerflex_lan.xml \
           lib/cmake/powerflex/powerflexIdlTargets.cmake; do
    [ -e "$P/$f" ] || fail "not installed: $f"
  done
  for b in powerflex-coordinator powerflex-worker powerflex-controller; do
    "$P/bin/$b" --version | grep -q "^$b " || fail "$b --version"
  done
  [ -x "$P/share/powerflex/qos/make_profiles.py" ] || fail "not installed: make_profiles.py"
  # The container image's entrypoint only with --component container (deploy/docker/Dockerfile).
  [ ! -e "$P/bin/powerflex-entrypoint" ] || fail "a full install has the container entrypoint"
  cmake --install "$BUILD" --prefix "$TMP/container" --component container > /dev/null ||
    fail "cmake --install --component container"
  [ -x "$TMP/container/bin/powerflex-entrypoint" ] || fail "--component container: no entrypoint"
  # The runtime component: what the image gets; no headers, libraries or package config.
  cmake --install "$BUILD" --prefix "$TMP/runtime" --component runtime > /dev/null ||
    fail "cmake --install --component runtime"
  for f in bin/powerflex bin/powerflex-coordinator bin/powerflex-worker bin/powerflex-controller \
           bin/check-health share/powerflex/qos/make_profiles.py \
           share/powerflex/qos/powerflex_profiles.xml share/powerflex/configs/paper.toml \
           share/powerflex/data/cycle_udds.csv; do
    [ -e "$TMP/runtime/$f" ] || fail "--component runtime: not installed: $f"
  done
  for d in include lib; do
    [ ! -e "$TMP/runtime/$d" ] || fail "--component runtime installs $d/"
  done
  # DDS Security's scripts (the image's pki service and entrypoint run them from here), and
  # make-pki.sh's default base profiles at ../qos from them.
  for f in make-pki.sh install-pki.sh make_profiles.py; do
    [ -x "$TMP/runtime/share/powerflex/security/$f" ] ||
      fail "--component runtime: not installed: share/powerflex/security/$f"
  done
  [ -f "$TMP/runtime/share/powerflex/security/../qos/powerflex_profiles.xml" ] ||
    fail "--component runtime: make-pki.sh's base profiles (../qos) missing"
fi
"$P/bin/powerflex" --version | grep -q "^powerflex " || fail "powerflex --version"

# Only the temporary prefix may provide the package (no user or system package registry).
cmake -S "$SRC/tests/deploy/consumer" -B "$TMP/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$P" -DWITH_IDL=$WITH_IDL -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF \
  -DCMAKE_FIND_USE_SYSTEM_PACKAGE_REGISTRY=OFF > "$TMP/configure.log" 2>&1 || {
  cat "$TMP/configure.log"; fail "the consumer does not configure"; }
grep -q "powerflex 0.1.0 from $P/lib/cmake/powerflex" "$TMP/configure.log" ||
  { cat "$TMP/configure.log"; fail "powerflex was not found in the temporary prefix"; }
cmake --build "$TMP/consumer" > "$TMP/build.log" 2>&1 || { cat "$TMP/build.log"; fail "the consumer does not build"; }
"$TMP/consumer/consumer" || fail "the consumer's checks failed"
echo "PASS: installed into $P; consumer (idl: $WITH_IDL) built and ran"
