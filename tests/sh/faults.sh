#!/usr/bin/env bash
# The fault suite's fast subset: `scripts/faults --quick` (stop of all inputs,
# VEHICLE_DYNAMICS stopping while WHEEL_SPEEDS continue, a corrupted CRC, a foreign sender,
# SIGTERM while braking, a bus-off error frame; timer and frame trigger), in one icount VM.
# Fails when any case fails (see RELIABILITY.md for the full run, `scripts/faults`). Also
# checks that bad arguments are refused before anything runs.
set -euo pipefail
cd "$(dirname "$0")/../.."
fail() { echo "faults.sh: $*" >&2; exit 1; }
if scripts/faults --only no-such-case 2>/tmp/faults-sh.err; then fail "an unknown case was accepted"; fi
grep -q "unknown case 'no-such-case'" /tmp/faults-sh.err || fail "no clear error for an unknown case"
if scripts/faults --modes sometimes 2>/tmp/faults-sh.err; then fail "an unknown mode was accepted"; fi
grep -q "unknown mode 'sometimes'" /tmp/faults-sh.err || fail "no clear error for an unknown mode"
rm -f /tmp/faults-sh.err
OUT=$(mktemp -d "${TMPDIR:-/tmp}/imcd-faults-test.XXXXXX")
trap 'rm -rf "$OUT"' EXIT
rc=0
scripts/faults --quick --out "$OUT" | tee "$OUT/table.txt" || rc=$?
# Every case judged: 6 cases x 2 modes rows, each PASS or FAIL.
rows=$(grep -cE '^\| [a-z0-9-]+ \| (timer|frame) \|' "$OUT/table.txt" || true)
[[ $rows == 12 ]] || fail "expected 12 judged rows, got $rows"
((rc == 0)) || fail "some fault cases failed (exit $rc): see the table above"
echo "faults.sh: ok"
