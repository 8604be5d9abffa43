#!/usr/bin/env bash
# bench/latency/profile.sh variants|callgrind|imcd [FRAMES]: the frame-mode latency profile of
# BENCHMARKS.md ("Frame-mode latency: second round"), apart from scripts/bench.
#
#   variants   the icount VM: the bare echo with each receive imcd could use
#              (bench/latency/echo_variants.c), FRAMES triggers each (default 1000) at 1 kHz;
#              prints p50 and p99 per variant
#   imcd       the icount VM: the bare C echo and imcd (bench/latency/imcd.toml), FRAMES each
#              (default 2000) at 1 kHz, through bench/latency/in-vm.sh; prints p50, p99, max
#   callgrind  a real-time VM: imcd under valgrind --tool=callgrind, engaged by the latency
#              driver at 200 Hz for FRAMES triggers (default 3000); prints the instructions per
#              call of the loop thread's functions (callgrind counts user space only)
# Needs what scripts/bench installs (qemu, can-utils, gcc) and valgrind for callgrind.
set -euo pipefail
cd "$(dirname "$0")/../.."
what=${1:?usage: profile.sh variants|callgrind|imcd [FRAMES]}
BIN=$(cargo metadata --no-deps --format-version 1 | sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')/release
WORK=$(mktemp -d "${TMPDIR:-/tmp}/latency-profile.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
# Two runs: built with the example, imcd would get the dev-dependencies' features (scripts/bench).
cargo build -q --release --bin imcd >&2
cargo build -q --release --example bench_latency_driver >&2
export VCAN_VM_FORCE_VM=1
case $what in
variants)
    gcc -O2 -Wall -o "$WORK/echo_variants" bench/latency/echo_variants.c
    cat >"$WORK/in-vm.sh" <<EOF
#!/usr/bin/env bash
set -eu
for m in 0 3 1 2 5 4 10 11 14; do
    "$WORK/echo_variants" vcan0 \$m & p=\$!
    sleep 0.2
    r=\$("$BIN/examples/bench_latency_driver" --subject echo --frames ${2:-1000} --rate-hz 1000 \
        --max-seconds 10 --dbc dbc/imcd.dbc)
    echo "mode \$m: \$(echo "\$r" | grep -o '"p50_us":[0-9.]*') \$(echo "\$r" | grep -o '"p99_us":[0-9.]*')"
    kill \$p; wait \$p 2>/dev/null || true
done
EOF
    chmod +x "$WORK/in-vm.sh"
    scripts/vcan-vm --icount -w "$WORK" -t 600 -- "$WORK/in-vm.sh" | grep '^mode'
    ;;
imcd)
    gcc -O2 -Wall -o "$WORK/echo_c" bench/latency/echo.c
    mkdir -p "$WORK/out"
    scripts/vcan-vm --icount -w "$WORK" -t 600 -- bench/latency/in-vm.sh "$WORK/out" "${2:-2000}" \
        1000 10 "$BIN" "$BIN/examples" "$WORK/echo_c" quiet:echo_c,imcd >/dev/null
    for f in "$WORK"/out/quiet.echo_c.json "$WORK"/out/quiet.imcd.json; do
        echo "$(basename "$f" .json): $(grep -o '"p50_us":[0-9.]*' "$f") $(grep -o '"p99_us":[0-9.]*' "$f") $(grep -o '"max_us":[0-9.]*' "$f")"
    done
    ;;
callgrind)
    command -v valgrind >/dev/null || { echo "profile.sh: valgrind not found (apt-get install valgrind)" >&2; exit 1; }
    cat >"$WORK/in-vm.sh" <<EOF
#!/usr/bin/env bash
set -eu
env IMCD_LOOP__RATE_HZ=200 IMCD_BUS__STALE_PERIODS=400 IMCD_BUS__CRUISE_STALE_PERIODS=800 \
    valgrind --tool=callgrind --callgrind-out-file="$WORK/cg.out" "$BIN/imcd" \
    --config bench/latency/imcd.toml 2>"$WORK/imcd.log" &
pid=\$!
sleep 25 # imcd's start-up under valgrind
"$BIN/examples/bench_latency_driver" --subject imcd --frames ${2:-3000} --rate-hz 200 \
    --max-seconds 60 --dbc dbc/imcd.dbc >"$WORK/driver.json"
kill -TERM \$pid
wait \$pid || true
EOF
    chmod +x "$WORK/in-vm.sh"
    scripts/vcan-vm -w "$WORK" -t 600 -- "$WORK/in-vm.sh" >/dev/null
    echo "driver: $(grep -o '"active_answers":[0-9]*' "$WORK/driver.json") (every answer engaged)"
    # Inclusive instructions per call of the functions on the loop thread's path.
    callgrind_annotate --inclusive=yes --tree=caller "$WORK/cg.out" 2>/dev/null | python3 -c '
import re, sys
want = ("FrameSource::wait_until", "BusInputs::on_frame", "MessageCodec::unpack",
        "LoopState::tick", "ControlLoop::command", "ControlLoop::complete",
        "ControlLoop::encode_actuator", "Envelope::step", "BusInputs::snapshot",
        "BusTx>::try_send", "SocketCanRx as imcd::can::bus::BlockingRx>::recv_timeout")
calls, cost, pending = {}, {}, 0
# --tree=caller: the line of each function ("*") follows the lines of its callers ("<"), each with
# the number of calls from that caller.
for line in sys.stdin:
    if not line.strip():
        pending = 0
        continue
    m = re.match(r"\s*([\d,]+) \([^)]*\)\s+([<*])\s+(.*)$", line)
    if not m:
        continue
    if m.group(2) == "<":
        c = re.search(r"\((\d[\d,]*)x\)", line)
        pending += int(c.group(1).replace(",", "")) if c else 0
        continue
    name = next((w for w in want if w in m.group(3)), None)
    if name is not None and name not in cost:
        cost[name], calls[name] = int(m.group(1).replace(",", "")), pending
    pending = 0
for w in want:
    if w in cost and calls.get(w):
        print(f"{w:58s} {cost[w] / calls[w]:8.0f} instructions per call ({calls[w]} calls)")
'
    ;;
*) echo "profile.sh: unknown $what (variants, imcd or callgrind)" >&2; exit 64 ;;
esac
