#!/usr/bin/env python3
"""bench/target_peer.py on a small made-up problem: its network is powerflex's layout (checked
by hand), its targets are the hand-computed min over admissible candidates, targets that differ
from powerflex's are refused, and its ratios are powerflex's rate over the peer's."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PEER = os.path.join(HERE, "target_peer.py")
SKIP = 77  # ctest SKIP_RETURN_CODE: no PyTorch here

try:
    import torch
except ImportError:
    print("no PyTorch (deploy/install-deps.sh --peers): skipped")
    sys.exit(SKIP)

sys.path.insert(0, HERE)
import target_peer  # noqa: E402


def problem(targets):
    # A [3, 2, 1] network: W0 (2 x 3, column-major) and b0, then W1 (1 x 2) and b1.
    W0 = np.array([[0.5, -1.0, 2.0], [1.5, 0.25, -0.5]])
    b0 = np.array([0.1, -0.2])
    W1 = np.array([[2.0, -1.0]])
    b1 = np.array([0.3])
    params = list(W0.flatten(order="F")) + list(b0) + list(W1.flatten(order="F")) + list(b1)
    return {
        "samples": 2, "candidates_per_sample": 3,
        "layer_sizes": [3, 2, 1], "params": params,
        "input_offset": [0.0, 0.0, 0.6], "input_scale": [2.0, 1.0, 0.1],
        "output_offset": 0.0, "output_scale": 2.0, "clamp_nonnegative": True,
        "targets": targets,
        "powerflex": {k: {"cand_per_s": r, "seconds": 6 / r} for k, r in (
            ("double_screened_1thread", 2e7), ("double_screened_2threads", 3e7),
            ("float_1thread", 4e7), ("float_2threads", 5e7))},
    }, W0, b0, W1, b1


def phi(x, W0, b0, W1, b1):
    a = (x - np.array([0.0, 0.0, 0.6])) / np.array([2.0, 1.0, 0.1])
    v = (W1 @ np.tanh(W0 @ a + b0) + b1)[0] * 2.0
    return max(0.0, v)


NEXT = np.array([[0.1, 0.2, 0.61], [-0.3, 0.0, 0.59], [1.0, -1.0, 0.65],
                 [0.0, 0.0, 0.60], [0.5, 0.5, 0.58], [-1.0, 1.0, 0.62]])
FUEL = np.array([0.5, 0.0, 1.25, 0.2, 0.1, 0.0])
OK = np.array([1, 1, 0, 0, 1, 1], dtype=np.uint8)


def hand_targets(W0, b0, W1, b1):
    out = []
    for s in range(2):
        costs = [FUEL[c] + phi(NEXT[c], W0, b0, W1, b1) for c in range(3 * s, 3 * s + 3) if OK[c]]
        out.append(min(costs))
    return out


def write(d, p):
    json.dump(p, open(os.path.join(d, "target_problem.json"), "w"))
    NEXT.astype(np.float64).tofile(os.path.join(d, "next.f64"))
    FUEL.astype(np.float64).tofile(os.path.join(d, "fuel.f64"))
    OK.tofile(os.path.join(d, "ok.u8"))


class TargetPeerTest(unittest.TestCase):
    def test_network_layout_by_hand(self):
        p, W0, b0, W1, b1 = problem([0.0, 0.0])
        net = target_peer.Net(p, torch.float64)
        with torch.no_grad():
            got = net(torch.from_numpy(NEXT)).numpy()
        want = [phi(x, W0, b0, W1, b1) for x in NEXT]
        np.testing.assert_allclose(got, want, rtol=1e-14)
        self.assertEqual(sum(v == 0.0 for v in want), 2)  # the clamp at 0 is exercised

    def test_targets_and_ratios(self):
        p, *w = problem(None)
        p["targets"] = hand_targets(*w)
        with tempfile.TemporaryDirectory() as d:
            write(d, p)
            out = os.path.join(d, "o.json")
            r = subprocess.run([sys.executable, PEER, d, out], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            o = json.load(open(out))
            self.assertEqual((o["samples"], o["candidates_per_sample"]), (2, 3))
            self.assertEqual(len(o["variants"]), 8)  # 2 precisions x 2 threads x 2 batchings
            for name, pf in (("float64", "double_screened"), ("float32", "float")):
                ratios = []
                for t, key in ((1, f"{pf}_1thread"), (2, f"{pf}_2threads")):
                    best = max(v["cand_per_s"] for v in o["variants"]
                               if v["precision"] == name and v["threads"] == t)
                    ratios.append(p["powerflex"][key]["cand_per_s"] / best)
                self.assertAlmostEqual(o[f"kernel_vs_torch_{name}"], min(ratios))
            self.assertEqual(o["kernel_vs_torch"], o["kernel_vs_torch_float64"])

    def test_targets_that_differ_are_refused(self):
        p, *w = problem(None)
        t = hand_targets(*w)
        t[1] += 1e-6
        p["targets"] = t
        with tempfile.TemporaryDirectory() as d:
            write(d, p)
            r = subprocess.run([sys.executable, PEER, d, os.path.join(d, "o.json")],
                               capture_output=True, text=True)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("float64: targets differ from powerflex's", r.stderr)
            self.assertFalse(os.path.exists(os.path.join(d, "o.json")))


if __name__ == "__main__":
    unittest.main()
