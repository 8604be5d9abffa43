#!/usr/bin/env python3
"""scipy.signal.dlsim of the closed loop bench_offline_sim exported, against its own run.

Usage: dlsim.py MODEL.json Y.bin RUNS

MODEL.json is bench_offline_sim's output (A, B with the set-point and load columns, C, the
input steps); Y.bin its simulated speed (one little-endian f64 per step). Checks that dlsim's
output is the Rust run's to 1e-9 m/s (so the two timings are of the same computation), then
prints one JSON object: the best CPU time of RUNS dlsim calls, per step, and the largest
difference. Exit 1 with one line when the outputs differ or the input is unusable.
"""
import json
import sys
import time

TOLERANCE_MPS = 1e-9


class DlsimError(Exception):
    """The model or the Rust run is unusable, or dlsim computes something else."""


def run(model_path, y_path, runs):
    """Times dlsim of the model in MODEL.json and checks it against Y.bin; returns a dict."""
    import numpy as np
    import scipy
    from scipy import signal

    try:
        with open(model_path) as f:
            m = json.load(f)
        y_rust = np.fromfile(y_path, dtype="<f8")
        a, b, c = (np.array(m[k], dtype=float) for k in ("a", "b", "c"))
        steps, ts = int(m["steps"]), 1.0 / float(m["rate_hz"])
        d_from = m["disturbance_from_step"]
        u = np.zeros((steps, 2))
        u[:, 0] = m["setpoint"]
        if d_from is not None:
            u[d_from:, 1] = m["disturbance_size"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DlsimError(f"bad input: {e}") from e
    if y_rust.size != steps:
        raise DlsimError(f"{y_path} has {y_rust.size} samples, the model {steps} steps")
    system = (a, b, c, np.zeros((1, 2)), ts)
    best = float("inf")
    y = None
    for _ in range(runs):
        t0 = time.process_time()
        _, y, _ = signal.dlsim(system, u)
        best = min(best, time.process_time() - t0)
    diff = float(np.max(np.abs(y[:, 0] - y_rust)))
    if not diff <= TOLERANCE_MPS:
        raise DlsimError(
            f"dlsim differs from the Rust run by {diff:.3e} m/s (> {TOLERANCE_MPS})"
        )
    return {
        "best_s": best,
        "ns_per_step": best * 1e9 / steps,
        "max_abs_diff_mps": diff,
        "scipy": scipy.__version__,
        "numpy": np.__version__,
    }


def main():
    if len(sys.argv) != 4:
        sys.exit("usage: dlsim.py MODEL.json Y.bin RUNS")
    try:
        print(json.dumps(run(sys.argv[1], sys.argv[2], int(sys.argv[3]))))
    except (DlsimError, ValueError) as e:
        sys.exit(f"dlsim.py: {e}")


if __name__ == "__main__":
    main()
