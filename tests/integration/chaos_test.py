#!/usr/bin/python3
"""The chaos soak (issue 16 item 4; docs/chaos.md).

For CHAOS_SECONDS (default 600) the long-running training service trains job after job (six
job contents: flexible and fixed, h = 200 and 1000, an ensemble of 3; a new job is submitted
whenever fewer than --max-running + 1 are unfinished), each job followed by a controller that
drives its models. Meanwhile a seeded random schedule, every 2 to 6 s, SIGKILLs or SIGSTOPs
(SIGCONT after 0.5 to 8 s, often longer than the coordinator's 3 s worker heartbeat, always
shorter than the 20 s DDS lease) one of the workers, the service
or a controller: never the last running worker, never every controller; a killed process is
restarted after 0.5 to 4 s (the service on its same state directory, a worker under its same
id, a controller on its same output directory). With root and `ip netns`, one worker runs in a
second network namespace and its veth link is cut twice for 5 to 9 s (longer than the heartbeat);
otherwise the output and the JSON say "link cut skipped: <reason>". powerflex-hostile-peer
floods every topic (moderately) all along. A fourth worker, the witness, is never touched: it
lives the whole soak amid the chaos, so that the RSS rule always checks one long life.

Every powerflex process is a CLIENT of one fast-discovery-server (never stopped): the Fast DDS
2.9.1 lease-check race on a participant DISPOSE (docs/fastdds.md) cannot happen to them.

At the end, every job is done and its model_digest is `powerflex solve`'s (bit-identical); no
checkpoint is lost (every step's steps/phi_k.json, fits.csv has each step once, model_set.json,
no checkpoint refused); every controller's drive is the in-process one; no process died
unbidden or aborted; memory is flat (rss_rule.py, and the RSS section below); every chaos
action is in events.log. The figures go to chaos.json in the scratch dir (and to CHAOS_JSON if set).

  chaos_test.py BUILD_DIR SOURCE_DIR
  env: CHAOS_SECONDS (600), CHAOS_SEED (random; printed), CHAOS_JSON (copy of the figures),
       KEEP_TMP (keep the scratch dir)
"""
import atexit
import csv
import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rss_rule  # noqa: E402

BUILD, SRC = sys.argv[1], sys.argv[2]
SECONDS = float(os.environ.get("CHAOS_SECONDS", "600"))
SEED = int(os.environ.get("CHAOS_SEED", str(int.from_bytes(os.urandom(4), "little") % 1000000)))
HEARTBEAT_S = 3.0  # the service's --worker-lease (the DDS lease is 20 s, docs/fastdds.md)
# RSS (rss_rule.py): an instance is checked once it has lived RSS_MIN_LIFE_S; its first
# RSS_WARMUP_S are not (start-up: discovery, the first jobs' buffers, and the readers' slots for
# the hostile peer's flood: a worker under the peer rises for about its first 100 s, then stays
# flat; measured in calm runs, docs/chaos.md). The witness worker lives the whole soak, so the
# rule always has an instance to check.
RSS_WARMUP_S = rss_rule.WARMUP_S
RSS_MIN_LIFE_S = rss_rule.MIN_LIFE_S
RSS_MAX_GROWTH = rss_rule.MAX_GROWTH
# Diagnostics (docs/chaos.md): CHAOS_ACTIONS=0 runs the same jobs, controllers and peer with
# no kill, stop or link cut (every process lives the whole soak: a baseline of its memory);
# CHAOS_HOSTILE=0 starts no hostile peer.
ACTIONS = os.environ.get("CHAOS_ACTIONS", "1") != "0"
HOSTILE_PEER = os.environ.get("CHAOS_HOSTILE", "1") != "0"

PF = f"{BUILD}/tools/powerflex"
COORD = f"{BUILD}/coordinator/powerflex-coordinator"
WORKER = f"{BUILD}/worker/powerflex-worker"
CTRL = f"{BUILD}/controller/powerflex-controller"
HOSTILE = f"{BUILD}/tests/powerflex-hostile-peer"
CYCLE = f"{SRC}/data/cycle_udds.csv"
TMP = tempfile.mkdtemp(prefix="pf-it-chaos-")
DOMAIN = os.getpid() % 180 + 30
PREFIX = f"ch{os.getpid()}"
NET = ["--domain", str(DOMAIN), "--prefix", PREFIX]
T0 = time.monotonic()
failures = []
events = []
EVENTS_LOG = open(f"{TMP}/events.log", "w")


def now():
    return time.monotonic() - T0


def event(kind, **fields):
    """Every action and observation, timestamped, in events.log and the JSON."""
    e = {"t_s": round(now(), 3), "utc": time.strftime("%H:%M:%S", time.gmtime()), "event": kind}
    e.update(fields)
    events.append(e)
    EVENTS_LOG.write(json.dumps(e) + "\n")
    EVENTS_LOG.flush()


def fail(msg):
    failures.append(msg)
    print(f"FAIL: {msg}", flush=True)


def say(msg):
    print(f"[{now():7.1f} s] {msg}", flush=True)


