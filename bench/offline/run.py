#!/usr/bin/env python3
"""The offline part of scripts/bench (issue 9, item 5); bench/parts/offline.sh runs it.

Usage: run.py [--quick] --out DIR   (from the repository root)

1. Closed-loop simulation per step, the recommended design with the full plant (16 states),
   90 s at 100 Hz and 1000 s at 1 kHz (--quick: 100 s at 1 kHz): imcd's `simulate_each` (what
   `imcctl sim` runs) against the arithmetic floor of the same loop written as one discrete
   state-space model (its multiply-adds in a plain loop) and against scipy's signal.dlsim of
   that model, whose output must be imcd's to 1e-9 m/s (examples/bench_offline_sim.rs,
   dlsim.py).
2. `imcctl decode` (to a CSV file and to /dev/null) and `imcctl replay` (with --out and
   without) of a generated 1-hour 100 Hz candump log (--quick: 5 minutes;
   examples/bench_offline_log.rs, the generator of benches/decode.rs) against `cantools decode
   --single-line` (the log on stdin, to a file and to /dev/null) and python-can's
   CanutilsLogReader iterating the log with cantools decoding every frame.

Times are CPU time (user + sys) of the process doing the work: the bench machines are shared
and time spent preempted is not the tool's. Writes DIR/offline.json (the contract in
BENCHMARKS.md); progress goes to stderr. A failure is one line and exit 1.
"""
import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import dlsim  # noqa: E402

PART = "offline"
BUDGET_S = {"full": 120, "quick": 30}


class PartError(Exception):
    """A step failed: the part reports it and exits 1."""


def say(msg):
    print(f"offline: {msg}", file=sys.stderr, flush=True)


def children_cpu_s():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_child(cmd, stdin=None, stdout=None, ok=(0,)):
    """Runs cmd; returns (cpu_s, stdout text or None, stderr text). Raises on other exits."""
    c0 = children_cpu_s()
    p = subprocess.run(
        cmd,
        stdin=stdin,
        stdout=stdout if stdout is not None else subprocess.PIPE,
        stderr=subprocess.PIPE,
        check=False,
    )
    cpu = children_cpu_s() - c0
    err = p.stderr.decode(errors="replace")
    if p.returncode not in ok:
        last = err.strip().splitlines()[-1] if err.strip() else "(no message)"
        raise PartError(f"{cmd[0]} exited {p.returncode}: {last}")
    out = p.stdout.decode(errors="replace") if stdout is None else None
    return cpu, out, err


def best_of(runs, fn):
    """The smallest CPU time of `runs` calls of fn() -> (cpu_s, extra); returns (best, extra)."""
    best, extra = float("inf"), None
    for _ in range(runs):
        cpu, extra = fn()
        best = min(best, cpu)
    return best, extra


def figure(fid, group, what, value, unit, n, floor=None):
    f = {
        "id": fid,
        "group": group,
        "what": what,
        "value": value,
        "unit": unit,
        "n": n,
        "floor": None,
        "ratio": None,
        "goal": None,
        "met": None,
    }
    if floor is not None:
        f["floor"] = {"id": floor["id"], "what": floor["what"], "value": floor["value"]}
        f["ratio"] = value / floor["value"] if floor["value"] else None
    return f


def sim_figures(bins, scratch, rate_hz, duration_s, runs, dlsim_runs, env):
    label = f"{rate_hz / 1000:g} kHz" if rate_hz >= 1000 else f"{rate_hz:g} Hz"
    key = f"{rate_hz:g}hz"
    say(f"simulation {label} x {duration_s:g} s: imcd and the floor, best of {runs}")
    y_path = os.path.join(scratch, f"y_{key}.bin")
    _, out, _ = run_child(
        [
            os.path.join(bins, "examples", "bench_offline_sim"),
            "--rate-hz", str(rate_hz),
            "--duration", str(duration_s),
            "--runs", str(runs),
            "--y-out", y_path,
        ]
    )
    try:
        m = json.loads(out)
        steps, macs, states = int(m["steps"]), int(m["macs_per_step"]), int(m["states"])
    except (ValueError, KeyError, TypeError) as e:
        raise PartError(f"bench_offline_sim printed no usable JSON: {e}") from e
    model_path = os.path.join(scratch, f"model_{key}.json")
    with open(model_path, "w") as f:
        f.write(out)
    say(f"simulation {label}: scipy signal.dlsim of the same {states}-state loop, best of {dlsim_runs}")
    try:
        d = dlsim.run(model_path, y_path, dlsim_runs)
    except dlsim.DlsimError as e:
        raise PartError(f"dlsim {label}: {e}") from e
    env[f"dlsim_vs_imcd_{key}"] = f"max |y_dlsim - y_imcd| = {d['max_abs_diff_mps']:.2e} m/s over {steps} steps"
    env["scipy"] = d["scipy"]
    env["numpy"] = d["numpy"]
    group = (
        f"Closed-loop simulation, recommended design with the full plant, {label} x "
        f"{duration_s:g} s ({steps} steps)"
    )
    fl = figure(
        f"offline.sim.{key}.floor",
        group,
        f"arithmetic floor: {macs} multiply-adds a step (the non-zeros of the loop's A, B, C), "
        f"a plain loop, best of {runs}",
        m["floor_ns_per_step"], "ns/step", steps,
    )
    imcd = figure(
        f"offline.sim.{key}.imcd",
        group,
        f"imcd simulate_each (imcctl sim's loop: controller + ZOH plant), best of {runs}",
        m["imcd_ns_per_step"], "ns/step", steps, fl,
    )
    sp = figure(
        f"offline.sim.{key}.dlsim",
        group,
        f"scipy signal.dlsim of the same {states}-state loop (output = imcd's to "
        f"{d['max_abs_diff_mps']:.0e} m/s), best of {dlsim_runs}",
        1e9 / d["ns_per_step"], "steps/s", steps,
    )
    rate = figure(
        f"offline.sim.{key}.imcd_rate",
        group,
        "imcd simulate_each against scipy dlsim (ratio: x faster)",
        1e9 / m["imcd_ns_per_step"], "steps/s", steps, sp,
    )
    say(
        f"simulation {label}: imcd {m['imcd_ns_per_step']:.1f} ns/step, floor "
        f"{m['floor_ns_per_step']:.1f} ns/step ({macs} multiply-adds), dlsim "
        f"{d['ns_per_step']:.0f} ns/step"
    )
    return [fl, imcd, sp, rate]


