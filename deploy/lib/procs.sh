# Shared by deploy/local/up.sh, bench/run.sh and tests/integration/lib.sh (source it).
#
# Sourcing it sets the OpenMP wait policy of the processes started afterwards (unless set):
# threads wait passively between parallel regions. With libgomp's default (spin first) the
# coordinator's idle fit thread was measured burning ~40 % of a core while the workers on the
# same cores computed targets (docs/performance.md); the fits are as fast either way.
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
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