# ---------------------------------------------------------------- network namespaces
NS_A = NS_B = None
VETH_A, VETH_B = f"ca{os.getpid()}", f"cb{os.getpid()}"
link_cut_skipped = None


def sh(*cmd):
    return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=globals().get("ENV"))


def setup_netns():
    global NS_A, NS_B, link_cut_skipped
    if os.geteuid() != 0:
        link_cut_skipped = "needs root (ip netns)"
    elif shutil.which("ip") is None:
        link_cut_skipped = "no ip command (iproute2)"
    elif sh("ip", "netns", "add", f"cha{os.getpid()}").returncode != 0:
        link_cut_skipped = "cannot create network namespaces here (ip netns add failed)"
    if link_cut_skipped:
        return "127.0.0.1"
    NS_A, NS_B = f"cha{os.getpid()}", f"chb{os.getpid()}"
    net = f"10.{100 + os.getpid() % 100}.{(os.getpid() // 100) % 250}"
    for cmd in (["ip", "netns", "add", NS_B],
                ["ip", "link", "add", VETH_A, "type", "veth", "peer", "name", VETH_B],
                ["ip", "link", "set", VETH_A, "netns", NS_A],
                ["ip", "link", "set", VETH_B, "netns", NS_B],
                ["ip", "-n", NS_A, "addr", "add", f"{net}.1/30", "dev", VETH_A],
                ["ip", "-n", NS_B, "addr", "add", f"{net}.2/30", "dev", VETH_B],
                ["ip", "-n", NS_A, "link", "set", "lo", "up"],
                ["ip", "-n", NS_B, "link", "set", "lo", "up"],
                ["ip", "-n", NS_A, "link", "set", VETH_A, "up"],
                ["ip", "-n", NS_B, "link", "set", VETH_B, "up"]):
        r = sh(*cmd)
        if r.returncode != 0:
            raise SystemExit(f"netns setup failed: {' '.join(cmd)}: {r.stdout}")
    return f"{net}.1"


def in_ns(ns, cmd):
    return (["ip", "netns", "exec", ns] + cmd) if ns else cmd


# ---------------------------------------------------------------- processes
class Proc:
    """One instance of a process; `slot` is its role's name (w1, service, ctl-j03, ...)."""

    def __init__(self, role, slot, instance, cmd, ns=None):
        self.role, self.slot, self.instance = role, slot, instance
        self.name = f"{slot}-{instance}"
        self.log_path = f"{TMP}/{self.name}.log"
        self.log = open(self.log_path, "w")
        self.p = subprocess.Popen(in_ns(ns, cmd), stdout=self.log, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, env=ENV)
        self.pid = self.p.pid
        self.start_s = now()
        self.end_s = None
        self.stopped_until = None  # SIGSTOPped until then (monotonic s since T0)
        self.killed = False        # by the chaos schedule
        self.rss = []              # (t_s, VmRSS kB)
        self.rc = None

    def alive(self):
        if self.rc is None and self.p.poll() is not None:
            self.rc = self.p.returncode
            self.end_s = now()
        return self.rc is None

    def running(self):
        return self.alive() and self.stopped_until is None

    def signal(self, sig):
        try:
            os.kill(self.pid, sig)
        except ProcessLookupError:
            pass

    def sample_rss(self):
        try:
            with open(f"/proc/{self.pid}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        self.rss.append((round(now(), 1), int(line.split()[1])))
                        return
        except OSError:
            pass


procs = []       # every instance ever started
current = {}     # slot -> its newest instance
instances = {}   # slot -> instances started


def launch(role, slot, cmd, ns=None):
    instances[slot] = instances.get(slot, 0) + 1
    p = Proc(role, slot, instances[slot], cmd, ns)
    procs.append(p)
    current[slot] = p
    event("start", role=role, slot=slot, instance=p.instance, pid=p.pid)
    return p


def stop_gracefully(ps, wait_s=10):
    for p in ps:
        if p.alive():
            p.signal(signal.SIGCONT)
            p.signal(signal.SIGINT)
    deadline = time.monotonic() + wait_s
    for p in ps:
        while p.alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        if p.alive():
            p.signal(signal.SIGKILL)
            p.p.wait()
            p.alive()


# ---------------------------------------------------------------- set-up
DS_ADDR = setup_netns()
PORT = 20000 + os.getpid() % 10000
if NS_A is None:  # a free loopback port in the shared namespace
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    PORT = s.getsockname()[1]
    s.close()
subprocess.run(["python3", f"{SRC}/deploy/qos/make_profiles.py", "--discovery-server",
                f"{DS_ADDR}:{PORT}", "--out", f"{TMP}/client.xml"], check=True,
               stdout=subprocess.DEVNULL)
ENV = dict(os.environ, POWERFLEX_QOS_FILE=f"{TMP}/client.xml",
           OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "passive"))


cleaned = False


def cleanup():
    """Every process started is stopped and the namespaces deleted (once; also at exit)."""
    global cleaned
    if cleaned:
        return
    cleaned = True
    for p in procs:
        if p.alive():
            p.signal(signal.SIGCONT)
    stop_gracefully([p for p in procs if p.role != "discovery"], 8)
    stop_gracefully([p for p in procs if p.role == "discovery"], 5)
    for ns in (NS_A, NS_B):
        if ns:
            sh("ip", "netns", "del", ns)


