#!/usr/bin/python3
"""peak_rss.py OUT CMD [ARG...]: runs CMD, passes SIGINT and SIGTERM on to it, and when it ends
writes its peak resident set size (kB: getrusage's ru_maxrss of the child, the kernel's VmHWM)
to OUT; exits with CMD's exit code (128 + N if a signal N ended it). Used by hostile_test.sh
to compare every process's peak memory with and without a hostile peer."""
import resource
import signal
import subprocess
import sys

out, cmd = sys.argv[1], sys.argv[2:]
child = subprocess.Popen(cmd)
for sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(sig, lambda number, _frame: child.send_signal(number))
rc = child.wait()
with open(out, "w") as f:
    f.write(f"{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}\n")
sys.exit(rc if rc >= 0 else 128 - rc)
