#!/usr/bin/env bash
# The container deployment for real, with Debian's podman (this machine kind has no Docker
# engine): builds the image from deploy/docker/Dockerfile as it is, starts
# deploy/docker/compose.yaml with podman-compose (secured by default: the one-shot pki service,
# a coordinator, two workers, a controller, each with its role's DDS Security identity) on a
# 30-step job (UDDS 190-220 s, configs/paper.toml), and checks
#   - the coordinator's model_digest (its log line and the job directory's summary.json) equals
#     that of `powerflex solve --method adp` run in-process by the image's own binary, in a
#     container of the same image: the same bits, so a difference can only come from the
#     distributed path (DDS between containers, the entrypoint's profile, the volume);
#   - the same digest from the build directory's `powerflex solve` on the host, when BUILD_DIR
#     has one: the image builds the same models as the tested build;
#   - the controller exited 0 having driven the whole window: its trajectory.csv and summary
#     equal the in-process ones;
#   - the deployment ran secured: each role's volume holds exactly its own five PKI files (no
#     CA key, no other role's key), the coordinator's rendered profile enables the three DDS
#     Security plugins with its own files.
# Prints the image size and the build time ("container: image ... MiB, built in ... s").
#
#   container_test.sh BUILD_DIR SOURCE_DIR        (ctest -L container; tests/run.sh --long)
#
# Needs root (rootful podman). Installs what is missing from Debian's packages: podman, runc
# (crun refuses this machine's hybrid cgroups v1/v2), debootstrap, podman-compose, netavark
# and aardvark-dns (the containers find each other by name on one network; the CNI backend
# that podman otherwise falls back to has no DNS without an extra plugin), iptables. Rootful
# podman needs no uidmap, slirp4netns or fuse-overlayfs (kernel overlayfs, bridge network).
# Uses its own CONTAINERS_CONF (runc, default_ulimits = []: the default ulimits cannot be raised
# here, netavark). The base image debian:12 is made once by debootstrap from the machine's
# Debian mirror when `podman image exists debian:12` is false, and kept in podman's storage,
# as is the layer cache of the image powerflex:container-test.
#
# Exit 77 (skipped) when the packages cannot be installed or the mirror cannot be reached;
# any other failure exits 1 naming what failed. Every container, network and volume it made is
# removed on exit; its scratch dir is kept (and the logs shown) on failure or with KEEP_TMP=1.
#   POWERFLEX_DEBIAN_MIRROR=URL   the mirror for debootstrap (default: the machine's apt sources)
set -euo pipefail
BUILD=$(cd "$1" && pwd)
SRC=$(cd "$2" && pwd)
T0=$SECONDS
TAG=container-test
IMAGE=powerflex:$TAG
PROJECT=pfct$$                 # compose project: network, volume and container names
JOB=ct
WINDOW=(--from 190 --to 220)
SHARE=/usr/local/share/powerflex
TMP=$(mktemp -d -t pf-container-XXXXXX)
COMPOSE=(podman-compose -p "$PROJECT" -f "$SRC/deploy/docker/compose.yaml" -f "$TMP/override.yaml")
CLEANUP_COMPOSE=0

say() { echo "container: $*"; }
fail() { echo "FAIL: $*"; exit 1; }
skip() { echo "SKIP: $*"; exit 77; }
json() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }

# Removes what compose project $1 made: its containers, stopped with each one's stop signal
# and removed with their anonymous volumes (the image's VOLUME
# /var/lib/powerflex, in every container without the named one; podman-compose's `down -v`
# leaves those), its named volumes and its network (which podman-compose 1.0.3's `down` leaves).
remove_project() {
  local p=$1
  podman ps -a -q --filter "label=io.podman.compose.project=$p" | xargs -r podman stop -t 5 \
    > /dev/null 2>&1
  podman ps -a -q --filter "label=io.podman.compose.project=$p" | xargs -r podman rm -f -v \
    > /dev/null 2>&1
  podman volume ls -q --filter "label=io.podman.compose.project=$p" | xargs -r podman volume rm -f \
    > /dev/null 2>&1
  podman network exists "${p}_default" 2>/dev/null && podman network rm -f "${p}_default" > /dev/null 2>&1
  podman rm -f -v -t 2 "${p}_solve" > /dev/null 2>&1
  return 0
}

