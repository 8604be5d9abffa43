#!/usr/bin/env python3
"""bench/latency/assemble.py: the latency part's JSON (bench contract) from the runs' files.

bench/latency/in-vm.sh leaves, per VM boot (MODE = icount or rt), SCENARIO.SUBJECT.json (the
driver's figures) and SCENARIO.SUBJECT.extra.json (vcan0's drop counters, imcd's loop-timing
totals) in WORK/MODE. This turns them into figures with their floors and ratios; a run that
is missing is named on stderr and makes the exit status 1 (its figures are left out, never
filled in).
"""
import argparse
import json
import os
import sys

PCTS = [("p50", "p50_us", "p50"), ("p99", "p99_us", "p99"), ("p999", "p999_us", "p99.9"),
        ("max", "max_us", "max")]
NAMES = {
    "cangw": "kernel CAN gateway (cangw -e)",
    "echo_c": "bare blocking C echo",
    "echo_tokio": "bare tokio echo",
    "imcd": "imcd (frame trigger, engaged)",
}
LOADS = {
    "flood": "under a cangen flood of a foreign ID at full rate",
    "badcrc": "while cangen sends the consumed IDs with a bad CRC",
    "hog": "beside a busy loop at nice 19 (the VM's only CPU)",
}
MODES = {"icount": "icount", "rt": "real time"}
EXPECTED = {"quiet": ["cangw", "echo_c", "echo_tokio", "imcd"]}
EXPECTED.update({k: ["imcd"] for k in LOADS})


def load(work, mode, scen, subj):
    base = os.path.join(work, mode, f"{scen}.{subj}")
    try:
        with open(base + ".json") as f:
            d = json.load(f)
        with open(base + ".extra.json") as f:
            d.update(json.load(f))
        return d
    except (OSError, ValueError) as e:
        print(f"assemble: {mode}/{scen}/{subj}: no result ({e})", file=sys.stderr)
        return None


