#!/usr/bin/env python3
"""bench/fit_peer.py on a small made-up problem: its network is powerflex's layout (a 1-1-1
network by hand), its Jacobian equals central differences, and it reaches a goal RMSE."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PEER = os.path.join(HERE, "fit_peer.py")
sys.path.insert(0, HERE)
import fit_peer  # noqa: E402


class FitPeerTest(unittest.TestCase):
    def test_layout_by_hand(self):
        # Layer 0: W = 2, b = 0.5; layer 1: W = -3, b = 1: y = 1 - 3 tanh(2 x + 0.5).
        net = fit_peer.Net([1, 1, 1])
        w = np.array([2.0, 0.5, -3.0, 1.0])
        x = np.array([[0.25, -1.0]])
        y = net.forward(w, x)[-1][0]
        np.testing.assert_allclose(y, 1.0 - 3.0 * np.tanh(2.0 * x[0] + 0.5), rtol=1e-15)
        # Column-major W: layer 0 of [2, 3, 1] is W (3 x 2) at 0..5, entry (i, j) at i + 3 j.
        net = fit_peer.Net([2, 3, 1])
        self.assertEqual(net.num_params, 3 * 3 + 4)
        w = np.arange(13, dtype=float)
        W0, b0 = next(net.layers(w))
        self.assertEqual(W0[1, 0], 1.0)
        self.assertEqual(W0[0, 1], 3.0)
        np.testing.assert_array_equal(b0, [6.0, 7.0, 8.0])

    def test_jacobian_equals_central_differences(self):
        net = fit_peer.Net([3, 4, 2, 1])
        rng = np.random.default_rng(5)
        w = rng.uniform(-1.5, 1.5, net.num_params)
        x = rng.uniform(-1, 1, (3, 7))
        J = net.jacobian(w, x)
        for p in range(net.num_params):
            e = np.zeros_like(w)
            e[p] = 1e-6
            fd = (net.forward(w + e, x)[-1][0] - net.forward(w - e, x)[-1][0]) / 2e-6
            np.testing.assert_allclose(J[:, p], fd, rtol=1e-6, atol=1e-8)

    def test_reaches_the_goal_on_a_problem_file(self):
        rng = np.random.default_rng(6)
        X = rng.uniform(-1, 1, (3, 60))
        y = X[0] ** 2 + np.sin(X[1])
        problem = {
            "layer_sizes": [3, 4, 1], "params": list(rng.uniform(-0.5, 0.5, 21)),
            "input_offset": [0.0, 0.0, 0.0], "input_scale": [1.0, 1.0, 1.0],
            "output_offset": float(y.mean()), "output_scale": float(y.std()),
            "X_train": X.tolist(), "y_train": y.tolist(),
            "powerflex": {"kernel_1thread": {"seconds": 0.01, "iterations": 50,
                                             "train_rmse_g": 0.05}},
        }
        with tempfile.TemporaryDirectory() as d:
            path, out = os.path.join(d, "p.json"), os.path.join(d, "o.json")
            json.dump(problem, open(path, "w"))
            r = subprocess.run([sys.executable, PEER, path, out], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            o = json.load(open(out))
            self.assertTrue(o["reached"])
            self.assertLessEqual(o["train_rmse_g"], 0.05)
            self.assertAlmostEqual(o["fit_vs_scipy"], o["seconds"] / 0.01)
            # The problem file was read as written.
            self.assertEqual((o["samples"], o["params"], o["goal_train_rmse_g"]), (60, 21, 0.05))


if __name__ == "__main__":
    unittest.main()
