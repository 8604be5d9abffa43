#!/usr/bin/env bash
# bench/timer/vm.sh OUT BIN TOOLS DUR_100 DUR_1K DUR_LOAD: the VM half of bench/parts/timer.sh,
# run inside scripts/vcan-vm (real time, not --icount) where vcan0 exists. Three phases, one
# after the other: imcd (timer trigger) with imcd-plant on vcan0 at 100 Hz, the same at 1 kHz,
# and 100 Hz again under load (a full-rate cangen of a foreign ID, full-rate cangens of the
# consumed IDs with random payload, so a wrong CRC, and a busy loop at nice 19). In each phase
# the bare clock_nanosleep loop (TOOLS/bare_loop) runs at the same rate at the same time, as
# the floor, from imcd's first command to its stop. imcd is started by TOOLS/notify_exec (exec
# to READY=1 and to the first ACTUATOR_CMD). Leaves per phase in OUT: NAME.notify, NAME.imcd.log (JSON lines),
# NAME.plant.log, NAME.bare.json, NAME.proc (CPU ticks and VmHWM of imcd and the emulator
# over the measuring window).
# Experiments (not used by the part): VM_PHASES="vmload" runs only the phases named;
# BENCH_FIFO=PRIO runs imcd's loop thread (loop.sched_fifo_priority) and the bare loop at
# SCHED_FIFO PRIO. BENCH_WAKE_SO=PATH preloads bench/timer/wake_log.so (built) into every process
# of a phase, which leaves per-wake-up records in OUT/NAME.wake.PID (bench/timer/wake_report.py).
# BENCH_PHASED_FLOORS="P1 P2 ..." runs, besides the floor, one more bare loop per phase Pk (ns:
# deadlines at CLOCK_MONOTONIC = Pk modulo the period; "free": one period after its start, as the
# floor was placed before it followed imcd's phase), results in OUT/NAME.floorK.json.
set -euo pipefail
OUT=$1 BIN=$2 TOOLS=$3 DUR_100=$4 DUR_1K=$5 DUR_LOAD=$6
cd "$(dirname "$0")/../.."
CLK_TCK=$(getconf CLK_TCK)
PIDS=()
cleanup() { kill "${PIDS[@]}" 2>/dev/null || true; }
trap cleanup EXIT

# Read with bash builtins only: under a flood every fork and exec in the one-vCPU VM takes long.
ticks_of() { # ticks_of PID VAR: utime + stime of a process (all its threads), clock ticks
    local line f
    read -r line <"/proc/$1/stat"
    read -ra f <<<"${line##*) }"
    printf -v "$2" %d $((f[11] + f[12]))
}
hwm_of() { # hwm_of PID VAR: VmHWM, KiB
    local k v _u
    while read -r k v _u; do
        if [[ $k == VmHWM: ]]; then printf -v "$2" %s "$v"; fi
    done <"/proc/$1/status"
}
uptime_of() { # uptime_of VAR: seconds since boot
    local u _i
    read -r u _i </proc/uptime
    printf -v "$1" %s "$u"
}
has_key() { # has_key FILE KEY
    local k _v
    [[ -f $1 ]] || return 1
    while read -r k _v; do
        if [[ $k == "$2" ]]; then return 0; fi
    done <"$1"
    return 1
}

loop_deadline_phase() { # loop_deadline_phase PID PERIOD_NS: imcd-loop's deadline mod PERIOD_NS
    local t=/sys/kernel/tracing tid="" d c line
    for d in /proc/"$1"/task/*; do
        read -r c <"$d/comm" && [[ $c == imcd-loop ]] && tid=${d##*/}
    done
    [[ -n $tid ]] || return 1
    mountpoint -q "$t" || mount -t tracefs nodev "$t" || return 1
    local ev=$t/events/timer/hrtimer_start was
    read -r was <"$ev/enable" # bench/timer/trace_vm.sh records it already: leave it on
    echo "common_pid == $tid" >"$ev/filter"
    echo 1 >"$ev/enable"
    local found=""
    while read -r -t 5 line; do
        if [[ $line == *"-$tid "*hrtimer_wakeup*softexpires=* && $line =~ softexpires=([0-9]+) ]]; then
            found=${BASH_REMATCH[1]}
            break
        fi
    done <"$t/trace_pipe"
    echo 0 >"$ev/filter"
    echo "${was:0:1}" >"$ev/enable"
    [[ -n $found ]] || return 1
    echo $((found % $2))
}

