#!/usr/bin/env bash
# bench/parts/timer.sh [--quick] --out DIR: the `timer` part of scripts/bench (issue 9, item 2,
# the timer half of item 3, item 4). Writes DIR/timer.json (bench/README contract: figures with
# floors, ratios and goals); progress and figures on stderr.
#
# - Host (no CAN in this kernel): examples/bench_timer_host runs the daemon's own run time
#   (daemon::run::run_on: receive thread, timer-triggered loop thread, log writer) on the
#   in-memory bus with the emulator on a thread, shipped configuration; at 100 Hz, then 1 kHz.
# - VM (scripts/vcan-vm, real time, not --icount): the imcd and imcd-plant binaries on vcan0
#   (bench/timer/vm.sh): 100 Hz, 1 kHz, and 100 Hz under load.
# - Floor: bench/timer/bare_loop.c, a bare clock_nanosleep(TIMER_ABSTIME) loop at the same rate,
#   run AT THE SAME TIME as imcd in every phase (the host is shared and its load changes from
#   minute to minute: one after the other would compare different loads; both loops are tiny
#   next to what else runs, so they barely disturb each other), and AT THE SAME PHASE: its
#   deadlines just before imcd's (VM: 50 us; host: 150 us before imcd's earliest command). What delays a wake-up is
#   phase-locked (the emulator's step, QEMU descheduled after the VM's busy moment), and two
#   loops at different phases of the period measured p99s up to 2x apart (BENCHMARKS.md,
#   "Timer lateness: profile"). BENCH_FLOOR_PHASE=free: the floor one period after its own
#   start, as before (for comparison).
# - The host phases run while the VM runs (the budget: 5 min full, 60 s quick); the VM's QEMU
#   is part of the host load both the example and its floor see.
# Full: 60 s per phase. --quick: 8 s per host phase, 6 s per VM phase at 100 Hz, 4 s at 1 kHz
# (said in the JSON).
# Experiment (not used by scripts/bench): BENCH_WAKE_LOG=1 preloads bench/timer/wake_log.so into
# imcd, the emulator and the floor of every phase: per-wake-up records in timer-work/*.wake.PID
# and timer-work/vm/*.wake.PID, read by bench/timer/wake_report.py.
set -euo pipefail
cd "$(dirname "$0")/../.."
QUICK=0 OUT=""
while (($#)); do
    case $1 in
    --quick) QUICK=1 ;;
    --out)
        (($# >= 2)) || { echo "timer.sh: --out needs a directory" >&2; exit 64; }
        OUT=$2
        shift
        ;;
    *) echo "timer.sh: unknown argument $1 (usage: timer.sh [--quick] --out DIR)" >&2; exit 64 ;;
    esac
    shift
done
[[ -n $OUT ]] || { echo "timer.sh: --out DIR is required" >&2; exit 64; }
mkdir -p "$OUT"
OUT=$(realpath "$OUT")
T_START=$(date +%s.%N)
if ((QUICK)); then HOST_S=8 VM_S=6 VM_1K_S=4; else HOST_S=60 VM_S=60 VM_1K_S=60; fi
log() { echo "[timer] $*" >&2; }

TGT=$(realpath -m "${CARGO_TARGET_DIR:-target}")
BIN=$TGT/release
WORK=$OUT/timer-work
rm -rf "$WORK"
mkdir -p "$WORK/vm" "$WORK/tools"
log "building examples/bench_timer_host (release) and the C tools"
T_BUILD=$(date +%s.%N)
# Two runs: built with the example, the binaries would get the dev-dependencies' features
# (scripts/bench), and not be the imcd that scripts/package ships.
CARGO_TARGET_DIR=$TGT cargo build --release --quiet --bins
CARGO_TARGET_DIR=$TGT cargo build --release --quiet --example bench_timer_host
gcc -O2 -Wall -o "$WORK/tools/bare_loop" bench/timer/bare_loop.c -lm
gcc -O2 -Wall -o "$WORK/tools/notify_exec" bench/timer/notify_exec.c
PRE=()
if [[ -n ${BENCH_WAKE_LOG:-} ]]; then
    gcc -O2 -Wall -shared -fPIC -o "$WORK/tools/wake_log.so" bench/timer/wake_log.c -ldl
    export BENCH_WAKE_SO=$WORK/tools/wake_log.so
    PRE=(LD_PRELOAD="$BENCH_WAKE_SO")
fi
BUILD_S=$(awk -v a="$T_BUILD" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
LOAD_BEFORE=$(cut -d' ' -f1-3 /proc/loadavg)

log "VM phases: 100 Hz ${VM_S} s, 1 kHz ${VM_1K_S} s, 100 Hz under load ${VM_S} s"
# BENCH_FREE_FLOOR=1 (experiment): a second floor at its own phase, as before, beside the one at
# imcd's phase: timer-work/NAME.free.json on the host, timer-work/vm/NAME.floor1.json in the VM.
[[ -z ${BENCH_FREE_FLOOR:-} ]] || export BENCH_PHASED_FLOORS=free
scripts/vcan-vm -w "$WORK/vm" -t 600 -- bench/timer/vm.sh "$WORK/vm" "$BIN" "$WORK/tools" \
    "$VM_S" "$VM_1K_S" "$VM_S" >"$WORK/vm.txt" 2>&1 &
VM_PID=$!

host_phase() { # host_phase NAME RATE_HZ [VAR=VALUE...]
    local name=$1 rate=$2
    shift 2
    log "host $name: imcd (example) and the bare loop at $rate Hz for $HOST_S s, at the same time"
    if [[ ${BENCH_FLOOR_PHASE:-imcd} == imcd ]]; then
        # The example starts the floor at its loop's phase (see its doc comment).
        env "${PRE[@]}" WAKE_LOG="$WORK/$name.wake" "$@" "$BIN/examples/bench_timer_host" --rate-hz "$rate" \
            --duration-s "$HOST_S" --floor "$WORK/tools/bare_loop" --floor-out "$WORK/$name.bare.json" \
            >"$WORK/$name.json" 2>"$WORK/$name.log" &
        local ex=$!
        if [[ -n ${BENCH_FREE_FLOOR:-} ]]; then
            env "${PRE[@]}" WAKE_LOG="$WORK/$name.wake" "$WORK/tools/bare_loop" $((1000000000 / rate)) \
                "$HOST_S" >"$WORK/$name.free.json"
        fi
        wait "$ex" || { echo "timer.sh: host $name failed:" >&2; tail -3 "$WORK/$name.log" >&2; return 1; }
        return 0
    fi
    env "${PRE[@]}" WAKE_LOG="$WORK/$name.wake" "$@" "$BIN/examples/bench_timer_host" --rate-hz "$rate" \
        --duration-s "$HOST_S" >"$WORK/$name.json" 2>"$WORK/$name.log" &
    local ex=$!
    env "${PRE[@]}" WAKE_LOG="$WORK/$name.wake" "$WORK/tools/bare_loop" $((1000000000 / rate)) "$HOST_S" \
        >"$WORK/$name.bare.json"
    wait "$ex" || { echo "timer.sh: host $name failed:" >&2; tail -3 "$WORK/$name.log" >&2; return 1; }
}
rc=0
host_phase host100 100 || rc=1
# At 1 kHz the DBC check needs two frame cycles of staleness: 20 and 200 periods.
host_phase host1k 1000 IMCD_BUS__STALE_PERIODS=20 IMCD_BUS__CRUISE_STALE_PERIODS=200 || rc=1
vm_rc=0
wait "$VM_PID" || vm_rc=$?
if ((vm_rc)); then
    echo "timer.sh: the VM phases failed (exit $vm_rc):" >&2
    tail -20 "$WORK/vm.txt" >&2
    rc=1
fi
((rc == 0)) || exit 1
SECONDS_RUN=$(awk -v a="$T_START" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')

python3 - "$WORK" "$OUT/timer.json" "$QUICK" "$SECONDS_RUN" "$HOST_S" "$VM_S" "$VM_1K_S" "$BUILD_S" "$LOAD_BEFORE" <<'PY'
import json, sys, os
work, out, quick, seconds, host_s, vm_s, vm_1k_s, build_s, load_before = sys.argv[1:]
quick = quick == "1"

def fail(msg):
    sys.exit(f"timer.sh: {msg}")

def read_json(p):
    try:
        with open(p) as f:
            return json.loads(f.read().strip().splitlines()[-1])
    except (OSError, ValueError, IndexError) as e:
        fail(f"{p}: no result ({e})")

def kv(p):
    d = {}
    with open(p) as f:
        for line in f:
            k, _, v = line.strip().partition(" ")
            if k:
                d[k] = float(v)
    return d

def last_loop_line(p):
    last = None
    with open(p) as f:
        for line in f:
            try:
                j = json.loads(line)
            except ValueError:
                continue
            fl = j.get("fields", j)
            if fl.get("message") == "loop timing":
                last = fl
    if last is None:
        fail(f"{p}: no \"loop timing\" line")
    return last

figs = []
def fig(id, group, what, value, unit, n=None, floor=None, goal=None):
    ratio = None
    if floor is not None and value is not None and floor["value"]:
        ratio = round(value / floor["value"], 3)
    met = None
    if goal is not None and value is not None:
        if "ratio_max" in goal:
            met = ratio is not None and ratio <= goal["ratio_max"]
        elif "value_max" in goal:
            met = value <= goal["value_max"]
    figs.append({"id": id, "group": group, "what": what, "value": value, "unit": unit, "n": n,
                 "floor": None if floor is None else {"id": floor["id"], "what": floor["what"], "value": floor["value"]},
                 "ratio": ratio, "goal": goal, "met": met})
    return figs[-1]

def timing(prefix, group, imcd, bare, rate_name, overrun_goal, p99_goal):
    """imcd: dict p50,p99,p999,max (us), overruns, ticks; bare: bare_loop's JSON."""
    for k, label in [("p50", "p50"), ("p99", "p99"), ("p999", "p99.9"), ("max", "max")]:
        f = fig(f"{prefix}.bare.{k}", group, f"bare clock_nanosleep loop, lateness {label} (exact)",
                round(bare[f"{k}_us"], 1), "us", bare["n"])
        fig(f"{prefix}.imcd.{k}", group, f"imcd wake-up lateness {label} (histogram bucket edge, <= 12.5 % above)",
            round(float(imcd[k]), 1), "us", imcd["ticks"], f, p99_goal if k == "p99" else None)
    f = fig(f"{prefix}.bare.overruns", group, f"bare loop, overruns (skipped ticks) at {rate_name}",
            bare["overruns"], "ticks", bare["n"])
    fig(f"{prefix}.imcd.overruns", group, f"imcd overruns (skipped ticks) at {rate_name}",
        imcd["overruns"], "ticks", imcd["ticks"], f, overrun_goal)

env = {
    "where": "host: examples/bench_timer_host (the daemon's run_on, in-memory bus, emulator thread); "
             "VM: scripts/vcan-vm real time (TCG, 1 vCPU, not icount), imcd + imcd-plant binaries on vcan0",
    "durations": f"host {host_s} s per phase; VM {vm_s} s at 100 Hz (each), {vm_1k_s} s at 1 kHz, plus start and stop"
                 + (" (--quick: shorter than the 60 s of the issue)" if quick else ""),
    "floor": "bench/timer/bare_loop.c at the same rate, run at the same time as imcd in each phase (shared host: "
             "a run one after the other would see another load), "
             + ("at imcd's phase (interference is phase-locked): deadlines just before imcd's "
                "(VM: 50 us before imcd-loop's deadline, read from its hrtimer in the kernel; host: 150 us before the earliest "
                "of the first 20 ACTUATOR_CMD send stamps, i.e. 40-110 us before the deadline); "
                if os.environ.get("BENCH_FLOOR_PHASE", "imcd") == "imcd" else
                "at its own phase (BENCH_FLOOR_PHASE=free: one period after its start); ")
             + "from imcd's first commands to its end on the host, from "
             "imcd's first ACTUATOR_CMD to its SIGTERM in the VM; same skip rule as imcd's ticker",
    "schedule": "the host phases (100 Hz, then 1 kHz) run while the VM runs its three phases one after the other",
    "percentiles": "nearest rank ceil(q n); imcd's are its histogram's bucket upper edges (at most 12.5 % above the true value, "
                   "and the VM log line truncates to whole us), the floor's exact; *_bucket values of the floor in floor_bucketed",
    "host_config": "systemd/imcd.toml as shipped (mlockall = true, stale_periods 5; at 1 kHz 20/200 periods, the DBC check's minimum)",
    "vm_config": "scripts/demo-bus overrides but mlockall as shipped (on): stale after 300 ms, overrun_limit 50; loop_report_period_s = 1, log json",
    "load": "VM phase under load: cangen -g 0 -i of foreign ID 0x5A5 and of each consumed ID (0x110, 0x200, 0x210, random payload: "
            "wrong CRC) all at once, plus a busy loop at nice 19 in the VM, started once imcd sent its first command and the "
            "emulator was started; nothing extra on the host (2 cores shared by other work: the other helpers' VMs load it anyway)",
    "host_load_before": load_before,
    "build_s": f"{build_s} (cargo build --release --bins, then --example bench_timer_host, + gcc; included in seconds)",
    "cpu": "utime + stime over the measuring window / wall time (CLK_TCK ticks); host: the daemon's threads in the example "
           "process (not the emulator's); VM: the whole imcd and imcd-plant processes",
}

# ---- host
host = {}
for name, rate_name, ogoal in [("host100", "100 Hz", {"value_max": 0}), ("host1k", "1 kHz", None)]:
    j = read_json(f"{work}/{name}.json")
    b = read_json(f"{work}/{name}.bare.json")
    host[name] = (j, b)
    imcd = {"p50": j["lateness_p50_us"], "p99": j["lateness_p99_us"], "p999": j["lateness_p999_us"],
            "max": j["lateness_max_us"], "overruns": j["overruns"], "ticks": j["ticks"]}
    tag = "100hz" if name == "host100" else "1khz"
    timing(f"timer.host.{tag}", f"Timer loop on the host at {rate_name} (in-memory bus)", imcd, b, rate_name,
           ogoal, {"ratio_max": 1.5})
    env[f"floor_bucketed.host.{tag}"] = f"p50 {b['p50_bucket_us']} us, p99 {b['p99_bucket_us']} us, p99.9 {b['p999_bucket_us']} us"

g = "Cost on the host at 100 Hz (in-memory bus)"
j = host["host100"][0]
fig("timer.host.100hz.imcd.cpu", g, f"imcd CPU time (daemon threads, over {j['cpu_window_s']:.0f} s)",
    round(j["cpu_pct_of_core"], 3), "% of a core", None, None, {"value_max": 1})
# Not imcd's own figure (the goal is judged on imcd in the VM, below): the example process also
# holds the emulator thread and none of imcd's main() set-up (small default stacks, one malloc
# arena), so this is an upper bound.
fig("timer.host.100hz.imcd.rss", g, "peak RSS (VmHWM) of the example process: imcd's loop with mlockall as shipped, the emulator thread, not imcd's main() (an upper bound; the goal is judged in the VM)",
    round(j["vmhwm_kib"] / 1024, 2), "MiB")
ticks = j["ticks_counted"]
fig("timer.host.100hz.imcd.allocs_per_tick", g,
    f"heap allocations per tick on the loop thread after start (counting allocator, {j['allocs_loop_thread']} in {ticks} ticks)",
    round(j["allocs_loop_thread"] / ticks, 4) if ticks else None, "allocs/tick", ticks, None, {"value_max": 0})
fig("timer.host.100hz.imcd.allocs_per_tick_other", g,
    f"heap allocations per tick on imcd's other threads (receive, log writer; {j['allocs_other_daemon_threads']} in {ticks} ticks)",
    round(j["allocs_other_daemon_threads"] / ticks, 4) if ticks else None, "allocs/tick", ticks)
j1 = host["host1k"][0]
fig("timer.host.1khz.imcd.cpu", "Cost on the host at 1 kHz (in-memory bus)", "imcd CPU time (daemon threads)",
    round(j1["cpu_pct_of_core"], 3), "% of a core")

# ---- VM
vm = f"{work}/vm"
for name, tag, rate_name, group, ogoal, pgoal in [
        ("vm100", "100hz", "100 Hz", "Timer loop in the VM at 100 Hz (vcan0, with the emulator)", {"value_max": 0}, {"ratio_max": 1.5}),
        ("vm1k", "1khz", "1 kHz", "Timer loop in the VM at 1 kHz (vcan0, with the emulator; not realistic under TCG: reported only)", None, None),
        ("vmload", "load100hz", "100 Hz", "Timer loop in the VM at 100 Hz under load (cangen floods, bad-CRC frames, nice 19 hog)", {"value_max": 0}, {"ratio_max": 1.5})]:
    line = last_loop_line(f"{vm}/{name}.imcd.log")
    b = read_json(f"{vm}/{name}.bare.json")
    proc = kv(f"{vm}/{name}.proc")
    if proc.get("imcd_exit", 1) != 0:
        fail(f"VM {name}: imcd exited {proc.get('imcd_exit')} (see {vm}/{name}.imcd.log)")
    if "lateness_p999_us" not in line:
        fail(f"VM {name}: the loop timing line has no lateness_p999_us (an old imcd binary?)")
    imcd = {"p50": line["lateness_p50_us"], "p99": line["lateness_p99_us"], "p999": line["lateness_p999_us"],
            "max": line["lateness_max_us"], "overruns": line["overruns"], "ticks": line["ticks"]}
    timing(f"timer.vm.{tag}", group, imcd, b, rate_name, ogoal, pgoal)
    env[f"floor_bucketed.vm.{tag}"] = f"p50 {b['p50_bucket_us']} us, p99 {b['p99_bucket_us']} us, p99.9 {b['p999_bucket_us']} us"
    env[f"vm.{name}.imcd_state_at_end"] = str(line.get("state"))
    env[f"vm.{name}.floor_phase"] = (
        f"imcd's deadlines at {proc['imcd_phase_ns']:.0f} ns mod the period, the floor's at {proc['floor_phase_ns']:.0f} ns"
        if "floor_phase_ns" in proc else "the floor at its own phase (imcd's deadline was not read)")
    if name == "vmload":
        fig("timer.vm.load100hz.kernel_drops", group, "frames dropped by the kernel before imcd read them (SO_MEMINFO, whole run)",
            line.get("rx_kernel_drops"), "frames", None)
        fig("timer.vm.load100hz.channel_drops", group, "frames dropped on imcd's receive-to-loop channel (full)",
            line.get("rx_channel_drops"), "frames", None)
        hw = line.get("rx_queue_hw")
        fig("timer.vm.load100hz.rx_queue_hw", group,
            "receive-queue high-water mark" + ("" if hw is not None else " (not in this imcd's loop timing line: null)"),
            hw, "frames", None)
    if name == "vm100":
        g = "Cost in the VM at 100 Hz (vcan0)"
        w = proc["window_s"]
        fig("timer.vm.100hz.imcd.cpu", g, f"imcd CPU time (over {w:.0f} s)",
            round(proc["imcd_ticks"] / proc["clk_tck"] / w * 100, 3), "% of a core")
        fig("timer.vm.100hz.imcd.rss", g, "imcd peak RSS (VmHWM), mlockall on (as shipped)",
            round(proc["imcd_hwm_kib"] / 1024, 2), "MiB", None, None, {"value_max": 10})
        fig("timer.vm.100hz.plant.cpu", g, f"imcd-plant CPU time (over {w:.0f} s)",
            round(proc["plant_ticks"] / proc["clk_tck"] / w * 100, 3), "% of a core")
        fig("timer.vm.100hz.plant.rss", g, "imcd-plant peak RSS (VmHWM)", round(proc["plant_hwm_kib"] / 1024, 2), "MiB")
        n = kv(f"{vm}/{name}.notify")
        g = "Start-up in the VM (exec to ...)"
        fig("timer.vm.startup.ready", g, "imcd exec to READY=1 (sd_notify socket of the bench)", round(n["ready_ms"], 1), "ms")
        fig("timer.vm.startup.first_cmd", g, "imcd exec to its first ACTUATOR_CMD on vcan0", round(n["first_cmd_ms"], 1), "ms")

doc = {"part": "timer", "quick": quick, "seconds": float(seconds), "env": env, "figures": figs}
with open(out, "w") as f:
    json.dump(doc, f, indent=1)
for x in figs:
    fl = "" if x["floor"] is None else f"  floor {x['floor']['value']}  ratio {x['ratio']}"
    met = "" if x["met"] is None else f"  goal {'met' if x['met'] else 'MISSED'}"
    print(f"[timer] {x['id']}: {json.dumps(x['value'])} {x['unit']}{fl}{met}", file=sys.stderr)
PY
log "wrote $OUT/timer.json in $SECONDS_RUN s"
