#!/usr/bin/env bash
# bench/latency/in-vm.sh: the inside of bench/parts/latency.sh, run in one scripts/vcan-vm
# boot (vcan0, vcan1, module can-gw). For each scenario and subject it starts the subject,
# runs examples/bench_latency_driver against it and leaves the driver's JSON (plus imcd's
# last loop-timing line and vcan0's drop counters) in OUT as SCENARIO.SUBJECT.json.
#
# Usage: in-vm.sh OUT FRAMES RATE_HZ MAX_S BIN_DIR EXAMPLES_DIR ECHO_C SCENARIO...
#   MAX_S caps each measurement (the driver's --max-seconds: fewer frames, and it says so)
#   scenarios (SCENARIO or SCENARIO:SUBJECT,... for a subset): quiet (cangw, echo_c,
#   echo_tokio, imcd), and the loads flood, badcrc, hog, hog0 (imcd under the load)
set -euo pipefail
OUT=$1 FRAMES=$2 RATE=$3 MAX_S=$4 BIN=$5 EX=$6 ECHO_C=$7
shift 7
DBC=dbc/imcd.dbc
PIDS=()
cleanup() {
    local p
    for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
    cangw -F 2>/dev/null || true
}
trap cleanup EXIT

log() { echo "[latency in-vm] $*" >&2; }

stat() { cat "/sys/class/net/vcan0/statistics/$1"; }

# run_subject SCENARIO SUBJECT: starts SUBJECT, measures, stops it.
run_subject() {
    local scen=$1 subj=$2 pid="" drv=echo
    local res="$OUT/$scen.$subj.json" imcd_log="$OUT/$scen.imcd.log"
    case $subj in
    cangw)
        cangw -A -s vcan0 -d vcan1 -e -f 210:7FF
        drv=cangw
        ;;
    echo_c)
        "$ECHO_C" vcan0 210 100 &
        pid=$!
        ;;
    echo_tokio)
        "$EX/bench_echo_tokio" vcan0 210 100 &
        pid=$!
        ;;
    imcd)
        # The loop rate is the trigger rate; staleness 1 s, the cruise message's 2 s (a
        # loaded host stalls the VM for 0.3 s and more: the figure is the latency, not the
        # fault path). `env` execs imcd, so $! is imcd itself and SIGTERM reaches it.
        env IMCD_LOOP__RATE_HZ="$RATE" IMCD_BUS__STALE_PERIODS="$RATE" \
            IMCD_BUS__CRUISE_STALE_PERIODS=$((RATE * 2)) \
            "$BIN/imcd" --config bench/latency/imcd.toml 2>"$imcd_log" &
        pid=$!
        drv=imcd
        ;;
    *) log "unknown subject $subj"; return 1 ;;
    esac
    [[ -n $pid ]] && PIDS+=("$pid")
    local rxd0 txd0 rc=0
    rxd0=$(stat rx_dropped) txd0=$(stat tx_dropped)
    "$EX/bench_latency_driver" --subject "$drv" --frames "$FRAMES" --rate-hz "$RATE" \
        --max-seconds "$MAX_S" --dbc "$DBC" >"$res.tmp" || rc=$?
    local rxd1 txd1 line=""
    rxd1=$(stat rx_dropped) txd1=$(stat tx_dropped)
    # imcd's own account: its last loop-timing line (totals since its start, at most 1 s
    # old), taken before its inputs go stale.
    [[ $subj == imcd ]] && line=$(grep 'loop timing' "$imcd_log" | tail -n 1 || true)
    if [[ $subj == cangw ]]; then
        cangw -F
    else
        kill -TERM "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    fi
    # Why imcd changed state, if it did (its log stays in OUT).
    [[ $subj == imcd ]] && grep -E 'state change|refused' "$imcd_log" | tail -n 5 >&2
    if ((rc != 0)); then
        log "$scen/$subj: the driver failed (exit $rc)"
        [[ $subj == imcd ]] && grep -v 'loop timing' "$imcd_log" | tail -n 20 >&2
        rm -f "$res.tmp"
        return 1
    fi
    # Beside the driver's JSON: the interface's drop counters and imcd's own account.
    {
        printf '{"vcan0_rx_dropped": %d, "vcan0_tx_dropped": %d' $((rxd1 - rxd0)) $((txd1 - txd0))
        if [[ $subj == imcd ]]; then
            [[ -n $line ]] || { log "$scen/imcd: no loop timing line in its log"; return 1; }
            local k v
            printf ', "imcd_log": {'
            local sep=""
            for k in ticks overruns rx_channel_drops send_drops lateness_p99_us compute_p99_us state; do
                [[ $line =~ [[:space:]]$k=([^[:space:]]+) ]] || { log "no $k= in: $line"; return 1; }
                v=${BASH_REMATCH[1]}
                [[ $v =~ ^[0-9]+$ ]] || v="\"$v\""
                printf '%s"%s": %s' "$sep" "$k" "$v"
                sep=", "
            done
            printf '}'
        fi
        printf '}\n'
    } >"$OUT/$scen.$subj.extra.json"
    mv "$res.tmp" "$res"
    log "$scen/$subj: $(cat "$res")"
}

