#!/bin/sh
# Entrypoint of the powerflex image: renders the process's Fast DDS profile, then runs its
# arguments with POWERFLEX_QOS_FILE pointing at it (the processes take it as if given --qos).
#
# DDS Security is on unless POWERFLEX_SECURITY=off (deploy/security/README.md, "Deployments"):
#   POWERFLEX_ROLE      coordinator | worker | controller | client: whose identity and
#                       permissions the process runs with (required when secured)
#   POWERFLEX_PKI_DIR   the role's files (default /etc/powerflex/pki): ca.pem, governance.p7s,
#                       <role>.pem, <role>.key, permissions_<role>.p7s, as
#                       deploy/security/install-pki.sh lays them out (compose: the pki
#                       service; Kubernetes: the Secret of deploy/k8s/make-secrets.sh)
# Discovery (the base profile), the first that is set:
#   POWERFLEX_QOS_FILE  a profiles file of your own (secured: used as the base)
#   POWERFLEX_PEERS=HOST[,HOST...]
#                       simple discovery announced by unicast to these hosts (the coordinator;
#                       names resolved to IPv4, retried up to 60 s while they appear)
#   POWERFLEX_DISCOVERY_SERVER=HOST:PORT
#                       the discovery-server client profile; unsecured only: Fast DDS 2.9.1's
#                       discovery server aborts under DDS Security (an assertion in
#                       SecurityManager::encode_rtps_message, measured)
#   none of them        simple discovery by multicast (powerflex_lan.xml)
# The profile goes to $POWERFLEX_RUN_DIR/qos.xml (default /run/powerflex). Also:
# POWERFLEX_WORKER_ID is exported as the hostname when unset (unique per container or pod;
# the worker's own default, w<pid>, is the same pid 1 in every container).
# POWERFLEX_SHARE_DIR (default /usr/local/share/powerflex) is where the profiles and scripts are
# installed; tests/security/security_test.sh (case deployment) runs this file from the sources.
set -eu
RUN_DIR=${POWERFLEX_RUN_DIR:-/run/powerflex}
SHARE=${POWERFLEX_SHARE_DIR:-/usr/local/share/powerflex}
SECURITY=${POWERFLEX_SECURITY:-on}
die() { echo "powerflex-entrypoint: $*" >&2; exit 2; }

case "$SECURITY" in
  on | off) ;;
  *) die "POWERFLEX_SECURITY='$SECURITY': expected on (the default) or off" ;;
esac

# Not a DDS process and no role (the pki service, a shell, check-health, --help, --version):
# nothing to render.
if [ "$SECURITY" = on ] && [ -z "${POWERFLEX_ROLE:-}" ]; then
  case "${2:-}" in --help | -h | --version) exec "$@" ;; esac
  case "$(basename "${1:-}") ${2:-}" in
    "powerflex-coordinator "* | "powerflex-worker "* | "powerflex-controller "* | \
      "powerflex submit" | "powerflex jobs")
      die "$1 needs POWERFLEX_ROLE (coordinator, worker, controller or client) for its DDS" \
        "Security identity, or POWERFLEX_SECURITY=off to run without DDS Security" ;;
    *) exec "$@" ;;
  esac
fi

mkdir -p "$RUN_DIR"
BASE=
if [ -n "${POWERFLEX_QOS_FILE:-}" ]; then
  BASE=$POWERFLEX_QOS_FILE
elif [ -n "${POWERFLEX_PEERS:-}" ]; then
  python3 "$SHARE/qos/make_profiles.py" --peers "$POWERFLEX_PEERS" --resolve-timeout 60 \
    --out "$RUN_DIR/base.xml"
  BASE=$RUN_DIR/base.xml
elif [ -n "${POWERFLEX_DISCOVERY_SERVER:-}" ]; then
  [ "$SECURITY" = off ] ||
    die "POWERFLEX_DISCOVERY_SERVER needs POWERFLEX_SECURITY=off: Fast DDS 2.9.1's discovery" \
      "server aborts under DDS Security; use POWERFLEX_PEERS"
  python3 "$SHARE/qos/make_profiles.py" \
    --discovery-server "$POWERFLEX_DISCOVERY_SERVER" --resolve-timeout 60 --out "$RUN_DIR/base.xml"
  BASE=$RUN_DIR/base.xml
else
  BASE=$SHARE/qos/powerflex_lan.xml
fi

if [ "$SECURITY" = on ]; then
  ROLE=${POWERFLEX_ROLE:-}
  case "$ROLE" in
    coordinator | worker | controller | client) ;;
    *) die "POWERFLEX_ROLE='$ROLE': expected coordinator, worker, controller or client" \
         "(or POWERFLEX_SECURITY=off to run without DDS Security)" ;;
  esac
  PKI=${POWERFLEX_PKI_DIR:-/etc/powerflex/pki}
  # compose starts every service at once when the engine ignores depends_on's condition
  # (podman-compose 1.0.3): wait for the pki service's files (install-pki.sh writes the
  # permissions last), up to POWERFLEX_PKI_WAIT seconds (default 60).
  waited=0
  while [ ! -r "$PKI/permissions_$ROLE.p7s" ] && [ "$waited" -lt "${POWERFLEX_PKI_WAIT:-60}" ]; do
    sleep 1
    waited=$((waited + 1))
  done
  for f in ca.pem governance.p7s "$ROLE.pem" "$ROLE.key" "permissions_$ROLE.p7s"; do
    [ -r "$PKI/$f" ] ||
      die "$PKI/$f: missing or unreadable. Make the PKI first (compose: the pki service;" \
        "Kubernetes: deploy/k8s/make-secrets.sh; see deploy/security/README.md), or set" \
        "POWERFLEX_SECURITY=off to run without DDS Security"
  done
  python3 "$SHARE/security/make_profiles.py" --base "$BASE" --out "$RUN_DIR/qos.xml" \
    --security ca="$PKI/ca.pem" certificate="$PKI/$ROLE.pem" private_key="$PKI/$ROLE.key" \
    governance="$PKI/governance.p7s" permissions="$PKI/permissions_$ROLE.p7s"
  export POWERFLEX_QOS_FILE="$RUN_DIR/qos.xml"
  # No other profiles file for Fast DDS to load besides it (one from the environment or a
  # DEFAULT_FASTRTPS_PROFILES.xml in the working directory could define the same profile names).
  unset FASTRTPS_DEFAULT_PROFILES_FILE
  export SKIP_DEFAULT_XML_FILE=1
else
  echo "powerflex-entrypoint: POWERFLEX_SECURITY=off: running without DDS Security" >&2
  export POWERFLEX_QOS_FILE="$BASE"
fi
export POWERFLEX_WORKER_ID="${POWERFLEX_WORKER_ID:-$(hostname)}"
exec "$@"
