#!/usr/bin/env bash
# The shipped units under real systemd: boots the VM with the host's systemd as PID 1
# (scripts/vcan-vm --systemd), installs the package built by scripts/package with dpkg -i,
# creates can0 the way a gateway does (systemd-networkd: a vcan .netdev plus the shipped
# 80-can0.network) and checks, with systemctl, journalctl and candump:
#   - `systemctl enable --now imcd` reaches active only after the bus is open (READY=1), and
#     StatusText shows the state; ACTUATOR_CMD frames flow with imcd-plant driving;
#   - `systemctl stop imcd`: the last ACTUATOR_CMD is the safe command, ExecMainStatus 0;
#   - SIGSTOP of the main process: watchdog kill and one restart (NRestarts=1);
#   - a bad key in /etc/imcd/imcd.toml: exit 78, one journal line naming it, no restart;
#   - can0 deleted: imcd stops (BindsTo); can0 back: imcd starts again by itself.
# Prints the start-up and watchdog-restart times (measured here, never asserted). Fails,
# saying why, when the VM cannot boot or a check fails. Needs root once to install udev (the
# VM's root is this machine's root, read-only, so udev must be installed here).
set -euo pipefail

# ================================================================ inside the VM
if [[ ${1:-} == --in-vm ]]; then
    T=$2
    cd /
    LOG=$T/guest.log
    FIG=$T/figures.txt
    : >"$FIG"
    say() { printf '[vm %6.1f s] %s\n' "$(cut -d' ' -f1 /proc/uptime)" "$*"; }
    fail() {
        echo "systemd_vm: FAIL: $*"
        {
            echo "==== systemctl status imcd"
            systemctl status --no-pager -n 30 imcd.service 2>&1 || true
            echo "==== journal (this boot)"
            journalctl -b --no-pager -o short-monotonic 2>&1 | tail -n 300
        } >"$T/journal.txt" 2>&1
        echo "systemd_vm: the guest's journal tail is in the test's log (journal.txt)"
        exit 1
    }
    # A command that fails outside a check still says where.
    trap 'fail "line $LINENO: $BASH_COMMAND (exit $?)"' ERR
    prop() { systemctl show -p "$1" --value imcd.service; }
    # wait_for SECS DESCRIPTION CMD...: polls CMD every 0.1 s; fails naming DESCRIPTION.
    wait_for() {
        local secs=$1 what=$2 end
        shift 2
        end=$(($(date +%s%N) + secs * 1000000000))
        until "$@"; do
            (($(date +%s%N) < end)) || fail "$what: not within $secs s"
            sleep 0.1
        done
    }
    uptime_us() { awk '{ printf "%d", $1 * 1000000 }' /proc/uptime; }
    is_state() { [[ $(prop ActiveState) == "$1" ]]; }
    # ACTUATOR_CMD rows of a candump log as "ACTIVE THROTTLE_PCT BRAKE_PCT", by column name
    # (the DBC's signal set may grow).
    actuator_rows() {
        imcctl decode "$1" 2>/dev/null | awk -F, '
            NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; next }
            $2 == "ACTUATOR_CMD" && $NF == "ok" {
                print $c["ACTUATOR_CMD.ACTIVE"], $c["ACTUATOR_CMD.THROTTLE_PCT"], $c["ACTUATOR_CMD.BRAKE_PCT"]
            }'
    }

    say "systemd $(systemctl --version | head -n1 | cut -d' ' -f2), state $(systemctl is-system-running || true)"

    # ---------------------------------------------------------------- install the package
    DEB=$(ls "$T"/pkg/imcd_*.deb)
    # man-db's trigger re-indexes every man page of the host: 2-3 minutes under TCG, and not
    # what is tested here. Its own switch turns it off.
    rm -f /var/lib/man-db/auto-update
    dpkg -i "$DEB" >"$T/dpkg.txt" 2>&1 || { cat "$T/dpkg.txt"; fail "dpkg -i $(basename "$DEB")"; }
    say "installed $(basename "$DEB")"
    [[ $(systemctl is-enabled imcd.service || true) == disabled ]] ||
        fail "imcd.service is not disabled after install: $(systemctl is-enabled imcd.service)"
    [[ $(prop FragmentPath) == /lib/systemd/system/imcd.service ]] ||
        fail "systemd does not load the packaged unit: $(prop FragmentPath)"

    # ---------------------------------------------------------------- the CAN link
    # A gateway's CAN adapter appears as a kernel netdev; here a vcan netdev stands in for it.
    # systemd-networkd brings it up with the shipped 80-can0.network; imcd-can0.service (the
    # iproute2 route, which sets a bitrate vcan does not have) is masked, as the docs say.
    mkdir -p /etc/systemd/network
    printf '[NetDev]\nName=can0\nKind=vcan\n' >/etc/systemd/network/70-can0-vcan.netdev
    cp /usr/share/doc/imcd/examples/80-can0.network /etc/systemd/network/
    # (--no-reload: the reload of `systemctl enable imcd` below loads these, the mask and the
    # drop-in at once; each reload costs 5-10 s under TCG.)
    systemctl mask --no-reload imcd-can0.service >/dev/null
    systemctl enable --no-reload systemd-networkd.service >/dev/null 2>&1 ||
        fail "systemctl enable systemd-networkd.service"

    # The emulated CPU of a shared host wakes processes 100-160 ms late at times
    # (docs/vcan-vm.md): as in the demo, the loop-health and staleness limits are raised for
    # the VM, through the environment overrides imcd.toml documents, so that only a real stall
    # (SIGSTOP) stops the watchdog pings. On a gateway the shipped values apply.
    mkdir -p /etc/systemd/system/imcd.service.d
    cat >/etc/systemd/system/imcd.service.d/vm-timing.conf <<'EOF'
