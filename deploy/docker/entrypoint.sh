#!/bin/sh
# Entrypoint of the powerflex image: runs its arguments, after two conveniences.
#  - POWERFLEX_DISCOVERY_SERVER=HOST:PORT (and no POWERFLEX_QOS_FILE): renders the
#    discovery-server client profile for that server (HOST resolved to IPv4, retried up to
#    60 s while the server's name appears) to $POWERFLEX_RUN_DIR/qos.xml and points
#    POWERFLEX_QOS_FILE at it; the processes then use it as if given --qos.
#  - POWERFLEX_WORKER_ID is exported as the hostname when unset (unique per container or pod;
#    the worker's own default, w<pid>, is the same pid 1 in every container).
set -eu
RUN_DIR=${POWERFLEX_RUN_DIR:-/run/powerflex}
if [ -n "${POWERFLEX_DISCOVERY_SERVER:-}" ] && [ -z "${POWERFLEX_QOS_FILE:-}" ]; then
  mkdir -p "$RUN_DIR"
  python3 /usr/local/share/powerflex/qos/make_profiles.py \
    --discovery-server "$POWERFLEX_DISCOVERY_SERVER" --resolve-timeout 60 --out "$RUN_DIR/qos.xml"
  export POWERFLEX_QOS_FILE="$RUN_DIR/qos.xml"
fi
export POWERFLEX_WORKER_ID="${POWERFLEX_WORKER_ID:-$(hostname)}"
exec "$@"
