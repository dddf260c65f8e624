#!/usr/bin/env python3
"""The fit's peer: the same network, data and starting point as one of powerflex's fits
(bench/fit_problem.cc writes the problem), fitted as a user would with SciPy's
least_squares(method="lm") (MINPACK's Levenberg-Marquardt) and an analytic Jacobian in NumPy.

    bench/fit_peer.py PROBLEM_JSON OUT_JSON [--threads N]

The goal is powerflex's training RMSE (its fit kernel at the same thread count; powerflex
minimises the Bayesian objective, so plain least squares can reach that RMSE with less). The
peer's work is searched for the fewest function evaluations (max_nfev) whose result reaches
it, by doubling then bisection; the time reported is the best of 3 runs of that call. If no
budget up to 20000 evaluations reaches it, "reached" is false and the time is that of the
largest budget. --threads sets the BLAS threads (before NumPy is imported).
"""
import json
import os
import sys
import time


def parse_args(argv):
    args = [a for a in argv[1:]]
    threads = 1
    if "--threads" in args:
        i = args.index("--threads")
        try:
            threads = int(args[i + 1])
        except (IndexError, ValueError):
            sys.exit("fit_peer.py: --threads needs a number")
        del args[i:i + 2]
    if len(args) != 2:
        sys.exit(__doc__)
    return args[0], args[1], threads


PROBLEM, OUT, THREADS = None, None, 1
if __name__ == "__main__":
    PROBLEM, OUT, THREADS = parse_args(sys.argv)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(THREADS)

import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402


def load(path):
    try:
        with open(path) as f:
            p = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"fit_peer.py: {path}: {e}")
    for key in ("layer_sizes", "params", "input_offset", "input_scale", "output_offset",
                "output_scale", "X_train", "y_train", "powerflex"):
        if key not in p:
            sys.exit(f"fit_peer.py: {path}: no '{key}'")
    return p


class Net:
    """The Mlp of powerflex (mlp.h): tanh hidden layers, linear output, W column-major."""

    def __init__(self, sizes):
        self.sizes = sizes
        self.offsets = []
        off = 0
        for i, o in zip(sizes[:-1], sizes[1:]):
            self.offsets.append(off)
            off += o * (i + 1)
        self.num_params = off

    def layers(self, w):
        for l, (i, o) in enumerate(zip(self.sizes[:-1], self.sizes[1:])):
            off = self.offsets[l]
            yield w[off:off + o * i].reshape((o, i), order="F"), w[off + o * i:off + o * i + o]

    def forward(self, w, a0):
        acts = [a0]
        a = a0
        last = len(self.sizes) - 2
        for l, (W, b) in enumerate(self.layers(w)):
            z = W @ a + b[:, None]
            a = np.tanh(z) if l < last else z
            acts.append(a)
        return acts

    def jacobian(self, w, a0):
        acts = self.forward(w, a0)
        layers = list(self.layers(w))
        n = a0.shape[1]
        J = np.empty((n, self.num_params))
        d = np.ones((1, n))  # d y / d z of the output layer
        for l in reversed(range(len(layers))):
            i, o = self.sizes[l], self.sizes[l + 1]
            off = self.offsets[l]
            a_in = acts[l]
            # Column off + r + c * o is d_r * a_c (the Mlp's layout).
            J[:, off:off + o * i] = (a_in[:, None, :] * d[None, :, :]).reshape(i * o, n).T
            J[:, off + o * i:off + o * i + o] = d.T
            if l > 0:
                d = (layers[l][0].T @ d) * (1.0 - a_in * a_in)
        return J


def main():
    p = load(PROBLEM)
    net = Net(p["layer_sizes"])
    w0 = np.asarray(p["params"], dtype=float)
    X = np.asarray(p["X_train"], dtype=float)
    a0 = (X - np.asarray(p["input_offset"])[:, None]) / np.asarray(p["input_scale"])[:, None]
    scale = float(p["output_scale"])
    t = (np.asarray(p["y_train"], dtype=float) - float(p["output_offset"])) / scale
    n = t.size
    key = "kernel_" + (f"{THREADS}threads" if THREADS > 1 else "1thread")
    if key not in p["powerflex"]:
        sys.exit(f"fit_peer.py: {PROBLEM}: no powerflex time '{key}'")
    goal = float(p["powerflex"][key]["train_rmse_g"])

    def residual(w):
        return net.forward(w, a0)[-1][0] - t

    def jac(w):
        return net.jacobian(w, a0)

    def fit(max_nfev):
        r = least_squares(residual, w0, jac=jac, method="lm", max_nfev=max_nfev,
                          xtol=1e-15, ftol=1e-15, gtol=1e-15)
        rmse = abs(scale) * np.sqrt(np.mean(r.fun ** 2))
        return r, rmse

    def reaches(m):
        return fit(m)[1] <= goal

    budget_max = 20000
    lo, hi = 0, 1  # reaches(lo) is false (nothing run), search for the smallest hi that does
    while hi <= budget_max and not reaches(hi):
        lo, hi = hi, hi * 2
    reached = hi <= budget_max
    if reached:
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if reaches(mid):
                hi = mid
            else:
                lo = mid
    else:
        hi = budget_max
    best = float("inf")
    for _ in range(3):
        s = time.perf_counter()
        r, rmse = fit(hi)
        best = min(best, time.perf_counter() - s)
    out = {
        "peer": "scipy.optimize.least_squares(method='lm') (MINPACK), analytic Jacobian (NumPy)",
        "scipy": __import__("scipy").__version__,
        "numpy": np.__version__,
        "threads": THREADS,
        "samples": n,
        "params": net.num_params,
        "goal_train_rmse_g": goal,
        "reached": reached,
        "train_rmse_g": rmse,
        "max_nfev": hi,
        "nfev": int(r.nfev),
        "njev": int(r.njev) if r.njev is not None else None,
        "seconds": best,
        "powerflex_seconds": float(p["powerflex"][key]["seconds"]),
        "powerflex_iterations": int(p["powerflex"][key]["iterations"]),
    }
    out["fit_vs_scipy"] = out["seconds"] / out["powerflex_seconds"]
    with open(OUT, "w") as f:
        json.dump(out, f, indent=1)
    print(f"fit peer ({THREADS} thread(s)): SciPy LM {best * 1e3:.1f} ms ({r.nfev} evaluations) "
          f"to RMSE {rmse:.6g} g (goal {goal:.6g}, reached {reached}); powerflex "
          f"{out['powerflex_seconds'] * 1e3:.1f} ms: {out['fit_vs_scipy']:.2f}x")


if __name__ == "__main__":
    main()