def on_term(signum, _frame):
    raise SystemExit(f"chaos_test.py: signal {signum}")


atexit.register(cleanup)
signal.signal(signal.SIGTERM, on_term)
signal.signal(signal.SIGINT, on_term)
rng = random.Random(SEED)
say(f"chaos soak: seed {SEED}, {SECONDS:.0f} s, domain {DOMAIN}, prefix {PREFIX}, "
    f"scratch {TMP}")
if link_cut_skipped:
    say(f"link cut skipped: {link_cut_skipped}")
event("seed", seed=SEED, seconds=SECONDS, link_cut_skipped=link_cut_skipped, actions=ACTIONS,
      hostile_peer=HOSTILE_PEER)

paper = open(f"{SRC}/configs/paper.toml").read()


def config(name, h, ensemble=None):
    s = re.sub(r"(?m)^samples_per_step = .*", f"samples_per_step = {h}", paper)
    if ensemble:
        s = re.sub(r"(?m)^ensemble_size = .*", f"ensemble_size = {ensemble}", s)
    path = f"{TMP}/{name}.toml"
    open(path, "w").write(s)
    return path


CONFIGS = {"small": config("small", 200), "long": config("long", 1000),
           "ensemble": config("ensemble", 200, 3)}
# The job contents (config, from, to, mode); job i has content i % 6.
# Small enough that the in-process solves (~1 min in all on a quiet machine) and the soak's
# jobs keep up on a loaded one; each lasts long enough to be hit mid-way by the schedule.
SPECS = [("small", 190, 250, "flexible"), ("small", 200, 230, "fixed"),
         ("long", 250, 280, "flexible"), ("ensemble", 190, 220, "flexible"),
         ("small", 300, 360, "flexible"), ("small", 420, 450, "fixed")]
inproc_digest = []
for i, (cfg, a, b, mode) in enumerate(SPECS):
    out = f"{TMP}/inproc-{i}"
    t = time.monotonic()
    subprocess.run([PF, "solve", "--config", CONFIGS[cfg], "--cycle", CYCLE, "--from", str(a),
                    "--to", str(b), "--mode", mode, "--method", "adp", "--out", out, "--quiet",
                    "--threads", "2"], check=True, stdout=subprocess.DEVNULL)
    inproc_digest.append(json.load(open(f"{out}/summary.json"))["model_digest"])
    say(f"in-process solve of content {i} ({cfg} {a}-{b} {mode}) in "
        f"{time.monotonic() - t:.1f} s: {inproc_digest[i][:16]}")

STATE = f"{TMP}/state"
WORKERS = ["w1", "w2", "w3"]  # the chaos's
# The witness: a fourth worker that no action targets (never killed, stopped or cut off). It
# trains and takes the peer's flood like the others, through every restart of the service and
# every loss of a worker around it, for the whole soak: the instance that tells a process that
# grows over a long life (a leak) from the others, whose lives the chaos keeps short and whose
# pauses raise their memory to a bounded high-water mark (docs/chaos.md, session 22).
WITNESS = "w4"
ALL_WORKERS = WORKERS + [WITNESS]
NS_OF = {w: NS_A for w in ALL_WORKERS}
if NS_B:
    NS_OF["w3"] = NS_B  # across the veth link


def start_service():
    # The 24 jobs that ended last stay served, so that a controller restarted late still gets
    # its job; older ones are retired, so that no process holds every job of the soak (the RSS
    # rule). With 6 (about 80 s of jobs on a loaded machine), a quiet machine ended six jobs
    # within 10 to 30 s, and a controller the chaos kept restarting found its job retired and
    # waited for ever (docs/chaos.md, 2026-12-21).
    return launch("service", "service", [COORD, "--service", "--state-dir", STATE,
                                         "--max-running", "2", "--retain-finished", "24"]
                  + NET, NS_A)


def start_worker(w):
    return launch("worker", w, [WORKER, "--id", w, "--threads", "1"] + NET, NS_OF[w])


def start_controller(job_id, content):
    return launch("controller", f"ctl-{job_id}",
                  [CTRL, "--job", job_id, "--out", f"{TMP}/ctl-{job_id}", "--timeout", "0",
                   "--step-period", "0.3"] + NET, NS_A)


launch("discovery", "discovery", ["fast-discovery-server", "-i", "0", "-l", DS_ADDR,
                                  "-p", str(PORT)], NS_A)
time.sleep(1)
start_service()
for w in ALL_WORKERS:
    start_worker(w)

jobs = {}        # id -> {"content": i, "submitted_s", "done_s", "controller": True}
submitting = {}  # id -> Popen of powerflex submit
next_job = 0
retry_at = {}


def submit(job_id, content):
    cfg, a, b, mode = SPECS[content]
    log = open(f"{TMP}/submit-{job_id}.log", "a")
    submitting[job_id] = subprocess.Popen(
        in_ns(NS_A, [PF, "submit", "--config", CONFIGS[cfg], "--cycle", CYCLE, "--from", str(a),
                     "--to", str(b), "--mode", mode, "--job", job_id, "--connect-timeout", "10"]
              + NET), stdout=log, stderr=subprocess.STDOUT, env=ENV)


