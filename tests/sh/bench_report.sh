#!/usr/bin/env bash
# scripts/bench's merging, table and --compare (bench/report.py) on the part JSON fixtures of
# tests/fixtures/bench: good parts merge into one results file and one table spliced between
# the BENCHMARKS.md markers (the text around them kept); a part that failed, wrote no JSON or
# broke the contract is a FAILED row with its reason and exit 1; --compare gives each ratio's
# change and the figures only in one file; bad JSON is one line and a non-zero exit, as is an
# unknown --only part of scripts/bench. No timing is judged.
set -euo pipefail
cd "$(dirname "$0")/../.."
FIX=tests/fixtures/bench
T=$(mktemp -d "${TMPDIR:-/tmp}/imcd-bench-report.XXXXXX")
trap 'rm -rf "$T"' EXIT
fail=0
passed=0
check() { # check NAME CONDITION-COMMAND...
    local name=$1
    shift
    if "$@"; then
        passed=$((passed + 1))
    else
        echo "bench_report: FAIL: $name" >&2
        fail=1
    fi
}
has() { grep -qF -- "$2" "$1"; }
hasnt() { ! grep -qF -- "$2" "$1"; }
one_line() { [[ $(wc -l <"$1") -eq 1 ]]; }
report() { python3 bench/report.py "$@"; }

cp -r "$FIX/parts" "$T/parts"
bench_md() { printf 'intro\n<!-- bench:begin -->\nthe old table\n<!-- bench:end -->\noutro\n' >"$1"; }

# 1. Good parts only: exit 0, every figure in the results, the table printed and spliced.
bench_md "$T/B.md"
set +e
report merge --meta "$FIX/meta.json" --dir "$T/parts" --results "$T/r.json" --md "$T/r.md" \
    --benchmarks "$T/B.md" alpha=0 beta=0 >"$T/out" 2>"$T/err"
rc=$?
set -e
check "merge of good parts exits 0 (got $rc: $(cat "$T/err"))" test "$rc" -eq 0
check "the results hold the 6 figures, in order, with their part" python3 - "$T/r.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
ids = [(f["part"], f["id"]) for f in r["figures"]]
assert ids == [("alpha", "alpha.echo.p50"), ("alpha", "alpha.imcd.p50"), ("alpha", "alpha.rss"),
               ("beta", "beta.floor"), ("beta", "beta.sim"), ("beta", "beta.extra")], ids
assert [p["status"] for p in r["parts"]] == ["ok", "ok"], r["parts"]
assert r["machine"]["cpu"] == "Test CPU @ 2.10GHz" and r["commit"] == "0123456789ab"
assert r["quick"] is False and r["seconds"] == 321.0 and r["date"].startswith("2026-12-17")
assert r["parts"][0]["env"]["runs"] == "3"
PY
check "table header" has "$T/r.md" "| group | what | value | floor | ratio | goal | met |"
check "a figure over its floor, goal missed" has "$T/r.md" \
    "|  | alpha imcd p50 | 34 us | 14 us | 2.43 | ratio <= 1.25 | **no** |"
check "a value goal met" has "$T/r.md" "| Group B | peak RSS | 3.4 MiB | - | - | <= 10 MiB | yes |"
check "a large value" has "$T/r.md" "| beta extra | 1.25 M frames/s | - | - | - | - |"
check "the machine line" has "$T/r.md" "Test CPU @ 2.10GHz, 2 cores, Linux 6.1.0-test, rustc 1.95.0"
check "each part's environment" has "$T/r.md" "\`alpha\`: where: vcan-vm, icount; runs: 3."
check "the table is printed" cmp -s "$T/out" "$T/r.md"
check "BENCHMARKS keeps the text around the markers" python3 - "$T/B.md" "$T/r.md" <<'PY'
import sys
b, t = open(sys.argv[1]).read(), open(sys.argv[2]).read()
assert b == "intro\n<!-- bench:begin -->\n" + t + "<!-- bench:end -->\noutro\n", b
PY

# 2. With a failed part (exit 1), one whose JSON is cut short and one breaking the contract:
#    FAILED rows with their reasons, the good parts still merged, exit 1.
bench_md "$T/B.md"
set +e
report merge --meta "$FIX/meta.json" --dir "$T/parts" --results "$T/r2.json" --md "$T/r2.md" \
    --benchmarks "$T/B.md" alpha=0 gamma=1 delta=0 epsilon=0 beta=0 >"$T/out2" 2>&1
