#!/usr/bin/python3
"""A discrete-event model of the training service, calibrated on bench/service_scaling.sh.

What it models (docs/scaling.md says why each part is there):
  - jobs of N steps; a step is T = ceil(h / task_size) targets tasks, then K fit tasks (one per
    ensemble member), then the next step (the backward walk: step k needs phi_{k+1});
  - W workers of one thread, each holding at most q = in_flight_per_thread tasks (FIFO),
    computing a targets task in t_target and a fit task in t_fit seconds;
  - one coordinator (a single thread) that spends c_start seconds to start a job (its
    reachable sets and their announcement, during which it dispatches nothing) and c_task
    seconds of CPU per task (half to send it, half to take its result: validation,
    scheduling, the step's PrepareFit and merge and the checkpoints are folded into it), and
    dispatches in turn over the running jobs (at most M at once), each task to the least
    loaded worker;
  - a one-way transport latency per message of L + L1 (W - 1): L from the one-job run with one
    worker, L1 (what each further worker adds) from the same job with two;
  - on one machine of C cores, worker threads and the coordinator share them (a worker's
    compute is stretched by max(1, (W + coordinator utilisation) / C)).

Calibration (from the JSON of `bench/service_scaling.sh --out FILE`, key service_scaling_raw):
  t_target, t_fit from the workers' own compute times of the 1-worker runs, c_start from the
  service's log (four jobs, 1 worker: the time from a job's submission, or the previous
  start, to its start), c_task from the service's CPU time less the starts over its tasks,
  and L and L1 such that the model gives the measured wall times of the one-job runs with 1
  and 2 workers. The
  four-job points are the service's own wall time (first submission received to the last job
  trained), without the submitting processes' start-up. The model is then checked against every other
  measured point (one job, an ensemble of 2, four jobs; 1 and 2 workers): within 15 %.

  bench/service_model.py --calibration FILE [--out JSON] [--quick]

Prints the check table and the predictions (1-512 workers, 1-1000 jobs, one coordinator and
sharded over S coordinators) and writes them as JSON.
"""
import argparse
import heapq
import json
import math
import sys
from collections import deque


class ModelError(Exception):
    pass


