#!/usr/bin/env bash
# Two hosts (issues 5 and 6): the coordinator and the discovery server in one network
# namespace, a worker in another, joined by a veth pair (addresses exist only inside the two
# namespaces; no shared memory crosses them, the profile is UDP only). Mid-job the worker's
# link is cut for longer than the lease (3 s), then restored: the coordinator must see the
# worker lost, wait (saying so), see it again, and finish with the models bit-identical to
# the in-process run. This is also the stand-in for a discovery-server cluster.
#
#   netns_test.sh BUILD_DIR SOURCE_DIR
# Needs root, `ip netns` and fast-discovery-server; without them it exits 77 (skipped) saying
# why.
set -euo pipefail
BUILD=$1
SRC=$2
CASE=netns
skip() { echo "SKIP: $*"; exit 77; }
[ "$(id -u)" = 0 ] || skip "needs root (ip netns)"
command -v ip > /dev/null || skip "no ip command (iproute2)"
command -v fast-discovery-server > /dev/null || skip "no fast-discovery-server (fastdds-tools)"
NS_A="pfa$$"; NS_B="pfb$$"
ip netns add "$NS_A" 2>/dev/null || skip "cannot create network namespaces here (ip netns add failed)"
ip netns add "$NS_B"
source "$SRC/tests/integration/lib.sh"
netns_cleanup() {
  local rc=$?
  pf_stop_pids "${PIDS[@]}"
  PIDS=()
  ip netns del "$NS_A" 2>/dev/null || true
  ip netns del "$NS_B" 2>/dev/null || true
  return $rc
}
trap 'netns_cleanup; cleanup' EXIT

# 10.<a>.<b>.1 and .2: a /30 of the private range, derived from the pid.
NET_ID="10.$(( 100 + $$ % 100 )).$(( ($$ / 100) % 250 ))"
ADDR_A="$NET_ID.1"; ADDR_B="$NET_ID.2"
ip link add "va$$" type veth peer name "vb$$"
ip link set "va$$" netns "$NS_A"
ip link set "vb$$" netns "$NS_B"
ip -n "$NS_A" addr add "$ADDR_A/30" dev "va$$"
ip -n "$NS_B" addr add "$ADDR_B/30" dev "vb$$"
for ns in "$NS_A" "$NS_B"; do ip -n "$ns" link set lo up; done
ip -n "$NS_A" link set "va$$" up
ip -n "$NS_B" link set "vb$$" up

PORT=$(( 20000 + $$ % 10000 ))
python3 "$SRC/deploy/qos/make_profiles.py" --discovery-server "$ADDR_A:$PORT" --out "$TMP/client.xml" > /dev/null
QOS=(--qos "$TMP/client.xml")

sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 250 --mode flexible)
"$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null

start server ip netns exec "$NS_A" fast-discovery-server -i 0 -l "$ADDR_A" -p "$PORT"
start worker ip netns exec "$NS_B" "$WORKER" --id wb --threads 1 "${NET[@]}" "${QOS[@]}"
start coordinator ip netns exec "$NS_A" "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" \
  "${NET[@]}" "${QOS[@]}" --task-size 40 --task-deadline 20
wait_for_fits "$TMP/job/fits.csv" 3 120
ip -n "$NS_B" link set "vb$$" down
echo "link cut after $(fits_rows "$TMP/job/fits.csv") steps"
wait_for_log "$TMP/coordinator.log" "worker wb lost" 30
wait_for_log "$TMP/coordinator.log" "no live worker: waiting" 30
rows=$(fits_rows "$TMP/job/fits.csv")
sleep 5  # longer than the lease
[ "$(fits_rows "$TMP/job/fits.csv")" -eq "$rows" ] || fail "steps finished with the only worker cut off"
ip -n "$NS_B" link set "vb$$" up
echo "link restored"
wait_for_file "$TMP/job/summary.json" 240
[ "$(grep -c "worker wb joined" "$TMP/coordinator.log")" -ge 2 ] || fail "the worker was not seen again"
expect_same_models "$TMP/job" "$TMP/inproc"
echo "PASS: netns (model_digest $(json "$TMP/inproc/summary.json" model_digest))"
