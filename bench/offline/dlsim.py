#!/usr/bin/env python3
"""scipy.signal.dlsim of the closed loop bench_offline_sim exported, against its own run.

Usage: dlsim.py MODEL.json Y.bin RUNS

MODEL.json is bench_offline_sim's output (A, B with the set-point and load columns, C, the
input steps); Y.bin its simulated speed (one little-endian f64 per step). Checks that dlsim's
output is the Rust run's to 1e-9 m/s (so the two timings are of the same computation), then
prints one JSON object: the best time of RUNS dlsim calls, per step, and the largest
difference. Exit 1 with one line when the outputs differ or the input is unusable.
"""
import json
import sys
import time

import numpy as np
from scipy import signal

TOLERANCE_MPS = 1e-9


def main():
    if len(sys.argv) != 4:
        sys.exit("usage: dlsim.py MODEL.json Y.bin RUNS")
    try:
        with open(sys.argv[1]) as f:
            m = json.load(f)
        y_rust = np.fromfile(sys.argv[2], dtype="<f8")
        runs = int(sys.argv[3])
        a, b, c = (np.array(m[k], dtype=float) for k in ("a", "b", "c"))
        steps, ts = int(m["steps"]), 1.0 / float(m["rate_hz"])
        d_from = m["disturbance_from_step"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        sys.exit(f"dlsim.py: bad input: {e}")
    if y_rust.size != steps:
        sys.exit(f"dlsim.py: {sys.argv[2]} has {y_rust.size} samples, the model {steps} steps")
    u = np.zeros((steps, 2))
    u[:, 0] = m["setpoint"]
    if d_from is not None:
        u[d_from:, 1] = m["disturbance_size"]
    system = (a, b, c, np.zeros((1, 2)), ts)
    best = float("inf")
    y = None
    for _ in range(runs):
        t0 = time.perf_counter()
        _, y, _ = signal.dlsim(system, u)
        best = min(best, time.perf_counter() - t0)
    diff = float(np.max(np.abs(y[:, 0] - y_rust)))
    if not diff <= TOLERANCE_MPS:
        sys.exit(f"dlsim.py: dlsim differs from the Rust run by {diff:.3e} m/s (> {TOLERANCE_MPS})")
    print(json.dumps({
        "best_s": best,
        "ns_per_step": best * 1e9 / steps,
        "max_abs_diff_mps": diff,
        "scipy": __import__("scipy").__version__,
        "numpy": np.__version__,
    }))


if __name__ == "__main__":
    main()