def fig(fid, group, what, value, unit, n, floor=None, goal=None):
    ratio = None
    if floor is not None and floor["value"]:
        ratio = round(value / floor["value"], 3)
    met = None
    if goal is not None:
        if "ratio_max" in goal:
            met = ratio is not None and ratio <= goal["ratio_max"]
        else:
            met = value <= goal["value_max"]
    return {"id": fid, "group": group, "what": what, "value": value, "unit": unit, "n": n,
            "floor": floor, "ratio": ratio, "goal": goal, "met": met}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--quick", type=int, required=True)
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--kernel", default="")
    ap.add_argument("--rates", required=True)
    ap.add_argument("--modes", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    rate_icount, rate_rt = a.rates.split(",")
    rates = {"icount": rate_icount, "rt": rate_rt}
    figures, missing = [], []
    for mode in a.modes.split(","):
        scens = ["quiet"] + ([] if mode == "icount" else list(LOADS))
        for scen in scens:
            runs = {s: load(a.work, mode, scen, s) for s in EXPECTED[scen]}
            missing += [f"{mode}/{scen}/{s}" for s, r in runs.items() if r is None]
            group = f"Frame-in to command-out latency, vcan0 in the VM, {MODES[mode]}"
            if scen != "quiet":
                group += ", " + LOADS[scen]
            pre = f"latency.{mode}" + ("" if scen == "quiet" else f".{scen}")
            # Under load the floors are the same boot's quiet runs (the load's cost shows).
            if scen == "quiet":
                floors = {}
            for subj in EXPECTED[scen]:
                r = runs[subj]
                if r is None:
                    continue
                if r.get("capped"):
                    print(f"[latency] {mode}/{scen}/{subj}: time cap reached, {r['n']} of "
                          f"{r['frames_asked']} frames (a slow or loaded host)", file=sys.stderr)
                if subj == "imcd" and scen == "quiet" and r["active_answers"] < r["n"]:
                    missing.append(f"{mode}/{scen}/imcd (left Active: {r['active_answers']} "
                                   f"of {r['n']} answers ACTIVE)")
                    continue
                for key, field, label in PCTS:
                    fid = f"{pre}.{subj}.{key}"
                    what = f"{NAMES[subj]} {label}"
                    floor = goal = None
                    if subj in ("echo_tokio", "imcd") and ("echo_c", key) in floors:
                        floor = dict(floors[("echo_c", key)])
                        if scen != "quiet":
                            floor["what"] += " (no load, same boot)"
                    if subj == "imcd" and key == "p50" and scen == "quiet":
                        goal = {"ratio_max": 1.25}
                    f = fig(fid, group, what, r[field], "us", r["n"], floor, goal)
                    figures.append(f)
                    if subj in ("cangw", "echo_c") and scen == "quiet":
                        floors[(subj, key)] = {"id": fid, "what": what, "value": r[field]}
                if subj == "imcd":
                    for key, _, label in PCTS[:2]:
                        if ("cangw", key) in floors:
                            figures.append(fig(f"{pre}.imcd_vs_cangw.{key}", group,
                                               f"imcd {label} against the kernel gateway",
                                               r[f"{key}_us"], "us", r["n"],
                                               floors[("cangw", key)]))
                    lg = r["imcd_log"]
                    counts = [
                        ("inactive_answers", r["n"] - r["active_answers"],
                         "answers with ACTIVE=0 (imcd left Active)"),
                        ("left_active", r["left_active"],
                         "times imcd left Active (the driver engages it again)"),
                        ("unanswered", r["unanswered"],
                         "trigger frames without an ACTUATOR_CMD within 50 ms"),
                        ("overruns", lg["overruns"],
                         "imcd overruns since its start, warm-up included (its log)"),
                        ("rx_channel_drops", lg["rx_channel_drops"],
                         "imcd receive-channel drops since its start (its log)"),
                        ("vcan0_rx_dropped", r["vcan0_rx_dropped"],
                         "vcan0 rx_dropped during the run"),
                        ("driver_rx_drops", r["driver_rx_drops"],
                         "driver socket drops (SO_RXQ_OVFL)"),
                    ]
                    if scen == "badcrc":
                        counts += [
                            ("extra_answers", r["extra_answers"],
                             "ACTUATOR_CMDs with no trigger of ours outstanding (ticks on "
                             "the bad-CRC trigger-ID frames)"),
                            ("ambiguous_pairs", r["ambiguous_pairs"],
                             "pairs with a bad-CRC trigger-ID frame since the previous "
                             "answer (the answer may be that frame's tick)"),
                        ]
                    for key, value, what in counts:
                        # Engaged is the premise of the figure: every answer must be ACTIVE.
                        goal = ({"value_max": 0} if key in ("inactive_answers", "left_active")
                                else None)
                        figures.append(fig(f"{pre}.imcd.{key}", group, what, value,
                                           "frames", r["n"], goal=goal))
    env = {
        "where": "scripts/vcan-vm (QEMU TCG, 1 vCPU, 256 MB; no KVM)",
        "icount": "-icount shift=0,sleep=on: guest time counts instructions, figures repeat "
                  "exactly; real time: the guest follows the host clock, host load shows",
        "kernel": a.kernel,
        "trigger": "VEHICLE_DYNAMICS (bus.speed_source = vehicle_speed), valid CRC and "
                   "counter, one outstanding at a time; WHEEL_SPEEDS and CRUISE_CMD every "
                   "10 ms after the answer",
        "rate_hz": f"icount {rates['icount']}, real time {rates['rt']} (imcd loop.rate_hz the same)",
        "timestamps": "kernel SO_TIMESTAMPNS of the trigger (own copy, CAN_RAW_RECV_OWN_MSGS) "
                      "and of the answer; exact nearest-rank percentiles",
        "imcd": "bench/latency/imcd.toml, engaged 2-DOF at set speed 22 m/s, measured 20 m/s; "
                "every answer checked ACTIVE",
        "loads": "flood: cangen -g 0 -I 400 (foreign ID); badcrc: cangen of 0x210 at 10 Hz, "
                 "0x200 and 0x110 at 1 Hz with a wrong CRC byte; hog: nice -n 19 busy loop",
        "host_cpus": str(os.cpu_count()),
    }
    try:
        env["host_load"] = open("/proc/loadavg").read().split()[0]
    except OSError:
        pass
    out = {"part": "latency", "quick": bool(a.quick), "seconds": a.seconds, "env": env,
           "figures": figures}
    if missing:
        out["failed"] = "no result for " + ", ".join(missing)
    with open(a.out, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    for f in figures:
        r = "" if f["ratio"] is None else f"  ratio {f['ratio']}"
        print(f"[latency] {f['id']}: {f['value']} {f['unit']}{r}", file=sys.stderr)
    if missing:
        print("[latency] FAILED: no result for " + ", ".join(missing), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