def job_done(job_id):
    return os.path.exists(f"{STATE}/jobs/{job_id}/summary.json")


def feed(accept_new):
    """Keeps max_running + 1 jobs unfinished; retries a submit the service did not answer."""
    global next_job
    for job_id, sp in list(submitting.items()):
        rc = sp.poll()
        if rc is None:
            continue
        del submitting[job_id]
        if rc == 0:
            jobs[job_id]["queued_s"] = round(now(), 1)
            event("job_queued", job=job_id)
        else:
            jobs[job_id]["submit_retries"] += 1
            event("submit_retry", job=job_id, rc=rc)
            retry_at[job_id] = now() + 2
    for job_id, t in list(retry_at.items()):
        if now() >= t:
            del retry_at[job_id]
            submit(job_id, jobs[job_id]["content"])
    for job_id, j in jobs.items():
        if "done_s" not in j and job_done(job_id):
            j["done_s"] = round(now(), 1)
            event("job_done", job=job_id)
    unfinished = sum(1 for j in jobs.values() if "done_s" not in j)
    if accept_new and unfinished < 3:
        job_id = f"j{next_job:02d}"
        content = next_job % len(SPECS)
        next_job += 1
        jobs[job_id] = {"content": content, "submitted_s": round(now(), 1), "submit_retries": 0}
        event("job_submitted", job=job_id, content=content)
        submit(job_id, content)
        start_controller(job_id, content)
        if job_id == "j00" and HOSTILE_PEER:
            start_hostile()


def start_hostile():
    cfg, a, b, mode = SPECS[0]
    w_args = sum((["--worker", w] for w in ALL_WORKERS), [])
    launch("hostile", "hostile", [HOSTILE, "--config", CONFIGS[cfg], "--cycle", CYCLE, "--from",
                                  str(a), "--to", str(b), "--mode", mode, "--job", "j00"]
           + w_args + NET + ["--period", "0.5", "--flood-rate", "4", "--flood-bytes", "65536",
                             "--flood-above-bound-every", "0", "--stats", f"{TMP}/hostile.stats"],
           NS_A)


# ---------------------------------------------------------------- the chaos
counts = {}  # "kill worker" -> n


def count(action, role):
    counts[f"{action} {role}"] = counts.get(f"{action} {role}", 0) + 1


DRAIN_JOBS_S = 300.0
DRAIN_DRIVES_S = 90.0
stuck_controllers = []
pending_restart = {}  # slot -> (t, role)
link_cuts = []
link_down_until = None
cut_times = [] if link_cut_skipped or not ACTIONS else [0.3, 0.65]  # fractions of the soak


def restart(slot):
    role = current[slot].role
    if role == "service":
        start_service()
    elif role == "worker":
        start_worker(slot)
    else:
        job_id = slot[len("ctl-"):]
        start_controller(job_id, jobs[job_id]["content"])
    count("restart", role)


def pick_target():
    live_workers = [w for w in WORKERS if current[w].running() and w not in pending_restart]
    candidates = []
    for w in live_workers:
        if len(live_workers) >= 2 and not (w == "w3" and link_down_until is not None):
            candidates.append((0.5 / len(live_workers), current[w]))
    svc = current["service"]
    if svc.running() and "service" not in pending_restart:
        candidates.append((0.25, svc))
    ctls = [p for s, p in current.items() if p.role == "controller" and p.running()
            and s not in pending_restart]
    if ctls:
        candidates += [(0.25 / len(ctls), p) for p in ctls]
    if not candidates:
        return None
    x = rng.random() * sum(w for w, _ in candidates)
    for w, p in candidates:
        x -= w
        if x <= 0:
            return p
    return candidates[-1][1]


def watch(chaos_on):
    """Unbidden deaths (a crash or an abort) are failures; processes are restarted."""
    for slot, p in list(current.items()):
        if p.alive() or p.killed or slot in pending_restart:
            continue
        if p.role == "controller" and p.rc == 0:
            continue  # drove its job to the end
        if p.role == "hostile" or p.role == "discovery":
            fail(f"{p.name} exited with {p.rc} (not a powerflex process; nothing was done to it)")
            continue
        fail(f"{p.name} (pid {p.pid}) died unbidden with exit code {p.rc}")
        event("unbidden_exit", slot=slot, instance=p.instance, rc=p.rc)
        restart(slot)


