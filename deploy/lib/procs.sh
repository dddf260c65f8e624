# Shared by deploy/local/up.sh and tests/integration/service_test.sh (source it).
#
# pf_stop_pids PID...: SIGINT each process (the powerflex processes then delete their DDS
# entities and leave no shared-memory files), wait up to 5 s for each, SIGKILL what is left.
pf_stop_pids() {
  local pid
  for pid in "$@"; do kill -INT "$pid" 2>/dev/null || true; done
  for pid in "$@"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2>/dev/null || true
  done
}
