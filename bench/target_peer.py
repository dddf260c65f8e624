#!/usr/bin/env python3
"""The Bellman-target kernel's peer: one step's targets (Eq. (36): the min over the input grid
of fuel + phi_{k+1}(X')) written as a user would in PyTorch, on the problem that
bench/target_problem.cc writes (the same network, samples and candidates as powerflex's
kernel benchmarks).

    bench/target_peer.py PROBLEM_DIR OUT_JSON

The peer is given the plant's step for free (X', the stage fuel and admissibility of every
candidate, precomputed by powerflex): it evaluates the network on all candidates, clamps at 0,
adds the fuel, masks inadmissible candidates and takes the min per sample. Variants: float64
and float32; all candidates as one batch, or chunks of 64 samples; 1 and 2 threads
(torch.set_num_threads). Each time is the best of 5 calls after a warm-up; the targets are
checked against powerflex's (float64 to 1e-9 g, float32 to 1e-3 relative) before any time is
reported. powerflex's times (from the problem file, the same run) include the plant step.
kernel_vs_torch_<precision> is, at the thread count where it is smallest, powerflex's
candidates per second over the peer's best variant's; kernel_vs_torch is the double one
(powerflex's default kernel against float64).
"""
import json
import os
import sys
import time

import numpy as np

try:
    import torch
except ImportError:
    sys.exit("target_peer.py: no PyTorch (Debian's python3-torch; deploy/install-deps.sh --peers)")


def load(d):
    try:
        with open(os.path.join(d, "target_problem.json")) as f:
            p = json.load(f)
        S, G = int(p["samples"]), int(p["candidates_per_sample"])
        nxt = np.fromfile(os.path.join(d, "next.f64"), dtype=np.float64)
        fuel = np.fromfile(os.path.join(d, "fuel.f64"), dtype=np.float64)
        ok = np.fromfile(os.path.join(d, "ok.u8"), dtype=np.uint8)
    except (OSError, ValueError, KeyError) as e:
        sys.exit(f"target_peer.py: {d}: {e}")
    if nxt.size != 3 * S * G or fuel.size != S * G or ok.size != S * G:
        sys.exit(f"target_peer.py: {d}: sizes do not match {S} samples x {G} candidates")
    return p, nxt.reshape(S * G, 3), fuel, ok.astype(bool)


class Net(torch.nn.Module):
    """powerflex's Mlp (mlp.h): inputs normalised, tanh hidden layers, linear output, the
    output de-normalised; W column-major in the parameter vector."""

    def __init__(self, p, dtype):
        super().__init__()
        sizes = p["layer_sizes"]
        w = np.asarray(p["params"], dtype=np.float64)
        self.layers = torch.nn.ModuleList()
        off = 0
        for i, o in zip(sizes[:-1], sizes[1:]):
            lin = torch.nn.Linear(i, o).to(dtype)
            with torch.no_grad():
                lin.weight.copy_(torch.from_numpy(w[off:off + o * i].reshape((o, i), order="F")))
                lin.bias.copy_(torch.from_numpy(w[off + o * i:off + o * i + o]))
            self.layers.append(lin)
            off += o * (i + 1)
        self.in_off = torch.tensor(p["input_offset"], dtype=dtype)
        self.in_scale = torch.tensor(p["input_scale"], dtype=dtype)
        self.out_off = float(p["output_offset"])
        self.out_scale = float(p["output_scale"])
        self.clamp = bool(p["clamp_nonnegative"])

    def forward(self, x):
        a = (x - self.in_off) / self.in_scale
        for l, lin in enumerate(self.layers):
            a = lin(a)
            if l + 1 < len(self.layers):
                a = torch.tanh(a)
        v = a[:, 0] * self.out_scale + self.out_off
        return v.clamp(min=0.0) if self.clamp else v


def targets(net, nxt, fuel, ok, S, G, chunk):
    out = torch.empty(S, dtype=nxt.dtype)
    step = S if chunk is None else chunk
    with torch.no_grad():
        for s0 in range(0, S, step):
            s1 = min(S, s0 + step)
            a, b = s0 * G, s1 * G
            cost = net(nxt[a:b]) + fuel[a:b]
            cost = cost.masked_fill(~ok[a:b], float("inf"))
            out[s0:s1] = cost.view(s1 - s0, G).min(dim=1).values
    return out


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    d, out_path = sys.argv[1], sys.argv[2]
    p, nxt64, fuel64, ok_np = load(d)
    S, G = int(p["samples"]), int(p["candidates_per_sample"])
    expected = np.asarray(p["targets"], dtype=np.float64)
    valid = expected >= 0.0
    ok = torch.from_numpy(ok_np)
    results = []
    best = {}
    for name, dtype, tol in (("float64", torch.float64, None), ("float32", torch.float32, 1e-3)):
        net = Net(p, dtype)
        nxt = torch.from_numpy(nxt64).to(dtype)
        fuel = torch.from_numpy(fuel64).to(dtype)
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for chunk in (None, 64):
                t = targets(net, nxt, fuel, ok, S, G, chunk).double().numpy()  # warm-up
                got_valid = np.isfinite(t)
                if not np.array_equal(got_valid, valid):
                    sys.exit(f"target_peer.py: {name}: admissible samples differ from powerflex's")
                err = np.abs(t[valid] - expected[valid])
                limit = 1e-9 if tol is None else tol * np.maximum(1.0, np.abs(expected[valid]))
                if np.any(err > limit):
                    sys.exit(f"target_peer.py: {name}: targets differ from powerflex's by up to "
                             f"{err.max():.3g} g")
                secs = float("inf")
                for _ in range(5):
                    s = time.perf_counter()
                    targets(net, nxt, fuel, ok, S, G, chunk)
                    secs = min(secs, time.perf_counter() - s)
                rate = S * G / secs
                variant = {"precision": name, "threads": threads,
                           "batch": "all" if chunk is None else f"{chunk} samples",
                           "seconds": secs, "cand_per_s": rate, "max_abs_error_g": float(err.max())}
                results.append(variant)
                key = (name, threads)
                if key not in best or rate > best[key]["cand_per_s"]:
                    best[key] = variant
                print(f"torch {name}, {threads} thread(s), batch {variant['batch']}: "
                      f"{rate / 1e6:.2f} M candidates/s", file=sys.stderr)
    pf = p["powerflex"]
    ratios = {}
    for name, pf_name in (("float64", "double_screened"), ("float32", "float")):
        per_threads = {}
        for threads in (1, 2):
            key = f"{pf_name}_{threads}thread" + ("s" if threads > 1 else "")
            per_threads[threads] = pf[key]["cand_per_s"] / best[(name, threads)]["cand_per_s"]
        ratios[name] = {"by_threads": per_threads, "min": min(per_threads.values())}
    out = {
        "peer": "PyTorch, batched candidates (the plant step given)",
        "torch": torch.__version__,
        "samples": S,
        "candidates_per_sample": G,
        "variants": results,
        "powerflex": pf,
        "kernel_vs_torch_float64": ratios["float64"]["min"],
        "kernel_vs_torch_float32": ratios["float32"]["min"],
        "by_threads": {k: v["by_threads"] for k, v in ratios.items()},
    }
    out["kernel_vs_torch"] = out["kernel_vs_torch_float64"]
    with open(out_path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"kernel vs torch: default (double) {out['kernel_vs_torch_float64']:.2f}x, "
          f"float {out['kernel_vs_torch_float32']:.2f}x (smallest over 1 and 2 threads)")


if __name__ == "__main__":
    main()