[Service]
Environment=IMCD_LOOP__OVERRUN_LIMIT=50 IMCD_BUS__STALE_PERIODS=30
EOF

    systemctl start systemd-networkd.service ||
        fail "systemd-networkd did not start: $(systemctl status --no-pager systemd-networkd 2>&1 | tail -n 5)"
    can0_up() { ip link show can0 2>/dev/null | grep -q '[<,]UP[,>]'; }
    wait_for 30 "networkd bringing can0 up" can0_up
    DEV=$(systemd-escape --path --suffix=device /sys/subsystem/net/devices/can0)
    wait_for 30 "$DEV active" systemctl -q is-active "$DEV"
    say "can0 up (networkd: $(networkctl list --no-legend can0 2>/dev/null | awk '{print $4 "/" $5}')), $DEV active"

    # ---------------------------------------------------------------- start, as a user would
    imcd --check-config --config /etc/imcd/imcd.toml >/dev/null ||
        fail "imcd --check-config on the installed configuration"
    systemctl enable imcd.service 2>&1 | sed 's/^/  /'
    [[ ${PIPESTATUS[0]} == 0 ]] || fail "systemctl enable imcd.service"
    [[ $(prop DropInPaths) == */vm-timing.conf && $(systemctl is-enabled imcd-can0.service || true) == masked ]] ||
        fail "after the reload: drop-ins '$(prop DropInPaths)', imcd-can0.service $(systemctl is-enabled imcd-can0.service)"
    t0=$(date +%s%N)
    timeout 60 systemctl start imcd.service || fail "systemctl start imcd.service failed"
    t1=$(date +%s%N)
    is_state active || fail "imcd.service is $(prop ActiveState) after systemctl start"
    start_us=$(($(prop ActiveEnterTimestampMonotonic) - $(prop ExecMainStartTimestampMonotonic)))
    echo "startup_systemctl_ms $(((t1 - t0) / 1000000))" >>"$FIG"
    echo "startup_exec_to_active_ms $((start_us / 1000))" >>"$FIG"
    say "active: systemctl start took $(((t1 - t0) / 1000000)) ms; ExecMainStart to active $((start_us / 1000)) ms"
    status=$(prop StatusText)
    [[ $status == "controlling on can0 at 100 Hz" ]] || fail "StatusText: '$status'"
    # READY=1 only after the bus is open: imcd's "bus open" line precedes systemd's "Started".
    order=$(journalctl -b -u imcd.service -o cat --no-pager |
        grep -nE 'bus open, DBC loaded|Started imcd' | cut -d: -f1 | tr '\n' ' ')
    read -r l_open l_started _ <<<"$order" || true
    [[ -n ${l_started:-} ]] || fail "journal lacks 'bus open' or 'Started imcd' lines (got line numbers: $order)"
    ((l_open < l_started)) || fail "READY=1 before the bus was open (journal lines $order)"
    say "StatusText '$status'; 'bus open' logged before 'Started'"
    # The hardening in effect: a dynamic user, no capabilities, no new privileges, seccomp.
    pid=$(prop MainPID)
    ps_status=$(cat "/proc/$pid/status")
    uid=$(awk '/^Uid:/ { print $2 }' <<<"$ps_status")
    ((uid != 0)) || fail "imcd runs as root"
    for want in 'CapEff:[[:space:]]+0+$' 'CapPrm:[[:space:]]+0+$' 'NoNewPrivs:[[:space:]]+1$' 'Seccomp:[[:space:]]+2$'; do
        grep -Eq "^$want" <<<"$ps_status" || fail "/proc/$pid/status has no line matching '$want'"
    done
    # Logged for journald: plain lines, no colour escapes.
    ! journalctl -b -u imcd.service -o cat --no-pager | grep -q $'\e\[' ||
        fail "imcd's journal lines carry terminal colour escapes"
    say "main process $pid: uid $uid (DynamicUser), no capabilities, NoNewPrivs, seccomp filter; plain journal lines"

    # ---------------------------------------------------------------- frames with imcd-plant
    cat >/run/scenario.toml <<'EOF'
