#!/usr/bin/env bash
# The install-time PKI step of the Kubernetes deployment: makes the PKI (once) in PKI_DIR, on
# the machine you install from and outside the repository, and prints one Secret per role for
# `kubectl apply -f -`:
#
#   deploy/k8s/make-secrets.sh PKI_DIR [--namespace NS] [make-pki.sh options] | kubectl apply -f -
#   e.g. deploy/k8s/make-secrets.sh ~/powerflex-pki --prefix powerflex --domain 0 | kubectl apply -f -
#
# The prefix and domain must be the ConfigMap's (deploy/k8s/job-config.yaml; defaults
# powerflex and 0). PKI_DIR/ca holds everything make-pki.sh writes, the CA key included: keep it
# there (or offline), it is never put in a Secret. A rerun keeps the PKI and prints the same
# Secrets. Secret powerflex-pki-<role> (role = coordinator, worker, controller, client) holds
# only ca.pem, governance.p7s, <role>.pem, <role>.key and permissions_<role>.p7s
# (deploy/security/install-pki.sh lays them out in PKI_DIR/roles/<role>); each pod mounts its
# role's Secret read-only at /etc/powerflex/pki (the one-job coordinator and the training service
# the coordinator's, the online controller the client's). See deploy/security/README.md.
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
die() { echo "make-secrets.sh: $*" >&2; exit 2; }
[ $# -ge 1 ] || die "usage: make-secrets.sh PKI_DIR [--namespace NS] [make-pki.sh options]"
PKI=$1
shift
case "$PKI" in -*) die "usage: make-secrets.sh PKI_DIR [--namespace NS] [make-pki.sh options]" ;; esac
NAMESPACE=
OPTS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --namespace) [ $# -ge 2 ] || die "--namespace needs a value"; NAMESPACE=$2; shift 2 ;;
    *) OPTS+=("$1"); shift ;;
  esac
done
if [ -n "$NAMESPACE" ]; then
  [[ "$NAMESPACE" =~ ^[a-z0-9]([-a-z0-9]*[a-z0-9])?$ ]] ||
    die "--namespace '$NAMESPACE': expected a DNS-1123 label"
fi
PKI=$(realpath -m "$PKI")
case "$PKI/" in
  "$REPO/"*) die "$PKI is inside the repository $REPO: private keys must stay out of it" ;;
esac
mkdir -p "$PKI"
"$HERE/../security/install-pki.sh" "$PKI/ca" "$PKI/roles" ${OPTS[@]+"${OPTS[@]}"} >&2
python3 - "$PKI/roles" "$NAMESPACE" <<'PY'
import base64, os, sys
roles_dir, namespace = sys.argv[1:]
for role in ("coordinator", "worker", "controller", "client"):
    files = ["ca.pem", "governance.p7s", role + ".pem", role + ".key", "permissions_%s.p7s" % role]
    print("---")
    print("# DDS Security files of the %s role (deploy/k8s/make-secrets.sh)." % role)
    print("apiVersion: v1\nkind: Secret\ntype: Opaque\nmetadata:")
    print("  name: powerflex-pki-%s" % role)
    if namespace:
        print("  namespace: %s" % namespace)
    print("  labels:\n    app.kubernetes.io/name: powerflex\n    app.kubernetes.io/component: pki")
    print("data:")
    for f in files:
        with open(os.path.join(roles_dir, role, f), "rb") as fh:
            print("  %s: %s" % (f, base64.b64encode(fh.read()).decode()))
PY