rc=$?
set -e
check "merge with failed parts exits 1 (got $rc)" test "$rc" -eq 1
check "a part that exited non-zero, with its last stderr line" has "$T/r2.md" \
    "| part \`gamma\` | **FAILED**: exit 1: gamma: qemu-system-x86_64 not found |"
check "a part whose JSON is not JSON" has "$T/r2.md" "| part \`delta\` | **FAILED**: delta.json is not JSON"
check "a part whose ratio is not value / floor" has "$T/r2.md" \
    "**FAILED**: epsilon.json breaks the contract: figure 1 (epsilon.x): ratio 2.0 is not value / floor.value = 3"
check "the good parts are still in the table" has "$T/r2.md" "| beta sim | 80 ns/step | 40 ns/step | 2 |"
check "the failure is said on stdout" has "$T/out2" "FAILED: gamma, delta, epsilon"
check "the failed parts' status and seconds" python3 - "$T/r2.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
st = {p["part"]: (p["status"], p["seconds"]) for p in r["parts"]}
assert st == {"alpha": ("ok", 200.5), "gamma": ("FAILED", 7.5), "delta": ("FAILED", 3.0),
              "epsilon": ("FAILED", 0.0), "beta": ("ok", 20.0)}, st
assert not [f for f in r["figures"] if f["part"] in ("gamma", "delta", "epsilon")]
PY
check "BENCHMARKS gets the FAILED rows too" has "$T/B.md" "| part \`gamma\` | **FAILED**"

# 3. --compare: the changed ratio, an unchanged one, a floor (value change), and the ids only
#    in one file.
report compare "$FIX/old.json" "$T/r.json" --as OLD.json >"$T/cmp"
check "a changed ratio: old, new, change, values" has "$T/cmp" \
    "| alpha.imcd.p50 | 2 | 2.43 | +21.5 % | 28 us | 34 us |"
check "an unchanged ratio" has "$T/cmp" "| beta.sim | 2 | 2 | +0.0 % | 80 ns/step | 80 ns/step |"
check "a floor compares by value" has "$T/cmp" "| alpha.echo.p50 | - | - | +0.0 % (value) | 14 us | 14 us |"
check "a figure only in the old file" has "$T/cmp" "Only in OLD.json: alpha.gone"
check "figures only in the new file" has "$T/cmp" "alpha.rss, beta.floor, beta.extra"
check "a figure in one file only is no row" hasnt "$T/cmp" "| alpha.gone |"

# 4. Bad JSON: one line naming the file, exit 2 (compare and merge's metadata).
set +e
report compare "$FIX/parts/delta/delta.json" "$T/r.json" >"$T/o4" 2>"$T/e4"
rc=$?
set -e
check "compare of bad JSON exits 2 (got $rc)" test "$rc" -eq 2
check "compare of bad JSON says so in one line" one_line "$T/e4"
check "the line names the file" has "$T/e4" "delta.json: a bench result is not JSON"
echo '{"figures": [{"id": "x"}]}' >"$T/nofig.json"
set +e
report compare "$T/nofig.json" "$T/r.json" >/dev/null 2>"$T/e5"
rc=$?
set -e
check "a result without values exits 2 (got $rc)" test "$rc" -eq 2
check "and says so in one line" one_line "$T/e5"
printf '{"date": ' >"$T/badmeta.json"
set +e
report merge --meta "$T/badmeta.json" --dir "$T/parts" --results "$T/r6.json" --md "$T/r6.md" \
    alpha=0 >/dev/null 2>"$T/e6"
rc=$?
set -e
check "bad metadata exits 2 (got $rc)" test "$rc" -eq 2
check "bad metadata is one line" one_line "$T/e6"
check "nothing written after bad metadata" test ! -e "$T/r6.json"

# 5. scripts/bench refuses an unknown part and an unreadable --compare before doing anything.
set +e
scripts/bench --only nosuch >/dev/null 2>"$T/e7"
rc=$?
set -e
check "scripts/bench --only nosuch exits 64 (got $rc)" test "$rc" -eq 64
check "and names the part" has "$T/e7" "--only: no part 'nosuch'"
set +e
scripts/bench --only "" >/dev/null 2>&1
rc=$?
set -e
check "scripts/bench --only '' exits 64, it does not run every part (got $rc)" test "$rc" -eq 64
set +e
scripts/bench --compare "$FIX/parts/delta/delta.json" >/dev/null 2>"$T/e8"
rc=$?
set -e
check "scripts/bench --compare BAD exits 64 (got $rc)" test "$rc" -eq 64
check "in one line" one_line "$T/e8"

((fail == 0)) || exit 1
echo "bench_report: $passed passed, 0 failed"
