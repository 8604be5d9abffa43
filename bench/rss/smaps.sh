#!/usr/bin/env bash
# bench/rss/smaps.sh [SECONDS]: where imcd's resident memory is (BENCHMARKS.md, "Peak RSS").
# In scripts/vcan-vm (real time): imcd as in the timer part's VM phase (timer trigger, 100 Hz,
# systemd/imcd.toml with mlockall on, staleness loosened for the VM) and imcd-plant on vcan0;
# after SECONDS (default 10) it prints imcd's VmHWM, VmRSS and VmLck and its resident KiB by
# mapping (file and permissions), largest first, from /proc/PID/smaps.
set -euo pipefail
cd "$(dirname "$0")/../.."
secs=${1:-10}
[[ $secs =~ ^[1-9][0-9]*$ ]] || { echo "smaps.sh: SECONDS must be a positive whole number" >&2; exit 64; }
BIN=$(cargo metadata --no-deps --format-version 1 | sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')/release
cargo build -q --release --bin imcd --bin imcd-plant >&2
WORK=$(mktemp -d "${TMPDIR:-/tmp}/rss-smaps.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
{
    echo '#!/usr/bin/env bash'
    echo 'set -eu'
    echo "env IMCD_BUS__INTERFACE=vcan0 IMCD_BUS__DBC_PATH=dbc/imcd.dbc IMCD_BUS__STALE_PERIODS=30 \\"
    echo "    IMCD_BUS__CRUISE_STALE_PERIODS=30 IMCD_LOOP__OVERRUN_LIMIT=50 IMCD_TELEMETRY__LOG_FORMAT=json \\"
    echo "    '$BIN/imcd' --config systemd/imcd.toml 2>'$WORK/imcd.log' &"
    echo 'p=$!'
    echo 'sleep 2'
    echo "'$BIN/imcd-plant' --scenario scenarios/thesis.toml --interface vcan0 2>/dev/null &"
    echo 'q=$!'
    echo "sleep $secs"
    echo "grep -E 'VmHWM|VmRSS|VmLck' /proc/\$p/status >'$WORK/status'"
    echo "cat /proc/\$p/smaps >'$WORK/smaps'"
    echo 'kill -TERM $p $q'
    echo 'wait || true'
} >"$WORK/in-vm.sh"
chmod +x "$WORK/in-vm.sh"
VCAN_VM_FORCE_VM=1 scripts/vcan-vm -w "$WORK" -t $((secs + 240)) -- "$WORK/in-vm.sh" >/dev/null
cat "$WORK/status"
python3 - "$WORK/smaps" <<'PY'
import re, sys
rows, cur = {}, None
for line in open(sys.argv[1]):
    m = re.match(r"^[0-9a-f]+-[0-9a-f]+ (\S+) \S+ \S+ \S+\s*(.*)$", line)
    if m:
        cur = (m.group(2).split("/")[-1] or "[anon]", m.group(1))
        rows.setdefault(cur, [0, 0])
        rows[cur][1] += 1
    elif line.startswith("Rss:") and cur:
        rows[cur][0] += int(line.split()[1])
for (name, perm), (kib, n) in sorted(rows.items(), key=lambda r: -r[1][0]):
    if kib:
        print(f"{kib:6d} KiB  {name} {perm} ({n} mapping{'s' if n > 1 else ''})")
print(f"{sum(r[0] for r in rows.values()):6d} KiB  in all")
PY