def chaos_step():
    global link_down_until
    t = now()
    # SIGCONT those whose pause is over; restart those killed.
    for p in procs:
        if p.stopped_until is not None and t >= p.stopped_until:
            p.signal(signal.SIGCONT)
            p.stopped_until = None
            event("sigcont", role=p.role, slot=p.slot, instance=p.instance, pid=p.pid)
    for slot, (at, _) in list(pending_restart.items()):
        if t >= at:
            del pending_restart[slot]
            restart(slot)
    if link_down_until is not None and t >= link_down_until:
        sh("ip", "-n", NS_B, "link", "set", VETH_B, "up")
        link_down_until = None
        event("link_restored", worker="w3")
        say("link of w3 restored")
    if cut_times and t >= cut_times[0] and link_down_until is None:
        cut_times.pop(0)
        dur = rng.uniform(5, 9)
        sh("ip", "-n", NS_B, "link", "set", VETH_B, "down")
        link_down_until = t + dur
        link_cuts.append({"t_s": round(t, 1), "seconds": round(dur, 1)})
        event("link_cut", worker="w3", seconds=round(dur, 1))
        say(f"link of w3 cut for {dur:.1f} s")


def act():
    p = pick_target()
    if p is None:
        event("no_target")
        return
    if rng.random() < 0.6:
        p.killed = True
        p.signal(signal.SIGKILL)
        p.p.wait()
        p.alive()
        delay = rng.uniform(0.5, 4)
        pending_restart[p.slot] = (now() + delay, p.role)
        count("kill", p.role)
        event("sigkill", role=p.role, slot=p.slot, instance=p.instance, pid=p.pid,
              restart_in_s=round(delay, 1))
    else:
        pause = rng.uniform(0.5, 8)
        p.signal(signal.SIGSTOP)
        p.stopped_until = now() + pause
        count("stop", p.role)
        if pause > HEARTBEAT_S:
            count("stop longer than the heartbeat", p.role)
        event("sigstop", role=p.role, slot=p.slot, instance=p.instance, pid=p.pid,
              pause_s=round(pause, 1))


def sample_all():
    for p in procs:
        if p.alive():
            p.sample_rss()


try:
    say("soak started")
    event("soak_start")
    soak_start = now()
    cut_times = [soak_start + f * SECONDS for f in cut_times]
    next_action = now() + rng.uniform(2, 6)
    next_sample = now()
    while now() - soak_start < SECONDS:
        feed(True)
        chaos_step()
        watch(True)
        if ACTIONS and now() >= next_action:
            act()
            next_action = now() + rng.uniform(2, 6)
        if now() >= next_sample:
            sample_all()
            next_sample += 1.0
        time.sleep(0.1)
    soak_end = now()
    event("soak_end")
    say(f"soak over: {sum(v for k, v in counts.items() if k.startswith('kill'))} kills, "
        f"{sum(v for k, v in counts.items() if k.startswith('stop '))} stops; draining")
    # Every pause ends, every killed process is back, the link is up; the jobs submitted finish.
    for p in procs:
        if p.stopped_until is not None:
            p.stopped_until = 0
    cut_times.clear()
    if link_down_until is not None:
        link_down_until = 0
    chaos_step()
    for slot in list(pending_restart):
        pending_restart[slot] = (0, pending_restart[slot][1])
    chaos_step()
    # The jobs get DRAIN_JOBS_S to finish, then the controllers DRAIN_DRIVES_S more (a drive
    # is 0.3 s x at most 60 steps).
    drain_deadline = now() + DRAIN_JOBS_S
    jobs_done_at = None
    while now() < drain_deadline:
        feed(False)
        watch(False)
        if now() >= next_sample:
            sample_all()
            next_sample += 1.0
        if jobs_done_at is None and not submitting and not retry_at and \
                all("done_s" in j for j in jobs.values()):
            jobs_done_at = now()
            drain_deadline = now() + DRAIN_DRIVES_S
        if jobs_done_at is not None and \
                not any(p.alive() for p in current.values() if p.role == "controller"):
            break
        time.sleep(0.2)
    for job_id, j in jobs.items():
        if "done_s" not in j:
            fail(f"job {job_id} did not finish within {DRAIN_JOBS_S:.0f} s of the soak's end")
    stuck = [p for p in current.values() if p.role == "controller" and p.alive()]
    for p in stuck:
        last = [l for l in open(p.log_path, errors="replace") if "waiting for" in l][-1:]
        fail(f"{p.name} had not finished its drive by the end of the drain "
             f"(last: {last[0].strip() if last else '-'})")
        # A fresh controller for the same job: does the service still serve it?
        job_id = p.slot[len("ctl-"):]
        if not job_done(job_id):
            continue
        probe = launch("probe", f"probe-{job_id}", [CTRL, "--job", job_id, "--out",
                                                    f"{TMP}/probe-{job_id}", "--timeout", "30",
                                                    "--step-period", "0"] + NET, NS_A)
        probe.p.wait()
        probe.alive()
        got = os.path.exists(f"{TMP}/probe-{job_id}/summary.json")
        stuck_controllers.append({"name": p.name, "job": job_id,
                                  "fresh_controller_got_the_job": got})
        say(f"{p.name} stuck; a fresh controller for {job_id} "
            f"{'drove it' if got else 'did not get it either'}")
    drained = now()
    say(f"drained in {drained - soak_end:.1f} s")
    listing = sh(*in_ns(NS_A, [PF, "jobs", "--connect-timeout", "10"] + NET)).stdout
    open(f"{TMP}/jobs.txt", "w").write(listing)
    for job_id in jobs:
        if not re.search(rf"(?m)^{job_id} +done, ", listing):
            fail(f"powerflex jobs does not list {job_id} done")
    # Graceful stops: the last instances report their drop counts.
    hostile = current.get("hostile")
    if hostile is not None and hostile.alive():
        hostile.killed = True
        hostile.signal(signal.SIGKILL)  # its writes may block (hostile_peer.cc)
        hostile.p.wait()
        hostile.alive()
    finals = [current[s] for s in ["service"] + ALL_WORKERS]
    for p in finals:
        if not p.alive():
            fail(f"{p.name} is not running at the end (exit code {p.rc})")
    stop_gracefully(finals, 15)
    for p in finals:
        if p.rc not in (0,):
            fail(f"{p.name} exited with {p.rc} when stopped with SIGINT")