def log_figures(root, bins, scratch, log_s, runs, env):
    imcctl = os.path.join(bins, "imcctl")
    dbc = os.path.join(root, "dbc", "imcd.dbc")
    config = os.path.join(root, "systemd", "imcd.toml")
    log = os.path.join(scratch, "bus.log")
    _, out, _ = run_child(
        [os.path.join(bins, "examples", "bench_offline_log"), "--seconds", str(log_s), "--out", log]
    )
    frames = int(json.loads(out)["frames"])
    length = "1 h" if log_s == 3600 else f"{log_s // 60} min"
    say(f"log: {length} generated, {frames} frames; imcctl decode and replay, best of {runs}")
    group = (
        f"Decode and replay of a {length} candump log at 100 Hz ({frames} frames, "
        "frames per CPU second)"
    )
    csv_path = os.path.join(scratch, "out.csv")
    txt_path = os.path.join(scratch, "out.txt")
    cmd_path = os.path.join(scratch, "replayed.log")

    def decode(to):
        with open(to, "wb") as f:
            cpu, _, err = run_child([imcctl, "decode", log, "--dbc", dbc], stdout=f)
        if f"{frames} rows" not in err:
            raise PartError(f"imcctl decode did not report {frames} rows: {err.strip()}")
        return cpu, None

    def replay(extra):
        cpu, out, _ = run_child(
            [imcctl, "replay", log, "--config", config, "--dbc", dbc, "--json", *extra],
            ok=(0, 2),  # 2: the replayed commands differ from the generated ones (expected)
        )
        try:
            rep = json.loads(out)
        except ValueError as e:
            raise PartError(f"imcctl replay printed no JSON report: {e}") from e
        if rep.get("frames_read") != frames or not rep.get("ticks"):
            raise PartError(f"imcctl replay read {rep.get('frames_read')} of {frames} frames")
        return cpu, rep["ticks"]

    def cantools(to, source=log):
        with open(source, "rb") as fin, open(to, "wb") as fout:
            cpu, _, _ = run_child(
                [sys.executable, "-m", "cantools", "decode", "--single-line", dbc],
                stdin=fin, stdout=fout,
            )
        return cpu, None

    csv_s, _ = best_of(runs, lambda: decode(csv_path))
    null_s, _ = best_of(runs, lambda: decode(os.devnull))
    rnull_s, ticks = best_of(runs, lambda: replay([]))
    rout_s, _ = best_of(runs, lambda: replay(["--out", cmd_path]))
    env["replay"] = (
        f"systemd/imcd.toml, ticking at each of the log's {ticks} ACTUATOR_CMD; the generated "
        "commands are not imcd's, so it reports them diverged (exit 2, expected)"
    )
    say("log: cantools decode --single-line (stdin), to a file and to /dev/null, once each")
    ct_file_s, _ = cantools(txt_path)
    with open(txt_path, "rb") as f:
        lines = sum(1 for _ in f)
    if lines != frames:
        raise PartError(f"cantools decode printed {lines} lines for {frames} frames")
    ct_null_s, _ = cantools(os.devnull)
    # Its start-up (python, imports, the DBC) is in its figures, as it is when a user runs it;
    # how much that is, on an empty log, says how far that weighs on a short (--quick) log.
    ct_start_s, _ = cantools(os.devnull, source=os.devnull)
    env["cantools_startup"] = (
        f"{ct_start_s:.2f} s CPU on an empty log, included in the cantools figures "
        f"({ct_start_s / ct_null_s * 100:.0f} % of its run to /dev/null)"
    )
    say("log: python-can CanutilsLogReader + cantools decode_message, once")
    pc_s, pc_n, pc_versions = python_can_decode(dbc, log)
    if pc_n != frames:
        raise PartError(f"python-can read {pc_n} of {frames} frames")
    env.update(pc_versions)
    for p in (csv_path, txt_path, cmd_path):
        if os.path.exists(p):
            os.remove(p)

    fps = lambda s: frames / s  # noqa: E731
    ct_file = figure(
        "offline.log.cantools_decode_file", group,
        "cantools decode --single-line < log > file (python, once)", fps(ct_file_s), "frames/s", frames,
    )
    ct_null = figure(
        "offline.log.cantools_decode_null", group,
        "cantools decode --single-line < log > /dev/null (python, once)", fps(ct_null_s), "frames/s", frames,
    )
    pc = figure(
        "offline.log.python_can_decode", group,
        "python-can CanutilsLogReader, each frame decoded by cantools decode_message, no output "
        "(in-process CPU time, once)",
        fps(pc_s), "frames/s", frames,
    )
    return [
        ct_file,
        ct_null,
        pc,
        figure("offline.log.imcctl_decode_csv", group,
               f"imcctl decode log > CSV file, best of {runs} (ratio: x cantools to a file)",
               fps(csv_s), "frames/s", frames, ct_file),
        figure("offline.log.imcctl_decode_null", group,
               f"imcctl decode log > /dev/null, best of {runs} (ratio: x cantools to /dev/null)",
               fps(null_s), "frames/s", frames, ct_null),
        figure("offline.log.imcctl_replay_null", group,
               f"imcctl replay (control loop at each recorded command), no output, best of {runs} "
               "(ratio: x python-can + cantools)",
               fps(rnull_s), "frames/s", frames, pc),
        figure("offline.log.imcctl_replay_out", group,
               f"imcctl replay --out file (the commands as a candump log), best of {runs} "
               "(ratio: x python-can + cantools)",
               fps(rout_s), "frames/s", frames, pc),
    ]


