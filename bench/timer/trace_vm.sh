#!/usr/bin/env bash
# bench/timer/trace_vm.sh OUT BIN TOOLS DUR_S [RATE_HZ]: the profile of the VM timer phase (not
# part of scripts/bench). Inside scripts/vcan-vm, records an ftrace of the scheduler and hrtimer
# events (trace clock "mono", so times compare with the timers' CLOCK_MONOTONIC expiries) while
# bench/timer/vm.sh runs its 100 Hz phase (imcd, imcd-plant and the bare loop on vcan0). Leaves
# OUT/trace.txt next to vm.sh's files; bench/timer/trace_report.py reads it.
#   scripts/vcan-vm -w OUT -t 300 -- bench/timer/trace_vm.sh OUT "$CARGO_TARGET_DIR/release" TOOLS 30
set -euo pipefail
OUT=$1 BIN=$2 TOOLS=$3 DUR=$4 RATE=${5:-100}
cd "$(dirname "$0")/../.."
T=/sys/kernel/tracing
mountpoint -q "$T" || mount -t tracefs nodev "$T"
echo 0 >"$T/tracing_on"
echo mono >"$T/trace_clock"
echo 65536 >"$T/buffer_size_kb"
: >"$T/trace"
for e in sched/sched_switch sched/sched_wakeup sched/sched_waking timer/hrtimer_start \
    timer/hrtimer_expire_entry irq/irq_handler_entry irq/softirq_entry irq/softirq_exit; do
    echo 1 >"$T/events/$e/enable"
done
# vm.sh's own prints and waits are part of what runs in the VM during a bench run too.
echo 1 >"$T/tracing_on"
rc=0
VM_PHASES=${VM_PHASES:-vm100} bench/timer/vm.sh "$OUT" "$BIN" "$TOOLS" "$DUR" "$DUR" "$DUR" || rc=$?
echo 0 >"$T/tracing_on"
cat "$T/per_cpu/cpu0/stats" >"$OUT/trace.stats"
cat "$T/trace" >"$OUT/trace.txt"
exit "$rc"
