#!/usr/bin/env bash
# bench/latency/assemble.py turns the latency runs' files into the bench contract's figures:
# fixtures of runs (no VM, no timing) in, figures with the right floors, ratios and goals out;
# a missing run, or a quiet imcd run with an answer that was not ACTIVE, fails it (exit 1, the
# reason in "failed") without inventing the figures.
set -euo pipefail
cd "$(dirname "$0")/../.."
W=$(mktemp -d "${TMPDIR:-/tmp}/bench-latency-test.XXXXXX")
trap 'rm -rf "$W"' EXIT
fail=0
no() { echo "bench_latency_assemble: FAIL: $*" >&2; fail=1; }

run() { # run SCEN SUBJ P50 ACTIVE (writes a driver JSON + extra JSON into $W/work/rt)
    local d=$W/work/rt
    mkdir -p "$d"
    cat >"$d/$1.$2.json" <<EOF
{"n": 100, "p50_us": $3, "p99_us": $(($3 * 2)), "p999_us": $(($3 * 3)), "max_us": $(($3 * 4)),
 "unanswered": 1, "driver_rx_drops": 0, "extra_answers": 4, "ambiguous_pairs": 5, "active_answers": $4, "left_active": 0, "frames_asked": 100, "capped": false}
EOF
    if [[ $2 == imcd ]]; then
        echo '{"vcan0_rx_dropped": 2, "vcan0_tx_dropped": 0, "imcd_log": {"ticks": 120, "overruns": 3, "rx_channel_drops": 0, "send_drops": 0, "lateness_p99_us": 9, "compute_p99_us": 4, "state": "active"}}' >"$d/$1.$2.extra.json"
    else
        echo '{"vcan0_rx_dropped": 0, "vcan0_tx_dropped": 0}' >"$d/$1.$2.extra.json"
    fi
}
assemble() {
    python3 bench/latency/assemble.py --work "$W/work" --quick 0 --seconds 1 --rates 1000,500 \
        --modes rt --out "$W/out.json" 2>"$W/err"
}
value() { # value ID FIELD
    python3 -c 'import json,sys
d = {f["id"]: f for f in json.load(open(sys.argv[1]))["figures"]}
print(d[sys.argv[2]][sys.argv[3]] if sys.argv[2] in d else "absent")' "$W/out.json" "$1" "$2"
}

run quiet cangw 5 100
run quiet echo_c 10 100
run quiet echo_tokio 12 100
run quiet imcd 12 100
for l in flood badcrc hog; do run "$l" imcd 20 100; done
assemble || no "a complete set failed: $(cat "$W/err")"
[[ $(value latency.rt.imcd.p50 ratio) == 1.2 ]] || no "imcd p50 ratio $(value latency.rt.imcd.p50 ratio), want 1.2"
[[ $(value latency.rt.imcd.p50 met) == True ]] || no "imcd p50 1.2x should meet ratio_max 1.25"
[[ $(value latency.rt.imcd.p99 goal) == None ]] || no "only p50 has a goal"
[[ $(value latency.rt.imcd_vs_cangw.p50 ratio) == 2.4 ]] || no "imcd against cangw $(value latency.rt.imcd_vs_cangw.p50 ratio), want 2.4"
[[ $(value latency.rt.echo_c.p50 floor) == None ]] || no "the C echo is a floor: no floor of its own"
[[ $(value latency.rt.flood.imcd.p50 ratio) == 2.0 ]] || no "flood ratio against the quiet C echo: $(value latency.rt.flood.imcd.p50 ratio)"
[[ $(value latency.rt.hog.imcd.overruns value) == 3 ]] || no "imcd's overruns from its log"
[[ $(value latency.rt.hog.imcd.inactive_answers met) == True ]] || no "0 inactive answers meets value_max 0"
[[ $(value latency.rt.badcrc.imcd.ambiguous_pairs value) == 5 ]] || no "bad-CRC run: ambiguous pairs reported"
[[ $(value latency.rt.hog.imcd.ambiguous_pairs value) == absent ]] || no "ambiguous pairs only where foreign trigger frames are sent"

# A load run whose answers were partly not ACTIVE: a figure that misses its goal.
run hog imcd 20 90
assemble || no "an inactive load run is a figure, not a failure"
[[ $(value latency.rt.hog.imcd.inactive_answers value) == 10 ]] || no "inactive answers counted"
[[ $(value latency.rt.hog.imcd.inactive_answers met) == False ]] || no "10 inactive answers miss value_max 0"

# A quiet imcd run outside Active, and a missing run: exit 1, named, figures left out.
run quiet imcd 12 99
rm "$W/work/rt/flood.imcd.json"
if assemble; then no "a quiet run outside Active and a missing run passed"; fi
grep -q "rt/quiet/imcd (left Active" "$W/out.json" || no "the inactive quiet run is not named in failed"
grep -q "rt/flood/imcd" "$W/out.json" || no "the missing run is not named in failed"
[[ $(value latency.rt.imcd.p50 value) == absent ]] || no "figures of a failed run were written"
[[ $(value latency.rt.flood.imcd.p50 value) == absent ]] || no "figures of a missing run were written"
((fail == 0)) && echo "bench_latency_assemble: ok"
exit $fail
