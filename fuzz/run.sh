#!/usr/bin/env bash
# Runs every fuzz target for a fixed budget and prints libFuzzer's final
# stats line for each. Needs cargo-fuzz (`cargo install cargo-fuzz`); the
# single stable toolchain is enough with RUSTC_BOOTSTRAP=1 (cargo fuzz
# passes nightly-only sanitizer flags). Usage: fuzz/run.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")"
budget=${1:-60}
for t in decode_json_v1 decode_sparkplug_b replay_mcap daemon_config calibration_spec core_messages; do
  mkdir -p "corpus/$t"
  log=$(mktemp)
  RUSTC_BOOTSTRAP=1 cargo fuzz run -O "$t" "corpus/$t" -- \
    -max_total_time="$budget" -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 >"$log" 2>&1 || {
    tail -40 "$log"; echo "FUZZ FAILURE in $t"; exit 1; }
  runs=$(grep -m1 'stat::number_of_executed_units' "$log" | awk '{print $2}')
  cov=$(grep -E '^#[0-9]+.*(DONE|pulse)' "$log" | tail -1 | sed -E 's/.*cov: ([0-9]+).*/\1/')
  echo "$t: ${budget} s, ${runs} executions, coverage ${cov} edges, no crash"
  rm -f "$log"
done