phase() { # phase NAME RATE_HZ DURATION_S LOAD(0|1)
    local name=$1 rate=$2 dur=$3 load=$4
    local stale=$((rate * 3 / 10)) loads=()
    if [[ -n ${BENCH_WAKE_SO:-} ]]; then export LD_PRELOAD=$BENCH_WAKE_SO WAKE_LOG=$OUT/$name.wake; fi
    # The overrides of scripts/demo-bus (the VM stalls processes for up to ~160 ms): staleness
    # after 300 ms, a raised loop-health limit; JSON log lines, the loop timing line every 1 s.
    # mlockall stays as shipped (on), so the RSS figure is what a gateway sees.
    env IMCD_BUS__INTERFACE=vcan0 IMCD_BUS__DBC_PATH=dbc/imcd.dbc \
        IMCD_BUS__STALE_PERIODS=$stale IMCD_BUS__CRUISE_STALE_PERIODS=$stale \
        IMCD_LOOP__RATE_HZ=$rate IMCD_LOOP__OVERRUN_LIMIT=50 \
        IMCD_TELEMETRY__LOG_FORMAT=json IMCD_TELEMETRY__LOOP_REPORT_PERIOD_S=1 \
        ${BENCH_FIFO:+IMCD_LOOP__SCHED_FIFO_PRIORITY=$BENCH_FIFO} \
        "$TOOLS/notify_exec" "$OUT/$name.notify" "/tmp/imcd-notify-$name" vcan0 100 -- \
        "$BIN/imcd" --config systemd/imcd.toml 2>"$OUT/$name.imcd.log" &
    local launcher=$! imcd="" i
    PIDS+=("$launcher")
    for ((i = 0; i < 600; i++)); do
        has_key "$OUT/$name.notify" first_cmd_ms && break
        kill -0 "$launcher" 2>/dev/null || break
        sleep 0.1
    done
    has_key "$OUT/$name.notify" first_cmd_ms || {
        echo "vm.sh: $name: imcd sent no ACTUATOR_CMD; its log:" >&2
        tail -5 "$OUT/$name.imcd.log" >&2
        return 1
    }
    local k v
    while read -r k v; do
        if [[ $k == pid ]]; then imcd=$v; fi
    done <"$OUT/$name.notify"
    # imcd's loop runs from here: the floor runs from here to imcd's stop, so both cover the
    # same stretch of time (imcd's last loop timing line is at most 1 s before its stop).
    local rt=()
    [[ -z ${BENCH_FIFO:-} ]] || rt=(chrt -f "$BENCH_FIFO")
    # The floor ticks at imcd's phase, 50 us (the timer slack) before imcd's deadlines: what
    # delays a wake-up here is phase-locked (the emulator's sensor step, imcd's receipt of it,
    # QEMU descheduled on the host right after the VM's busiest moment), so a floor at another
    # phase of the period sees other interference (BENCHMARKS.md, "Timer lateness: profile").
    # The margin makes the floor's timer due first, so it never waits for imcd's compute, and
    # is small, so a stall that delays both adds little to the floor's lateness. imcd's
    # deadline is read exactly from the kernel: the next hrtimer its loop thread arms (ftrace).
    local period=$((1000000000 / rate)) imcd_phase="" floor_phase=()
    if [[ ${BENCH_FLOOR_PHASE:-imcd} == imcd ]]; then
        if imcd_phase=$(loop_deadline_phase "$imcd" "$period"); then
            floor_phase=($(((imcd_phase - 50000 + period) % period)))
        else
            # No tracefs (a host with vcan, not the VM): the floor at its own phase, said in
            # the JSON (no floor_phase_ns in NAME.proc).
            echo "vm.sh: $name: imcd's loop deadline not readable (tracefs); the floor runs at its own phase" >&2
            imcd_phase=""
        fi
    fi
    "${rt[@]}" "$TOOLS/bare_loop" "$period" 3600 "${floor_phase[@]}" >"$OUT/$name.bare.json" &
    local bare=$!
    PIDS+=("$bare")
    local extra=() k=0 ph
    for ph in ${BENCH_PHASED_FLOORS:-}; do
        k=$((k + 1))
        [[ $ph == free ]] && ph=() || ph=("$ph")
        "${rt[@]}" "$TOOLS/bare_loop" "$period" 3600 "${ph[@]}" >"$OUT/$name.floor$k.json" &
        extra+=($!)
    done
    PIDS+=("${extra[@]}")
    "$BIN/imcd-plant" --scenario scenarios/thesis.toml --interface vcan0 \
        2>"$OUT/$name.plant.log" &
    local plant=$!
    PIDS+=("$plant")
    if ((load)); then
        # Started once imcd and the emulator run (start-up under the flood is not what is
        # measured, and takes many times longer). A foreign ID at full rate (imcd's receive
        # filter drops it in the kernel), the consumed IDs (CRUISE_CMD 0x110, WHEEL_SPEEDS
        # 0x200, VEHICLE_DYNAMICS 0x210) at full rate with random payload, so a wrong CRC (1 in
        # 256 right by chance), and a CPU hog at the lowest priority.
        cangen vcan0 -g 0 -i -I 5A5 -L 8 -D r & loads+=($!)
        cangen vcan0 -g 0 -i -I 210 -L 8 -D r & loads+=($!)
        cangen vcan0 -g 0 -i -I 200 -L 8 -D r & loads+=($!)
        cangen vcan0 -g 0 -i -I 110 -L 4 -D r & loads+=($!)
        nice -n 19 bash -c 'while :; do :; done' & loads+=($!)
        PIDS+=("${loads[@]}")
    fi
    sleep 0.5
    local c0 p0 u0 c1 p1 u1 hi hp
    ticks_of "$imcd" c0; ticks_of "$plant" p0; uptime_of u0
    sleep "$dur"
    ticks_of "$imcd" c1; ticks_of "$plant" p1; uptime_of u1
    hwm_of "$imcd" hi; hwm_of "$plant" hp
    if ((load)); then
        # Before imcd's stop: its safe command must find room in the transmit queue.
        kill "${loads[@]}" 2>/dev/null || true
        wait "${loads[@]}" 2>/dev/null || true
    fi
    kill -TERM "$imcd" "$bare" "${extra[@]}"
    local rc=0
    wait "$launcher" || rc=$?
    wait "$bare" "${extra[@]}" || rc=1
    kill -TERM "$plant" 2>/dev/null || true
    wait "$plant" 2>/dev/null || true
    {
        echo "clk_tck $CLK_TCK"
        echo "window_s $(awk -v a="$u0" -v b="$u1" 'BEGIN { print b - a }')"
        echo "imcd_ticks $((c1 - c0))"
        echo "plant_ticks $((p1 - p0))"
        echo "imcd_hwm_kib $hi"
        echo "plant_hwm_kib $hp"
        echo "imcd_exit $rc"
        [[ -z $imcd_phase ]] || echo "imcd_phase_ns $imcd_phase"
        [[ -z $imcd_phase ]] || echo "floor_phase_ns ${floor_phase[0]}"
    } >"$OUT/$name.proc"
    uptime_of u1
    echo "[vm.sh] $name done (imcd exit $rc) at uptime $u1 s" >&2
}

for p in ${VM_PHASES:-vm100 vm1k vmload}; do
    case $p in
    vm100) phase vm100 100 "$DUR_100" 0 ;;
    vm1k) phase vm1k 1000 "$DUR_1K" 0 ;;
    vmload) phase vmload 100 "$DUR_LOAD" 1 ;;
    *) echo "vm.sh: unknown phase $p" >&2; exit 64 ;;
    esac
done
