#!/usr/bin/env bash
# The install-time step of a secured deployment: makes the PKI once and lays out, per role, the
# only files a process of that role needs. Run by compose's one-shot `pki` service (into its
# volumes) and by deploy/k8s/make-secrets.sh (which turns each role's directory into a Secret).
#
#   install-pki.sh CA_DIR ROLES_DIR [make-pki.sh options: --prefix P --domain D --days N ...]
#
# CA_DIR: where make-pki.sh writes everything, the CA key included; made only when CA_DIR has no
#   ca.pem yet (a rerun keeps the CA and every identity; the options are then ignored).
# ROLES_DIR/<role>/ for role in coordinator worker controller client: ca.pem, governance.p7s,
#   <role>.pem, <role>.key (0600) and permissions_<role>.p7s, rewritten at every run. Never the
#   CA key, never another role's key. The entrypoint (deploy/docker/entrypoint.sh) renders the
#   role's profile from these (POWERFLEX_PKI_DIR=ROLES_DIR/<role>).
# A ROLES_DIR/<role> that is a mount point of its own (compose: one volume per role) is filled
# in place. See deploy/security/README.md, "Deployments".
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
die() { echo "install-pki.sh: $*" >&2; exit 2; }
[ $# -ge 2 ] || die "usage: install-pki.sh CA_DIR ROLES_DIR [make-pki.sh options]"
CA_DIR=$1
ROLES_DIR=$2
shift 2
case "$CA_DIR$ROLES_DIR" in -*) die "usage: install-pki.sh CA_DIR ROLES_DIR [make-pki.sh options]" ;; esac
if [ -e "$CA_DIR/ca.pem" ]; then
  echo "install-pki.sh: $CA_DIR/ca.pem exists: keeping the PKI (options ignored)"
else
  "$HERE/make-pki.sh" "$CA_DIR" "$@"
fi
umask 077
for role in coordinator worker controller client; do
  dir=$ROLES_DIR/$role
  mkdir -p "$dir"
  for f in ca.pem governance.p7s "$role.pem" "$role.key" "permissions_$role.p7s"; do
    [ -f "$CA_DIR/$f" ] || die "$CA_DIR/$f missing: not a PKI of make-pki.sh"
    cp "$CA_DIR/$f" "$dir/$f.tmp"
    mv -f "$dir/$f.tmp" "$dir/$f"
  done
  chmod 644 "$dir/ca.pem" "$dir/governance.p7s" "$dir/$role.pem" "$dir/permissions_$role.p7s"
  chmod 600 "$dir/$role.key"
  # Only the role's own files: anything else (an older layout, a stray key) is removed.
  for f in "$dir"/* "$dir"/.[!.]*; do
    [ -e "$f" ] || continue
    case "$(basename "$f")" in
      ca.pem | governance.p7s | "$role.pem" | "$role.key" | "permissions_$role.p7s") ;;
      *) rm -rf "$f" ;;
    esac
  done
done
echo "install-pki.sh: role files of $CA_DIR in $ROLES_DIR/{coordinator,worker,controller,client}"