def python_can_decode(dbc_path, log):
    import can
    import cantools

    db = cantools.database.load_file(dbc_path)
    t0 = time.process_time()
    n = 0
    for msg in can.CanutilsLogReader(log):
        db.decode_message(msg.arbitration_id, msg.data)
        n += 1
    cpu = time.process_time() - t0
    return cpu, n, {"python-can": can.__version__, "cantools": cantools.__version__}


def main():
    ap = argparse.ArgumentParser(prog="bench/parts/offline.sh")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    t_start = time.monotonic()
    for mod in ("numpy", "scipy", "can", "cantools"):
        try:
            __import__(mod)
        except ImportError as e:
            raise PartError(
                f"python module {mod} missing ({e}): scripts/bench installs it "
                "(pip install scipy cantools python-can)"
            ) from e
    root = os.getcwd()
    if not os.path.isfile(os.path.join(root, "dbc", "imcd.dbc")):
        raise PartError("run from the repository root (no dbc/imcd.dbc here)")
    if not os.path.isdir(args.out):
        raise PartError(f"--out {args.out}: no such directory")
    # Where cargo builds (CARGO_TARGET_DIR, build.target-dir), as cargo itself says.
    _, meta, _ = run_child(["cargo", "metadata", "--no-deps", "--format-version", "1"])
    bins = os.path.join(json.loads(meta)["target_directory"], "release")
    say("cargo build --release (imcctl, bench_offline_sim, bench_offline_log)")
    run_child(
        ["cargo", "build", "--release", "-q", "--bin", "imcctl",
         "--example", "bench_offline_sim", "--example", "bench_offline_log"]
    )
    env = {
        "where": "host",
        "timing": "CPU time (user + sys) of the process doing the work; best of N where said",
        "python": platform.python_version(),
    }
    figures = []
    with tempfile.TemporaryDirectory(prefix="imcd-bench-offline.") as scratch:
        figures += sim_figures(bins, scratch, 100.0, 90.0, 3 if args.quick else 5, 3, env)
        figures += sim_figures(
            bins, scratch, 1000.0, 100.0 if args.quick else 1000.0,
            3 if args.quick else 5, 2 if args.quick else 1, env,
        )
        figures += log_figures(
            root, bins, scratch, 300 if args.quick else 3600, 2 if args.quick else 3, env
        )
    seconds = time.monotonic() - t_start
    budget = BUDGET_S["quick" if args.quick else "full"]
    env["budget"] = f"{budget} s"
    if seconds > budget:
        say(f"took {seconds:.0f} s, over its budget of {budget} s")
    doc = {"part": PART, "quick": args.quick, "seconds": seconds, "env": env, "figures": figures}
    with open(os.path.join(args.out, f"{PART}.json"), "w") as f:
        json.dump(doc, f, indent=1)
    say(f"done in {seconds:.1f} s")


if __name__ == "__main__":
    try:
        main()
    except PartError as e:
        sys.exit(f"offline: {e}")
