#!/usr/bin/env bash
# The README's main command, shortened: scripts/demo on the thesis scenario compressed to 20 s
# (tests/fixtures/scenarios/thesis-short.toml). Checks that it leaves the files it promises:
# both candump logs with imcd's commands in them, both decoded CSVs, a PNG, the effective
# configs, the structure each run asked for on the bus shown in IMCD_STATUS, and a summary
# with both runs engaged and no fault. Also that a --duration that cuts
# the scenario's events off is refused before anything runs.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=$(mktemp -d "${TMPDIR:-/tmp}/imcd-demo-test.XXXXXX")
trap 'rm -rf "$OUT" "$OUT-cut" "$OUT-cut.err"' EXIT
fail() { echo "demo.sh: $*" >&2; exit 1; }
if scripts/demo --duration 20 --out "$OUT-cut" 2>"$OUT-cut.err"; then
    fail "a --duration before the scenario's disturbance was accepted"
fi
grep -q 'not within the run' "$OUT-cut.err" || fail "no clear error for a cut scenario: $(cat "$OUT-cut.err")"
scripts/demo --scenario tests/fixtures/scenarios/thesis-short.toml --out "$OUT"
for s in 2dof 1dof; do
    [[ -s $OUT/$s.log ]] || fail "$s.log missing"
    grep -q ' 100#' "$OUT/$s.log" || fail "$s.log has no ACTUATOR_CMD"
    grep -q ' 210#' "$OUT/$s.log" || fail "$s.log has no VEHICLE_DYNAMICS"
    head -1 "$OUT/$s.csv" | grep -q '^t,message,' || fail "$s.csv has no decode header"
    [[ -s $OUT/$s.config.toml ]] || fail "$s.config.toml missing"
done
# The structure was chosen on the bus: IMCD_STATUS.ACTIVE_STRUCTURE (1 1-DOF, 2 2-DOF) shows
# the requested one while active, never the other.
structures() { # structures CSV: the distinct ACTIVE_STRUCTURE values of its status rows
    awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "IMCD_STATUS.ACTIVE_STRUCTURE") c = i; next }
        $2 == "IMCD_STATUS" && c { print $c }' "$1" | sort -u | tr '\n' ' '
}
[[ $(structures "$OUT/2dof.csv") == "0 2 " ]] || fail "2dof run's ACTIVE_STRUCTURE values: $(structures "$OUT/2dof.csv")"
[[ $(structures "$OUT/1dof.csv") == "0 1 " ]] || fail "1dof run's ACTIVE_STRUCTURE values: $(structures "$OUT/1dof.csv")"
[[ $(head -c 4 "$OUT/fig42.png" | od -An -tx1 | tr -d ' ') == 89504e47 ]] || fail "fig42.png is not a PNG"
grep -q '^2-DOF: set-point step +1.00 m/s' "$OUT/summary.txt" || fail "summary lacks the 2-DOF step"
grep -q '^1-DOF: set-point step +1.00 m/s' "$OUT/summary.txt" || fail "summary lacks the 1-DOF step"
[[ $(grep -c 'faults reported: none' "$OUT/summary.txt") == 2 ]] || fail "faults during the demo: $(grep faults "$OUT/summary.txt")"
echo "demo.sh: ok"