finally:
    cleanup()

# ---------------------------------------------------------------- checks and figures
for p in procs:
    p.alive()
# Aborts and crashes in any log (also of instances the schedule killed later).
for p in procs:
    text = open(p.log_path, errors="replace").read()
    for pat in ("Assertion", "terminate called", "Segmentation fault", "runtime error: ",
                "ERROR: AddressSanitizer", "WARNING: ThreadSanitizer"):
        if pat in text:
            fail(f"{p.name}: '{pat}' in its log")

digests = {}
for job_id, j in sorted(jobs.items()):
    d = f"{STATE}/jobs/{job_id}"
    want = inproc_digest[j["content"]]
    try:
        s = json.load(open(f"{d}/summary.json"))
    except OSError:
        fail(f"job {job_id}: no summary.json")
        continue
    got = s["model_digest"]
    digests[job_id] = {"content": j["content"], "model_digest": got, "inproc": want,
                       "identical": got == want, "resumed_steps": s.get("resumed_steps"),
                       "scheduler": s.get("scheduler")}
    if got != want:
        fail(f"job {job_id}: model_digest {got} differs from powerflex solve's {want}")
    n = s["steps"]
    missing = [k for k in range(n) if not os.path.exists(f"{d}/steps/phi_{k}.json")]
    if missing:
        fail(f"job {job_id}: checkpoints lost: steps {missing}")
    if not os.path.exists(f"{d}/model_set.json"):
        fail(f"job {job_id}: no model_set.json")

    steps = sorted(int(r["step"]) for r in csv.DictReader(open(f"{d}/fits.csv")))
    if steps != list(range(n)):
        fail(f"job {job_id}: fits.csv does not hold each of its {n} steps once")
    corrupt = [f for f in os.listdir(f"{d}/steps") if f.endswith(".corrupt")]
    if corrupt:
        fail(f"job {job_id}: checkpoints refused: {corrupt}")
    digests[job_id]["checkpoints"] = n - len(missing)


def jload(path):
    return json.load(open(path))


drives = {}
for job_id, j in sorted(jobs.items()):
    c, ref = f"{TMP}/ctl-{job_id}", f"{TMP}/inproc-{j['content']}"
    ok = True
    why = []
    try:
        cs, rs = jload(f"{c}/summary.json"), jload(f"{ref}/summary.json")
        for key in ("model_digest", "fuel_g", "terminal_soc", "terminal_dx_m",
                    "terminal_dv_mps", "feasible"):
            if cs.get(key) != rs.get(key):
                ok = False
                why.append(key)
        if open(f"{c}/trajectory.csv", "rb").read() != open(f"{ref}/trajectory.csv", "rb").read():
            ok = False
            why.append("trajectory.csv")
        drives[job_id] = {"identical": ok, "instances": instances.get(f"ctl-{job_id}", 0),
                          "dropped_by_topic": cs.get("dropped_by_topic", {})}
    except OSError as e:
        ok = False
        why.append(str(e))
    if not ok:
        fail(f"controller of {job_id}: drive differs from powerflex solve's ({', '.join(why)})")

# Drops by kind: the final counts of every instance that stopped itself (the last service and
# workers on SIGINT, the controllers at the end of their drives); an instance SIGKILLed
# reported none, and its log lines (the first 10 per topic) are a lower bound.
drops_exact = {}
drops_killed_lower_bound = {}
for p in procs:
    text = open(p.log_path, errors="replace").read()
    if p.role in ("service", "worker") and not p.killed:
        m = re.search(r"stopping: .*? (\d+) messages dropped \(([^)]*)\)", text)
        if m and m.group(2) != "none":
            for part in m.group(2).split(", "):
                topic, n = part.rsplit(" ", 1)
                key = f"{p.role}:{topic}"
                drops_exact[key] = drops_exact.get(key, 0) + int(n)
        continue
    if p.role in ("service", "worker", "controller"):
        if p.role == "controller" and not p.killed and p.rc == 0:
            continue  # counted from its summary.json below
        for topic in re.findall(r"dropped an? (\w+) message from", text):
            key = f"{p.role}:{topic}"
            drops_killed_lower_bound[key] = drops_killed_lower_bound.get(key, 0) + 1
for job_id, d in drives.items():
    for topic, n in d["dropped_by_topic"].items():
        drops_exact[f"controller:{topic}"] = drops_exact.get(f"controller:{topic}", 0) + n
