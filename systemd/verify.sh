#!/usr/bin/env bash
# Check systemd/rotortwin.service with `systemd-analyze verify`, and its
# sandbox with `systemd-analyze security` (exposure at most 1.6).
#
# Usage: systemd/verify.sh [PATH-TO-ROTORTWIN-BINARY]
#
# verify fails when an Exec*= binary does not exist, so the unit is copied to
# a temporary directory with /usr/local/bin/rotortwin replaced by the given
# binary (default: target/debug/rotortwin in the repo) and the copy is checked.
# Exits non-zero if verify fails or prints any line about rotortwin.service;
# lines about other units on this system are shown but ignored.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
unit_name="rotortwin.service"
unit="$here/$unit_name"
bin="${1:-$repo/target/debug/rotortwin}"

if ! command -v systemd-analyze >/dev/null 2>&1; then
    echo "verify.sh: systemd-analyze not found" >&2
    exit 2
fi
if [[ ! -x "$bin" ]]; then
    echo "verify.sh: $bin is not an executable (build it, or pass a path)" >&2
    exit 2
fi
bin="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
# The copy keeps the unit's file name: verify derives the unit name from it.
sed "s#/usr/local/bin/rotortwin#${bin}#g" "$unit" >"$tmp/$unit_name"

set +e
out="$(systemd-analyze verify "$tmp/$unit_name" 2>&1)"
rc=$?
set -e

[[ -n "$out" ]] && printf '%s\n' "$out"
ours="$(printf '%s\n' "$out" | grep -F "$unit_name" || true)"

if [[ -n "$ours" ]]; then
    echo "verify.sh: FAIL: systemd-analyze verify reported problems with $unit_name" >&2
    exit 1
fi
if [[ $rc -ne 0 ]]; then
    echo "verify.sh: FAIL: systemd-analyze verify exited with $rc" >&2
    exit 1
fi
# The sandbox's exposure figure must not get worse than the 1.6 of the unit
# before the hardening of issue 14 (it is 1.1 with it).
max_exposure="1.6"
exposure="$(systemd-analyze security --offline=true "$tmp/$unit_name" 2>/dev/null \
    | sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')"
if [[ -z "$exposure" ]]; then
    echo "verify.sh: FAIL: systemd-analyze security gave no exposure figure" >&2
    exit 1
fi
if ! awk -v e="$exposure" -v m="$max_exposure" 'BEGIN { exit !(e <= m) }'; then
    echo "verify.sh: FAIL: exposure $exposure is above $max_exposure" >&2
    exit 1
fi
echo "verify.sh: OK: $unit_name (ExecStart binary $bin), exposure $exposure"
