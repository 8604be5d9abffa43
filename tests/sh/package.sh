#!/usr/bin/env bash
# The Debian package: scripts/package builds it (lintian must report no error or warning that
# the shipped overrides do not explain), its metadata and contents are what the package
# promises (dpkg-deb -I / -c), and it installs, works, keeps a locally edited conffile, and
# removes and purges cleanly in a throwaway root (dpkg --root).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT_DIR=$PWD
T=$(mktemp -d "${TMPDIR:-/tmp}/imcd-package-test.XXXXXX")
trap 'rm -rf "$T"' EXIT
fail() {
    echo "package.sh: FAIL: $*" >&2
    exit 1
}

# scripts/test builds the release binaries before this suite (build-release): packaging must
# use them as they are, not rebuild them (a SOURCE_DATE_EPOCH in cargo's environment made the
# cc-using build script of psm, and all that depends on it, dirty on every new commit).
cargo build --release --bins --quiet
REL=$(cargo metadata --no-deps --format-version 1 | sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')/release
built=$(stat -c %y "$REL/imcd")
scripts/package --out "$T/out"
[[ $(stat -c %y "$REL/imcd") == "$built" ]] ||
    fail "scripts/package rebuilt the release binaries that cargo build --release --bins had just built"
DEB=$(ls "$T"/out/imcd_*.deb)
[[ -f $DEB ]] || fail "no .deb in $T/out"

# ---------------------------------------------------------------- metadata
INFO=$(dpkg-deb -I "$DEB")
for want in '^ Package: imcd$' '^ Architecture: ' '^ Depends: .*libc6' '^ Maintainer: ' \
    '^ Description: ' '^ Installed-Size: [0-9]+$'; do
    grep -qE "$want" <<<"$INFO" || fail "control: no line matching '$want'"$'\n'"$INFO"
done
[[ $(dpkg-deb -f "$DEB" Version) == "$(sed -n 's/^version = "\([^"]*\)"/\1/p' Cargo.toml | head -n1)" ]] ||
    fail "Version is not Cargo.toml's"
dpkg-deb --ctrl-tarfile "$DEB" | tar -xO ./conffiles | grep -qx /etc/imcd/imcd.toml ||
    fail "/etc/imcd/imcd.toml is not a conffile"

# ---------------------------------------------------------------- contents
LIST=$(dpkg-deb -c "$DEB")
for path in ./usr/bin/imcd ./usr/bin/imcd-plant ./usr/bin/imcctl \
    ./lib/systemd/system/imcd.service ./lib/systemd/system/imcd-can0.service \
    ./etc/imcd/imcd.toml ./usr/share/imcd/imcd.dbc \
    ./usr/share/doc/imcd/README.md ./usr/share/doc/imcd/systemd-README.md \
    ./usr/share/doc/imcd/thesis-errata.md ./usr/share/doc/imcd/copyright \
    ./usr/share/doc/imcd/changelog.gz \
    ./usr/share/man/man1/imcd.1.gz ./usr/share/man/man1/imcd-plant.1.gz \
    ./usr/share/man/man1/imcctl.1.gz ./usr/share/man/man1/imcctl-decode.1.gz \
    ./usr/share/bash-completion/completions/imcctl ./usr/share/zsh/vendor-completions/_imcd \
    ./usr/share/fish/vendor_completions.d/imcd-plant.fish; do
    grep -qE " $path\$" <<<"$LIST" || fail "the package lacks $path"
done
! grep -vqE '^[-dl][rwx-]{9} root/root ' <<<"$LIST" || fail "files not owned by root/root"
grep -E ' ./usr/bin/[^/]+$' <<<"$LIST" | grep -qvE '^-rwxr-xr-x ' && fail "a program is not 0755"
! grep -qE 'target/|/work/|\.\./' <<<"$LIST" || fail "build paths in the package"
# Nothing enables a unit: no symlinks into *.wants, and the maintainer scripts call no enable.
! grep -q '\.wants/' <<<"$LIST" || fail "the package enables a unit"
! dpkg-deb --ctrl-tarfile "$DEB" | tar -xO ./postinst | grep -v '^ *#' |
    grep -qE '(systemctl|deb-systemd-helper|deb-systemd-invoke|invoke-rc.d).*(enable|start)' ||
    fail "postinst enables or starts a unit"

# ---------------------------------------------------------------- install in a throwaway root
R=$T/root
mkdir -p "$R/var/lib/dpkg/info" "$R/var/lib/dpkg/updates" "$R/var/lib/dpkg/triggers"
: >"$R/var/lib/dpkg/status"
DPKG=(dpkg --root="$R" --log=/dev/null --force-depends --force-script-chrootless --force-unsafe-io)
"${DPKG[@]}" -i "$DEB" >"$T/dpkg.txt" 2>&1 || { cat "$T/dpkg.txt" >&2; fail "dpkg -i"; }
status=$(dpkg-query --admindir="$R/var/lib/dpkg" -W -f '${Status}' imcd)
[[ $status == "install ok installed" ]] || fail "installed status: $status"
dpkg-query --admindir="$R/var/lib/dpkg" -W -f '${Conffiles}\n' imcd | grep -q ' /etc/imcd/imcd.toml ' ||
    fail "dpkg did not register the conffile"

# The installed programs, run from elsewhere, find the installed DBC and configuration.
cd "$T"
"$R/usr/bin/imcd-plant" --check --scenario "$ROOT_DIR/scenarios/thesis.toml" >/dev/null ||
    fail "installed imcd-plant --check"
"$R/usr/bin/imcctl" decode "$ROOT_DIR/tests/fixtures/logs/imcd_sample.log" >"$T/decode.csv" 2>/dev/null ||
    fail "installed imcctl decode"
[[ $(wc -l <"$T/decode.csv") -eq 13 ]] || fail "installed imcctl decode: $(wc -l <"$T/decode.csv") lines"
IMCD_BUS__DBC_PATH="$R/usr/share/imcd/imcd.dbc" "$R/usr/bin/imcd" --check-config \
    --config "$R/etc/imcd/imcd.toml" >/dev/null || fail "installed imcd --check-config"
cp "$ROOT_DIR/tests/fixtures/logs/thesis-2dof.toml" "$R/etc/imcd/imcd.toml"
# Output captured first: `| grep -q` stops reading at the match, and under pipefail the
# SIGPIPE (141) of the lines imcctl still writes failed this check 4 times in 6.
replay=$("$R/usr/bin/imcctl" replay "$ROOT_DIR/tests/fixtures/logs/thesis-2dof.log" --tolerance 0) ||
    fail "installed imcctl replay with /etc/imcd/imcd.toml: exit $?"
grep -q '^match: every command' <<<"$replay" || fail "installed imcctl replay: no match line:"$'\n'"$replay"
zcat "$R/usr/share/man/man1/imcctl.1.gz" | grep -q '^\.TH imcctl 1' || fail "imcctl.1 is not a man page"
bash -c "source '$R/usr/share/bash-completion/completions/imcctl' && complete -p imcctl" >/dev/null ||
    fail "the bash completion does not load"
cd "$ROOT_DIR"

# A locally edited conffile survives a reinstall and a remove; purge deletes it.
echo '# edited here' >>"$R/etc/imcd/imcd.toml"
"${DPKG[@]}" --force-confold -i "$DEB" >"$T/dpkg.txt" 2>&1 || { cat "$T/dpkg.txt" >&2; fail "reinstall"; }
grep -q '^# edited here$' "$R/etc/imcd/imcd.toml" || fail "reinstall overwrote the edited conffile"
"${DPKG[@]}" -r imcd >"$T/dpkg.txt" 2>&1 || { cat "$T/dpkg.txt" >&2; fail "dpkg -r"; }
[[ ! -e $R/usr/bin/imcd ]] || fail "dpkg -r left /usr/bin/imcd"
[[ -f $R/etc/imcd/imcd.toml ]] || fail "dpkg -r removed the conffile"
"${DPKG[@]}" -P imcd >"$T/dpkg.txt" 2>&1 || { cat "$T/dpkg.txt" >&2; fail "dpkg -P"; }
[[ ! -e $R/etc/imcd/imcd.toml ]] || fail "purge left /etc/imcd/imcd.toml"
left=$(cd "$R" && find . -path ./var -prune -o ! -type d -print)
[[ -z $left ]] || fail "files left after purge: $left"

echo "package.sh: $(basename "$DEB"): contents, install, conffile, remove and purge; 1 passed, 0 failed"