description = "systemd VM test: engage at 1 s and hold"
duration_s = 900.0
v0_mps = 20.0

[plant]
mode = "linear"

[[driver]]
action = "engage"
at_s = 1.0
EOF
    candump -L can0 >/run/bus1.log 2>/dev/null &
    CANDUMP=$!
    imcd-plant --scenario /run/scenario.toml --interface can0 >/run/plant.log 2>&1 &
    PLANT=$!
    sleep 4
    kill -0 "$PLANT" 2>/dev/null || { cat /run/plant.log; fail "imcd-plant exited"; }
    is_state active || fail "imcd.service is $(prop ActiveState) with imcd-plant running"
    systemctl stop imcd.service || fail "systemctl stop imcd.service failed"
    sleep 0.5
    kill -TERM "$CANDUMP"
    wait "$CANDUMP" || true
    cp /run/bus1.log "$T/bus-stop.log"
    rows=$(actuator_rows /run/bus1.log)
    n=$(wc -l <<<"$rows")
    n_active=$(grep -c '^1 ' <<<"$rows" || true)
    ((n >= 100)) || fail "only $n valid ACTUATOR_CMD frames in 4 s (want >= 100 at 100 Hz)"
    ((n_active > 0)) || fail "no ACTUATOR_CMD with ACTIVE=1: imcd never engaged on imcd-plant's request"
    last=$(tail -n 1 <<<"$rows")
    [[ $last == "0 0.00 0.00" ]] ||
        fail "last ACTUATOR_CMD after systemctl stop is '$last' (ACTIVE THROTTLE BRAKE), not the safe command '0 0.00 0.00'"
    [[ $(prop ExecMainStatus) == 0 && $(prop Result) == success ]] ||
        fail "after systemctl stop: ExecMainStatus $(prop ExecMainStatus), Result $(prop Result)"
    say "$n ACTUATOR_CMD frames ($n_active engaged); stop: last frame '$last' (safe), ExecMainStatus 0"

    # ---------------------------------------------------------------- watchdog
    timeout 60 systemctl start imcd.service || fail "systemctl start imcd.service (before the watchdog test)"
    pid=$(prop MainPID)
    r0=$(prop NRestarts)
    sleep 2
    is_state active || fail "imcd.service is $(prop ActiveState) 2 s after start"
    stop_us=$(uptime_us)
    kill -STOP "$pid"
    restarted() {
        local p
        p=$(prop MainPID)
        [[ $(prop NRestarts) -gt $r0 && $p != 0 && $p != "$pid" ]] && is_state active
    }
    wait_for 30 "restart after SIGSTOP (NRestarts $r0 -> $((r0 + 1)), active)" restarted
    back_us=$(prop ActiveEnterTimestampMonotonic)
    kill -0 "$pid" 2>/dev/null && fail "the stopped process $pid still exists after the restart"
    wd_us=$(journalctl -b -u imcd.service -o export --no-pager | awk -v s="$stop_us" '
        /^__MONOTONIC_TIMESTAMP=/ { t = substr($0, 23) }
        /^MESSAGE=.*[Ww]atchdog timeout/ && t >= s { print t; exit }')
    [[ -n $wd_us ]] || fail "no 'Watchdog timeout' in the journal after SIGSTOP"
    sleep 3
    [[ $(prop NRestarts) == $((r0 + 1)) ]] || fail "NRestarts $(prop NRestarts) 3 s after the watchdog restart (want $((r0 + 1)))"
    is_state active || fail "imcd.service $(prop ActiveState) 3 s after the watchdog restart"
    echo "watchdog_stop_to_timeout_ms $(((wd_us - stop_us) / 1000))" >>"$FIG"
    echo "watchdog_stop_to_active_ms $(((back_us - stop_us) / 1000))" >>"$FIG"
    say "SIGSTOP -> 'Watchdog timeout' $(((wd_us - stop_us) / 1000)) ms -> active again $(((back_us - stop_us) / 1000)) ms; NRestarts $(prop NRestarts)"

    # ---------------------------------------------------------------- can0 goes away and comes back
    pid=$(prop MainPID)
    r0=$(prop NRestarts)
    ip link del can0 || fail "ip link del can0"
    # Stopped by BindsTo=. The safe command cannot reach a vanished interface: imcd says so and
    # exits 1 (systemd/README.md, exit statuses), so the unit ends "failed", truthfully.
    stopped() { is_state inactive || is_state failed; }
    wait_for 20 "imcd.service stopping after can0 was deleted (BindsTo)" stopped
    say "can0 deleted: imcd.service $(prop ActiveState) (Result $(prop Result), ExecMainStatus $(prop ExecMainStatus))"
    journalctl -b -u imcd.service -o cat --no-pager | grep -q 'Stopping imcd.service' ||
        fail "imcd.service ended after can0 went away, but not by a stop job (BindsTo)"
    sleep 3
    stopped || fail "imcd.service is $(prop ActiveState) 3 s after can0 went away (want stopped)"
    [[ $(prop NRestarts) == "$r0" ]] || fail "NRestarts $r0 -> $(prop NRestarts) while can0 is gone"
    ip link add dev can0 type vcan || fail "ip link add can0 type vcan"
    wait_for 30 "networkd bringing the new can0 up" can0_up
    wait_for 30 "imcd.service starting again once can0 is back" is_state active
    [[ $(prop MainPID) != "$pid" ]] || fail "same MainPID after can0 came back"
    sleep 2
    is_state active || fail "imcd.service is $(prop ActiveState) 2 s after can0 came back"
    [[ $(prop StatusText) == "controlling on can0 at 100 Hz" ]] || fail "StatusText after can0 came back: '$(prop StatusText)'"
    timeout 1.5 candump -L can0 >/run/bus2.log 2>/dev/null || true
    n=$(actuator_rows /run/bus2.log | wc -l)
    ((n >= 50)) || fail "only $n ACTUATOR_CMD frames in 1.5 s after can0 came back"
    say "can0 back: imcd.service active again, $n ACTUATOR_CMD frames in 1.5 s"
    systemctl stop imcd.service

    # ---------------------------------------------------------------- a broken configuration
    cp /etc/imcd/imcd.toml /run/imcd.toml.good
    sed -i 's/^\[loop\]$/[loop]\nrate_hzz = 100.0/' /etc/imcd/imcd.toml
    grep -q '^rate_hzz' /etc/imcd/imcd.toml || fail "could not break the configuration"
    r0=$(prop NRestarts)
    if timeout 60 systemctl start imcd.service 2>/dev/null; then fail "imcd.service started with a bad key"; fi
    inv=$(prop InvocationID)
    [[ $(prop ExecMainStatus) == 78 ]] || fail "bad key: ExecMainStatus $(prop ExecMainStatus), want 78"
    sleep 4 # RestartSec=1s: a restart loop would have begun
    is_state failed || fail "bad key: imcd.service is $(prop ActiveState) 4 s later (want failed, no restart)"
    [[ $(prop NRestarts) == "$r0" ]] || fail "bad key: NRestarts $r0 -> $(prop NRestarts) (restart loop)"
    [[ $(prop InvocationID) == "$inv" ]] || fail "bad key: a new invocation started (restart)"
    journalctl --sync 2>/dev/null || true
    lines=$(journalctl -b "_SYSTEMD_INVOCATION_ID=$inv" -o cat --no-pager)
    [[ $(grep -c . <<<"$lines") == 1 ]] || fail "bad key: imcd wrote $(grep -c . <<<"$lines") journal lines, want 1:"$'\n'"$lines"
    grep -q rate_hzz <<<"$lines" || fail "bad key: the journal line does not name rate_hzz: $lines"
    say "bad key: exit 78, no restart, journal: $lines"
    cp /run/imcd.toml.good /etc/imcd/imcd.toml
    systemctl reset-failed imcd.service
    timeout 60 systemctl start imcd.service || fail "start with the configuration restored"
    systemctl stop imcd.service
    [[ $(prop ExecMainStatus) == 0 ]] || fail "final stop: ExecMainStatus $(prop ExecMainStatus)"
    kill -TERM "$PLANT" 2>/dev/null || true

    say "all checks passed"
    exit 0
fi

# ================================================================ on the host
cd "$(dirname "$0")/../.."
fail() {
    echo "systemd_vm: FAIL: $*" >&2
    exit 1
}
t_begin=$(date +%s)

# The VM's root is this machine's: udev (udevd, the device units) must be installed here.
if [[ ! -x /lib/systemd/systemd-udevd && ! -x /usr/lib/systemd/systemd-udevd ]]; then
    ((EUID == 0)) || fail "udev is not installed and this is not root (apt-get install udev)"
    echo "systemd_vm: installing udev"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends udev >/dev/null 2>&1 ||
        { apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -q --no-install-recommends udev >/dev/null; } ||
        fail "apt-get install udev failed"
fi
for tool in /lib/systemd/systemd /lib/systemd/systemd-networkd candump ip dpkg; do
    command -v "$tool" >/dev/null || fail "$tool missing (apt-get install systemd can-utils iproute2)"
done

T=$(mktemp -d "${TMPDIR:-/tmp}/imcd-systemd-vm.XXXXXX")
trap 'rm -rf "$T"' EXIT
mkdir "$T/pkg"
# lintian is package.sh's job; here only the installed result matters.
scripts/package --out "$T/pkg" --no-lintian >"$T/package.txt" 2>&1 ||
    { cat "$T/package.txt" >&2; fail "scripts/package"; }
echo "systemd_vm: package built ($(($(date +%s) - t_begin)) s); booting the VM"

set +e
scripts/vcan-vm --systemd -w "$T" -t 420 -- bash "$PWD/tests/sh/systemd_vm.sh" --in-vm "$T"
rc=$?
set -e
if ((rc != 0)); then
    [[ -f $T/journal.txt ]] && sed 's/^/  journal: /' "$T/journal.txt" >&2
    case $rc in
    124) fail "the VM timed out (420 s)" ;;
    125) fail "the VM could not boot or ended without a status (see the kernel log above)" ;;
    *) fail "a check in the VM failed (exit $rc, see above)" ;;
    esac
fi
[[ -s $T/figures.txt ]] || fail "the VM passed but left no figures"
echo "systemd_vm: figures (TCG VM, 1 vCPU; measured, not asserted):"
sed 's/^/  /' "$T/figures.txt"
echo "systemd_vm: total $(($(date +%s) - t_begin)) s; 1 passed, 0 failed"
