#!/usr/bin/env bash
# The discovery-server client profile, rendered by make_profiles.py for a fast-discovery-server
# started here on a free loopback port: two participants made from it discover each other
# only through that server (CLIENT participants do no multicast discovery) and exchange tasks.
#   qos_discovery_test.sh QOS_VARIANTS_TEST_BINARY SOURCE_DIR
set -euo pipefail
BIN=$1
SRC=$2
PY=/usr/bin/python3
command -v fast-discovery-server >/dev/null || { echo "fast-discovery-server missing (fastdds-tools)" >&2; exit 1; }
TMP=$(mktemp -d)
SERVER=
cleanup() {
  if [ -n "$SERVER" ] && kill -0 "$SERVER" 2>/dev/null; then
    kill -INT "$SERVER"  # SIGINT: SIGTERM leaves its shared-memory files (FASTDDS_NOTES.md)
    for _ in $(seq 50); do kill -0 "$SERVER" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$SERVER" 2>/dev/null || true
  fi
  rm -rf "$TMP"
}
trap cleanup EXIT
PORT=$($PY -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
# A clean start: no profiles file from the environment or the working directory.
cd "$TMP"
env -u FASTRTPS_DEFAULT_PROFILES_FILE SKIP_DEFAULT_XML_FILE=1 \
  fast-discovery-server -i 0 -l 127.0.0.1 -p "$PORT" > "$TMP/server.log" 2>&1 &
SERVER=$!
for _ in $(seq 100); do
  grep -qi ":$(printf '%04X' "$PORT") " /proc/net/udp && break
  kill -0 "$SERVER" 2>/dev/null || { cat "$TMP/server.log" >&2; exit 1; }
  sleep 0.1
done
# A host name, not an address: make_profiles.py resolves it.
$PY "$SRC/deploy/qos/make_profiles.py" --discovery-server "localhost:$PORT" --out "$TMP/client.xml"
grep -q "<address>127.0.0.1</address>" "$TMP/client.xml"
grep -q "<port>$PORT</port>" "$TMP/client.xml"
POWERFLEX_TEST_QOS_FILE="$TMP/client.xml" POWERFLEX_TEST_QOS_KIND=discovery_client \
  POWERFLEX_TEST_DS_PORT="$PORT" POWERFLEX_TEST_DS_LIVE=1 SKIP_DEFAULT_XML_FILE=1 "$BIN"