hostile_sent = {}
if os.path.exists(f"{TMP}/hostile.stats"):
    for line in open(f"{TMP}/hostile.stats"):
        m = re.match(r"sent (\d+) x (.*)", line.strip())
        if m:
            hostile_sent[m.group(2)] = int(m.group(1))


# RSS (rss_rule.py has the rules and their reasons; docs/chaos.md the runs behind them).
# - Per instance that lived RSS_MIN_LIFE_S or more (the witness always): the Theil-Sen trend of
#   its series after RSS_WARMUP_S grows less than RSS_MAX_GROWTH, and its highest point there is
#   at most PEAK_RATIO times its median there.
# - Per worker slot the chaos touches: every instance's highest point is at most PEAK_RATIO
#   times the witness's median. Their lives (2 to 140 s) are too short for a growth of their
#   own, and the highest VmRSS of a slot's last third over that of its first third swung from
#   -11 % to +23 % over the 14 soaks of sessions 22 and 23, with no leak behind it.
# - The service's slot: the highest VmRSS over the soak's last third / that over its first
#   third (after RSS_WARMUP_S), minus 1, below RSS_MAX_GROWTH: a restarted service that held
#   more for the jobs it has done would show here (-7 % to +4 % in those 14 soaks).
# The discovery server and the hostile peer are reported only. The old rule's per-instance and
# per-slot figures (max of the last third / max of the first third) are reported beside.
def growth_max_of_thirds(samples, t_from, t_to):
    span = (t_to - t_from) / 3
    first = [r for t, r in samples if t_from <= t <= t_from + span]
    last = [r for t, r in samples if t_to - span <= t <= t_to]
    if not first or not last:
        return None, None, None
    return max(first), max(last), max(last) / max(first) - 1


def round4(x):
    return None if x is None else round(x, 4)


def pct(g):
    return "-" if g is None else f"{100 * g:+.1f}%"


POWERFLEX_ROLES = ("service", "worker", "controller")
rss = []
for p in procs:
    if not p.rss:
        continue
    t0, t1 = p.rss[0][0], p.rss[-1][0]
    e = {"name": p.name, "role": p.role, "slot": p.slot, "pid": p.pid, "t0_s": t0,
         "life_s": round(t1 - t0, 1), "start_kB": p.rss[0][1],
         "peak_kB": max(r for _, r in p.rss), "killed": p.killed,
         "series_kB": rss_rule.series(p.rss, t0)}
    if t1 - t0 >= RSS_MIN_LIFE_S:
        g, ratio = rss_rule.growth(e["series_kB"]), rss_rule.peak_ratio(e["series_kB"])
        e.update({"growth": round4(g),
                  "median_kB": rss_rule.median_after_warmup(e["series_kB"]),
                  "peak_ratio": round4(ratio),
                  "growth_max_of_thirds": round4(growth_max_of_thirds(
                      p.rss, t0 + RSS_WARMUP_S, t1)[2])})
        if p.role in POWERFLEX_ROLES:
            if g is not None and g >= RSS_MAX_GROWTH:
                fail(f"{p.name}: RSS grew {100 * g:.1f} % over its life after its first "
                     f"{RSS_WARMUP_S:.0f} s (Theil-Sen trend of its series)")
            if ratio is not None and ratio > rss_rule.PEAK_RATIO:
                fail(f"{p.name}: peak RSS {e['peak_kB']} kB is {ratio:.2f} times its median "
                     f"{e['median_kB']} kB (at most {rss_rule.PEAK_RATIO})")
    rss.append(e)
witness = [e for e in rss if e["slot"] == WITNESS]
witness_median = None
if soak_end - soak_start < RSS_MIN_LIFE_S:
    say(f"the witness {WITNESS} is not checked: the soak is shorter than {RSS_MIN_LIFE_S:.0f} s")
elif len(witness) != 1 or witness[0].get("growth") is None:
    fail(f"the witness {WITNESS} did not live the soak in one instance of at least "
         f"{RSS_MIN_LIFE_S:.0f} s: {[(e['name'], e['life_s']) for e in witness]}")
else:
    witness_median = witness[0]["median_kB"]
rss_slots = {}
for slot in ["service"] + ALL_WORKERS:
    samples = sorted(s for p in procs if p.slot == slot for s in p.rss)
    f, l, g = growth_max_of_thirds(samples, soak_start + RSS_WARMUP_S, soak_end)
    peaks = [e["peak_kB"] for e in rss if e["slot"] == slot]
    r = {"instances": instances[slot], "first_third_max_kB": f, "last_third_max_kB": l,
         "growth_max_of_thirds": round4(g),
         "peak_kB": max(peaks) if peaks else None}
    if slot == "service":
        r["rule"] = f"growth_max_of_thirds < {RSS_MAX_GROWTH:.0%}"
        if g is not None and g >= RSS_MAX_GROWTH:
            fail(f"service: peak RSS grew {100 * g:.1f} % over the soak ({f} -> {l} kB)")
    elif slot in WORKERS and witness_median is not None and peaks:
        ratio = r["peak_kB"] / witness_median
        r["peak_over_witness_median"] = round(ratio, 3)
        r["rule"] = f"peak_over_witness_median <= {rss_rule.PEAK_RATIO}"
        if ratio > rss_rule.PEAK_RATIO:
            fail(f"{slot}: an instance peaked at {r['peak_kB']} kB, {ratio:.2f} times the "
                 f"witness's median {witness_median} kB (at most {rss_rule.PEAK_RATIO})")
    rss_slots[slot] = r

