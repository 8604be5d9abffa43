#!/usr/bin/env bash
# Frame-in to command-out latency of imcd (loop.trigger = "frame") on vcan0, in the icount VM.
#
#   bench/rxfix/latency.sh [--frames N] [--hz HZ] [--perf] [--record] [--realtime]
#
# imcd-plant (linear mode, an engage press every 2 s) sends WHEEL_SPEEDS and VEHICLE_DYNAMICS at HZ
# (default 250); imcd runs frame-triggered on VEHICLE_DYNAMICS (the default speed source);
# `candump -L vcan0` records kernel timestamps; every VEHICLE_DYNAMICS frame is paired with the
# first ACTUATOR_CMD after it (before the next VEHICLE_DYNAMICS) and the percentiles of that
# delay are printed. --perf records `perf stat` of imcd (context switches, syscalls) in the
# guest, --record a `perf record -e cpu-clock` profile (reported in the guest, whose kallsyms
# name its kernel); both slow imcd, so the latency figures of such a run are not comparable.
# --realtime boots the VM without icount. RXFIX_BIN_DIR=DIR runs the binaries in DIR instead of
# CARGO_TARGET_DIR/release (default ./target/release; `cargo build --release --bins` first).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
tgt="${RXFIX_BIN_DIR:-${CARGO_TARGET_DIR:-$root/target}/release}"
frames=10000 hz=250 mode=icount extra=""
while [ $# -gt 0 ]; do
  case "$1" in
    --frames) frames="$2"; shift 2 ;;
    --hz) hz="$2"; shift 2 ;;
    --perf) extra=perf; shift ;;
    --record) extra=record; shift ;;
    --realtime) mode=realtime; shift ;;
    *) echo "latency.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
out="$(mktemp -d /tmp/rxfix-lat.XXXXXX)"
dur=$(python3 -c "print(2.0 + $frames / $hz + 1.0)")
cat > "$out/scenario.toml" <<TOML
description = "rxfix latency: engaged, no disturbance"
duration_s = $dur
[timing]
output_rate_hz = $hz
cruise_rate_hz = 10.0
[plant]
mode = "linear"
TOML
# Engage again every 2 s: a start-up stall of the VM (a LOOP_OVERRUN at the first press)
# must not leave imcd disengaged, so the measured ticks run the controller.
python3 -c "
for i in range(int($dur // 2)):
    print('[[driver]]\naction = \"engage\"\nat_s = %.1f' % (1.0 + 2 * i))
" >> "$out/scenario.toml"
cat > "$out/guest.sh" <<GUEST
#!/usr/bin/env bash
set -u
cd "$root"
candump -L vcan0 > "$out/dump.log" &
cd_pid=\$!
export IMCD_BUS__INTERFACE=vcan0 IMCD_BUS__DBC_PATH="$root/dbc/imcd.dbc" IMCD_LOOP__MLOCKALL=false \
  IMCD_BUS__STALE_PERIODS=30 IMCD_LOOP__OVERRUN_LIMIT=50 IMCD_TELEMETRY__LOG_FORMAT=plain \
  IMCD_LOOP__TRIGGER=frame IMCD_TELEMETRY__LOOP_REPORT_PERIOD_S=10
case "$extra" in
  *) "$tgt/imcd" --config "$root/systemd/imcd.toml" 2> "$out/imcd.log" & ;;
esac
imcd_pid=\$!
sleep 1
[ "$extra" = perf ] && { perf stat -e task-clock,context-switches,cpu-migrations,raw_syscalls:sys_enter,syscalls:sys_enter_recvmsg,syscalls:sys_enter_epoll_wait,syscalls:sys_enter_futex,syscalls:sys_enter_write,syscalls:sys_enter_ppoll,syscalls:sys_enter_clock_gettime,syscalls:sys_enter_clock_nanosleep \
  --per-thread -p \$imcd_pid -o "$out/perf.txt" -- sleep $dur & }
[ "$extra" = record ] && { perf record -e cpu-clock -F 20000 -g -o "$out/perf.data" -p \$imcd_pid -- sleep $dur 2> "$out/record.log" & }
"$tgt/imcd-plant" --scenario "$out/scenario.toml" --interface vcan0 --dbc "$root/dbc/imcd.dbc" 2> "$out/plant.log"
kill -INT \$imcd_pid; wait \$imcd_pid; echo "imcd exit \$?" >> "$out/imcd.log"
sleep 0.2; kill \$cd_pid; wait \$cd_pid 2>/dev/null
# Reported in the guest: its /proc/kallsyms names the guest kernel's symbols.
[ -f "$out/perf.data" ] && perf report -i "$out/perf.data" --no-children --sort comm,dso,sym -g none --stdio \
  > "$out/report.txt" 2>/dev/null
true
GUEST
chmod +x "$out/guest.sh"
vmflags=()
[ "$mode" = icount ] && vmflags+=(--icount)
"$root/scripts/vcan-vm" "${vmflags[@]}" -w "$out" -t 900 -- "$out/guest.sh"
python3 "$root/bench/rxfix/pair.py" "$out/dump.log"
grep -h "loop timing" "$out/imcd.log" | tail -1 || true
[ -f "$out/perf.txt" ] && cat "$out/perf.txt"
[ -f "$out/perf.data" ] && perf report -i "$out/perf.data" --no-children --sort comm,dso,sym --stdio 2>/dev/null | grep -v "^$" | head -60
[ -f "$out/report.txt" ] && grep -v "^#" "$out/report.txt" | grep -v "^$" | head -60
echo "files: $out"

