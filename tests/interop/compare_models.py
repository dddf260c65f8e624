#!/usr/bin/env python3
"""What a Cyclone DDS client received (powerflex-cyclone-models' JSON lines, every double as
the hex of its IEEE-754 bits) against the coordinator's job directory, bit for bit.

    compare_models.py JOB_DIR RECEIVED.jsonl [RECEIVED.jsonl ...]

For every file: the models of every step of JOB_DIR/model_set.json were received, each step's
newest version equal in every field to model_set.json and to steps/phi_<k>.json (layer sizes,
parameters, normalisation and fit summary, the doubles compared as bits; config digest,
mode, N, clamp and log scale); no sample of a step that the set does not have; the JobSpec
with the set's config and cycle digests and N. Exit 0 if all hold, else 1 with one line per
difference (at most 20)."""
import json
import math
import os
import struct
import sys


def bits(x):
    """The 16 hex digits of a double (None, the files' form of a non-finite value: NaN)."""
    return struct.pack(">d", float("nan") if x is None else float(x)).hex()


def is_nan_bits(h):
    return math.isnan(struct.unpack(">d", bytes.fromhex(h))[0])


def expected_fields(header, model):
    """The fields of a model as powerflex-cyclone-models writes them, from a model file."""
    fit = model["fit"]
    return {
        "layer_sizes": model["layer_sizes"],
        "params": [bits(p) for p in model["params"]],
        "input_offset": [bits(v) for v in model["input_offset"]],
        "input_scale": [bits(v) for v in model["input_scale"]],
        "output_offset": bits(model["output_offset"]),
        "output_scale": bits(model["output_scale"]),
        "fit_iterations": fit["iterations"],
        "fit_termination": fit["termination"],
        "fit_train_rmse": fit["train_rmse"],
        "fit_holdout_rmse": fit["holdout_rmse"],
        "fit_effective_params": fit["effective_params"],
        "config_digest": header["config_digest"],
        "mode": {"fixed": 0, "flexible": 1}[header["mode"]],
        "steps_total": header["steps"],
        "clamp_nonnegative": header["clamp_nonnegative"],
        "log_scale_g": bits(header["log_scale_g"]),
    }


def differences(want, got):
    out = []
    for key, w in want.items():
        g = got.get(key)
        if key in ("fit_train_rmse", "fit_holdout_rmse", "fit_effective_params"):
            # The files write a non-finite value as null; the wire has the double itself.
            if w is None:
                if g is None or not is_nan_bits(g):
                    out.append("%s: %s, expected NaN (null in the file)" % (key, g))
                continue
            w = bits(w)
        if g != w:
            if isinstance(w, list) and isinstance(g, list) and len(w) == len(g):
                i = next(i for i in range(len(w)) if w[i] != g[i])
                out.append("%s[%d]: %s, expected %s (of %d)" % (key, i, g[i], w[i], len(w)))
            else:
                out.append("%s: %s, expected %s" % (key, str(g)[:80], str(w)[:80]))
    return out


def main(argv):
    if len(argv) < 3:
        print(__doc__)
        return 2
    job_dir = argv[1]
    with open(os.path.join(job_dir, "model_set.json")) as f:
        model_set = json.load(f)
    steps = {m["step"]: m for m in model_set["models"]}
    errors = []
    for path in argv[2:]:
        name = os.path.basename(path)
        newest = {}
        jobs = []
        with open(path) as f:
            for n, line in enumerate(f, 1):
                sample = json.loads(line)
                if sample["topic"] == "model":
                    k = sample["step"]
                    if k not in newest or sample["version"] >= newest[k]["version"]:
                        newest[k] = sample
                elif sample["topic"] == "job":
                    jobs.append(sample)
        if sorted(newest) != sorted(steps):
            errors.append("%s: models of steps %s, model_set.json has %s" %
                          (name, sorted(newest), sorted(steps)))
        for k in sorted(set(newest) & set(steps)):
            with open(os.path.join(job_dir, "steps", "phi_%d.json" % k)) as f:
                step_file = json.load(f)
            for source, header, model in (("model_set.json", model_set, steps[k]),
                                          ("steps/phi_%d.json" % k, step_file,
                                           step_file["model"])):
                for d in differences(expected_fields(header, model), newest[k]):
                    errors.append("%s: step %d differs from %s: %s" % (name, k, source, d))
        if not jobs:
            errors.append("%s: no JobSpec received" % name)
        for j in jobs:
            for key, want in (("config_digest", model_set["config_digest"]),
                              ("cycle_digest", model_set["cycle_digest"]),
                              ("steps", model_set["steps"])):
                if j[key] != want:
                    errors.append("%s: JobSpec %s %s, expected %s" % (name, key, j[key], want))
        params = sum(len(m["params"]) for m in newest.values())
        print("%s: %d models (%d parameters), %d JobSpec%s" %
              (name, len(newest), params, len(jobs), "" if errors else ", bit-identical"))
    for e in errors[:20]:
        print("DIFF:", e)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