kills = {k.split(" ", 1)[1]: v for k, v in counts.items() if k.startswith("kill ")}
stops = {k.split(" ", 1)[1]: v for k, v in counts.items() if k.startswith("stop ") and
         "heartbeat" not in k}
figures = {
    "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    "seed": SEED, "actions": ACTIONS, "hostile_peer": HOSTILE_PEER,
    "soak_s": round(soak_end - soak_start, 1), "drain_s": round(drained - soak_end, 1),
    "load_avg_at_end": os.getloadavg(), "nproc": os.cpu_count(),
    "kills_survived": kills, "stops_survived": stops,
    "stops_longer_than_heartbeat": {k.rsplit(" ", 1)[1]: v for k, v in counts.items()
                                    if "heartbeat" in k},
    "restarts": {k.split(" ", 1)[1]: v for k, v in counts.items() if k.startswith("restart ")},
    "link_cuts": link_cuts, "link_cut_skipped": link_cut_skipped,
    "jobs": len(jobs), "jobs_identical": sum(1 for d in digests.values() if d["identical"]),
    "drives_identical": sum(1 for d in drives.values() if d["identical"]),
    "job_digests": digests, "drives": {k: {"identical": v["identical"],
                                           "instances": v["instances"]}
                                       for k, v in drives.items()},
    "drops_counted_by_kind": drops_exact,
    "drops_logged_by_killed_instances_lower_bound": drops_killed_lower_bound,
    "hostile_sent": hostile_sent,
    "rss_rule": f"per powerflex instance living >= {RSS_MIN_LIFE_S:.0f} s (the witness "
                f"{WITNESS} always): Theil-Sen growth of its series after {RSS_WARMUP_S:.0f} s "
                f"< {RSS_MAX_GROWTH:.0%} and peak <= {rss_rule.PEAK_RATIO} x its median there; "
                f"per chaos worker slot: every peak <= {rss_rule.PEAK_RATIO} x the witness's "
                f"median; the service's slot: max of the soak's last third / max of its first "
                f"third - 1 < {RSS_MAX_GROWTH:.0%} (tests/integration/rss_rule.py)",
    "witness": WITNESS,
    "rss_slots": rss_slots, "rss": rss,
    "stuck_controllers": stuck_controllers,
    "events": len(events), "failures": failures,
}
json.dump(figures, open(f"{TMP}/chaos.json", "w"), indent=1)
if os.environ.get("CHAOS_JSON"):
    shutil.copy(f"{TMP}/chaos.json", os.environ["CHAOS_JSON"])

print(f"---- chaos soak: seed {SEED}, {figures['soak_s']} s (+{figures['drain_s']} s drain)")
print(f"kills survived:  {kills}")
print(f"stops survived:  {stops} (longer than the heartbeat: "
      f"{figures['stops_longer_than_heartbeat']})")
print(f"restarts:        {figures['restarts']}")
print(f"link cuts:       {link_cuts or 'skipped: ' + str(link_cut_skipped)}")
print(f"jobs:            {len(jobs)} submitted, {figures['jobs_identical']} bit-identical; "
      f"drives {figures['drives_identical']} of {len(drives)} identical")
print(f"drops counted:   {drops_exact}")
print(f"drops (killed, lower bound): {drops_killed_lower_bound}")
print(f"{'slot':<9} {'instances':>9} {'peak kB':>9}  rule")
for slot, r in rss_slots.items():
    thirds = f"max of thirds {pct(r['growth_max_of_thirds'])}"
    if slot == "service":
        verdict = thirds
    elif slot == WITNESS:
        verdict = f"its instance, below ({thirds})"
    else:
        verdict = f"peak / witness median {r.get('peak_over_witness_median', '-')} ({thirds})"
    print(f"{slot:<9} {r['instances']:>9} {r['peak_kB'] or '-':>9}  {verdict}")
for e in rss:
    if "growth" in e:
        print(f"  {e['name']:<16} life {e['life_s']:>6} s  start {e['start_kB']} kB  median "
              f"{e['median_kB']:.0f} kB  peak {e['peak_kB']} kB ({e['peak_ratio']} x)  growth "
              f"{pct(e['growth'])} (max of thirds {pct(e['growth_max_of_thirds'])})")
print(f"figures: {TMP}/chaos.json; events: {TMP}/events.log ({len(events)})")
if failures:
    print(f"FAIL: {len(failures)} failures (logs kept in {TMP})")
    for f in failures:
        print(f"  - {f}")
    sys.exit(1)
print("PASS: chaos soak")
if not os.environ.get("KEEP_TMP"):
    shutil.rmtree(TMP, ignore_errors=True)
