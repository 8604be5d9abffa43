#!/usr/bin/env bash
# Scripts, tests and docs honour CARGO_TARGET_DIR: none names a build product by the default
# ./target path (`target/release/imcd`, `$ROOT/target/debug/...`), which does not exist when
# cargo builds elsewhere (CARGO_TARGET_DIR, build.target-dir). Scripts ask cargo
# (`cargo metadata`'s target_directory), Rust tests use CARGO_BIN_EXE_*, docs write
# `${CARGO_TARGET_DIR:-target}/release/...`.
#
# And the scripts really do: with CARGO_TARGET_DIR pointing elsewhere, the path they compute is
# the one cargo reports.
set -euo pipefail
cd "$(dirname "$0")/../.."
fail=0

# Default-target paths: "target/" + a profile, not right after "}" (the ${VAR:-target} form).
while IFS= read -r hit; do
    echo "target_dir: FAIL: $hit: names ./target; use cargo's target directory" >&2
    fail=1
done < <(grep -rnE '(^|[^}])\btarget/(release|debug)\b' \
    scripts tests/*.rs tests/vcan tests/sh README.md systemd docs BENCHMARKS.md 2>/dev/null |
    grep -v '^tests/sh/target_dir.sh:' || true)

# The scripts' way of finding the target directory follows CARGO_TARGET_DIR.
elsewhere=$(mktemp -d "${TMPDIR:-/tmp}/imcd-target-dir.XXXXXX")
trap 'rm -rf "$elsewhere"' EXIT
got=$(CARGO_TARGET_DIR="$elsewhere" cargo metadata --no-deps --format-version 1 |
    sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
[[ $got == "$elsewhere" ]] || {
    echo "target_dir: FAIL: cargo metadata says '$got' for CARGO_TARGET_DIR=$elsewhere" >&2
    fail=1
}
for s in scripts/demo scripts/hil-replay; do
    grep -qF "cargo metadata --no-deps --format-version 1 | sed -n 's/.*\"target_directory\"" "$s" || {
        echo "target_dir: FAIL: $s does not ask cargo for the target directory" >&2
        fail=1
    }
done

((fail == 0)) || exit 1
echo "target_dir: 1 passed, 0 failed"
