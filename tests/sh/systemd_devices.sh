#!/usr/bin/env bash
# Checks that every `.device` unit the shipped units (and their docs) name is one udev really
# creates for a network interface. systemd-analyze verify cannot catch a wrong name: a
# BindsTo= on a device unit that never appears only fails at start, after the 90 s job timeout
# ("Dependency failed").
#
# The expected name is derived, not written down: the SYSTEMD_ALIAS udev gives network
# interfaces (99-systemd.rules, e.g. /sys/subsystem/net/devices/$name) with the interface of
# each unit, escaped by `systemd-escape --path --suffix=device`.
set -euo pipefail

root="$(cd "$(dirname "$0")/../.." && pwd)"
fail=0
checked=0
err() {
    echo "systemd_devices: FAIL: $*" >&2
    fail=1
}

command -v systemd-escape >/dev/null || {
    echo "systemd_devices: FAIL: systemd-escape not found (apt-get install systemd)" >&2
    exit 1
}

# The alias template for network interfaces, from the installed udev rules.
rules=""
for f in /usr/lib/udev/rules.d/99-systemd.rules /lib/udev/rules.d/99-systemd.rules; do
    [ -r "$f" ] && rules="$f" && break
done
[ -n "$rules" ] || {
    echo "systemd_devices: FAIL: no 99-systemd.rules (apt-get install udev)" >&2
    exit 1
}
alias_template="$(sed -n 's/^SUBSYSTEM=="net".*ENV{SYSTEMD_ALIAS}+="\([^"]*\$name\)".*/\1/p' "$rules" | head -n1)"
[ -n "$alias_template" ] || {
    echo "systemd_devices: FAIL: no network-interface SYSTEMD_ALIAS in $rules" >&2
    exit 1
}
echo "udev alias for network interfaces: $alias_template ($rules)"

device_unit() { systemd-escape --path --suffix=device "${alias_template/\$name/$1}"; }

# The interface imcd opens (bus.interface in the shipped config).
iface="$(sed -n 's/^interface = "\([^"]*\)".*/\1/p' "$root/systemd/imcd.toml" | head -n1)"
[ -n "$iface" ] || {
    echo "systemd_devices: FAIL: no bus.interface in systemd/imcd.toml" >&2
    exit 1
}
expected="$(device_unit "$iface")"
echo "bus.interface = $iface: device unit $expected"

# Both units must be bound to the interface's device unit and ordered after it.
for unit in imcd.service imcd-can0.service; do
    f="$root/systemd/$unit"
    for key in BindsTo After; do
        grep -Eq "^$key=(.* )?$expected( |$)" "$f" ||
            err "$unit: no $key=$expected"
    done
done

# imcd-can0.service must configure the same interface it is bound to.
while read -r link_iface; do
    [ "$link_iface" = "$iface" ] ||
        err "imcd-can0.service configures $link_iface but imcd uses $iface"
done < <(sed -n 's/.*ip link set \([^ ]*\).*/\1/p' "$root/systemd/imcd-can0.service" | sort -u)

# Every .device name anywhere in the units or the docs must be one udev creates.
shopt -s nullglob
files=("$root"/systemd/* "$root/README.md" "$root"/docs/*.md)
shopt -u nullglob
while IFS=: read -r file line name; do
    checked=$((checked + 1))
    # Which interface does this name claim to be for? Unescape it and match the template.
    path="$(systemd-escape --unescape --path "${name%.device}")"
    prefix="${alias_template%\$name}"
    if [ "${path#"$prefix"}" = "$path" ]; then
        err "${file#"$root"/}:$line: $name is not a network-interface device unit (udev's are $(device_unit NAME))"
        continue
    fi
    want="$(device_unit "${path#"$prefix"}")"
    [ "$name" = "$want" ] ||
        err "${file#"$root"/}:$line: $name: udev creates $want"
done < <(grep -HnoE '[A-Za-z0-9_\\.:-]+\.device\b' "${files[@]}" || true)

[ "$checked" -gt 0 ] || err "no .device unit found in systemd/ (the units lost their dependencies)"
if [ "$fail" -ne 0 ]; then
    exit 1
fi
echo "systemd_devices: $checked device-unit names match udev; 1 passed, 0 failed"
