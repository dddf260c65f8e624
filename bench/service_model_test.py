#!/usr/bin/python3
"""bench/service_model.py against hand calculations: the simulator's makespan on problems small
enough to add up by hand, the coordinator's share, sharding, and the calibration recovering the
parameters it was made from."""
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import service_model as m  # noqa: E402

BASE = {"t_target": 0.010, "t_fit": 0.100, "c_task": 0.002, "c_start": 0.0, "L": 0.001,
        "T": 1, "K": 1, "N": 1, "q": 2}


class Simulate(unittest.TestCase):
    def test_one_task_each_way_adds_up(self):
        # One step: a targets task then a fit task, each c/2 to send, L out, its compute, L
        # back, c/2 to take: 2 (c + 2 L) + t_target + t_fit.
        out = m.simulate(BASE, 1, 1)
        want = 2 * (0.002 + 2 * 0.001) + 0.010 + 0.100
        self.assertAlmostEqual(out["makespan_s"], want, places=12)
        self.assertAlmostEqual(out["coordinator_utilisation"], 2 * 0.002 / want, places=12)

    def test_steps_are_a_chain(self):
        # N steps of the same: N times one step, whatever the workers.
        one = m.simulate(BASE, 1, 1)["makespan_s"]
        for w in (1, 4):
            self.assertAlmostEqual(m.simulate(dict(BASE, N=5), 1, w)["makespan_s"], 5 * one,
                                   places=9)

    def test_members_are_fitted_side_by_side(self):
        # K = 2 members on 2 workers: the fit phase takes one fit, plus the second send and take.
        p = dict(BASE, K=2, c_task=0.0, L=0.0)
        self.assertAlmostEqual(m.simulate(p, 1, 2)["makespan_s"], 0.010 + 0.100, places=12)
        self.assertAlmostEqual(m.simulate(p, 1, 1)["makespan_s"], 0.010 + 2 * 0.100, places=12)

    def test_a_job_start_holds_the_coordinator(self):
        p = dict(BASE, c_start=0.5)
        self.assertAlmostEqual(m.simulate(p, 1, 1)["makespan_s"] - m.simulate(BASE, 1, 1)["makespan_s"],
                               0.5, places=12)

    def test_the_coordinator_saturates(self):
        # Many jobs, many workers: throughput -> 1 / (c_task (T + K)) steps per second.
        p = dict(BASE, t_target=0.0001, t_fit=0.0001, N=3)
        out = m.simulate(p, 200, 400)
        steps_per_s = 200 * 3 / out["makespan_s"]
        self.assertGreater(out["coordinator_utilisation"], 0.98)
        self.assertAlmostEqual(steps_per_s, 1 / (0.002 * 2), delta=0.03 * (1 / 0.004))

    def test_shards_are_independent(self):
        p = dict(BASE, N=3)
        one = m.simulate(p, 10, 4)
        two = m.simulate(p, 20, 8, shards=2)
        self.assertAlmostEqual(two["makespan_s"], one["makespan_s"], places=12)
        self.assertEqual(len(two["latency_s"]), 20)


class Calibrate(unittest.TestCase):
    def test_recovers_the_latencies_it_was_made_from(self):
        truth = {"t_target": 0.0015, "t_fit": 0.1, "c_task": 0.0005, "c_start": 0.2,
                 "L": 0.002, "L1": 0.003, "T": 10, "K": 1, "N": 30, "q": 2}
        def wall(p, workers):
            return m.simulate(dict(p, c_start=0.0), 1, workers, cores=2)["makespan_s"]
        sched = {"tasks_sent": 30 * 11}
        single = {str(w): {"train_wall_s": wall(truth, w), "workers_compute_s": 0.0015 * 300,
                           "workers_fit_compute_s": 0.1 * 30, "steps": 30, "scheduler": sched}
                  for w in (1, 2)}
        raw = {"samples_per_step": 1000, "single": single,
               "ensemble2": {"1": dict(single["1"], workers_fit_compute_s=0.1 * 60)},
               "jobs4": {"1": {"service_cpu_s": 4 * 0.2 + 0.0005 * 1320, "tasks_sent": 1320,
                               "job_start_s": 0.2}}}
        p, t_fit2 = m.calibrate(raw)
        self.assertAlmostEqual(p["L"], 0.002, delta=1e-6)
        self.assertAlmostEqual(p["L1"], 0.003, delta=1e-6)
        self.assertAlmostEqual(p["c_task"], 0.0005, places=9)
        self.assertAlmostEqual(t_fit2, 0.1, places=12)

    def test_an_old_file_is_refused(self):
        with self.assertRaises(m.ModelError):
            m.calibrate({"samples_per_step": 1000,
                         "single": {"1": {"steps": 30, "workers_compute_s": 1, "workers_fit_compute_s": 1}},
                         "ensemble2": {"1": {"workers_fit_compute_s": 1}},
                         "jobs4": {"1": {"tasks_sent": 10}}})


if __name__ == "__main__":
    unittest.main()