# load_start SCENARIO: starts the scenario's load, its pids in LOAD.
LOAD=()
load_start() {
    LOAD=()
    case $1 in
    flood)
        # Foreign ID 0x400 (in no DBC message) as fast as the one CPU allows.
        cangen vcan0 -g 0 -i -I 400 -L 8 -D r &
        LOAD+=($!)
        ;;
    badcrc)
        # Every consumed ID with a wrong CRC byte, well below the receive-validity bucket's
        # trip ratio (a bad frame costs 5, a good one drains 1, three bad in a row trip) even
        # when a loaded host slows the driver to a fifth of its rate: 10 Hz on the trigger
        # (500 Hz good), 1 Hz on the 100 Hz inputs. imcd rejects them and stays engaged; at
        # rates near the trip ratio it faults (CRC) and refuses to engage, as it must. A stall
        # of the driver alone can still let bad frames pile up and trip a stream: imcd then
        # faults, the driver engages it again and the figures count it.
        local id msg gap
        for spec in 210:VEHICLE_DYNAMICS:100 200:WHEEL_SPEEDS:1000 110:CRUISE_CMD:1000; do
            IFS=: read -r id msg gap <<<"$spec"
            cangen vcan0 -g "$gap" -i -I "$id" -L "$(dlc "$msg")" \
                -D "$("$EX/bench_latency_driver" --bad-crc-hex "$msg" --dbc "$DBC")" &
            LOAD+=($!)
        done
        ;;
    hog)
        # A busy loop at the lowest priority on the VM's only CPU: what it costs is the
        # wake-up preemption of the hog, not a share of the CPU.
        nice -n 19 bash -c 'while :; do :; done' &
        LOAD+=($!)
        ;;
    hog0)
        # The same busy loop at the same priority as everything else.
        bash -c 'while :; do :; done' &
        LOAD+=($!)
        ;;
    *) log "unknown scenario $1"; return 1 ;;
    esac
    PIDS+=("${LOAD[@]}")
    sleep 0.3
}
load_stop() {
    local p
    for p in "${LOAD[@]}"; do kill "$p" 2>/dev/null || true; done
    for p in "${LOAD[@]}"; do wait "$p" 2>/dev/null || true; done
    LOAD=()
}
dlc() { awk -v m="$1" '$1 == "BO_" && $3 == m ":" { print $4; exit }' "$DBC"; }

rc=0
for arg in "$@"; do
    # SCENARIO or SCENARIO:SUBJECT,... (a subset, for trying one out)
    scen=${arg%%:*} subjects=""
    [[ $arg == *:* ]] && subjects=${arg#*:}
    if [[ $scen == quiet ]]; then
        for s in $(tr , ' ' <<<"${subjects:-cangw,echo_c,echo_tokio,imcd}"); do
            run_subject quiet "$s" || rc=1
        done
    else
        load_start "$scen"
        for s in $(tr , ' ' <<<"${subjects:-imcd}"); do run_subject "$scen" "$s" || rc=1; done
        load_stop
    fi
done
exit $rc