cleanup() {
  local rc=$?
  set +e
  if [ "$CLEANUP_COMPOSE" -eq 1 ]; then
    # Keep the containers' logs, then remove what the project made (remove_project rather
    # than `podman-compose down -v`, which leaves the network and the anonymous volumes).
    for c in $(podman ps -a --filter "label=io.podman.compose.project=$PROJECT" \
                 --format '{{.Names}}' 2>/dev/null); do
      podman logs "$c" > "$TMP/$c.log" 2>&1
    done
  fi
  command -v podman > /dev/null && remove_project "$PROJECT"
  if { [ $rc -ne 0 ] && [ $rc -ne 77 ]; } || [ -n "${KEEP_TMP:-}" ]; then
    echo "---- logs ($TMP) ----"
    for f in "$TMP"/*.log; do [ -e "$f" ] && { echo "== $f"; tail -n 30 "$f"; }; done
  else
    rm -rf "$TMP"
  fi
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# ---- 1. Prerequisites --------------------------------------------------------------------
[ "$(id -u)" -eq 0 ] || skip "needs root (rootful podman and apt-get install)"
PKGS=(podman runc debootstrap podman-compose netavark aardvark-dns iptables)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing missing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  { apt-get update -qq && apt-get install -y -qq --no-install-recommends "${missing[@]}"; } \
    > "$TMP/apt.log" 2>&1 || { tail -n 20 "$TMP/apt.log"; skip "could not install ${missing[*]} (apt mirror unreachable?)"; }
fi
[ -x /usr/sbin/runc ] || fail "/usr/sbin/runc missing after installing runc"

export CONTAINERS_CONF=$TMP/containers.conf
cat > "$CONTAINERS_CONF" <<'EOF'
[containers]
default_ulimits = []
[engine]
runtime = "/usr/sbin/runc"
events_logger = "file"
[network]
network_backend = "netavark"
EOF

# The machine's Debian mirror: the first deb source for the suite bookworm (one-line or
# deb822 format).
debian_mirror() {
  if [ -n "${POWERFLEX_DEBIAN_MIRROR:-}" ]; then echo "$POWERFLEX_DEBIAN_MIRROR"; return; fi
  python3 - /etc/apt/sources.list /etc/apt/sources.list.d/* <<'EOF'
import re, sys
for path in sys.argv[1:]:
    try:
        text = open(path).read()
    except OSError:
        continue
    if path.endswith(".sources"):
        for para in re.split(r"\n\s*\n", text):
            f = {}
            for line in para.splitlines():
                m = re.match(r"^([A-Za-z-]+):\s*(.*)$", line)
                if m:
                    f[m.group(1).lower()] = m.group(2).split()
            if "deb" in f.get("types", []) and "bookworm" in f.get("suites", []) and f.get("uris"):
                print(f["uris"][0]); sys.exit(0)
    else:
        for line in text.splitlines():
            w = re.sub(r"\[[^]]*\]", "", line.split("#", 1)[0]).split()
            if len(w) >= 3 and w[0] == "deb" and w[2] == "bookworm":
                print(w[1]); sys.exit(0)
sys.exit(1)
EOF
}

# A run killed outright (ctest's timeout) could not clean up: remove the projects of test runs
# whose process is gone.
for p in $({ podman ps -a --format '{{index .Labels "io.podman.compose.project"}}'
             podman volume ls --format '{{index .Labels "io.podman.compose.project"}}'
             podman network ls --format '{{.Name}}' | sed 's/_default$//'; } 2>/dev/null |
           grep -E '^pfct[0-9]+$' | sort -u); do
  kill -0 "${p#pfct}" 2>/dev/null || { say "removing the leftovers of an earlier run ($p)"; remove_project "$p"; }
done

# ---- 2. The base image debian:12, made once -----------------------------------------------
BASE_NOTE="cached"
if ! podman image exists debian:12; then
  MIRROR=$(debian_mirror) || skip "no Debian bookworm mirror in /etc/apt/sources.list{,.d/*}"
  say "making the base image debian:12 by debootstrap from $MIRROR"
  t=$SECONDS
  debootstrap --variant=minbase bookworm "$TMP/rootfs" "$MIRROR" > "$TMP/debootstrap.log" 2>&1 ||
    { tail -n 20 "$TMP/debootstrap.log"; skip "debootstrap from $MIRROR failed (mirror unreachable?)"; }
  # As the official image does: no package cache or lists in the image.
  rm -rf "$TMP"/rootfs/var/cache/apt/archives/*.deb "$TMP"/rootfs/var/lib/apt/lists/* \
         "$TMP"/rootfs/var/cache/apt/*.bin
  tar --numeric-owner -C "$TMP/rootfs" -c . | podman import - debian:12 > "$TMP/import.log" 2>&1 ||
    fail "podman import of the debootstrapped root file system (see $TMP/import.log)"
  rm -rf "$TMP/rootfs"
  BASE_NOTE="made in $((SECONDS - t)) s"
fi
podman run --rm --network none debian:12 true > "$TMP/podman-smoke.log" 2>&1 ||
  fail "podman cannot run a container of debian:12 with runc (see podman-smoke.log)"

# ---- 3. The image, from the Dockerfile as it is ------------------------------------------
# podman 4.3 reads only the context's .dockerignore, not deploy/docker/Dockerfile.dockerignore:
# pass it. The layer cache makes a rebuild of an unchanged tree take seconds. The RUN steps use
# the host's network (--network host): podman's default bridge network 10.88.0.0/16 is
# unreachable when a bridge of the other backend (CNI's cni-podman0, left by an earlier podman
# run) holds that subnet, seen here; apt-get in the build then cannot resolve the mirror.
old_id=$(podman image inspect --format '{{.Id}}' "$IMAGE" 2>/dev/null || true)
say "building $IMAGE from deploy/docker/Dockerfile (log: $TMP/build.log)"
t=$SECONDS
podman build --network host -f "$SRC/deploy/docker/Dockerfile" --ignorefile "$SRC/deploy/docker/Dockerfile.dockerignore" \
  -t "$IMAGE" "$SRC" > "$TMP/build.log" 2>&1 || { tail -n 40 "$TMP/build.log"; fail "podman build failed"; }
BUILD_S=$((SECONDS - t))
new_id=$(podman image inspect --format '{{.Id}}' "$IMAGE")
if [ -n "$old_id" ] && [ "$old_id" != "$new_id" ]; then
  podman rmi "$old_id" > /dev/null 2>&1 || true  # the previous test image, now untagged
fi
SIZE_MIB=$(podman image inspect --format '{{.Size}}' "$IMAGE" | awk '{printf "%.1f", $1 / 1048576}')
say "image $IMAGE ${SIZE_MIB} MiB, built in ${BUILD_S} s"
for b in powerflex powerflex-coordinator powerflex-worker powerflex-controller; do
  podman run --rm --network none "$IMAGE" "$b" --version > /dev/null 2>&1 || fail "$b --version in the image"
done

# ---- 4. In-process references ------------------------------------------------------------
SOLVE=(solve --config "$SHARE/configs/paper.toml" --cycle "$SHARE/data/cycle_udds.csv" "${WINDOW[@]}"
       --mode flexible --method adp --quiet)
mkdir -p "$TMP/inproc"
chmod 777 "$TMP/inproc"  # the image runs as uid 10001
t=$SECONDS
podman run --rm --name "${PROJECT}_solve" --network none -v "$TMP/inproc:/out" "$IMAGE" \
  powerflex "${SOLVE[@]}" --out /out/image > "$TMP/solve-image.log" 2>&1 ||
  fail "powerflex solve in the image (see solve-image.log)"
SOLVE_S=$((SECONDS - t))
D_IMAGE=$(json "$TMP/inproc/image/summary.json" model_digest)
D_HOST=
if [ -x "$BUILD/tools/powerflex" ]; then
  "$BUILD/tools/powerflex" solve --config "$SRC/configs/paper.toml" --cycle "$SRC/data/cycle_udds.csv" \
    "${WINDOW[@]}" --mode flexible --method adp --quiet --out "$TMP/inproc/host" \
    > "$TMP/solve-host.log" 2>&1 || fail "powerflex solve of $BUILD (see solve-host.log)"
  D_HOST=$(json "$TMP/inproc/host/summary.json" model_digest)
  [ "$D_HOST" = "$D_IMAGE" ] ||
    fail "the image's powerflex solve gives model_digest $D_IMAGE, $BUILD's gives $D_HOST"
fi
HOST_NOTE=
[ -n "$D_HOST" ] && HOST_NOTE="; the same from $BUILD/tools/powerflex"
say "in-process model_digest $D_IMAGE (the image's powerflex solve, ${SOLVE_S} s)$HOST_NOTE"

# ---- 5. The compose deployment -----------------------------------------------------------
# podman-compose 1.0.3 ignores --scale (parsed, never used); replicas come from deploy.replicas
# in an override file, merged onto compose.yaml. It also ignores depends_on's condition (only
# the start order): the entrypoint waits up to 60 s for the pki service's files, and for the
# coordinator's name (POWERFLEX_PEERS).
cat > "$TMP/override.yaml" <<'EOF'
services:
  worker:
    deploy:
      replicas: 2
EOF
export POWERFLEX_IMAGE_TAG=$TAG POWERFLEX_JOB=$JOB POWERFLEX_FROM=${WINDOW[1]} POWERFLEX_TO=${WINDOW[3]}
export POWERFLEX_CONFIG=paper.toml POWERFLEX_CYCLE=cycle_udds.csv POWERFLEX_MODE=flexible
CLEANUP_COMPOSE=1
t=$SECONDS
(cd "$SRC/deploy/docker" && "${COMPOSE[@]}" up -d --no-build) > "$TMP/compose-up.log" 2>&1 ||
  fail "podman-compose up (see compose-up.log)"
names=$(podman ps -a --filter "label=io.podman.compose.project=$PROJECT" --format '{{.Names}}' | sort | tr '\n' ' ')
want="${PROJECT}_controller_1 ${PROJECT}_coordinator_1 ${PROJECT}_pki_1 ${PROJECT}_worker_1 ${PROJECT}_worker_2 "
[ "$names" = "$want" ] || fail "containers started: '$names', expected '$want'"

CTL=${PROJECT}_controller_1
COORD=${PROJECT}_coordinator_1
# The controller exits when it has driven the window (0 feasible, 3 infeasible).
ctl_rc=$(timeout 900 podman wait "$CTL") || fail "the controller did not finish within 900 s"
JOB_S=$((SECONDS - t))
[ "$ctl_rc" = 0 ] || fail "the controller exited with $ctl_rc"
for _ in $(seq 100); do podman logs "$COORD" 2>&1 | grep -q "model_digest" && break; sleep 0.1; done
line=$(podman logs "$COORD" 2>&1 | grep -m1 "job $JOB trained in .* model_digest ") ||
  fail "no 'job $JOB trained in ... model_digest' line in the coordinator's log"
D_LOG=$(sed -E 's/.*model_digest ([0-9a-fA-F]+).*/\1/' <<< "$line")
VOL=$(podman volume inspect --format '{{.Mountpoint}}' "${PROJECT}_powerflex-data") ||
  fail "no volume ${PROJECT}_powerflex-data"
JOBDIR=$VOL/jobs/$JOB
CTLDIR=$VOL/controller/$JOB
[ -s "$JOBDIR/summary.json" ] || fail "no $JOBDIR/summary.json on the volume"
D_JOB=$(json "$JOBDIR/summary.json" model_digest)
[ "$D_LOG" = "$D_IMAGE" ] || fail "the coordinator logged model_digest $D_LOG, in-process $D_IMAGE"
[ "$D_JOB" = "$D_IMAGE" ] || fail "the job directory's model_digest is $D_JOB, in-process $D_IMAGE"
# Both workers joined the job: it really was distributed over the containers.
[ "$(json "$JOBDIR/summary.json" workers_seen)" = 2 ] ||
  fail "the coordinator saw $(json "$JOBDIR/summary.json" workers_seen) workers, expected 2"
for w in 1 2; do
  podman logs "${PROJECT}_worker_$w" 2>&1 | grep -q "job $JOB (epoch" ||
    fail "worker $w did not log that it joined job $JOB"
done
# The controller drove the whole window with these models, as powerflex solve did.
[ "$(json "$CTLDIR/summary.json" model_digest)" = "$D_IMAGE" ] || fail "the controller's model_digest differs"
cmp -s "$CTLDIR/trajectory.csv" "$TMP/inproc/image/trajectory.csv" ||
  fail "the controller's trajectory.csv differs from powerflex solve's"
for key in fuel_g terminal_soc terminal_dx_m terminal_dv_mps feasible; do
  [ "$(json "$CTLDIR/summary.json" $key)" = "$(json "$TMP/inproc/image/summary.json" $key)" ] ||
    fail "the controller's summary.json $key differs from powerflex solve's"
done
# Secured: each role's volume holds only its files, the coordinator ran its secured profile.
for role in coordinator worker controller; do
  dir=$(podman volume inspect --format '{{.Mountpoint}}' "${PROJECT}_powerflex-pki-$role") ||
    fail "no volume ${PROJECT}_powerflex-pki-$role"
  got=$(ls -A "$dir" | sort | tr '\n' ' ')
  want=$(printf '%s\n' ca.pem governance.p7s "$role.key" "$role.pem" "permissions_$role.p7s" |
    sort | tr '\n' ' ')
  [ "$got" = "$want" ] || fail "volume powerflex-pki-$role holds '$got', expected '$want'"
done
podman exec "$COORD" cat /run/powerflex/qos.xml > "$TMP/coordinator-qos.xml" ||
  fail "cannot read the coordinator's rendered profile"
for want in builtin.PKI-DH builtin.Access-Permissions builtin.AES-GCM-GMAC \
    file:///etc/powerflex/pki/coordinator.key file:///etc/powerflex/pki/permissions_coordinator.p7s; do
  grep -q "$want" "$TMP/coordinator-qos.xml" || fail "the coordinator's profile lacks $want"
done
steps=$(($(wc -l < "$CTLDIR/trajectory.csv") - 1))
say "compose (secured): pki, coordinator, 2 workers, controller; job and drive in ${JOB_S} s"
say "PASS: model_digest $D_IMAGE (coordinator log, job directory, controller, in-process); $steps trajectory rows"
say "image $IMAGE ${SIZE_MIB} MiB, built in ${BUILD_S} s (base image debian:12 $BASE_NOTE); whole test $((SECONDS - T0)) s"