def simulate(p, jobs, workers, max_running=None, cores=None, shards=1):
    """Runs the model; returns makespan, per-job latency, coordinator utilisation.

    p: dict with t_target, t_fit, c_task, L, T (targets tasks per step), K (members), N (steps),
    q (in flight per worker). jobs: number of jobs, all submitted at t = 0. shards: jobs and
    workers split evenly over that many independent coordinators (the result is the slowest
    shard's makespan and all jobs' latencies).
    """
    if shards > 1:
        per_jobs = [jobs // shards + (1 if i < jobs % shards else 0) for i in range(shards)]
        per_workers = [workers // shards + (1 if i < workers % shards else 0) for i in range(shards)]
        outs = [simulate(p, j, max(1, w), max_running, cores, 1)
                for j, w in zip(per_jobs, per_workers) if j > 0]
        lat = [x for o in outs for x in o["latency_s"]]
        return {"makespan_s": max(o["makespan_s"] for o in outs), "latency_s": lat,
                "coordinator_utilisation": max(o["coordinator_utilisation"] for o in outs)}
    M = jobs if max_running is None else max_running
    T, K, N, q = p["T"], p["K"], p["N"], p["q"]
    L, c_half = p["L"] + p.get("L1", 0.0) * (workers - 1), p["c_task"] / 2.0
    # Core sharing on one machine, iterated with the coordinator's utilisation.
    stretch = 1.0
    for _ in range(3 if cores else 1):
        out = _run(p, jobs, workers, M, stretch, T, K, N, q, L, c_half)
        if not cores:
            break
        stretch = max(1.0, (min(workers, cores * 10) + out["coordinator_utilisation"]) / cores)
    return out


def _run(p, jobs, workers, M, stretch, T, K, N, q, L, c_half):
    t_target, t_fit = p["t_target"] * stretch, p["t_fit"] * stretch
    events = []  # (time, seq, kind, data)
    seq = 0

    def push(t, kind, data):
        nonlocal seq
        heapq.heappush(events, (t, seq, kind, data))
        seq += 1

    coord_free = 0.0
    coord_busy = 0.0
    in_flight = [0] * workers           # tasks held by each worker (queued + computing)
    queue = [deque() for _ in range(workers)]
    busy = [False] * workers
    # Per job: step left, phase ('t' or 'f'), tasks left to send, results left.
    state = {}
    waiting = deque(range(jobs))
    running = []
    done_at = {}
    turn = 0

    def start_phase(j, phase):
        state[j]["phase"] = phase
        n = T if phase == "t" else K
        state[j]["to_send"] = n
        state[j]["left"] = n

    def admit(now):
        nonlocal coord_free, coord_busy
        while waiting and len(running) < M:
            j = waiting.popleft()
            # The job's start (R(k), its announcement) holds the coordinator.
            coord_free = max(now, coord_free) + p.get("c_start", 0.0)
            coord_busy += p.get("c_start", 0.0)
            state[j] = {"step": N}
            start_phase(j, "t")
            running.append(j)

    def dispatch(now):
        nonlocal coord_free, coord_busy, turn
        t = max(now, coord_free)
        progress = True
        while progress and running:
            progress = False
            for i in range(len(running)):
                j = running[(turn + i) % len(running)]
                s = state[j]
                if s["to_send"] == 0:
                    continue
                w = min(range(workers), key=lambda x: (in_flight[x], x))
                if in_flight[w] >= q:
                    return _end(t)
                s["to_send"] -= 1
                in_flight[w] += 1
                t += c_half
                coord_busy += c_half
                push(t + L, "arrive", (w, j, s["phase"]))
                progress = True
            turn += 1
        return _end(t)

    def _end(t):
        nonlocal coord_free
        coord_free = t
        return t

    def start_work(w, now):
        if busy[w] or not queue[w]:
            return
        j, phase = queue[w].popleft()
        busy[w] = True
        push(now + (t_target if phase == "t" else t_fit), "done", (w, j, phase))

    admit(0.0)
    dispatch(0.0)
    while events:
        now, _, kind, data = heapq.heappop(events)
        if kind == "arrive":
            w, j, phase = data
            queue[w].append((j, phase))
            start_work(w, now)
        elif kind == "done":
            w, j, phase = data
            busy[w] = False
            push(now + L, "result", (w, j, phase))
            start_work(w, now)
        elif kind == "result":
            w, j, phase = data
            in_flight[w] -= 1
            t = max(now, coord_free) + c_half
            coord_busy += c_half
            coord_free = t
            s = state[j]
            s["left"] -= 1
            if s["left"] == 0:
                if s["phase"] == "t":
                    start_phase(j, "f")
                else:
                    s["step"] -= 1
                    if s["step"] == 0:
                        running.remove(j)
                        done_at[j] = t
                        admit(t)
                    else:
                        start_phase(j, "t")
            dispatch(t)
    makespan = max(done_at.values())
    return {"makespan_s": makespan, "latency_s": [done_at[j] for j in range(jobs)],
            "coordinator_utilisation": coord_busy / makespan}


def fit_parameter(base, name, lo, hi, workers, measured):
    """The value of base[name] in [lo, hi] for which one job on `workers` workers (this
    machine's two cores) takes `measured` seconds, by bisection (the wall time grows with it)."""
    for _ in range(60):
        mid = (lo + hi) / 2
        got = simulate(dict(base, **{name: mid}, c_start=0.0), 1, workers, cores=2)["makespan_s"]
        if got < measured:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def calibrate(raw):
    h = raw["samples_per_step"]
    single1, ens1 = raw["single"]["1"], raw["ensemble2"]["1"]
    N = single1["steps"]
    T = math.ceil(h / 100)  # the coordinator's default --task-size 100
    t_target = single1["workers_compute_s"] / (N * T)
    t_fit1 = single1["workers_fit_compute_s"] / N
    t_fit2 = ens1["workers_fit_compute_s"] / (2 * N)
    j1 = raw["jobs4"]["1"]
    if not j1.get("service_cpu_s") or "job_start_s" not in j1:
        raise ModelError("service_scaling_raw.jobs4.1 has no service_cpu_s or job_start_s (an older bench?)")
    c_start = j1["job_start_s"]
    c_task = max(0.0, j1["service_cpu_s"] - 4 * c_start) / j1["tasks_sent"]
    base = {"t_target": t_target, "t_fit": t_fit1, "c_task": c_task, "c_start": c_start,
            "T": T, "K": 1, "N": N, "q": 2}
    # train_wall_s of the one-job coordinator starts after its reachable sets (c_start = 0).
    base["L"] = fit_parameter(base, "L", 0.0, 0.05, 1, single1["train_wall_s"])
    base["L1"] = fit_parameter(base, "L1", -base["L"], 0.05, 2, raw["single"]["2"]["train_wall_s"])
    return base, t_fit2


def summary_row(out, jobs, workers, shards, steps):
    """One prediction: throughput, job latency p50 and p99, the busiest coordinator's share."""
    lat = sorted(out["latency_s"])
    return {"jobs": jobs, "workers": workers, "shards": shards,
            "steps_per_s": jobs * steps / out["makespan_s"],
            "latency_p50_s": lat[len(lat) // 2],
            "latency_p99_s": lat[min(len(lat) - 1, int(0.99 * len(lat)))],
            "coordinator_utilisation": out["coordinator_utilisation"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calibration", required=True, help="JSON of bench/service_scaling.sh --out")
    ap.add_argument("--out", help="write the check and the predictions here (JSON)")
    ap.add_argument("--quick", action="store_true", help="a smaller prediction grid")
    a = ap.parse_args()
    try:
        with open(a.calibration) as f:
            raw = json.load(f)["service_scaling_raw"]
        p, t_fit2 = calibrate(raw)
    except (OSError, KeyError, ValueError, ModelError) as e:
        print(f"service_model.py: {a.calibration}: {e}", file=sys.stderr)
        return 2
    print(f"calibration: t_target {1e3 * p['t_target']:.2f} ms, t_fit {1e3 * p['t_fit']:.1f} ms "
          f"(ensemble member {1e3 * t_fit2:.1f} ms), coordinator {1e3 * p['c_task']:.2f} ms CPU per "
          f"task and {1e3 * p['c_start']:.0f} ms per job start, latency L {1e3 * p['L']:.2f} ms "
          f"+ {1e3 * p['L1']:.2f} ms per further worker; "
          f"T = {p['T']} targets tasks per step, N = {p['N']}")
    checks = []
    N = p["N"]
    for case, key, K, tf in (("one job", "single", 1, p["t_fit"]),
                             ("ensemble of 2", "ensemble2", 2, t_fit2)):
        for w in (1, 2):
            got = simulate(dict(p, K=K, t_fit=tf, c_start=0.0), 1, w, cores=2)["makespan_s"]
            checks.append((f"{case}, {w} worker(s)", raw[key][str(w)]["train_wall_s"], got))
    for w in (1, 2):
        got = simulate(p, 4, w, max_running=4, cores=2)["makespan_s"]
        checks.append((f"four jobs, {w} worker(s)", raw["jobs4"][str(w)]["service_wall_s"], got))
    print(f"\n{'measured point':28s} {'measured s':>10s} {'model s':>8s} {'error':>7s}")
    worst = 0.0
    for name, meas, got in checks:
        err = (got - meas) / meas
        worst = max(worst, abs(err))
        print(f"{name:28s} {meas:10.2f} {got:8.2f} {100 * err:6.1f} %")
    print(f"largest error {100 * worst:.1f} % (goal: within 15 %)")

    workers = [1, 4, 16, 64, 256, 512] if not a.quick else [1, 16, 512]
    jobs = [1, 10, 100, 1000] if not a.quick else [1, 100]
    preds = []
    # Beyond this machine the per-worker latency L1 is not extrapolated: it is the two cores
    # shared and every task reaching every worker (the task topic's reader-side filter). The
    # predictions take L1 = 0, a task delivered to its worker only (docs/scaling.md).
    p = dict(p, L1=0.0)
    print(f"\nprediction (one coordinator; each worker on a core of its own; all jobs admitted; L1 = 0):")
    print(f"{'jobs':>5s} {'workers':>7s} {'steps/s':>9s} {'p50 job s':>9s} {'p99 job s':>9s} {'coord. util':>11s}")
    for J in jobs:
        for W in workers:
            row = summary_row(simulate(p, J, W), J, W, 1, N)
            preds.append(row)
            print(f"{J:5d} {W:7d} {row['steps_per_s']:9.1f} {row['latency_p50_s']:9.1f} "
                  f"{row['latency_p99_s']:9.1f} {row['coordinator_utilisation']:11.2f}")
    # The coordinator's ceiling: every task costs it c_task, a step T + K tasks.
    ceiling = 1.0 / (p["c_task"] * (p["T"] + 1) + p["c_start"] / p["N"])
    print(f"\none coordinator's ceiling: 1 / (c_task (T + K) + c_start / N) = {ceiling:.0f} steps/s")
    sharded = []
    J = max(jobs)
    print(f"sharded ({J} jobs, 512 workers over S coordinators, jobs and workers split evenly):")
    for S in (1, 2, 4, 8):
        row = summary_row(simulate(p, J, 512, shards=S), J, 512, S, N)
        sharded.append(row)
        print(f"  S = {S}: {row['steps_per_s']:.0f} steps/s, p50 {row['latency_p50_s']:.1f} s, "
              f"p99 {row['latency_p99_s']:.1f} s, busiest coordinator {row['coordinator_utilisation']:.2f}")
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"calibration": p, "ensemble_member_fit_s": t_fit2,
                       "check": [{"point": n, "measured_s": m, "model_s": g} for n, m, g in checks],
                       "largest_error": worst, "coordinator_ceiling_steps_per_s": ceiling,
                       "predictions": preds, "sharded": sharded}, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
