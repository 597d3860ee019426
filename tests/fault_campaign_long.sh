#!/usr/bin/env bash
# The fault campaign's long form (docs/reliability.md, "Fault campaign"):
# every run of tests/it/faults.rs, tests/it/alarm_faults.rs and tests/it/overload.rs
# at the sizes the issue asks for (20 kills, 20 broker restarts, absences of
# 60 s, 60 s of HTTP load and of overload, 10^5 mutated payloads), then,
# with --fuzz, every fuzz target for 10 minutes. CI runs the short form
# (`cargo test`); this took 14.5 minutes on 2 cores on 2026-12-17, plus an
# hour with --fuzz.
#
# Needs what .ci/run installs (mosquitto, cargo-fuzz for --fuzz). Each run's
# figure lines (what the tests print) go to stdout and, whole, to
# target/fault-campaign/<run>.log. Exits non-zero on the first failure.
#
# Usage: tests/fault_campaign_long.sh [--fuzz]
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/fault-campaign
mkdir -p "$out"
export ROTORTWIN_REQUIRE_E2E=1

run() {
  local name=$1 test=$2 filter=$3
  shift 3
  local t0
  t0=$(date +%s)
  echo "== $name: $* cargo test --release --test it $test::$filter"
  if ! env "$@" cargo test --release --test it "$test::$filter" -- --nocapture --test-threads=1 \
    >"$out/$name.log" 2>&1; then
    tail -60 "$out/$name.log"
    echo "FAILED: $name (log: $out/$name.log)"
    exit 1
  fi
  # The figure lines the tests print (eprintln), not the daemon's log.
  grep -E "kills|broker restarts|broker down|idle connections|oversized packet|^overload:|^mutated:|journaled" \
    "$out/$name.log" | grep -vE "^20[0-9]{2}-|^test |INFO|WARN|ERROR" || true
  echo "   ($(( $(date +%s) - t0 )) s)"
}

cargo build --release --tests -q
run sigkill-20 faults a_daemon_sigkilled ROTORTWIN_FAULT_ROUNDS=20
run broker-restarts-20 faults broker_restarts ROTORTWIN_BROKER_RESTARTS=20
run absences-60s faults a_broker_down ROTORTWIN_ABSENCE_S=60
run http-60s faults a_thousand ROTORTWIN_HTTP_LOAD_S=60
run oversized faults an_oversized
run twin-sigkill-20 alarm_faults active ROTORTWIN_FAULT_ROUNDS=20
run twin-broker-restarts-20 alarm_faults broker_restarts ROTORTWIN_BROKER_RESTARTS=20
run twin-broker-away-kill alarm_faults away
run overload-60s overload five_times ROTORTWIN_OVERLOAD_S=60
run mutated-100000 overload mutated ROTORTWIN_MUTATED=100000

if [ "${1:-}" = "--fuzz" ]; then
  echo "== fuzz: every target for 10 minutes"
  fuzz/run.sh 600
fi
echo "== the long form passed; logs in $out/"
