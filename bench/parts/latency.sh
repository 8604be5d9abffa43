#!/usr/bin/env bash
# bench/parts/latency.sh [--quick] --out DIR: issue 9 item 1 and the latency half of item 3.
#
# Frame-in to command-out latency on vcan0 in scripts/vcan-vm: from the kernel timestamp of
# each speed-source frame (VEHICLE_DYNAMICS, bus.speed_source = "vehicle_speed") to that of
# the ACTUATOR_CMD it caused, imcd engaged in frame-trigger mode
# (bench/latency/imcd.toml), against floors measured the same way in the same VM boot: the
# kernel CAN gateway (cangw), a bare blocking C echo (bench/latency/echo.c) and a bare tokio
# echo (examples/bench_echo_tokio.rs). The driver is examples/bench_latency_driver.rs; the
# inside of the VM is bench/latency/in-vm.sh. BENCHMARKS.md "Latency: how it is measured".
#
#   full:    icount boot (1 kHz, 10 000 frames per subject), real-time boot (500 Hz, 10 000
#            frames per subject, quiet; then imcd under a cangen flood, bad-CRC frames, a CPU
#            hog); each measurement capped at 25 s (a loaded host: fewer frames, "n" says so)
#   --quick: the icount boot only, 1 000 frames per subject, capped at 4 s
# Writes DIR/latency.json (the bench contract); progress and figures on stderr.
set -euo pipefail
cd "$(dirname "$0")/../.."
QUICK=0 OUT=""
while (($#)); do
    case $1 in
    --quick) QUICK=1; shift ;;
    --out) OUT=${2:?--out needs a directory}; shift 2 ;;
    *) echo "latency.sh: unknown argument $1 (usage: latency.sh [--quick] --out DIR)" >&2; exit 64 ;;
    esac
done
[[ -n $OUT ]] || { echo "latency.sh: --out DIR is required" >&2; exit 64; }
mkdir -p "$OUT"
T0=$EPOCHREALTIME
log() { echo "[latency] $*" >&2; }
for tool in gcc cangw cangen python3 qemu-system-x86_64; do
    command -v "$tool" >/dev/null || { log "$tool not found (scripts/bench installs it)"; exit 1; }
done

BIN=$(cargo metadata --no-deps --format-version 1 | sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')/release
EX=$BIN/examples
log "building imcd and the examples bench_latency_driver, bench_echo_tokio (release)"
# Two runs: built with the examples, imcd would get the dev-dependencies' features (scripts/bench).
cargo build -q --release --bin imcd >&2
cargo build -q --release --example bench_latency_driver --example bench_echo_tokio >&2
WORK=$(mktemp -d "${TMPDIR:-/tmp}/bench-latency.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
gcc -O2 -Wall -Wextra -o "$WORK/echo_c" bench/latency/echo.c

if ((QUICK)); then
    FRAMES_ICOUNT=1000 RUNS=(icount) MAX_S=4
else
    FRAMES_ICOUNT=10000 RUNS=(icount rt) MAX_S=25
fi
FRAMES_RT=10000
RATE_ICOUNT=1000 RATE_RT=500
# Always a VM (also on a host with vcan): the figures are the VM's, in both clock modes.
export VCAN_VM_FORCE_VM=1
rc=0
for mode in "${RUNS[@]}"; do
    mkdir -p "$WORK/$mode"
    tb=$EPOCHREALTIME
    if [[ $mode == icount ]]; then
        log "icount boot: cangw, C echo, tokio echo, imcd; $FRAMES_ICOUNT frames each at $RATE_ICOUNT Hz"
        scripts/vcan-vm --icount -w "$WORK" -t 900 -- bench/latency/in-vm.sh "$WORK/$mode" \
            "$FRAMES_ICOUNT" "$RATE_ICOUNT" "$MAX_S" "$BIN" "$EX" "$WORK/echo_c" quiet >&2 || rc=1
    else
        log "real-time boot: the same, then imcd under flood, bad CRC, CPU hog; $FRAMES_RT frames each at $RATE_RT Hz"
        scripts/vcan-vm -w "$WORK" -t 900 -- bench/latency/in-vm.sh "$WORK/$mode" \
            "$FRAMES_RT" "$RATE_RT" "$MAX_S" "$BIN" "$EX" "$WORK/echo_c" quiet flood badcrc hog >&2 || rc=1
    fi
    log "$mode boot: $(awk -v a="$tb" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.0f", b - a }') s"
    # The runs' own files (driver JSON, imcd's log) stay beside the part's JSON.
    mkdir -p "$OUT/latency-runs/$mode"
    cp "$WORK/$mode"/* "$OUT/latency-runs/$mode/" 2>/dev/null || true
done
KERNEL=$(basename "$(ls -d "${VCAN_VM_CACHE:-$HOME/.cache/vcan-vm}"/linux-image-*/ 2>/dev/null | sort -V | tail -n 1)")
SECONDS_TOTAL=$(awk -v a="$T0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.1f", b - a }')
python3 bench/latency/assemble.py --work "$WORK" --quick "$QUICK" --seconds "$SECONDS_TOTAL" \
    --kernel "$KERNEL" --rates "$RATE_ICOUNT,$RATE_RT" --modes "$(IFS=,; echo "${RUNS[*]}")" \
    --out "$OUT/latency.json" || rc=1
log "wrote $OUT/latency.json in $SECONDS_TOTAL s"
exit $rc
